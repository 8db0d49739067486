//! RANSAC + reweighting wrapper around [`umeyama`].
//!
//! Dense matches between real and rendered views (Stage 4) contain many gross outliers: wrong
//! matches, depth bleeding at silhouettes, occluders. A plain least-squares fit is dragged by
//! every one of them, so the pose is first hypothesised from minimal 3-point samples (RANSAC),
//! then refitted on the consensus set, then optionally polished by iteratively reweighted least
//! squares (IRLS) with Cauchy weights so that residuals near the threshold count less.

use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ras_scene::Sim3;
use serde::{Deserialize, Serialize};

use crate::error::{GeomError, Result};
use crate::umeyama::{umeyama, umeyama_weighted};

/// Parameters of [`robust_umeyama`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustParams {
    /// A pair is an inlier when `||dst - T src|| < inlier_threshold` (target units).
    pub inlier_threshold: f64,
    /// Upper bound on RANSAC hypotheses.
    pub max_iterations: usize,
    /// Stop early once the probability of having drawn an all-inlier sample reaches this
    /// (standard adaptive RANSAC stopping rule); `1.0` disables early stopping.
    pub confidence: f64,
    /// Fit a scale (similarity) or keep `s = 1` (rigid).
    pub with_scale: bool,
    /// Seed of the sampler: equal inputs and seeds give equal outputs.
    pub seed: u64,
    /// Number of IRLS passes after the inlier refit (0 disables).
    pub irls_iterations: usize,
}

impl Default for RobustParams {
    fn default() -> Self {
        RobustParams {
            inlier_threshold: 0.05,
            max_iterations: 1000,
            confidence: 0.999,
            with_scale: true,
            seed: 0,
            irls_iterations: 3,
        }
    }
}

/// Result of [`robust_umeyama`].
#[derive(Clone, Debug, PartialEq)]
pub struct RobustFit {
    /// Maps `src` onto `dst` (the RANSAC winner refit on its inliers, then IRLS if asked).
    pub transform: Sim3,
    /// `inliers[i]` tells whether pair `i` is within the threshold of the final transform.
    pub inliers: Vec<bool>,
    /// Root-mean-square residual over the final inliers.
    pub rmse: f64,
    /// RANSAC hypotheses actually drawn.
    pub iterations: usize,
}

impl RobustFit {
    /// Pairs within the threshold.
    pub fn inlier_count(&self) -> usize {
        self.inliers.iter().filter(|&&b| b).count()
    }
}

