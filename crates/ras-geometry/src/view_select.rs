//! Optimal-view selection (paper Stage 3).
//!
//! The asset generator sees one view of an object, so the view should show as much of the
//! object's *surface* as possible. Pixel area is a poor proxy: a close-up of a corner fills the
//! image but shows little surface, and an oblique view of a table top covers many pixels that each
//! span a sliver. The paper instead lifts the mask with depth, triangulates the pixel grid and sums
//! the metric surface area of the triangles.
//!
//! Triangulation rule: every 2×2 block of pixels that are all valid (mask set and depth > 0,
//! finite) gives two triangles, split along the block's main diagonal. A triangle is dropped when
//! it straddles a depth discontinuity: `max(z) / min(z) > 1 + max_depth_ratio` over its three
//! vertices. Why a ratio: pixel footprint grows linearly with depth, so a relative test treats
//! near and far objects alike; a foreground/background edge inside a mask would otherwise add a
//! long "curtain" triangle of spurious area.
//!
//! Areas are computed in the camera frame: area is invariant under rigid motion, so no extrinsics
//! are needed. Pixel `(u, v)` is lifted at its centre `(u + 0.5, v + 0.5)` (project convention).

use nalgebra::Vector3;
use ras_scene::{FloatMap, Intrinsics, Mask};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{GeomError, Result};

/// Default depth-discontinuity ratio: triangles whose depths differ by more than 5% are dropped.
pub const DEFAULT_MAX_DEPTH_RATIO: f64 = 0.05;

/// Number of pixels set in the mask (the ablation criterion).
pub fn pixel_area(mask: &Mask) -> usize {
    mask.data.iter().filter(|&&v| v != 0).count()
}

/// Metric surface area (square depth units) of the mask lifted with `depth` (see module docs).
///
/// Errors when mask, depth and intrinsics disagree on the size, or on invalid intrinsics /
/// negative ratio. Non-finite or non-positive depths are simply invalid pixels.
pub fn lifted_surface_area(
    mask: &Mask,
    depth: &FloatMap,
    intrinsics: &Intrinsics,
    max_depth_ratio: f64,
) -> Result<f64> {
    let (w, h) = (mask.width as usize, mask.height as usize);
    if (depth.width, depth.height) != (mask.width, mask.height) {
        return Err(GeomError::SizeMismatch {
            what: "mask and depth width*height",
            left: w * h,
            right: depth.width as usize * depth.height as usize,
        });
    }
    if (intrinsics.width, intrinsics.height) != (mask.width, mask.height) {
        return Err(GeomError::SizeMismatch {
            what: "mask and intrinsics width*height",
            left: w * h,
            right: intrinsics.width as usize * intrinsics.height as usize,
        });
    }
    if mask.data.len() != w * h || depth.data.len() != w * h {
        return Err(GeomError::SizeMismatch {
            what: "buffer length and width*height",
            left: mask.data.len().min(depth.data.len()),
            right: w * h,
        });
    }
    let k = intrinsics;
    let finite = k.fx.is_finite() && k.fy.is_finite() && k.cx.is_finite() && k.cy.is_finite();
    if !finite || k.fx == 0.0 || k.fy == 0.0 {
        return Err(GeomError::InvalidParameter {
            name: "intrinsics",
            reason: "focal lengths must be finite and non-zero",
        });
    }
    if !(max_depth_ratio.is_finite() && max_depth_ratio >= 0.0) {
        return Err(GeomError::InvalidParameter {
            name: "max_depth_ratio",
            reason: "must be finite and >= 0",
        });
    }
    if w < 2 || h < 2 {
        return Ok(0.0);
    }
    let limit = 1.0 + max_depth_ratio;
    let (ifx, ify) = (1.0 / k.fx, 1.0 / k.fy);
    // Normalised ray x for each column (pixel centre), reused by every row.
    let ray_x: Vec<f64> = (0..w).map(|u| (u as f64 + 0.5 - k.cx) * ifx).collect();
    let valid = |i: usize| -> Option<f64> {
        let z = depth.data[i];
        (mask.data[i] != 0 && z > 0.0 && z.is_finite()).then_some(f64::from(z))
    };
    let mut total = 0.0;
    for v in 0..h - 1 {
        let row0 = v * w;
        let row1 = row0 + w;
        // Skip rows without any mask pixel quickly (masks are usually small).
        if !mask.data[row0..row1 + w].iter().any(|&m| m != 0) {
            continue;
        }
        let ry0 = (v as f64 + 0.5 - k.cy) * ify;
        let ry1 = ry0 + ify;
        for u in 0..w - 1 {
            let (Some(za), Some(zb), Some(zc), Some(zd)) = (
                valid(row0 + u),
                valid(row0 + u + 1),
                valid(row1 + u),
                valid(row1 + u + 1),
            ) else {
                continue;
            };
            let a = Vector3::new(ray_x[u] * za, ry0 * za, za);
            let b = Vector3::new(ray_x[u + 1] * zb, ry0 * zb, zb);
            let c = Vector3::new(ray_x[u] * zc, ry1 * zc, zc);
            let d = Vector3::new(ray_x[u + 1] * zd, ry1 * zd, zd);
            // Triangles (a, b, d) and (a, d, c): split along the a–d diagonal.
            if ratio_ok(za, zb, zd, limit) {
                total += 0.5 * (b - a).cross(&(d - a)).norm();
            }
            if ratio_ok(za, zd, zc, limit) {
                total += 0.5 * (d - a).cross(&(c - a)).norm();
            }
        }
    }
    Ok(total)
}

