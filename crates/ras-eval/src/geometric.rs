//! Geometric metrics (MonoSDF protocol): accuracy, completeness, Chamfer, precision / recall /
//! F-score at a distance threshold (5 cm) and normal consistency, over surface samples of the
//! whole scene and of each matched object.
//!
//! **Sampling floor.** Prediction and ground truth are sampled independently (separate random
//! streams per side and object, see [`crate::sampling::stream_seed`]), as in MonoSDF, so even
//! identical surfaces give a non-zero Chamfer distance. The report measures it: the metrics of
//! the ground truth against a second independent sampling of itself at the same count
//! ([`SamplingFloor`]); a goal below it is unreachable. For `N`
//! uniform samples on area `A` (density `λ = N/A`) the expected nearest-neighbour distance of a
//! 2-D Poisson process is `1 / (2 √λ)`, i.e. `CD_floor ≈ 0.5 √(A/N)` — about 1.6 mm for a
//! 20 m² scene at 200k samples, far below the 5 cm F-score threshold. [`sampling_floor`]
//! reports it beside every result so a reader can tell "perfect" from "limited by sampling".
//! Normal consistency has a floor of the same origin: on parts thinner than the sample spacing
//! (door frames, shelf boards) a sample's nearest neighbour may lie on a perpendicular face,
//! so identical meshes score NC = 1 only on smooth, thick surfaces or at high sample counts.

use ras_geometry::metrics::{geometry_metrics, GeometryMetrics};
use serde::Serialize;

use crate::error::EvalError;
use crate::sampling::Samples;

/// Expected Chamfer distance between two independent uniform samplings of the same surface
/// of area `area` with `n` points each: `0.5 √(area / n)`.
pub fn sampling_floor(area: f64, n: usize) -> f64 {
    if n == 0 || area.is_nan() || area <= 0.0 {
        return 0.0;
    }
    0.5 * (area / n as f64).sqrt()
}

/// Metrics between two sample sets.
pub fn compare(pred: &Samples, gt: &Samples, threshold: f64) -> Result<GeometryMetrics, EvalError> {
    if pred.is_empty() || gt.is_empty() {
        return Err(EvalError::Empty(
            "geometric metrics need samples on both surfaces".into(),
        ));
    }
    Ok(geometry_metrics(
        &pred.points,
        &pred.normals,
        &gt.points,
        &gt.normals,
        threshold,
    )?)
}

/// Scene-level geometry: with the alignment applied (the headline number) and in the
/// prediction's own frame (to show what the alignment contributed).
#[derive(Clone, Debug, Serialize)]
pub struct SceneGeometry {
    /// Prediction mapped into the GT world by the report's alignment: the headline number.
    pub aligned: GeometryMetrics,
    /// Prediction in its own room frame: the difference to `aligned` is what the alignment contributed.
    pub unaligned: GeometryMetrics,
    /// Surface samples per side ([`crate::EvalOptions::scene_samples`]).
    pub samples: usize,
    /// What a perfect prediction scores at this sample count.
    pub sampling_floor: SamplingFloor,
    /// F-score distance threshold (metres).
    pub threshold: f64,
}

/// The ground truth against an independent sampling of itself (same count, same threshold).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SamplingFloor {
    /// Chamfer distance (metres) of two independent samplings of the ground truth.
    pub chamfer: f64,
    /// F-score at the threshold of those two samplings (below 1 only through sampling noise).
    pub fscore: f64,
    /// Normal consistency of those two samplings.
    pub normal_consistency: f64,
    /// The Poisson estimate `0.5 √(A_gt / N)` of the Chamfer floor.
    pub estimate: f64,
    /// Whether the measured floor came from a [`crate::gt_figures::FigureStore`] (an earlier
    /// evaluation of the same ground-truth content and settings).
    pub cached: bool,
}

/// Geometry of one matched object pair, in the aligned frame.
#[derive(Clone, Debug, Serialize)]
pub struct ObjectGeometry {
    /// Object id in the prediction's `scene.json`.
    pub pred_id: u64,
    /// Ground-truth object id.
    pub gt_id: u32,
    /// Ground-truth label of the pair.
    pub label: String,
    /// Metrics of the pair's aligned meshes, sampled with [`crate::EvalOptions::object_samples`] each.
    pub metrics: GeometryMetrics,
    /// Poisson estimate of the Chamfer floor of this object at that sample count (metres; see [`sampling_floor`]).
    pub sampling_floor: f64,
}

/// Mean of per-object metrics (each field averaged), `None` for no objects.
pub fn mean_metrics(items: &[GeometryMetrics]) -> Option<GeometryMetrics> {
    if items.is_empty() {
        return None;
    }
    let n = items.len() as f64;
    let avg = |f: fn(&GeometryMetrics) -> f64| items.iter().map(f).sum::<f64>() / n;
    Some(GeometryMetrics {
        accuracy: avg(|m| m.accuracy),
        completeness: avg(|m| m.completeness),
        chamfer: avg(|m| m.chamfer),
        precision: avg(|m| m.precision),
        recall: avg(|m| m.recall),
        fscore: avg(|m| m.fscore),
        normal_consistency: avg(|m| m.normal_consistency),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::sample_meshes;
    use ras_scene::{Mesh, Sim3};

    pub(crate) fn unit_square() -> Mesh {
        Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ],
            indices: vec![[0, 1, 2], [0, 2, 3]],
            ..Mesh::default()
        }
    }

    #[test]
    fn identical_surfaces_sit_at_the_sampling_floor() {
        let n = 20_000;
        let m = unit_square();
        let a = sample_meshes(std::slice::from_ref(&m), n, 1).unwrap();
        let b = sample_meshes(std::slice::from_ref(&m), n, 2).unwrap();
        let r = compare(&a, &b, 0.05).unwrap();
        let floor = sampling_floor(1.0, n); // 0.5 / √20000 ≈ 3.5 mm
        assert!(
            r.chamfer < 1.5 * floor && r.chamfer > 0.5 * floor,
            "{r:?} floor {floor}"
        );
        assert_eq!(r.fscore, 1.0);
        assert!((r.normal_consistency - 1.0).abs() < 1e-6);
    }

    #[test]
    fn shifted_square_gives_its_offset() {
        let n = 20_000;
        let d = 0.1;
        let a = unit_square();
        let mut b = unit_square();
        b.transform(&Sim3::new(
            1.0,
            Default::default(),
            nalgebra::Vector3::new(0.0, 0.0, d),
        ));
        let sa = sample_meshes(&[a], n, 1).unwrap();
        let sb = sample_meshes(&[b], n, 2).unwrap();
        let r = compare(&sa, &sb, 0.05).unwrap();
        // Nearest points are straight across plus a lateral offset of the order of the sample
        // spacing: CD = √(d² + ε²) ≈ d (1 + 0.5 ε²/d²), well within 2 %.
        assert!((r.chamfer - d).abs() < 0.02 * d, "{r:?}");
        assert_eq!(r.fscore, 0.0);
        assert!((r.normal_consistency - 1.0).abs() < 1e-6);
    }
}
