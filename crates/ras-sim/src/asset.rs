//! Simulated asset generation (SAM 3D Objects stand-in): the ground-truth canonical mesh of
//! the object the view's mask covers, with SAM3D-like layout errors: translation noise
//! proportional to the object's size, rotation noise, log-normal scale error, and optional
//! vertex jitter (shape degradation), all growing as the conditioning view shows less of the
//! object. Parts of the object outside the conditioning view's frustum (a close-up cuts them
//! off) are *guessed*, as a single-view generator must: those vertices are pulled horizontally
//! toward the seen part (optionally jittered), and their colours wash out toward the seen
//! part's mean. This is the failure the paper attributes to largest-pixel-area views ("extreme
//! camera proximity ... incomplete and inaccurate" assets). A mask over nothing known fails, as
//! a hallucinated instance should.
//!
//! Which object: the one whose ground-truth instance ids the mask mostly covers in the view's
//! frame (the frame index and the mask are what a real generator is given too).
//!
//! The `realistic` preset ([`Presets::realistic`](crate::Presets::realistic)) also makes the mesh itself differ
//! from the ground truth, as a real generator's does ([`crate::shape`]): thin parts lost,
//! remeshed at the generator's resolution, smoothed, proportions a few per cent off, canonical
//! axes a few degrees off. The `easy` preset (the default) returns the ground-truth mesh up to
//! the unseen-side guess.

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::Vector3;
use ras_backends::registry::{non_negative, unit, Entry, FieldError, Knobs, Role};
use ras_backends::{
    AssetGenerator, AssetRequest, BackendError, BackendRegistry, Built, GeneratedAsset,
};
use ras_scene::{Image, Mask, Sim3};
use serde::{Deserialize, Serialize};

use crate::shape::{degrade, ShapeErrors};
use crate::{
    fail, gaussian, model_world, object_under, point, require_ground_truth, rng, scene,
    small_rotation, WithPreset,
};

/// `backends.asset` with `backend: sim`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimAssetConfig {
    /// The C3DR-Synth scene whose ground truth is simulated.
    pub ground_truth: PathBuf,
    /// Which preset the knobs not named here take (`easy` or `realistic`).
    pub preset: String,
    /// Translation error, as a fraction of the object's bounding-box diagonal.
    pub translation_error: f64,
    /// Standard deviation of the rotation error, degrees (about a random axis).
    pub rotation_error_deg: f64,
    /// Standard deviation of log(scale error).
    pub scale_error: f64,
    /// Vertex jitter as a fraction of the bbox diagonal (0 = exact shape).
    pub shape_noise: f64,
    /// How strongly errors grow as the view shows less of the object: all errors are scaled
    /// by `1 + view_sensitivity * (0.5 - f)`, f = lifted visible area / half the surface area.
    pub view_sensitivity: f64,
    /// Vertices outside the conditioning view move this fraction of the way toward the seen
    /// part's centroid, horizontally (0 = unseen parts are exact).
    pub unseen_shrink: f64,
    /// ... plus jitter of this fraction of the bbox diagonal.
    pub unseen_jitter: f64,
    /// ... and their vertex colours blend this much toward the seen part's mean colour.
    pub unseen_color_wash: f64,
    /// Rod-like parts (second-smallest extent) thinner than this, in metres, are lost.
    ///
    /// Realistic 0.02 m, from the generator's resolution: SAM 3D Objects' geometry model
    /// predicts a coarse 64³ occupancy grid of the object (4096 shape tokens for a 64³ grid;
    /// SAM 3D paper, arXiv 2511.16624, as summarised in its architecture notes), so for a
    /// 1-1.3 m object a cell is 1.6-2 cm and a pole or leg thinner than that is not reliably
    /// occupied. No published per-part recall was found; the value is that cell size.
    pub thin_part_thickness: f64,
    /// Remeshing resolution: vertex clustering at the object's largest extent / this many
    /// cells (0: keep the ground-truth topology). Realistic 64, the same 64³ grid.
    pub remesh_resolution: u32,
    /// Taubin smoothing iterations after remeshing. Realistic 3: a surface extracted from a
    /// 64³ grid has edges rounded over about two cells. No published figure; chosen so that a
    /// box's corner rounds by about one cell.
    pub smooth_iterations: u32,
    /// Standard deviation of the per-axis scale error (relative). Realistic 0.04: "proportions
    /// a few per cent off" is what we observe in single-view generators' outputs; no table of
    /// SAM 3D reports per-axis aspect error, so the value is a stated assumption.
    pub proportion_error: f64,
    /// Standard deviation (degrees) of the error of the mesh's canonical axes (the layout
    /// compensates, so it shows only where the canonical axes are trusted). Realistic 3°: no
    /// published figure found for SAM 3D's canonical-frame error; a few degrees is the
    /// assumption.
    pub axis_error_deg: f64,
}