/// Robust similarity fit: RANSAC on 3-point samples, inlier refit, optional IRLS.
///
/// Errors as [`umeyama`] for bad input, plus [`GeomError::Degenerate`] when no non-degenerate
/// sample with at least 3 inliers is found.
pub fn robust_umeyama(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    params: &RobustParams,
) -> Result<RobustFit> {
    if src.len() != dst.len() {
        return Err(GeomError::SizeMismatch {
            what: "source and target point counts",
            left: src.len(),
            right: dst.len(),
        });
    }
    if src.len() < 3 {
        return Err(GeomError::TooFew {
            what: "point pairs",
            needed: 3,
            got: src.len(),
        });
    }
    if !(params.inlier_threshold.is_finite() && params.inlier_threshold > 0.0) {
        return Err(GeomError::InvalidParameter {
            name: "inlier_threshold",
            reason: "must be positive and finite",
        });
    }
    if !(0.0..=1.0).contains(&params.confidence) {
        return Err(GeomError::InvalidParameter {
            name: "confidence",
            reason: "must be in [0, 1]",
        });
    }
    if src
        .iter()
        .chain(dst)
        .any(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
    {
        return Err(GeomError::NonFinite("point coordinates"));
    }
    let n = src.len();
    let thr2 = params.inlier_threshold * params.inlier_threshold;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);

    // (inlier count, sum of clamped squared residuals) — the MSAC-style tie breaker prefers
    // tighter consensus sets among equally large ones.
    let mut best: Option<(usize, f64, Sim3)> = None;
    let mut budget = params.max_iterations.max(1);
    let mut drawn = 0;
    while drawn < budget {
        drawn += 1;
        let i = rng.random_range(0..n);
        let mut j = rng.random_range(0..n - 1);
        if j >= i {
            j += 1;
        }
        let mut k = rng.random_range(0..n - 2);
        let (lo, hi) = (i.min(j), i.max(j));
        if k >= lo {
            k += 1;
        }
        if k >= hi {
            k += 1;
        }
        let s = [src[i], src[j], src[k]];
        let d = [dst[i], dst[j], dst[k]];
        let Ok(t) = umeyama(&s, &d, params.with_scale) else {
            continue;
        };
        let (count, cost) = score(&t, src, dst, thr2);
        let better = match &best {
            None => true,
            Some((bc, bcost, _)) => count > *bc || (count == *bc && cost < *bcost),
        };
        if better && count >= 3 {
            best = Some((count, cost, t));
            let w = count as f64 / n as f64;
            if params.confidence < 1.0 && w > 0.0 {
                let p_good = w.powi(3);
                let needed = if p_good >= 1.0 {
                    1.0
                } else {
                    (1.0 - params.confidence).ln() / (1.0 - p_good).ln()
                };
                if needed.is_finite() {
                    budget = budget.min((needed.ceil() as usize).max(drawn));
                }
            }
        }
    }
    let Some((_, _, mut transform)) = best else {
        return Err(GeomError::Degenerate("no RANSAC hypothesis with 3 inliers"));
    };

    // Refit on the consensus set until it stops changing (usually 1–2 rounds).
    let mut inliers = inlier_mask(&transform, src, dst, thr2);
    for _ in 0..5 {
        let (s, d) = select(src, dst, &inliers);
        match umeyama(&s, &d, params.with_scale) {
            Ok(t) => transform = t,
            Err(_) => break,
        }
        let next = inlier_mask(&transform, src, dst, thr2);
        let stable = next == inliers;
        inliers = next;
        if stable {
            break;
        }
    }

    // IRLS with Cauchy weights over pairs within 3 thresholds: smooths the hard inlier cut.
    let c2 = thr2;
    for _ in 0..params.irls_iterations {
        let w: Vec<f64> = src
            .iter()
            .zip(dst)
            .map(|(s, d)| {
                let r2 = (transform.apply(s) - d).norm_squared();
                if r2 < 9.0 * c2 {
                    1.0 / (1.0 + r2 / c2)
                } else {
                    0.0
                }
            })
            .collect();
        match umeyama_weighted(src, dst, Some(&w), params.with_scale) {
            Ok(t) => transform = t,
            Err(_) => break,
        }
    }
    let inliers = inlier_mask(&transform, src, dst, thr2);
    let (ss, m) = src
        .iter()
        .zip(dst)
        .zip(&inliers)
        .filter(|(_, &b)| b)
        .fold((0.0, 0usize), |(ss, m), ((s, d), _)| {
            (ss + (transform.apply(s) - d).norm_squared(), m + 1)
        });
    if m < 3 {
        return Err(GeomError::Degenerate(
            "fewer than 3 inliers after refinement",
        ));
    }
    Ok(RobustFit {
        transform,
        inliers,
        rmse: (ss / m as f64).sqrt(),
        iterations: drawn,
    })
}

fn score(t: &Sim3, src: &[Point3<f64>], dst: &[Point3<f64>], thr2: f64) -> (usize, f64) {
    let mut count = 0;
    let mut cost = 0.0;
    for (s, d) in src.iter().zip(dst) {
        let r2 = (t.apply(s) - d).norm_squared();
        if r2 < thr2 {
            count += 1;
            cost += r2;
        } else {
            cost += thr2;
        }
    }
    (count, cost)
}

fn inlier_mask(t: &Sim3, src: &[Point3<f64>], dst: &[Point3<f64>], thr2: f64) -> Vec<bool> {
    src.iter()
        .zip(dst)
        .map(|(s, d)| (t.apply(s) - d).norm_squared() < thr2)
        .collect()
}

fn select(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    mask: &[bool],
) -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
    src.iter()
        .zip(dst)
        .zip(mask)
        .filter(|(_, &b)| b)
        .map(|((s, d), _)| (*s, *d))
        .unzip()
}

/// [`pose_update`] on point pairs as the Stage 4 port data carries them (`[x, y, z]` arrays),
/// with the inlier threshold `inlier_fraction` of the object's current size (`object_size`, the
/// canonical mesh's diagonal, times the pose's scale). This is the whole of `solve.umeyama` and of
/// the external `plugin.solve.umeyama` beyond reading and writing their ports.
pub fn pose_update_from_pairs(
    src: &[[f64; 3]],
    dst: &[[f64; 3]],
    current: &Sim3,
    inlier_fraction: f64,
    object_size: f64,
    seed: u64,
) -> Option<Sim3> {
    let p = |a: &[f64; 3]| Point3::new(a[0], a[1], a[2]);
    let src: Vec<_> = src.iter().map(p).collect();
    let dst: Vec<_> = dst.iter().map(p).collect();
    let threshold = inlier_fraction * (object_size * current.scale);
    pose_update(&src, &dst, current, threshold, seed)
}

