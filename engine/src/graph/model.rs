//! The YAML shape of a graph file, exactly as written (before validation).
//!
//! These structs are what serde reads; they check only shape (unknown keys are errors). Every
//! meaning (types, references, params, ordering) is checked later by `validate`, which reports
//! against the source lines. The doc comments here are also the descriptions of the JSON Schema
//! that `ras graph schema` prints (`docs/graph.schema.json`), so they speak to graph authors.

use indexmap::IndexMap;
use schemars::JsonSchema;
use serde::Deserialize;

/// One graph file: a pipeline (`nodes`), or an overlay that `extends` a base graph and changes it
/// with `replace`, `remove`, `rewire` and `add`.
#[derive(Clone, Debug, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GraphFile {
    /// Format version; this build reads version 1 only.
    pub version: u32,
    /// What this pipeline does, for `ras graph show` and readers.
    #[serde(default)]
    pub description: String,
    /// Graph input name -> type name.
    #[serde(default)]
    pub inputs: IndexMap<String, String>,
    /// Graph params with their defaults.
    #[serde(default)]
    pub params: IndexMap<String, serde_json::Value>,
    /// Node id -> declaration. Ids are letters, digits, `_` and `-`, starting with a letter or
    /// `_`; order does not matter (validation sorts nodes by what they read).
    #[serde(default)]
    pub nodes: IndexMap<String, NodeDecl>,
    /// Graph output name -> reference.
    #[serde(default)]
    pub outputs: IndexMap<String, String>,
    /// A base graph (path relative to this file) that this one changes node by node
    /// (see `extends.rs`).
    pub extends: Option<String>,
    /// Node path (`objects/align/solve`) -> the declaration that replaces the base's.
    #[serde(default)]
    pub replace: IndexMap<String, NodeDecl>,
    /// Node paths removed from the base.
    #[serde(default)]
    pub remove: Vec<String>,
    /// `NODE.PORT` -> new source (`null` disconnects).
    #[serde(default)]
    pub rewire: IndexMap<String, Option<String>>,
    /// Node path -> a node the base does not have.
    #[serde(default)]
    pub add: IndexMap<String, NodeDecl>,
}

/// A node: a task of a registered type (`type`), a `map` scope or an `iterate` scope.
// All three shapes share one struct (rather than an untagged enum) so that serde's errors keep
// naming the offending field and line; validation checks that a node uses one shape's keys.
#[derive(Clone, Debug, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NodeDecl {
    /// A registered node type (`geometry.estimate`); `ras plugins list` shows them all.
    #[serde(rename = "type")]
    pub ty: Option<String>,
    /// Input port -> reference: `node.port` (an output in this scope or an enclosing one) or
    /// `$name` (a graph input, a map element or an iterate state).
    #[serde(default)]
    pub inputs: IndexMap<String, String>,
    /// Param name -> value, checked against the node type's param specs; a string `$name`
    /// takes the graph param `name`.
    #[serde(default)]
    pub params: serde_json::Map<String, serde_json::Value>,
    /// `false` forces this node to run every time.
    pub cache: Option<bool>,
    /// Free text for readers of the graph; ignored by validation and the cache.
    #[serde(default)]
    pub doc: String,
    /// `map` scopes only: the list to fan out over.
    pub map: Option<String>,
    /// `map`: the name the element is bound to inside the body (`$name`); `iterate`: the
    /// optional name of the iteration index (a Scalar from 0).
    #[serde(rename = "as")]
    pub as_name: Option<String>,
    /// `map` and `iterate` scopes only: the body, node id -> declaration.
    pub nodes: Option<IndexMap<String, NodeDecl>>,
    /// `map` scopes only: gathered output -> `node.port` of a body node; outside the map it is
    /// a `List` of that port's type, one entry per element.
    #[serde(default)]
    pub outputs: IndexMap<String, String>,
    /// `map` scopes only: at most this many elements in flight (default: the config's
    /// `objects.concurrency`).
    pub concurrency: Option<usize>,
    /// `iterate` scopes only: how many times, what to keep, when to stop.
    pub iterate: Option<IterateDecl>,
    /// `iterate` scopes only: loop-carried state name -> reference to its initial value.
    #[serde(default)]
    pub state: IndexMap<String, String>,
    /// `iterate` scopes only: state name -> body output that becomes the next iteration's state.
    #[serde(default)]
    pub next: IndexMap<String, String>,
}

/// `iterate: { times: K, keep: best_by(iou), stop: solve.stop, cache_iterations: false }`.
#[derive(Clone, Debug, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct IterateDecl {
    /// An integer or `$graph_param`.
    pub times: serde_json::Value,
    /// `last` (default) or `best_by(STATE)` where STATE is a Scalar state; ties keep the
    /// earliest state, the initial one included.
    pub keep: Option<String>,
    /// A Scalar output of the body: non-zero ends the loop, and that iteration's `next` state
    /// is discarded (a solver that found too few matches).
    pub stop: Option<String>,
    /// Cache every inner node of every iteration (default: only the scope's result is cached).
    pub cache_iterations: Option<bool>,
}

/// The JSON Schema (draft 2020-12) of graph files, from these structs and their serde
/// attributes, so it accepts what the parser accepts: the same keys, `deny_unknown_fields` as
/// `additionalProperties: false`, `default`ed keys optional, `null` wherever an `Option` is.
/// It checks shape only; types, references and params are checked by `ras graph check`.
/// `ras graph schema` prints it; `docs/graph.schema.json` is its checked-in copy, which a test
/// keeps equal to it.
pub fn json_schema() -> serde_json::Value {
    let mut schema = schemars::schema_for!(GraphFile);
    schema.insert(
        "title".into(),
        "ReplicateAnyScene graph file (version 1)".into(),
    );
    serde_json::to_value(&schema).expect("a schema serialises")
}
