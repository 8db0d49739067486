//! Pure geometry algorithms of the ReplicateAnyScene method (paper Section 3), free of I/O,
//! models and rendering so that every stage's maths can be unit-tested with known answers.
//!
//! Shared data types (`Mesh`, `Intrinsics`, `Sim3`, `Mask`, `FloatMap`, `Image`) come from
//! [`ras_scene`]. Every entry point validates its input and returns [`GeomError`] instead of
//! panicking. Randomised algorithms take an explicit seed and are deterministic.
//!
//! | module | capability | used by |
//! | --- | --- | --- |
//! | [`umeyama`] | `umeyama(src, dst, with_scale) -> Sim3` closed-form similarity/rigid fit with reflection correction; weighted variant | Stage 4 alignment |
//! | [`robust`] | `robust_umeyama(src, dst, &RobustParams) -> RobustFit { transform, inliers, rmse, .. }`: RANSAC (3-point samples, seeded, adaptive stop) + inlier refit + Cauchy IRLS | Stage 4 alignment |
//! | [`spatial_index`] | `KdTree` over `Point3<f32>`: `nearest`, `nearest_excluding`, `nearest_within`, `any_within`, `within_radius`, `k_nearest` | everything below |
//! | [`surface_distance`] | `SurfaceTree` (a BVH over a mesh's triangles): exact nearest surface point and side | interpenetration depth |
//! | [`union_find`] | `UnionFind` with stable dense `labels()` | Stage 2 |
//! | [`dedup`] | `deduplicate(&[Fragment], &DedupParams) -> DedupResult { instance_ids, overlaps, radii, taus, .. }` spatial-guided deduplication (r_i, tau_i, ov(i→j), union-find) | Stage 2 |
//! | [`view_select`] | `lifted_surface_area`, `pixel_area`, `select_view(&[ViewCandidate], ViewCriterion)` | Stage 3 |
//! | [`icp`] | `icp(src, dst, normals, &init, &IcpParams) -> IcpResult`: point-to-point / point-to-plane, rigid or similarity | Stage 4 ablation |
//! | [`sampling`] | `sample_surface(&Mesh, n, seed) -> (points, face normals)` area-weighted | evaluation |
//! | [`metrics`] | `geometry_metrics` (accuracy, completeness, Chamfer, P/R/F, normal consistency), `psnr`, `ssim` (skimage convention) | evaluation |
//! | [`plane`] | `fit_plane_ransac(points, &PlaneParams) -> PlaneFit { normal, offset, inliers, rmse }` | Stage 5 floor/walls |
//! | [`assignment`] | `hungarian(cost, rows, cols) -> Assignment` min-cost rectangular matching | instance F1 |
//!
//! Precision: point clouds are `f32` (they come from depth maps; memory matters at 10M points),
//! transforms and accumulations are `f64`.

pub mod assignment;
pub mod dedup;
pub mod error;
pub mod icp;
pub mod metrics;
pub mod plane;
pub mod robust;
pub mod sampling;
pub mod spatial_index;
pub mod surface_distance;
pub mod umeyama;
pub mod union_find;
pub mod view_select;

#[cfg(test)]
mod test_support;

pub use error::{GeomError, Result};