impl Default for SimAssetConfig {
    fn default() -> Self {
        SimAssetConfig {
            ground_truth: PathBuf::new(),
            translation_error: 0.15,
            rotation_error_deg: 8.0,
            scale_error: 0.1,
            shape_noise: 0.0,
            view_sensitivity: 1.0,
            unseen_shrink: 0.3,
            unseen_jitter: 0.0,
            unseen_color_wash: 0.6,
            preset: crate::easy(),
            thin_part_thickness: 0.0,
            remesh_resolution: 0,
            smooth_iterations: 0,
            proportion_error: 0.0,
            axis_error_deg: 0.0,
        }
    }
}

impl crate::Presets for SimAssetConfig {
    /// Layout errors (translation 15% of the diagonal, 8° rotation, 10% log-scale) are the
    /// `easy` ones: SAM 3D's layout tables could not be found in the references this project
    /// can read, so they are not changed without a source. The shape is no longer the ground
    /// truth (see each shape knob), and guessed unseen sides are bumpy (1% of the diagonal).
    fn realistic() -> Self {
        SimAssetConfig {
            preset: "realistic".into(),
            unseen_jitter: 0.01,
            thin_part_thickness: 0.02,
            remesh_resolution: 64,
            smooth_iterations: 3,
            proportion_error: 0.04,
            axis_error_deg: 3.0,
            ..SimAssetConfig::default()
        }
    }
}

impl Knobs for SimAssetConfig {
    fn check(&self) -> Result<(), FieldError> {
        require_ground_truth(&self.ground_truth)?;
        crate::check_preset(&self.preset)?;
        non_negative("thin_part_thickness", self.thin_part_thickness)?;
        non_negative("proportion_error", self.proportion_error)?;
        non_negative("axis_error_deg", self.axis_error_deg)?;
        non_negative("translation_error", self.translation_error)?;
        non_negative("rotation_error_deg", self.rotation_error_deg)?;
        non_negative("scale_error", self.scale_error)?;
        non_negative("shape_noise", self.shape_noise)?;
        non_negative("view_sensitivity", self.view_sensitivity)?;
        unit("unseen_shrink", self.unseen_shrink)?;
        non_negative("unseen_jitter", self.unseen_jitter)?;
        unit("unseen_color_wash", self.unseen_color_wash)
    }
}

pub(crate) fn register(reg: &mut BackendRegistry) {
    reg.register(
        Entry::new::<WithPreset<SimAssetConfig>, _>(
            Role::Asset,
            crate::NAME,
            "simulated SAM 3D Objects: ground-truth meshes of a C3DR-Synth scene, with layout and shape errors",
            &["ground_truth"],
            |c| Ok(Built::Asset(Arc::new(SimAssetGenerator { cfg: c.0 }))),
        )
        .simulated(),
    );
}

/// The simulated asset generator: the scene's ground-truth mesh and pose, perturbed by
/// [`SimAssetConfig`]'s errors, seeded per object.
pub struct SimAssetGenerator {
    /// Its knobs.
    pub cfg: SimAssetConfig,
}

impl SimAssetConfig {
    /// The shape errors for a ground-truth canonical mesh placed at `scale` (metres per
    /// canonical unit): the knobs are in metres, the mesh in canonical units.
    pub fn shape_errors(&self, mesh: &ras_scene::Mesh, scale: f64) -> ShapeErrors {
        let scale = if scale > 0.0 { scale } else { 1.0 };
        let largest = mesh
            .bounds()
            .map(|(lo, hi)| (0..3).map(|k| f64::from(hi[k] - lo[k])).fold(0.0, f64::max))
            .unwrap_or(0.0);
        ShapeErrors {
            thin_part_thickness: self.thin_part_thickness / scale,
            remesh_cell: if self.remesh_resolution > 0 {
                largest / f64::from(self.remesh_resolution)
            } else {
                0.0
            },
            smooth_iterations: self.smooth_iterations as usize,
            proportion_error: self.proportion_error,
            axis_error_deg: self.axis_error_deg,
        }
    }
}

