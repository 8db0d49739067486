//! Built-in node types, one per file, grouped by the stage of the method they belong to.
//!
//! `debug.*` nodes are small arithmetic and control nodes used to test and benchmark the engine
//! (cache behaviour, concurrency, failure handling); they are documented and stable so that users
//! can use them to try the engine too.

use ras_engine::Registry;

pub mod debug;

/// Identity of this build of the built-in nodes (see build.rs), part of every cache key.
pub const BUILD_ID: &str = env!("RAS_NODES_BUILD_ID");

/// Registers every built-in node type.
pub fn register_all(reg: &mut Registry) {
    debug::register(reg);
}

/// A registry with every built-in node type.
pub fn builtin_registry() -> Registry {
    let mut r = Registry::new();
    register_all(&mut r);
    r
}
