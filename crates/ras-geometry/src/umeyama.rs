//! Closed-form similarity (or rigid) alignment of corresponding point sets (Umeyama 1991).
//!
//! Stage 4 of the method lifts matched pixels of real and rendered views to 3D and solves for the
//! object pose `T = (s, R, t)` that maps the rendered (asset) points onto the real (scene) points.
//! The least-squares optimum has a closed form through the SVD of the cross-covariance, which is
//! what [`umeyama`] computes. Feature matches contain gross outliers, so the pipeline normally
//! calls the RANSAC wrapper [`crate::robust::robust_umeyama`] instead.

use nalgebra::{Matrix3, Point3, Rotation3, SymmetricEigen, UnitQuaternion, Vector3};
use ras_scene::Sim3;

use crate::error::{GeomError, Result};

/// Relative size below which a singular value / eigenvalue counts as zero.
///
/// Why relative: the data may be in millimetres or kilometres; only the shape of the spread matters.
const RANK_EPS: f64 = 1e-12;

/// Least-squares similarity `dst ≈ s R src + t` (Umeyama 1991).
///
/// Minimises `Σ ||dst_i - (s R src_i + t)||²`. With `with_scale == false` the scale is fixed to 1
/// (a rigid fit, as point-to-point ICP uses). Reflections are excluded by the determinant
/// correction of the SVD, so the returned rotation is always proper (det = +1), even when the
/// unconstrained optimum would be a reflection.
///
/// Errors: fewer than 3 pairs, different lengths, non-finite coordinates, or a degenerate spread
/// (coincident or collinear source points, or a target spread of rank < 2), because then the
/// rotation about the line is not determined.
pub fn umeyama(src: &[Point3<f64>], dst: &[Point3<f64>], with_scale: bool) -> Result<Sim3> {
    umeyama_weighted(src, dst, None, with_scale)
}

