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
//! References: `node.port` names an output of a node in the same scope or an enclosing one
//! (inner names shadow outer ones); `$name` names a `map` element (`as:`) or a graph input.

mod locate;
mod model;
mod plan;
mod validate;

pub use locate::SourceMap;
pub use model::{GraphFile, NodeDecl};
pub use plan::{Plan, PlanKind, PlanNode, PlanOutput, Ref, Scope};
pub use validate::{
    load_graph, load_graph_str, ErrorKind, Overrides, ValidationError, ValidationErrors,
};
