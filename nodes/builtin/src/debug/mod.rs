//! Engine test and demo nodes working on scalars.

use ras_engine::{NodeError, Registry, Value};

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

pub fn register(reg: &mut Registry) {
    let id = crate::BUILD_ID;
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

pub(crate) fn scalar(v: &Value, port: &str) -> Result<f64, NodeError> {
    v.as_scalar()
        .ok_or_else(|| NodeError::input(port, "not a number"))
}