/// Weighted variant of [`umeyama`]: minimises `Σ w_i ||dst_i - (s R src_i + t)||²`.
///
/// Used by iteratively reweighted refinement and ICP. `weights == None` means all ones. Weights
/// must be finite and non-negative with a positive sum; zero-weight pairs are ignored.
pub fn umeyama_weighted(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    weights: Option<&[f64]>,
    with_scale: bool,
) -> Result<Sim3> {
    if src.len() != dst.len() {
        return Err(GeomError::SizeMismatch {
            what: "source and target point counts",
            left: src.len(),
            right: dst.len(),
        });
    }
    if let Some(w) = weights {
        if w.len() != src.len() {
            return Err(GeomError::SizeMismatch {
                what: "weights and point counts",
                left: w.len(),
                right: src.len(),
            });
        }
        if w.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(GeomError::InvalidParameter {
                name: "weights",
                reason: "must be finite and non-negative",
            });
        }
    }
    let used = match weights {
        Some(w) => w.iter().filter(|x| **x > 0.0).count(),
        None => src.len(),
    };
    if used < 3 {
        return Err(GeomError::TooFew {
            what: "point pairs with positive weight",
            needed: 3,
            got: used,
        });
    }
    if src
        .iter()
        .chain(dst)
        .any(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
    {
        return Err(GeomError::NonFinite("point coordinates"));
    }
    let w_at = |i: usize| weights.map_or(1.0, |w| w[i]);
    let w_sum: f64 = (0..src.len()).map(w_at).sum();

    let mut mu_s = Vector3::zeros();
    let mut mu_d = Vector3::zeros();
    for i in 0..src.len() {
        let w = w_at(i);
        mu_s += w * src[i].coords;
        mu_d += w * dst[i].coords;
    }
    mu_s /= w_sum;
    mu_d /= w_sum;

    let mut cov_s = Matrix3::zeros();
    let mut sigma = Matrix3::zeros();
    let mut var_s = 0.0;
    for i in 0..src.len() {
        let w = w_at(i);
        if w == 0.0 {
            continue;
        }
        let a = src[i].coords - mu_s;
        let b = dst[i].coords - mu_d;
        cov_s += w * a * a.transpose();
        sigma += w * b * a.transpose();
        var_s += w * a.norm_squared();
    }
    cov_s /= w_sum;
    sigma /= w_sum;
    var_s /= w_sum;

    if var_s <= 0.0 {
        return Err(GeomError::Degenerate("source points coincide"));
    }
    // Collinear sources leave the rotation about their line undetermined: the source covariance
    // then has a single non-zero eigenvalue.
    let mut eig = SymmetricEigen::new(cov_s).eigenvalues;
    eig.as_mut_slice()
        .sort_by(|a, b| b.partial_cmp(a).unwrap_or(std::cmp::Ordering::Equal));
    if eig[1] <= RANK_EPS * eig[0] {
        return Err(GeomError::Degenerate("source points are collinear"));
    }

    let svd = sigma.svd(true, true);
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => (u, v_t),
        _ => return Err(GeomError::Degenerate("SVD did not converge")),
    };
    let mut d = svd.singular_values;
    // nalgebra sorts singular values in descending order, but do not rely on it for the rank test.
    let mut sorted = [d[0], d[1], d[2]];
    sorted.sort_by(|a, b| b.partial_cmp(a).unwrap_or(std::cmp::Ordering::Equal));
    if sorted[1] <= RANK_EPS * sorted[0].max(f64::MIN_POSITIVE) {
        return Err(GeomError::Degenerate(
            "cross-covariance has rank < 2 (target points coincide or are collinear)",
        ));
    }

    // Determinant correction: flip the axis of the smallest singular value if U V^T would be a
    // reflection. This is what keeps R in SO(3) for mirrored or noisy planar data.
    let mut s_diag = Vector3::new(1.0, 1.0, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        let (k, _) =
            d.iter().enumerate().fold(
                (0, f64::INFINITY),
                |acc, (k, &v)| if v < acc.1 { (k, v) } else { acc },
            );
        s_diag[k] = -1.0;
    }
    let r = u * Matrix3::from_diagonal(&s_diag) * v_t;
    for k in 0..3 {
        d[k] *= s_diag[k];
    }
    let scale = if with_scale { d.sum() / var_s } else { 1.0 };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(GeomError::Degenerate("estimated scale is not positive"));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let translation = mu_d - scale * (rotation * mu_s);
    Ok(Sim3::new(scale, rotation, translation))
}