/// One step of the method's visual alignment (paper Stage 4): the similarity taking rendered
/// points `src` onto real ones `dst` (robust Umeyama with `threshold` as the RANSAC inlier
/// distance and `seed` seeding it), composed onto the current pose. `None` when fewer than six
/// pairs are given or no fit is found. `solve.umeyama`, the coarse
/// `align.render_match_optimize` and the external `plugin.solve.umeyama` all call this.
pub fn pose_update(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    current: &Sim3,
    threshold: f64,
    seed: u64,
) -> Option<Sim3> {
    if src.len() < 6 {
        return None;
    }
    let params = RobustParams {
        inlier_threshold: threshold,
        seed,
        ..RobustParams::default()
    };
    robust_umeyama(src, dst, &params)
        .ok()
        .map(|fit| fit.transform.compose(current))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{assert_sim3_close, gaussian, random_points, random_sim3};
    use nalgebra::Vector3;

    #[allow(clippy::type_complexity)]
    fn corrupted(
        seed: u64,
        n: usize,
        outlier_frac: f64,
        noise: f64,
    ) -> (Sim3, Vec<Point3<f64>>, Vec<Point3<f64>>, Vec<bool>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let t = random_sim3(&mut rng);
        let src = random_points(&mut rng, n, 2.0);
        let mut truth = vec![true; n];
        let dst = src
            .iter()
            .enumerate()
            .map(|(i, p)| {
                if (i as f64) < outlier_frac * n as f64 {
                    truth[i] = false;
                    Point3::from(Vector3::new(
                        rng.random_range(-20.0..20.0),
                        rng.random_range(-20.0..20.0),
                        rng.random_range(-20.0..20.0),
                    ))
                } else {
                    t.apply(p)
                        + noise
                            * Vector3::new(
                                gaussian(&mut rng),
                                gaussian(&mut rng),
                                gaussian(&mut rng),
                            )
                }
            })
            .collect();
        (t, src, dst, truth)
    }

    #[test]
    fn recovers_transform_with_30_percent_gross_outliers() {
        let (t, src, dst, truth) = corrupted(11, 500, 0.3, 0.002);
        // The plain fit is ruined by the outliers...
        let plain = umeyama(&src, &dst, true).unwrap();
        assert!(
            plain.rotation.angle_to(&t.rotation) > 0.05 || (plain.scale - t.scale).abs() > 0.05
        );
        // ...the robust one is not.
        let params = RobustParams {
            inlier_threshold: 0.02 * t.scale.max(1.0),
            ..Default::default()
        };
        let fit = robust_umeyama(&src, &dst, &params).unwrap();
        assert!(fit.rotation_error(&t) < 2e-3);
        assert!((fit.transform.scale - t.scale).abs() / t.scale < 2e-3);
        assert!((fit.transform.translation - t.translation).norm() < 0.02);
        // Inlier labels agree with the ground truth almost everywhere.
        let agree = fit
            .inliers
            .iter()
            .zip(&truth)
            .filter(|(a, b)| a == b)
            .count();
        assert!(agree as f64 >= 0.99 * src.len() as f64, "agree {agree}");
        assert!(fit.rmse < 0.01);
    }

    #[test]
    fn exact_on_clean_data_and_deterministic() {
        let (t, src, dst, _) = corrupted(12, 100, 0.0, 0.0);
        let p = RobustParams::default();
        let a = robust_umeyama(&src, &dst, &p).unwrap();
        let b = robust_umeyama(&src, &dst, &p).unwrap();
        assert_eq!(a, b);
        assert_sim3_close(&a.transform, &t, 1e-9);
        assert_eq!(a.inlier_count(), 100);
        // All-inlier data triggers the adaptive stop after very few hypotheses.
        assert!(a.iterations < 10, "iterations {}", a.iterations);
    }

    #[test]
    fn bad_input_errors() {
        let (_, src, dst, _) = corrupted(13, 10, 0.0, 0.0);
        assert!(robust_umeyama(&src[..2], &dst[..2], &RobustParams::default()).is_err());
        assert!(robust_umeyama(&src, &dst[..5], &RobustParams::default()).is_err());
        let p = RobustParams {
            inlier_threshold: -1.0,
            ..Default::default()
        };
        assert!(robust_umeyama(&src, &dst, &p).is_err());
        let line: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert!(robust_umeyama(&line, &line, &RobustParams::default()).is_err());
    }

    impl RobustFit {
        fn rotation_error(&self, t: &Sim3) -> f64 {
            self.transform.rotation.angle_to(&t.rotation)
        }
    }
}
