//! Scalar nodes (`debug.*`) for the engine's own tests, benches and demos.
//!
//! They live in the engine, not in the node crate, so that `cargo test -p ras-engine` can test
//! scheduling, caching and validation on real nodes without depending on `ras-nodes` (which
//! depends on the engine: a dev-dependency the other way would give the tests a second copy of
//! every engine type). The built-in registry of `ras-nodes` registers them too.

use crate::{NodeError, Registry, Value};

mod add;
mod constant;
mod delay;
mod fail_if;
mod fallback;
mod panic;
mod range;
mod round;
mod sum;

pub use add::Add;
pub use constant::Constant;
pub use delay::Delay;
pub use fail_if::FailIf;
pub use fallback::Fallback;
pub use panic::Panic;
pub use range::Range;
pub use round::Round;
pub use sum::Sum;

/// Registers every `debug.*` node type under `id`, the caller's build id (it enters their
/// cache keys as every built-in's does).
pub fn register(reg: &mut Registry, id: &str) {
    reg.builtin(Add::new(), id);
    reg.builtin(Constant::new(), id);
    reg.builtin(Delay::new(), id);
    reg.builtin(FailIf::new(), id);
    reg.builtin(Fallback::new(), id);
    reg.builtin(Panic::new(), id);
    reg.builtin(Range::new(), id);
    reg.builtin(Round::new(), id);
    reg.builtin(Sum::new(), id);
}

/// A registry holding only the `debug.*` node types, with a fixed build id.
pub fn registry() -> Registry {
    let mut reg = Registry::new();
    register(
        &mut reg,
        concat!("ras-engine-debug-", env!("CARGO_PKG_VERSION")),
    );
    reg
}

pub(crate) fn scalar(v: &Value, port: &str) -> Result<f64, NodeError> {
    v.as_scalar()
        .ok_or_else(|| NodeError::input(port, "not a number"))
}