#[inline]
fn ratio_ok(a: f64, b: f64, c: f64, limit: f64) -> bool {
    a.max(b).max(c) <= limit * a.min(b).min(c)
}

/// One candidate view of an instance: its mask, the frame's depth map and intrinsics.
#[derive(Clone, Copy, Debug)]
pub struct ViewCandidate<'a> {
    /// The instance's mask in this frame.
    pub mask: &'a Mask,
    /// The frame's depth map (same size as the mask).
    pub depth: &'a FloatMap,
    /// The frame's intrinsics.
    pub intrinsics: &'a Intrinsics,
}

/// How views are ranked.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ViewCriterion {
    /// The paper's criterion: largest lifted surface area.
    LiftedSurfaceArea {
        /// A triangle of neighbouring pixels counts only when its depths are within
        /// `1 + max_depth_ratio` of each other (not across a depth discontinuity).
        max_depth_ratio: f64,
    },
    /// Ablation: largest mask pixel count.
    PixelArea,
}

impl Default for ViewCriterion {
    fn default() -> Self {
        ViewCriterion::LiftedSurfaceArea {
            max_depth_ratio: DEFAULT_MAX_DEPTH_RATIO,
        }
    }
}

/// Winner of [`select_view`] and every candidate's score (for logging and ablations).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewSelection {
    /// Index of the chosen candidate (ties: the earliest).
    pub index: usize,
    /// Score per candidate, in input order.
    pub scores: Vec<f64>,
}

