//! Iterative closest point (point-to-point and point-to-plane), rigid or similarity.
//!
//! The method's ablation "ICP alignment" (Stage 4) and any local pose polishing need a local
//! registration from an initial pose `T0`: alternate nearest-neighbour correspondences (k-d tree,
//! parallel) with a closed-form update. Point-to-point uses Umeyama on the matches; point-to-plane
//! linearises the rotation and scale around the current estimate and solves a 6×6 (rigid) or
//! 7×7 (similarity) normal-equation system, which converges in far fewer iterations on smooth
//! surfaces because it lets points slide along the target surface.

use nalgebra::{Point3, SMatrix, SVector, UnitQuaternion, Vector3};
use ras_scene::Sim3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{GeomError, Result};
use crate::spatial_index::KdTree;
use crate::umeyama::umeyama;

/// Error metric minimised at each iteration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum IcpMethod {
    /// Minimises squared point distances.
    PointToPoint,
    /// Needs target normals.
    PointToPlane,
}

/// Parameters of [`icp`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IcpParams {
    /// The error metric.
    pub method: IcpMethod,
    /// Estimate a scale too (similarity ICP).
    pub with_scale: bool,
    /// Iterations at most.
    pub max_iterations: usize,
    /// Stop when the RMSE changes by less than this fraction between iterations.
    pub tolerance: f64,
    /// Correspondences farther apart than this are ignored (outlier rejection).
    pub max_correspondence_distance: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        IcpParams {
            method: IcpMethod::PointToPlane,
            with_scale: false,
            max_iterations: 50,
            tolerance: 1e-6,
            max_correspondence_distance: 0.1,
        }
    }
}

/// Result of [`icp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpResult {
    /// Maps `src` onto `dst`.
    pub transform: Sim3,
    /// Iterations run.
    pub iterations: usize,
    /// RMSE of the final correspondences (point-to-point distance).
    pub rmse: f64,
    /// Whether the tolerance was reached before `max_iterations`.
    pub converged: bool,
    /// Number of correspondences within the distance limit at the end.
    pub correspondences: usize,
}

/// Registers `src` to `dst` starting from `init`.
///
/// Errors: empty clouds, missing or mismatched normals for point-to-plane, invalid parameters,
/// non-finite coordinates, or too few correspondences within the distance limit.
pub fn icp(
    src: &[Point3<f32>],
    dst: &[Point3<f32>],
    dst_normals: Option<&[Vector3<f32>]>,
    init: &Sim3,
    params: &IcpParams,
) -> Result<IcpResult> {
    if src.is_empty() || dst.is_empty() {
        return Err(GeomError::TooFew {
            what: "points in each cloud",
            needed: 1,
            got: 0,
        });
    }
    if params.max_correspondence_distance.is_nan() || params.max_correspondence_distance <= 0.0 {
        return Err(GeomError::InvalidParameter {
            name: "max_correspondence_distance",
            reason: "must be positive",
        });
    }
    if params.tolerance.is_nan() || params.tolerance < 0.0 {
        return Err(GeomError::InvalidParameter {
            name: "tolerance",
            reason: "must be >= 0",
        });
    }
    let normals = match (params.method, dst_normals) {
        (IcpMethod::PointToPlane, None) => {
            return Err(GeomError::InvalidParameter {
                name: "dst_normals",
                reason: "point-to-plane ICP needs target normals",
            })
        }
        (_, Some(n)) if n.len() != dst.len() => {
            return Err(GeomError::SizeMismatch {
                what: "target points and normals",
                left: dst.len(),
                right: n.len(),
            })
        }
        (_, n) => n,
    };
    let tree = KdTree::new(dst)?;
    let src64: Vec<Point3<f64>> = src.iter().map(|p| p.cast::<f64>()).collect();
    if src64
        .iter()
        .any(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(GeomError::NonFinite("source points"));
    }
    let max_d = params.max_correspondence_distance;
    let mut t = *init;
    let mut prev_rmse = f64::INFINITY;
    let mut converged = false;
    let mut iterations = 0;
    for _ in 0..params.max_iterations {
        iterations += 1;
        let (pairs, rmse) = correspondences(&src64, &tree, &t, max_d);
        let needed = if params.method == IcpMethod::PointToPlane {
            7
        } else {
            3
        };
        if pairs.len() < needed {
            return Err(GeomError::TooFew {
                what: "correspondences within max_correspondence_distance",
                needed,
                got: pairs.len(),
            });
        }
        if rmse < 1e-12
            || (prev_rmse.is_finite() && (prev_rmse - rmse).abs() <= params.tolerance * prev_rmse)
        {
            converged = true;
            break;
        }
        prev_rmse = rmse;
        t = match (params.method, normals) {
            (IcpMethod::PointToPlane, Some(nrm)) => {
                point_to_plane_step(&src64, dst, nrm, &pairs, &t, params.with_scale)?
            }
            _ => {
                let (s, d): (Vec<_>, Vec<_>) = pairs
                    .iter()
                    .map(|&(i, j)| (src64[i], dst[j].cast::<f64>()))
                    .unzip();
                umeyama(&s, &d, params.with_scale)?
            }
        };
    }
    let (pairs, rmse) = correspondences(&src64, &tree, &t, max_d);
    Ok(IcpResult {
        transform: t,
        iterations,
        rmse,
        converged,
        correspondences: pairs.len(),
    })
}

