//! The set of node types a graph may use.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use ras_plugin_api::abi::NodeManifest;

use crate::node::Node;

/// Where a node type came from (shown by `ras plugins list`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Origin {
    /// Compiled into the binary (`ras-nodes`, the engine's debug nodes).
    Builtin,
    /// Loaded from a plugin library.
    Plugin {
        /// The library file.
        path: PathBuf,
        /// The plugin's name as its manifest gives it.
        plugin: String,
    },
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Origin::Builtin => f.write_str("built in"),
            Origin::Plugin { path, plugin } => {
                write!(f, "plugin `{plugin}` from {}", path.display())
            }
        }
    }
}

/// A registered node type with its implementation identity.
#[derive(Clone)]
pub struct Registered {
    /// The implementation.
    pub node: Arc<dyn Node>,
    /// Part of every cache key: changes whenever the implementation's code could have changed
    /// (a hash of the sources for built-ins, of the library file for plugins).
    pub build_id: String,
    /// Where the type came from.
    pub origin: Origin,
}

impl Registered {
    /// The node type's manifest.
    pub fn manifest(&self) -> &NodeManifest {
        self.node.manifest()
    }
}

/// Type name -> node type: what validation resolves `type:` against and the executor runs.
/// A name is registered once; a second registration is refused, never shadowing the first.
#[derive(Clone, Default)]
pub struct Registry {
    nodes: BTreeMap<String, Registered>,
    /// The version of the typed port layouts the built-in nodes speak, set by whoever registers
    /// them (`ras-nodes`); the engine only compares it with what plugin nodes declare.
    layout_version: Option<u32>,
}

/// Two registrations claimed the same type name.
#[derive(Debug, thiserror::Error)]
#[error("node type `{type_name}` is registered twice ({first} and {second})")]
pub struct DuplicateType {
    /// The contested type name.
    pub type_name: String,
    /// The registration that stays.
    pub first: Origin,
    /// The registration refused.
    pub second: Origin,
}

impl Registry {
    /// An empty registry (the binary adds the built-ins, then plugins).
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a node type under its manifest's type name; `build_id` enters the cache key of
    /// every run of it. Refuses a name already taken.
    pub fn register(
        &mut self,
        node: Arc<dyn Node>,
        build_id: &str,
        origin: Origin,
    ) -> Result<(), DuplicateType> {
        let name = node.manifest().type_name.clone();
        if let Some(existing) = self.nodes.get(&name) {
            return Err(DuplicateType {
                type_name: name,
                first: existing.origin.clone(),
                second: origin,
            });
        }
        self.nodes.insert(
            name,
            Registered {
                node,
                build_id: build_id.to_string(),
                origin,
            },
        );
        Ok(())
    }

    /// Registers a built-in node; a duplicate built-in is a programming error.
    pub fn builtin(&mut self, node: impl Node, build_id: &str) {
        self.register(Arc::new(node), build_id, Origin::Builtin)
            .expect("built-in node types are unique");
    }

    /// Sets the typed port layout version plugin nodes must declare to be loaded
    /// ([`NodeManifest::layout_version`]). The engine knows no layout; it compares numbers.
    pub fn set_layout_version(&mut self, version: u32) {
        self.layout_version = Some(version);
    }

    /// The layout version set by [`Registry::set_layout_version`], if any.
    pub fn layout_version(&self) -> Option<u32> {
        self.layout_version
    }

    /// The node type registered under `type_name`.
    pub fn get(&self, type_name: &str) -> Option<&Registered> {
        self.nodes.get(type_name)
    }

    /// Every node type, by name (sorted).
    pub fn iter(&self) -> impl Iterator<Item = (&String, &Registered)> {
        self.nodes.iter()
    }

    /// Number of registered types.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether no type is registered.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Up to three registered names closest to `name`, for "did you mean" hints.
    pub fn suggest(&self, name: &str) -> Vec<String> {
        let mut scored: Vec<(usize, &String)> = self
            .nodes
            .keys()
            .map(|k| (edit_distance(k, name), k))
            .collect();
        scored.sort();
        scored
            .into_iter()
            .filter(|(d, _)| *d <= 4)
            .take(3)
            .map(|(_, k)| k.clone())
            .collect()
    }
}

/// Levenshtein distance, for suggestions only.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != *cb))
                .min(prev[j + 1] + 1)
                .min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}
