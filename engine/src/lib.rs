//! The engine: everything that is not a node.
//!
//! A pipeline is a YAML graph ([`graph`]) whose nodes are instances of node types registered in a
//! [`Registry`] (built-in or loaded from plugins by [`plugin_host`]). Loading a graph validates it
//! completely against the registry — every port typed, every param checked — and yields a [`Plan`].
//! [`exec::Executor`] runs a plan on tokio with a bounded CPU pool, fanning out `map` scopes per
//! object, and consults the content-addressed [`cache::Cache`] for every node run. What happened is
//! recorded in a [`report::RunReport`].
//!
//! Invariants worth knowing before changing anything here:
//! - A node's cache key depends only on *content* (input value hashes, canonical params, node
//!   identity including a build hash, backend config, model file digests). Never on paths of
//!   intermediate results, times or run ids.
//! - Cache writes are atomic (temporary file then rename); a reader never sees half an entry.
//! - A value's hash is the hash of its wire encoding ([`ras_plugin_api::Value::encode`]); the
//!   bytes stored on disk are those same bytes, so verification is a re-hash.

pub mod cache;
pub mod cache_lock;
pub mod config;
pub mod debug;
pub mod exec;
pub mod graph;
pub mod hash;
pub mod node;
pub mod params;
pub mod plugin_host;
pub mod registry;
pub mod report;

pub use config::Config;
pub use graph::{Plan, ValidationError};
pub use node::{Node, NodeContext, NodeError, NodeInputs, NodeOutputs, Recorder};
pub use ras_plugin_api::abi::{NodeManifest, ParamKind, ParamSpec, PortSpec, ResourceClass};
pub use ras_plugin_api::{bytes_to_f32s, f32s_to_bytes, PortType, Value};
pub use registry::Registry;

/// Bumped whenever the meaning of a cache key or entry changes; old entries then simply miss.
pub const CACHE_SCHEMA_VERSION: u32 = 1;
