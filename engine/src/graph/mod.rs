//! Pipeline graphs: the YAML format, source locations, and validation into a [`Plan`].
//!
//! The format (version 1):
//!
//! ```yaml
//! version: 1
//! description: what this pipeline does
//! inputs:  { video: Path }             # graph inputs and their types, bound by `ras run --input`
//! params:  { k: 20 }                   # graph params with defaults; node params say `$k`
//! nodes:
//!   geometry: { type: geometry.estimate, inputs: { frames: frames.out } }
//!   objects:                           # a map: runs its nodes once per list element
//!     map: instances.list              # a List<T> output
//!     as: instance                     # inside, `$instance` is one element of type T
//!     concurrency: 4                   # optional bound on elements in flight
//!     nodes:
//!       view: { type: view.select, inputs: { instance: $instance, geometry: geometry.out } }
//!     outputs: { view: view.out }      # gathered: objects.view is List<type of view.out>
//! outputs: { scene: scene.out }
//! ```
//!
//! An `iterate` scope runs its body K times in order, each time with the previous iteration's
//! state (paper Stage 4: render at T(i-1), match, solve, score):
//!
//! ```yaml
//!   align:
//!     iterate: { times: $iterations, keep: best_by(iou), stop: solve.stop }
//!     as: i                               # optional: `$i` is the iteration index (Scalar, from 0)
//!     state: { pose: asset.pose, iou: score0.iou }   # initial values, from outside the body
//!     nodes: { ... }                      # inside, `$pose` and `$iou` are the previous state
//!     next: { pose: solve.pose, iou: score.iou }     # body outputs, same types as the state
//! ```
//!
//! Its outputs are, for every state `s`, `align.s` (the kept state: the last one, or the best by
//! a Scalar state) and `align.s_history` (`List<T>`: the initial state and one per completed
//! iteration). Inner nodes are not cached one by one (unless `cache_iterations: true`); the
//! scope's result is, keyed by everything the body reads.
//!
//! References: `node.port` names an output of a node in the same scope or an enclosing one
//! (inner names shadow outer ones); `$name` names a `map` element (`as:`) or a graph input.

mod extends;
mod locate;
mod model;
mod plan;
mod validate;

pub use locate::SourceMap;
pub use model::{json_schema, GraphFile, IterateDecl, NodeDecl};
pub use plan::{Keep, Plan, PlanKind, PlanNode, PlanOutput, Ref, Scope};
pub use validate::{
    load_graph, load_graph_str, ErrorKind, Overrides, ValidationError, ValidationErrors,
};
