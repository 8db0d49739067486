//! Rigid-body settle test (feature `physics`): drop the predicted scene into a simulator and
//! measure how far objects move. A plausible scene is already at rest, so large displacements
//! reveal floating, unsupported or interpenetrating objects that static checks may miss.
//!
//! Without the feature the report says so (`available: false`).

use crate::physical::{PhysObject, PhysicalOptions, SettleReport};
use crate::prediction::PredRelation;

#[cfg(not(feature = "physics"))]
pub fn settle(
    _objects: &[PhysObject],
    _rel: &[PredRelation],
    opts: &PhysicalOptions,
) -> SettleReport {
    SettleReport {
        available: false,
        seconds: opts.settle_seconds,
        note: Some("settle test needs ras-eval's `physics` feature (rapier3d)".into()),
        ..SettleReport::default()
    }
}