/// Scores all candidates in parallel and returns the best one (the first on ties).
///
/// Errors on an empty candidate list or when any candidate is malformed.
pub fn select_view(
    candidates: &[ViewCandidate<'_>],
    criterion: ViewCriterion,
) -> Result<ViewSelection> {
    if candidates.is_empty() {
        return Err(GeomError::TooFew {
            what: "view candidates",
            needed: 1,
            got: 0,
        });
    }
    let scores: Vec<f64> = candidates
        .par_iter()
        .map(|c| match criterion {
            ViewCriterion::LiftedSurfaceArea { max_depth_ratio } => {
                lifted_surface_area(c.mask, c.depth, c.intrinsics, max_depth_ratio)
            }
            ViewCriterion::PixelArea => Ok(pixel_area(c.mask) as f64),
        })
        .collect::<Result<_>>()?;
    let mut index = 0;
    for (i, s) in scores.iter().enumerate() {
        if *s > scores[index] {
            index = i;
        }
    }
    Ok(ViewSelection { index, scores })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    /// Renders the plane `n·X = n·p0` restricted to the world square [-0.5,0.5]² (z = 0 plane of
    /// the object frame) seen by a pinhole camera; returns mask and depth by ray casting.
    fn render_square(k: &Intrinsics, cam_from_obj: &nalgebra::Isometry3<f64>) -> (Mask, FloatMap) {
        let mut mask = Mask::new(k.width, k.height);
        let mut depth = FloatMap::new(k.width, k.height);
        let obj_from_cam = cam_from_obj.inverse();
        for v in 0..k.height {
            for u in 0..k.width {
                let dir = Vector3::new(
                    (u as f64 + 0.5 - k.cx) / k.fx,
                    (v as f64 + 0.5 - k.cy) / k.fy,
                    1.0,
                );
                let o = obj_from_cam * Point3::origin();
                let d = obj_from_cam * dir;
                if d.z.abs() < 1e-12 {
                    continue;
                }
                let s = -o.z / d.z;
                if s <= 0.0 {
                    continue;
                }
                let hit = o + d * s;
                if hit.x.abs() <= 0.5 && hit.y.abs() <= 0.5 {
                    let i = (v * k.width + u) as usize;
                    mask.data[i] = 1;
                    depth.data[i] = s as f32; // dir has z = 1, so s is the camera depth
                }
            }
        }
        (mask, depth)
    }

    #[test]
    fn fronto_parallel_square_has_known_area() {
        let k = Intrinsics {
            width: 64,
            height: 48,
            fx: 100.0,
            fy: 80.0,
            cx: 32.0,
            cy: 24.0,
        };
        let z = 2.5f32;
        let mut mask = Mask::new(64, 48);
        let depth = FloatMap {
            width: 64,
            height: 48,
            data: vec![z; 64 * 48],
        };
        let n = 20usize;
        for v in 10..10 + n {
            for u in 5..5 + n {
                mask.data[v * 64 + u] = 1;
            }
        }
        // (n-1) pixel steps in each direction; one step spans z/fx by z/fy metres.
        let expected = ((n - 1) as f64 * 2.5 / 100.0) * ((n - 1) as f64 * 2.5 / 80.0);
        let got = lifted_surface_area(&mask, &depth, &k, 0.05).unwrap();
        assert!(
            (got - expected).abs() < 1e-9 * expected,
            "{got} vs {expected}"
        );
    }

    #[test]
    fn depth_step_does_not_add_area() {
        let k = Intrinsics::from_fov(40, 40, 60.0);
        let mut mask = Mask::new(40, 40);
        let mut depth = FloatMap::new(40, 40);
        let mut near_only = Mask::new(40, 40);
        let mut far_only = Mask::new(40, 40);
        for v in 5..35 {
            for u in 5..35 {
                let i = v * 40 + u;
                mask.data[i] = 1;
                if u < 20 {
                    depth.data[i] = 1.0;
                    near_only.data[i] = 1;
                } else {
                    depth.data[i] = 3.0;
                    far_only.data[i] = 1;
                }
            }
        }
        let whole = lifted_surface_area(&mask, &depth, &k, 0.05).unwrap();
        let near = lifted_surface_area(&near_only, &depth, &k, 0.05).unwrap();
        let far = lifted_surface_area(&far_only, &depth, &k, 0.05).unwrap();
        assert!(
            (whole - (near + far)).abs() < 1e-12,
            "{whole} vs {}",
            near + far
        );
        // Without the discontinuity rule the step would add a large curtain.
        let curtain = lifted_surface_area(&mask, &depth, &k, 10.0).unwrap();
        assert!(curtain > whole + 1.0, "{curtain} vs {whole}");
    }

    #[test]
    fn distant_frontal_view_beats_oblique_close_up() {
        let k = Intrinsics::from_fov(160, 120, 60.0);
        // Frontal: 1 m square, 3 m away, facing the camera.
        let frontal = nalgebra::Isometry3::translation(0.0, 0.0, 3.0);
        // Oblique close-up: 0.9 m away, tilted 75° about the x axis.
        let oblique = nalgebra::Isometry3::new(
            Vector3::new(0.0, 0.0, 0.9),
            Vector3::x() * 75f64.to_radians(),
        );
        let (m1, d1) = render_square(&k, &frontal);
        let (m2, d2) = render_square(&k, &oblique);
        assert!(
            pixel_area(&m2) > pixel_area(&m1),
            "{} {}",
            pixel_area(&m2),
            pixel_area(&m1)
        );
        let cands = [
            ViewCandidate {
                mask: &m2,
                depth: &d2,
                intrinsics: &k,
            },
            ViewCandidate {
                mask: &m1,
                depth: &d1,
                intrinsics: &k,
            },
        ];
        let by_area = select_view(&cands, ViewCriterion::default()).unwrap();
        assert_eq!(by_area.index, 1, "{:?}", by_area.scores);
        // The frontal view recovers most of the true 1 m² surface.
        assert!(
            by_area.scores[1] > 0.85 && by_area.scores[1] <= 1.0,
            "{:?}",
            by_area.scores
        );
        let by_pixels = select_view(&cands, ViewCriterion::PixelArea).unwrap();
        assert_eq!(by_pixels.index, 0);
    }

    #[test]
    fn bad_inputs_error() {
        let k = Intrinsics::from_fov(8, 8, 60.0);
        let m = Mask::new(8, 8);
        let d = FloatMap::new(4, 8);
        assert!(lifted_surface_area(&m, &d, &k, 0.05).is_err());
        let d = FloatMap::new(8, 8);
        assert!(lifted_surface_area(&m, &d, &k, -1.0).is_err());
        assert_eq!(lifted_surface_area(&m, &d, &k, 0.05).unwrap(), 0.0);
        assert!(select_view(&[], ViewCriterion::PixelArea).is_err());
    }
}