/// Nearest-neighbour pairs `(src index, dst index)` within `max_d` under `t`, and their RMSE.
fn correspondences(
    src: &[Point3<f64>],
    tree: &KdTree,
    t: &Sim3,
    max_d: f64,
) -> (Vec<(usize, usize)>, f64) {
    let found: Vec<(usize, usize, f64)> = src
        .par_iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let q = t.apply(p).cast::<f32>();
            let nn = tree.nearest_within(&q, max_d as f32)?;
            Some((i, nn.index, f64::from(nn.distance_sq)))
        })
        .collect();
    let ss: f64 = found.iter().map(|f| f.2).sum();
    let rmse = if found.is_empty() {
        f64::INFINITY
    } else {
        (ss / found.len() as f64).sqrt()
    };
    (found.into_iter().map(|(i, j, _)| (i, j)).collect(), rmse)
}

/// One Gauss–Newton step of point-to-plane ICP around the current transform.
///
/// The increment acts about the centroid `c` of the transformed source points (better
/// conditioned than about the origin): `x ↦ c + e^σ R(ω)(x − c) + τ`.
fn point_to_plane_step(
    src: &[Point3<f64>],
    dst: &[Point3<f32>],
    normals: &[Vector3<f32>],
    pairs: &[(usize, usize)],
    t: &Sim3,
    with_scale: bool,
) -> Result<Sim3> {
    let moved: Vec<Vector3<f64>> = pairs
        .iter()
        .map(|&(i, _)| t.apply(&src[i]).coords)
        .collect();
    let c = moved.iter().sum::<Vector3<f64>>() / moved.len() as f64;
    let mut ata = SMatrix::<f64, 7, 7>::zeros();
    let mut atb = SVector::<f64, 7>::zeros();
    for (q, &(_, j)) in moved.iter().zip(pairs) {
        let n = normals[j].cast::<f64>();
        let nn = n.norm();
        if nn.is_nan() || nn <= 0.0 {
            continue;
        }
        let n = n / nn;
        let a = q - c;
        let r = (q - dst[j].cast::<f64>().coords).dot(&n);
        let w = a.cross(&n);
        let jac = SVector::<f64, 7>::from_column_slice(&[
            w.x,
            w.y,
            w.z,
            n.x,
            n.y,
            n.z,
            if with_scale { a.dot(&n) } else { 0.0 },
        ]);
        ata += jac * jac.transpose();
        atb -= jac * r;
    }
    if !with_scale {
        ata[(6, 6)] = 1.0;
    }
    // Tiny Tikhonov term keeps directions the data does not constrain (e.g. sliding along a
    // single plane) at zero instead of failing the solve.
    let reg = 1e-12 * (0..7).map(|k| ata[(k, k)]).fold(0.0, f64::max).max(1e-300);
    for k in 0..7 {
        ata[(k, k)] += reg;
    }
    let x = ata
        .cholesky()
        .ok_or(GeomError::Degenerate(
            "point-to-plane normal equations are singular",
        ))?
        .solve(&atb);
    let rot = UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2]));
    let s = x[6].exp();
    let tau = Vector3::new(x[3], x[4], x[5]);
    let delta = Sim3::new(s, rot, c + tau - s * (rot * c));
    Ok(delta.compose(t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::sample_surface;
    use crate::test_support::box_mesh;

    #[allow(clippy::type_complexity)]
    fn setup(scale: f64) -> (Vec<Point3<f32>>, Vec<Vector3<f32>>, Vec<Point3<f32>>, Sim3) {
        let mesh = box_mesh(1.0, 0.6, 0.3);
        let (dst, nrm) = sample_surface(&mesh, 40_000, 1).unwrap();
        let (src0, _) = sample_surface(&mesh, 3_000, 2).unwrap();
        let pert = Sim3::new(
            scale,
            UnitQuaternion::from_scaled_axis(
                Vector3::new(0.3, -0.5, 0.8).normalize() * 4f64.to_radians(),
            ),
            Vector3::new(0.03, -0.02, 0.015),
        );
        let src = src0
            .iter()
            .map(|p| pert.apply(&p.cast::<f64>()).cast::<f32>())
            .collect();
        (dst, nrm, src, pert)
    }

    fn check(est: &Sim3, pert: &Sim3, rot_tol: f64, trans_tol: f64) {
        let residual = est.compose(pert);
        assert!(
            residual.rotation.angle() < rot_tol,
            "rot {}",
            residual.rotation.angle()
        );
        assert!(
            residual.translation.norm() < trans_tol,
            "trans {:?}",
            residual.translation
        );
        assert!(
            (residual.scale - 1.0).abs() < 5e-3,
            "scale {}",
            residual.scale
        );
    }

    #[test]
    fn point_to_plane_rigid_converges_from_small_perturbation() {
        let (dst, nrm, src, pert) = setup(1.0);
        let params = IcpParams::default();
        let r = icp(&src, &dst, Some(&nrm), &Sim3::identity(), &params).unwrap();
        assert!(r.converged, "{r:?}");
        check(&r.transform, &pert, 0.2f64.to_radians(), 2e-3);
        assert!(r.rmse < 6e-3, "{r:?}");
        assert_eq!(r.transform.scale, 1.0);
    }

    #[test]
    fn point_to_point_similarity_converges() {
        let (dst, nrm, src, pert) = setup(1.03);
        let params = IcpParams {
            method: IcpMethod::PointToPoint,
            with_scale: true,
            max_iterations: 100,
            ..Default::default()
        };
        let start = icp(
            &src,
            &dst,
            None,
            &Sim3::identity(),
            &IcpParams {
                max_iterations: 0,
                ..params
            },
        )
        .unwrap();
        let r = icp(&src, &dst, None, &Sim3::identity(), &params).unwrap();
        check(&r.transform, &pert, 0.5f64.to_radians(), 5e-3);
        assert!(r.rmse < 0.5 * start.rmse, "{} vs {}", r.rmse, start.rmse);
        // Point-to-plane similarity as well.
        let p2l = IcpParams {
            with_scale: true,
            ..Default::default()
        };
        let r = icp(&src, &dst, Some(&nrm), &Sim3::identity(), &p2l).unwrap();
        check(&r.transform, &pert, 0.2f64.to_radians(), 2e-3);
    }

    #[test]
    fn bad_inputs_error() {
        let (dst, nrm, src, _) = setup(1.0);
        let p = IcpParams::default();
        assert!(icp(&src, &dst, None, &Sim3::identity(), &p).is_err());
        assert!(icp(&src, &dst, Some(&nrm[1..]), &Sim3::identity(), &p).is_err());
        assert!(icp(&[], &dst, Some(&nrm), &Sim3::identity(), &p).is_err());
        let far = Sim3::new(
            1.0,
            UnitQuaternion::identity(),
            Vector3::new(10.0, 0.0, 0.0),
        );
        assert!(matches!(
            icp(&src, &dst, Some(&nrm), &far, &p),
            Err(GeomError::TooFew { .. })
        ));
    }
}