/// Which canonical vertices of an object at `pose` (canonical → scene world) the camera
/// sees: in front of it and inside the image (occlusion is not modelled: a truncating close-up
/// is the failure this simulates).
fn in_view(mesh: &ras_scene::Mesh, pose: &Sim3, cam: &ras_scene::Camera) -> Vec<bool> {
    let k = &cam.intrinsics;
    mesh.positions
        .iter()
        .map(|p| {
            let w = pose.apply(&point(*p));
            let (u, v, z) = cam.project(&w);
            z > 0.05 && u >= 0.0 && v >= 0.0 && u < f64::from(k.width) && v < f64::from(k.height)
        })
        .collect()
}

/// Degrades the vertices the conditioning view did not see (see the module docs).
fn guess_unseen(
    mesh: &mut ras_scene::Mesh,
    seen: &[bool],
    cfg: &SimAssetConfig,
    diag: f64,
    rng: &mut rand_chacha::ChaCha8Rng,
) {
    let n_seen = seen.iter().filter(|s| **s).count();
    if n_seen == 0 || n_seen == seen.len() {
        return;
    }
    let mut c = [0.0f64; 3];
    let mut col = [0.0f64; 3];
    for (i, p) in mesh.positions.iter().enumerate() {
        if seen[i] {
            for k in 0..3 {
                c[k] += f64::from(p[k]) / n_seen as f64;
                if let Some(cc) = mesh.colors.get(i) {
                    col[k] += f64::from(cc[k]) / n_seen as f64;
                }
            }
        }
    }
    for (i, p) in mesh.positions.iter_mut().enumerate() {
        if seen[i] {
            continue;
        }
        // Horizontally only (canonical x and z; y is up): a single-view generator gets the
        // object's height and ground contact from its shape prior, and errs in the depth and
        // width it could not see.
        for k in [0, 2] {
            let x = f64::from(p[k]);
            p[k] = (x + cfg.unseen_shrink * (c[k] - x)) as f32;
        }
        if cfg.unseen_jitter > 0.0 {
            for v in p.iter_mut() {
                *v += (cfg.unseen_jitter * diag * gaussian(rng)) as f32;
            }
        }
        if let Some(cc) = mesh.colors.get_mut(i) {
            for k in 0..3 {
                let x = f64::from(cc[k]);
                cc[k] = (x + cfg.unseen_color_wash * (col[k] - x)) as f32;
            }
        }
    }
    // Positions moved: stored normals no longer match.
    if !mesh.normals.is_empty() {
        mesh.normals.clear();
    }
}

impl AssetGenerator for SimAssetGenerator {
    fn name(&self) -> &str {
        "sim-asset"
    }

    fn generate(
        &self,
        _image: &Image,
        _mask: &Mask,
        _points: Option<&[[f32; 3]]>,
    ) -> Result<GeneratedAsset, BackendError> {
        Err(fail(
            "sim-asset",
            "the simulated asset generator needs the view's frame index and camera (generate_view)",
        ))
    }

