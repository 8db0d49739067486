//! RANSAC plane fitting (floor and wall estimation for Stage 5).
//!
//! Semantic refinement snaps objects onto the floor or a wall, so those planes must be estimated
//! from a scene point cloud full of furniture: RANSAC over 3-point samples finds the dominant
//! plane, and a least-squares refit (smallest-eigenvector of the inlier covariance) removes the
//! sampling noise of the minimal hypothesis.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{GeomError, Result};

/// Parameters of [`fit_plane_ransac`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaneParams {
    /// Inlier distance to the plane (metres).
    pub threshold: f64,
    /// RANSAC hypotheses at most.
    pub max_iterations: usize,
    /// Adaptive stopping confidence (1.0 disables early stopping).
    pub confidence: f64,
    /// Seed of the sampling RNG (same seed, same fit).
    pub seed: u64,
}

impl Default for PlaneParams {
    fn default() -> Self {
        PlaneParams {
            threshold: 0.02,
            max_iterations: 1000,
            confidence: 0.999,
            seed: 0,
        }
    }
}

/// A plane `normal · x + offset = 0` with its inliers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaneFit {
    /// Unit normal, oriented so its largest-magnitude component is positive (deterministic sign;
    /// for a floor in the z-up world frame that is +z).
    pub normal: Vector3<f64>,
    /// `offset` in `normal · x + offset = 0` (world units).
    pub offset: f64,
    /// `inliers[i]`: point `i` is within `threshold` of the plane.
    pub inliers: Vec<bool>,
    /// RMS point-to-plane distance of the inliers.
    pub rmse: f64,
}

impl PlaneFit {
    /// Signed distance of `p` from the plane, positive on the normal's side.
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.offset
    }

    /// Points within the threshold.
    pub fn inlier_count(&self) -> usize {
        self.inliers.iter().filter(|&&b| b).count()
    }
}

/// Fits the dominant plane. Errors on fewer than 3 points, non-finite input, invalid
/// parameters, or when every sample is degenerate (all points collinear or coincident).
pub fn fit_plane_ransac(points: &[Point3<f32>], params: &PlaneParams) -> Result<PlaneFit> {
    let n = points.len();
    if n < 3 {
        return Err(GeomError::TooFew {
            what: "points",
            needed: 3,
            got: n,
        });
    }
    if !(params.threshold.is_finite() && params.threshold > 0.0) {
        return Err(GeomError::InvalidParameter {
            name: "threshold",
            reason: "must be positive and finite",
        });
    }
    let pts: Vec<Vector3<f64>> = points.iter().map(|p| p.coords.cast::<f64>()).collect();
    if pts.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(GeomError::NonFinite("points"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut best: Option<(usize, Vector3<f64>, f64)> = None;
    let mut budget = params.max_iterations.max(1);
    let mut k = 0;
    while k < budget {
        k += 1;
        let (a, b, c) = (
            pts[rng.random_range(0..n)],
            pts[rng.random_range(0..n)],
            pts[rng.random_range(0..n)],
        );
        let cr = (b - a).cross(&(c - a));
        let len = cr.norm();
        let scale = (b - a).norm().max((c - a).norm());
        if len.is_nan() || len <= 1e-12 * scale * scale {
            continue;
        }
        let nrm = cr / len;
        let d = -nrm.dot(&a);
        let count = pts
            .iter()
            .filter(|p| (nrm.dot(p) + d).abs() < params.threshold)
            .count();
        if best.as_ref().is_none_or(|b| count > b.0) {
            best = Some((count, nrm, d));
            let w = count as f64 / n as f64;
            if params.confidence < 1.0 && w < 1.0 {
                let need = (1.0 - params.confidence).ln() / (1.0 - w.powi(3)).ln();
                if need.is_finite() {
                    budget = budget.min((need.ceil() as usize).max(k));
                }
            } else if w >= 1.0 {
                budget = k;
            }
        }
    }
    let Some((_, mut nrm, mut d)) = best else {
        return Err(GeomError::Degenerate(
            "all points are collinear or coincident",
        ));
    };
    // Least-squares refit on the consensus set (two rounds: the set may grow after the first).
    for _ in 0..2 {
        let inl: Vec<&Vector3<f64>> = pts
            .iter()
            .filter(|p| (nrm.dot(p) + d).abs() < params.threshold)
            .collect();
        if inl.len() < 3 {
            break;
        }
        let c = inl.iter().copied().sum::<Vector3<f64>>() / inl.len() as f64;
        let cov = inl
            .iter()
            .fold(Matrix3::zeros(), |m, p| m + (*p - c) * (*p - c).transpose());
        let eig = SymmetricEigen::new(cov);
        let imin = eig.eigenvalues.imin();
        nrm = eig.eigenvectors.column(imin).into_owned().normalize();
        d = -nrm.dot(&c);
    }
    let imax = nrm.iamax();
    if nrm[imax] < 0.0 {
        nrm = -nrm;
        d = -d;
    }
    let inliers: Vec<bool> = pts
        .iter()
        .map(|p| (nrm.dot(p) + d).abs() < params.threshold)
        .collect();
    let (ss, m) = pts
        .iter()
        .zip(&inliers)
        .filter(|(_, &b)| b)
        .fold((0.0, 0usize), |(s, m), (p, _)| {
            (s + (nrm.dot(p) + d).powi(2), m + 1)
        });
    Ok(PlaneFit {
        normal: nrm,
        offset: d,
        inliers,
        rmse: if m > 0 { (ss / m as f64).sqrt() } else { 0.0 },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::gaussian;

    #[test]
    fn finds_floor_among_wall_and_clutter() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut pts = Vec::new();
        let mut truth = Vec::new();
        for _ in 0..2000 {
            pts.push(Point3::new(
                rng.random_range(0.0..4.0f32),
                rng.random_range(0.0..4.0f32),
                0.1 + 0.005 * gaussian(&mut rng) as f32,
            ));
            truth.push(true);
        }
        for _ in 0..800 {
            pts.push(Point3::new(
                4.0,
                rng.random_range(0.0..4.0),
                rng.random_range(0.1..2.5),
            ));
            truth.push(false);
        }
        for _ in 0..600 {
            pts.push(Point3::new(
                rng.random_range(0.0..4.0),
                rng.random_range(0.0..4.0),
                rng.random_range(0.3..2.5),
            ));
            truth.push(false);
        }
        let fit = fit_plane_ransac(&pts, &PlaneParams::default()).unwrap();
        assert!(fit.normal.z > 0.9999, "{:?}", fit.normal);
        assert!((fit.offset + 0.1).abs() < 2e-3, "{}", fit.offset);
        assert!(fit.rmse < 0.007);
        let agree = fit
            .inliers
            .iter()
            .zip(&truth)
            .filter(|(a, b)| a == b)
            .count();
        assert!(agree as f64 > 0.99 * pts.len() as f64, "{agree}");
        assert!((fit.distance(&Point3::new(1.0, 1.0, 1.1)) - 1.0).abs() < 3e-3);
    }

    #[test]
    fn degenerate_inputs_error() {
        let line: Vec<_> = (0..50).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
        assert!(fit_plane_ransac(&line, &PlaneParams::default()).is_err());
        assert!(fit_plane_ransac(&line[..2], &PlaneParams::default()).is_err());
        let bad = PlaneParams {
            threshold: 0.0,
            ..Default::default()
        };
        let tri = [
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        assert!(fit_plane_ransac(&tri, &bad).is_err());
        let fit = fit_plane_ransac(&tri, &PlaneParams::default()).unwrap();
        assert_eq!(fit.inlier_count(), 3);
    }
}
