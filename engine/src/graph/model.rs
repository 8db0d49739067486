//! The YAML shape of a graph file, exactly as written (before validation).

use indexmap::IndexMap;
use serde::Deserialize;

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphFile {
    pub version: u32,
    #[serde(default)]
    pub description: String,
    /// Graph input name -> type name.
    #[serde(default)]
    pub inputs: IndexMap<String, String>,
    /// Graph params with their defaults.
    #[serde(default)]
    pub params: IndexMap<String, serde_json::Value>,
    pub nodes: IndexMap<String, NodeDecl>,
    /// Graph output name -> reference.
    #[serde(default)]
    pub outputs: IndexMap<String, String>,
}

/// A node or a `map` scope. Both shapes share one struct (rather than an untagged enum) so that
/// serde's errors keep naming the offending field and line.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeDecl {
    #[serde(rename = "type")]
    pub ty: Option<String>,
    #[serde(default)]
    pub inputs: IndexMap<String, String>,
    #[serde(default)]
    pub params: serde_json::Map<String, serde_json::Value>,
    /// `false` forces this node to run every time.
    pub cache: Option<bool>,
    #[serde(default)]
    pub doc: String,
    /// `map` scopes only: the list to fan out over.
    pub map: Option<String>,
    #[serde(rename = "as")]
    pub as_name: Option<String>,
    pub nodes: Option<IndexMap<String, NodeDecl>>,
    #[serde(default)]
    pub outputs: IndexMap<String, String>,
    pub concurrency: Option<usize>,
}