/// Root-mean-square residual of `t` on the pairs (a convenience for callers and tests).
pub fn rmse(t: &Sim3, src: &[Point3<f64>], dst: &[Point3<f64>]) -> f64 {
    let n = src.len().min(dst.len());
    if n == 0 {
        return 0.0;
    }
    let ss: f64 = src
        .iter()
        .zip(dst)
        .map(|(s, d)| (t.apply(s) - d).norm_squared())
        .sum();
    (ss / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{assert_sim3_close, gaussian, random_points, random_sim3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn recovers_random_sim3_exactly_on_clean_data() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..20 {
            let t = random_sim3(&mut rng);
            let src = random_points(&mut rng, 50, 2.0);
            let dst: Vec<_> = src.iter().map(|p| t.apply(p)).collect();
            let est = umeyama(&src, &dst, true).unwrap();
            assert_sim3_close(&est, &t, 1e-9);
            assert!(rmse(&est, &src, &dst) < 1e-9);
        }
    }

    #[test]
    fn rigid_mode_keeps_unit_scale() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut t = random_sim3(&mut rng);
        t.scale = 1.0;
        let src = random_points(&mut rng, 30, 1.0);
        let dst: Vec<_> = src.iter().map(|p| t.apply(p)).collect();
        let est = umeyama(&src, &dst, false).unwrap();
        assert_eq!(est.scale, 1.0);
        assert_sim3_close(&est, &t, 1e-9);
    }

    #[test]
    fn within_tolerance_under_gaussian_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let t = random_sim3(&mut rng);
        let src = random_points(&mut rng, 2000, 2.0);
        let sigma = 0.01;
        let dst: Vec<_> = src
            .iter()
            .map(|p| {
                t.apply(p)
                    + Vector3::new(
                        gaussian(&mut rng) * sigma,
                        gaussian(&mut rng) * sigma,
                        gaussian(&mut rng) * sigma,
                    )
            })
            .collect();
        let est = umeyama(&src, &dst, true).unwrap();
        assert!((est.scale - t.scale).abs() / t.scale < 5e-3);
        assert!(est.rotation.angle_to(&t.rotation) < 5e-3);
        // RMSE should be the noise level (sqrt(3) sigma), not more.
        let e = rmse(&est, &src, &dst);
        assert!(e < 1.1 * 3f64.sqrt() * sigma, "rmse {e}");
    }

    #[test]
    fn reflection_yields_proper_rotation() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let src = random_points(&mut rng, 40, 1.0);
        // Mirror through the x = 0 plane: the unconstrained optimum is a reflection.
        let dst: Vec<_> = src.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
        let est = umeyama(&src, &dst, true).unwrap();
        let r = est.rotation.to_rotation_matrix().into_inner();
        assert!((r.determinant() - 1.0).abs() < 1e-9);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-9);
        assert!(est.scale > 0.0);
        // A reflection cannot be reproduced exactly by a rotation.
        assert!(rmse(&est, &src, &dst) > 1e-3);
    }

    #[test]
    fn planar_points_are_fine() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let t = random_sim3(&mut rng);
        let src: Vec<_> = random_points(&mut rng, 20, 1.0)
            .into_iter()
            .map(|p| Point3::new(p.x, p.y, 0.0))
            .collect();
        let dst: Vec<_> = src.iter().map(|p| t.apply(p)).collect();
        let est = umeyama(&src, &dst, true).unwrap();
        assert_sim3_close(&est, &t, 1e-9);
    }

    #[test]
    fn degenerate_inputs_error() {
        let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
        let two = [p(0., 0., 0.), p(1., 0., 0.)];
        assert!(matches!(
            umeyama(&two, &two, true),
            Err(GeomError::TooFew { .. })
        ));
        let line = [p(0., 0., 0.), p(1., 1., 1.), p(2., 2., 2.), p(3., 3., 3.)];
        assert!(matches!(
            umeyama(&line, &line, true),
            Err(GeomError::Degenerate(_))
        ));
        let same = [p(1., 2., 3.); 5];
        assert!(matches!(
            umeyama(&same, &same, true),
            Err(GeomError::Degenerate(_))
        ));
        let tri = [p(0., 0., 0.), p(1., 0., 0.), p(0., 1., 0.)];
        let collapsed = [p(5., 5., 5.); 3];
        assert!(umeyama(&tri, &collapsed, true).is_err());
        assert!(matches!(
            umeyama(&tri, &two, true),
            Err(GeomError::SizeMismatch { .. })
        ));
        let nan = [p(f64::NAN, 0., 0.), p(1., 0., 0.), p(0., 1., 0.)];
        assert!(matches!(
            umeyama(&nan, &tri, true),
            Err(GeomError::NonFinite(_))
        ));
    }

    #[test]
    fn weights_ignore_zero_weight_outlier() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let t = random_sim3(&mut rng);
        let src = random_points(&mut rng, 10, 1.0);
        let mut dst: Vec<_> = src.iter().map(|p| t.apply(p)).collect();
        dst[0] += Vector3::new(100.0, 0.0, 0.0);
        let mut w = vec![1.0; 10];
        w[0] = 0.0;
        let est = umeyama_weighted(&src, &dst, Some(&w), true).unwrap();
        assert_sim3_close(&est, &t, 1e-9);
        let plain = umeyama(&src, &dst, true).unwrap();
        assert!(plain.translation.metric_distance(&t.translation) > 1.0);
    }
}