    fn generate_view(&self, req: &AssetRequest<'_>) -> Result<GeneratedAsset, BackendError> {
        let cfg = &self.cfg;
        let scene = scene(&cfg.ground_truth)?;
        let label = req.label;
        let Some((gid, n)) = object_under(&scene, req.frame, req.mask)? else {
            return Err(fail(
                "sim-asset",
                format!("the mask of `{label}` covers no object (nothing to generate)"),
            ));
        };
        if n * 3 < req.mask.area() {
            return Err(fail(
                "sim-asset",
                format!("the mask of `{label}` is mostly background"),
            ));
        }
        let camera = req.camera.ok_or_else(|| {
            fail(
                "sim-asset",
                "the view has no camera (the layout is given in the view's camera frame)",
            )
        })?;
        let k = scene
            .gt
            .objects
            .iter()
            .position(|o| o.id == gid)
            .ok_or_else(|| fail("sim-asset", format!("unknown ground-truth id {gid}")))?;
        let gt = &scene.gt.objects[k];
        let mut mesh = scene.meshes[k].clone();
        let gt_pose = gt.pose.to_sim3();
        let world = model_world(&scene);
        let diag = mesh.bbox_diagonal() * gt.pose.scale * world.scale;
        let mut rng = rng(req.seed, &format!("asset/{gid}/{}", req.frame));
        // Single-view generators do better the more of the object they see: errors scale
        // with how much of the surface the conditioning view lifts (half the surface = a
        // fully informative view).
        let seen = req
            .depth
            .and_then(|d| {
                ras_geometry::view_select::lifted_surface_area(
                    req.mask,
                    d,
                    &camera.intrinsics,
                    0.05,
                )
                .ok()
            })
            .unwrap_or(0.0);
        let surface = scene.meshes[k].area() * (gt.pose.scale * world.scale).powi(2);
        let fraction = if surface > 0.0 {
            (seen / (0.5 * surface)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let m = (1.0 + cfg.view_sensitivity * (0.5 - fraction)).max(0.0);
        if let Some(cam) = scene.cameras.get(req.frame) {
            if cfg.unseen_shrink > 0.0 || cfg.unseen_jitter > 0.0 || cfg.unseen_color_wash > 0.0 {
                let seen = in_view(&scene.meshes[k], &gt_pose, cam);
                let canonical_diag = scene.meshes[k].bbox_diagonal();
                guess_unseen(&mut mesh, &seen, cfg, canonical_diag, &mut rng);
            }
        }
        if cfg.shape_noise > 0.0 {
            let j = m * cfg.shape_noise * diag / (gt.pose.scale * world.scale);
            for p in &mut mesh.positions {
                for c in p.iter_mut() {
                    *c += (j * gaussian(&mut rng)) as f32;
                }
            }
        }
        let shape = cfg.shape_errors(&scene.meshes[k], gt.pose.scale);
        // The canonical-axis error is compensated by the layout (see `crate::shape`), so the
        // object stays where it is and only its canonical axes are off.
        let mut axes = nalgebra::UnitQuaternion::identity();
        if !shape.is_identity() {
            let mut shape_rng = crate::rng(req.seed, &format!("asset-shape/{gid}/{}", req.frame));
            let (m2, r) = degrade(&mesh, &shape, &mut shape_rng);
            if !m2.indices.is_empty() {
                mesh = m2;
                axes = r;
            }
        }
        let err = Sim3::new(
            (m * cfg.scale_error * gaussian(&mut rng)).exp(),
            small_rotation(&mut rng, m * cfg.rotation_error_deg),
            Vector3::zeros(),
        );
        let mut t0 = world.compose(&gt_pose).compose(&err).compose(&Sim3::new(
            1.0,
            axes.inverse(),
            Vector3::zeros(),
        ));
        t0.translation += Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng))
            * (m * cfg.translation_error * diag / 3f64.sqrt());
        // A generator reports the layout in the conditioning view's camera frame.
        let w2c = camera.world_to_camera;
        let world_to_camera = Sim3::new(1.0, w2c.rotation, w2c.translation.vector);
        Ok(GeneratedAsset {
            mesh,
            object_to_camera: world_to_camera.compose(&t0),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unseen_vertices_are_guessed_and_seen_ones_kept() {
        let mut mesh = ras_scene::Mesh {
            positions: vec![[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [10.0, 0.0, 0.0]],
            colors: vec![[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            indices: vec![[0, 1, 2]],
            ..Default::default()
        };
        let cfg = SimAssetConfig::default();
        let mut rng = crate::rng(0, "test");
        guess_unseen(&mut mesh, &[true, true, false], &cfg, 10.0, &mut rng);
        assert_eq!(mesh.positions[0], [0.0, 0.0, 0.0]);
        assert_eq!(mesh.positions[1], [2.0, 0.0, 0.0]);
        // Pulled 30% of the way toward the seen centroid (1, 0, 0), no jitter by default.
        assert!(
            (mesh.positions[2][0] - 7.3).abs() < 1e-5,
            "{:?}",
            mesh.positions[2]
        );
        // Colour washed 60% toward the seen mean (red).
        assert!((mesh.colors[2][0] - 0.6).abs() < 1e-6 && (mesh.colors[2][2] - 0.4).abs() < 1e-6);
        // Nothing seen, or everything seen: unchanged.
        let before = mesh.clone();
        guess_unseen(&mut mesh, &[false, false, false], &cfg, 10.0, &mut rng);
        guess_unseen(&mut mesh, &[true, true, true], &cfg, 10.0, &mut rng);
        assert_eq!(mesh.positions, before.positions);
    }
}
