//! Sim-ready export of a compositional scene: every object becomes a rigid body with collision
//! hulls, a mass, an inertia tensor and contact material, in three simulator formats.
//!
//! Pipeline per object ([`build`]):
//! 1. bake the pose's scale into the mesh (simulators want rigid transforms: body frame =
//!    the asset's canonical axes rotated into the room, in metres, origin at the asset origin);
//! 2. watertight volume estimate ([`volume`]);
//! 3. material from the label ([`material`]: density × solid fraction, friction, restitution);
//! 4. convex decomposition ([`hull`]: CoACD, V-HACD or one hull) with the hull/mesh volume
//!    ratio reported and bounded;
//! 5. mass = volume × density, centre of mass and inertia from the hulls ([`mass`]).
//!
//! Then [`write_files`] lays out `sim/` (paths relative to it):
//! - `meshes/<stem>/visual.obj`, `meshes/<stem>/hull_NN.obj` (OBJ: read by MuJoCo, PyBullet,
//!   URDF loaders; USD inlines the same geometry);
//! - `scene.xml` ([`mjcf`]), `scene.usda` ([`usda`]), `objects/<stem>.urdf`, `room.urdf`,
//!   `scene.urdf.json` ([`urdf`]);
//! - `physics.json`: the per-object physical description (also merged into `scene.json`).
//!
//! The room frame is z up, metres, floor z = 0, gravity −z. Objects attached to or embedded
//! in walls are static (they hang on the wall, which the simulator cannot glue them to);
//! everything else is a free body. Floor and walls are static boxes (MJCF: the floor is a
//! plane) behind the room's planes.
//!
//! This crate knows nothing of the engine or of port types, so the node (`export.sim` in
//! `ras-nodes`) and the evaluation (ground-truth scenes) share it.

pub mod error;
pub mod hull;
pub mod mass;
pub mod material;
pub mod mjcf;
pub mod obj;
pub mod urdf;
pub mod usda;
pub mod volume;

use std::path::Path;

use nalgebra::{Point3, UnitQuaternion, Vector3};
use ras_scene::{Mesh, Sim3};
use serde::Serialize;

pub use error::SimError;
pub use hull::{Hull, HullReport, HullSettings, Method};
pub use mass::MassProps;
pub use material::{Material, PhysicalSpec};
pub use volume::{VolumeEstimate, VolumeMethod};

/// One object to export.
#[derive(Clone, Debug)]
pub struct ObjectInput<'a> {
    /// Object id (as in `scene.json`).
    pub id: usize,
    /// Label, which picks the material (see [`material`]).
    pub label: &'a str,
    /// Canonical mesh (asset frame).
    pub mesh: &'a Mesh,
    /// Canonical → room similarity.
    pub pose: Sim3,
    /// Static (hung on or built into a wall).
    pub fixed: bool,
    /// Replaces the category's material, with who chose it (`override`, `vlm`), as the
    /// physics report's `material_source` says.
    pub material: Option<(Material, &'static str)>,
}

/// The room: wall planes `normal · p = offset`, normals horizontal and pointing into the room.
#[derive(Clone, Debug, Default)]
pub struct RoomInput {
    /// Wall planes `(normal, offset)`.
    pub walls: Vec<([f64; 3], f64)>,
}

/// Export settings (node params).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExportSettings {
    /// Convex decomposition settings.
    pub hulls: HullSettings,
    /// Columns of the column-winding volume estimate along the longer footprint side.
    pub volume_resolution: usize,
    /// Surface samples of the hull containment check.
    pub containment_samples: usize,
    /// Thickness of the static floor and wall slabs (metres).
    pub slab_thickness: f64,
}

impl Default for ExportSettings {
    fn default() -> Self {
        ExportSettings {
            hulls: HullSettings::default(),
            volume_resolution: 128,
            containment_samples: 2000,
            slab_thickness: 0.2,
        }
    }
}

/// A static box: centre, half extents, rotation (room frame).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Slab {
    /// Name of the body in the simulator files (`floor`, `wall_<i>`).
    pub name: String,
    /// Centre (room frame, metres).
    pub center: [f64; 3],
    /// Half extents along the box's own axes (metres).
    pub half_extents: [f64; 3],
    /// `[w, x, y, z]`.
    pub rotation_wxyz: [f64; 4],
}

/// One exported object.
#[derive(Clone, Debug)]
pub struct SimObject {
    /// Object id (as in `scene.json`).
    pub id: usize,
    /// Label, as given.
    pub label: String,
    /// `<id>_<sanitised label>`.
    pub stem: String,
    /// Body frame origin in the room.
    pub position: [f64; 3],
    /// Body frame orientation in the room (the pose's rotation; its scale is baked into the meshes).
    pub rotation: UnitQuaternion<f64>,
    /// Visual mesh in the body frame (metres), with per-vertex colours when known.
    pub visual_positions: Vec<[f64; 3]>,
    /// Visual mesh faces, indices into `visual_positions`.
    pub visual_triangles: Vec<[u32; 3]>,
    /// Per-vertex RGB (0..1) of the visual mesh; empty when the mesh has none.
    pub visual_colors: Vec<[f32; 3]>,
    /// Mean colour (RGBA), for formats without vertex colours.
    pub rgba: [f64; 4],
    /// Collision hulls (body frame, metres).
    pub hulls: Vec<Hull>,
    /// Static body (attached to or embedded in a wall).
    pub fixed: bool,
    /// Material, density, friction, restitution.
    pub spec: PhysicalSpec,
    /// Watertight volume of the scaled mesh.
    pub volume: VolumeEstimate,
    /// Mass, centre of mass and inertia from the hulls.
    pub mass: MassProps,
    /// How the decomposition went (hull count, volume ratio).
    pub hull_report: HullReport,
    /// Fraction of the mesh's surface samples inside the hulls.
    pub containment: f64,
}

/// An object that could not be exported, and why (recorded, never dropped silently).
#[derive(Clone, Debug, Serialize)]
pub struct Skipped {
    /// Object id.
    pub id: usize,
    /// Label.
    pub label: String,
    /// Why it was skipped.
    pub reason: String,
}

/// The exported scene.
#[derive(Clone, Debug)]
pub struct SimScene {
    /// Every exported object.
    pub objects: Vec<SimObject>,
    /// Objects that could not be exported, with the reason.
    pub skipped: Vec<Skipped>,
    /// Static floor slab (its top at z = 0).
    pub floor: Slab,
    /// Static wall slabs, behind the wall planes.
    pub walls: Vec<Slab>,
    /// The settings the export used.
    pub settings: ExportSettings,
}

use ras_scene::sanitise;
use rayon::prelude::*;

fn build_object(
    o: &ObjectInput<'_>,
    s: &ExportSettings,
    scratch: &Path,
) -> Result<SimObject, SimError> {
    let err = |m: String| SimError::object(o.id, o.label, m);
    if o.mesh.positions.is_empty() || o.mesh.indices.is_empty() {
        return Err(err("empty mesh".into()));
    }
    if !(o.pose.scale.is_finite()
        && o.pose.scale > 0.0
        && o.pose.translation.iter().all(|v| v.is_finite()))
    {
        return Err(err(format!("invalid pose (scale {})", o.pose.scale)));
    }
    let sc = o.pose.scale;
    let pts: Vec<[f64; 3]> = o
        .mesh
        .positions
        .iter()
        .map(|p| {
            [
                sc * f64::from(p[0]),
                sc * f64::from(p[1]),
                sc * f64::from(p[2]),
            ]
        })
        .collect();
    if pts.iter().flatten().any(|v| !v.is_finite()) {
        return Err(err("mesh has non-finite vertices".into()));
    }
    let tris = &o.mesh.indices;
    if tris.iter().flatten().any(|&i| i as usize >= pts.len()) {
        return Err(err("mesh index out of range".into()));
    }
    // Volume in the room's orientation, so that the column estimator's vertical rays are
    // gravity's (rotation does not change a volume; it only picks the rays).
    let rot = o.pose.rotation;
    let room_pts: Vec<[f64; 3]> = pts
        .iter()
        .map(|p| {
            let v = rot * Vector3::from(*p);
            [v.x, v.y, v.z]
        })
        .collect();
    let volume = volume::estimate(&room_pts, tris, s.volume_resolution);
    if volume.volume.is_nan() || volume.volume <= 0.0 {
        return Err(err("the mesh encloses no volume".into()));
    }
    let mut spec = material::spec_for(o.label, o.material.map(|(m, _)| m));
    if let Some((_, source)) = o.material {
        spec.source = source;
    }
    let hull_settings = if o.fixed {
        hull::HullSettings {
            refinements: 0,
            ..s.hulls.clone()
        }
    } else {
        s.hulls.clone()
    };
    let (hulls, hull_report) = hull::decompose(&pts, tris, volume.volume, &hull_settings, scratch)
        .map_err(|e| err(e.to_string()))?;
    let mass_kg = volume.volume * spec.density;
    let mass =
        mass::from_hulls(&hulls, mass_kg).ok_or_else(|| err("hulls have no volume".into()))?;
    let samples = volume::surface_samples(&pts, tris, s.containment_samples);
    let containment = hull::containment(&hulls, &samples, 1e-4 * (1.0 + sc));
    let colors = o.mesh.colors.clone();
    let rgba = if colors.len() == pts.len() && !colors.is_empty() {
        let n = colors.len() as f64;
        let m = colors.iter().fold([0.0; 3], |a, c| {
            [
                a[0] + f64::from(c[0]),
                a[1] + f64::from(c[1]),
                a[2] + f64::from(c[2]),
            ]
        });
        [m[0] / n, m[1] / n, m[2] / n, 1.0]
    } else {
        [0.7, 0.7, 0.7, 1.0]
    };
    Ok(SimObject {
        id: o.id,
        label: o.label.to_string(),
        stem: format!("{}_{}", o.id, sanitise(o.label)),
        position: [
            o.pose.translation.x,
            o.pose.translation.y,
            o.pose.translation.z,
        ],
        rotation: rot,
        visual_positions: pts,
        visual_triangles: tris.clone(),
        visual_colors: if colors.len() == o.mesh.positions.len() {
            colors
        } else {
            Vec::new()
        },
        rgba,
        hulls,
        fixed: o.fixed,
        spec,
        volume,
        mass,
        hull_report,
        containment,
    })
}

impl SimObject {
    /// A body-frame point in the room.
    pub fn to_room(&self, p: &[f64; 3]) -> [f64; 3] {
        let v = self.rotation * Vector3::from(*p) + Vector3::from(self.position);
        [v.x, v.y, v.z]
    }

    /// Room-frame axis-aligned bounds of the visual mesh.
    pub fn room_bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::MAX; 3];
        let mut hi = [f64::MIN; 3];
        for p in &self.visual_positions {
            let q = self.to_room(p);
            for k in 0..3 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
        (lo, hi)
    }

    /// `[w, x, y, z]`.
    pub fn rotation_wxyz(&self) -> [f64; 4] {
        let q = self.rotation.coords;
        [q.w, q.x, q.y, q.z]
    }

    /// Centre of mass in the room frame.
    pub fn room_center_of_mass(&self) -> [f64; 3] {
        self.to_room(&self.mass.center_of_mass)
    }
}

fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let c = q.coords;
    [c.w, c.x, c.y, c.z]
}

/// Floor and wall slabs around the objects: the floor covers the objects' footprint and the
/// walls' lines plus a margin; each wall is a slab `thickness` deep behind its plane, as long
/// as the footprint, as high as the tallest object plus a margin (at least 2.5 m).
fn room_slabs(objects: &[SimObject], room: &RoomInput, t: f64) -> (Slab, Vec<Slab>) {
    let (mut lo, mut hi) = ([-1.0f64, -1.0, 0.0], [1.0f64, 1.0, 2.5]);
    for o in objects {
        let (a, b) = o.room_bounds();
        for k in 0..3 {
            lo[k] = lo[k].min(a[k]);
            hi[k] = hi[k].max(b[k]);
        }
    }
    for (n, d) in &room.walls {
        // Axis-aligned walls bound the footprint; others only through the objects.
        for k in 0..2 {
            if n[k].abs() > 0.99 {
                let c = d / n[k];
                lo[k] = lo[k].min(c);
                hi[k] = hi[k].max(c);
            }
        }
    }
    let m = 0.5;
    let (x0, x1, y0, y1) = (lo[0] - m, hi[0] + m, lo[1] - m, hi[1] + m);
    let height = (hi[2] + 0.5).max(2.5);
    let floor = Slab {
        name: "floor".into(),
        center: [0.5 * (x0 + x1), 0.5 * (y0 + y1), -0.5 * t],
        half_extents: [0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * t],
        rotation_wxyz: [1.0, 0.0, 0.0, 0.0],
    };
    let span = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
    let mut walls = Vec::new();
    for (i, (n, d)) in room.walls.iter().enumerate() {
        let nv = Vector3::new(n[0], n[1], 0.0);
        if nv.norm() < 1e-6 || !d.is_finite() {
            continue;
        }
        let nv = nv.normalize();
        // The wall's point nearest the footprint centre, then back by half the thickness.
        let c = Vector3::new(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0);
        let on_plane = c + nv * (d - nv.dot(&c));
        let centre = on_plane - nv * (0.5 * t) + Vector3::z() * (0.5 * height);
        // Slab axes: x along the wall, y = −normal (depth), z up.
        let along = Vector3::z().cross(&nv).normalize();
        let rot = UnitQuaternion::from_basis_unchecked(&[along, -nv, Vector3::z()]);
        walls.push(Slab {
            name: format!("wall_{i}"),
            center: [centre.x, centre.y, centre.z],
            half_extents: [0.5 * span + t, 0.5 * t, 0.5 * height],
            rotation_wxyz: wxyz(&rot),
        });
    }
    (floor, walls)
}

/// Builds every object (failures are recorded in [`SimScene::skipped`]) and the room.
pub fn build(
    objects: &[ObjectInput<'_>],
    room: &RoomInput,
    settings: &ExportSettings,
    scratch: &Path,
) -> Result<SimScene, SimError> {
    settings.hulls.validate()?;
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    // Objects are independent and convex decomposition is most of the export's time (about
    // 2 s per object on a hard scene): build them in parallel, then take the results in input
    // order, so the output and which error wins are what the sequential loop gave.
    let built: Vec<Result<SimObject, SimError>> = objects
        .par_iter()
        .map(|o| {
            let _span = tracing::debug_span!("sim_object", id = o.id, label = o.label).entered();
            build_object(o, settings, scratch)
        })
        .collect();
    for (o, r) in objects.iter().zip(built) {
        match r {
            Ok(s) => out.push(s),
            Err(SimError::Coacd(m)) => return Err(SimError::Coacd(m)),
            Err(e) => {
                tracing::warn!("sim export skips object {} ({}): {e}", o.id, o.label);
                skipped.push(Skipped {
                    id: o.id,
                    label: o.label.to_string(),
                    reason: e.to_string(),
                })
            }
        }
    }
    let (floor, walls) = room_slabs(&out, room, settings.slab_thickness);
    Ok(SimScene {
        objects: out,
        skipped,
        floor,
        walls,
        settings: settings.clone(),
    })
}

/// The physical description of one object (the `physics` field of `scene.json`).
pub fn physics_json(o: &SimObject) -> serde_json::Value {
    serde_json::json!({
        "material": o.spec.material.name(),
        "material_source": o.spec.source,
        "solid_fraction": o.spec.solid_fraction,
        "density": o.spec.density,
        "static_friction": o.spec.static_friction,
        "dynamic_friction": o.spec.dynamic_friction,
        "restitution": o.spec.restitution,
        "volume": o.volume.volume,
        "volume_method": o.volume.method,
        "mesh_closed": o.volume.closed,
        "mass": o.mass.mass,
        "center_of_mass": o.mass.center_of_mass,
        "inertia": o.mass.inertia,
        "principal_moments": o.mass.principal_moments,
        "fixed": o.fixed,
        "collision": {
            "method": o.hull_report.method,
            "hulls": o.hull_report.hulls,
            "hull_volume": o.hull_report.hull_volume,
            "hull_volume_ratio": o.hull_report.volume_ratio,
            "ratio_within_bound": o.hull_report.within_bound,
            "attempts": o.hull_report.attempts,
            "surface_containment": o.containment,
            "note": o.hull_report.note,
        },
        "urdf": format!("sim/objects/{}.urdf", o.stem),
        "body_frame": "asset canonical axes rotated into the room, scale baked into the meshes, origin at the asset origin",
    })
}

/// `physics.json`: every object's description plus the settings and skipped objects.
pub fn physics_report(scene: &SimScene) -> serde_json::Value {
    let ratios: Vec<f64> = scene
        .objects
        .iter()
        .map(|o| o.hull_report.volume_ratio)
        .collect();
    serde_json::json!({
        "schema": "ras.sim/1",
        "frame": "room frame: z up, metres, floor z = 0, gravity -z 9.81 m/s^2",
        "objects": scene.objects.iter().map(|o| {
            let mut j = physics_json(o);
            j["id"] = o.id.into();
            j["label"] = o.label.clone().into();
            j
        }).collect::<Vec<_>>(),
        "skipped": scene.skipped,
        "max_hull_volume_ratio": ratios.iter().copied().fold(0.0, f64::max),
        "settings": scene.settings,
        "files": { "mjcf": "sim/scene.xml", "usd": "sim/scene.usda", "urdf_scene": "sim/scene.urdf.json" },
    })
}

/// Every file of `sim/`, paths relative to it.
pub fn write_files(scene: &SimScene) -> Vec<(String, Vec<u8>)> {
    let mut files = Vec::new();
    for o in &scene.objects {
        files.push((
            format!("meshes/{}/visual.obj", o.stem),
            obj::write(&o.visual_positions, &o.visual_triangles, &o.visual_colors),
        ));
        for (k, h) in o.hulls.iter().enumerate() {
            files.push((
                format!("meshes/{}/hull_{k:02}.obj", o.stem),
                obj::write(&h.vertices, &h.triangles, &[]),
            ));
        }
        files.push((
            format!("objects/{}.urdf", o.stem),
            urdf::object(o).into_bytes(),
        ));
    }
    files.push(("room.urdf".into(), urdf::room(scene).into_bytes()));
    files.push(("scene.urdf.json".into(), urdf::scene_json(scene)));
    files.push(("scene.xml".into(), mjcf::write(scene).into_bytes()));
    files.push(("scene.usda".into(), usda::write(scene).into_bytes()));
    files.push((
        "physics.json".into(),
        serde_json::to_vec_pretty(&physics_report(scene)).expect("json"),
    ));
    files
}

/// The hull vertices of an object in the room frame (for settle checks in other crates).
pub fn room_points(o: &SimObject) -> Vec<Point3<f64>> {
    o.hulls
        .iter()
        .flat_map(|h| h.vertices.iter().map(|p| Point3::from(o.to_room(p))))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed box mesh in the asset frame (y up, origin bottom-centre).
    fn box_mesh(sx: f32, sy: f32, sz: f32) -> Mesh {
        let (x, z) = (sx / 2.0, sz / 2.0);
        let mut m = Mesh::default();
        for k in 0..8 {
            m.positions.push([
                if k & 1 == 0 { -x } else { x },
                if k & 2 == 0 { 0.0 } else { sy },
                if k & 4 == 0 { -z } else { z },
            ]);
        }
        // Outward triangles (same table as volume::tests::box_mesh, axes x, y, z).
        m.indices = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        m
    }

    fn attr(doc: &str, after: &str, name: &str) -> f64 {
        let i = doc.find(after).unwrap_or_else(|| panic!("no {after}"));
        let rest = &doc[i..];
        let j = rest.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        rest[j..j + rest[j..].find('"').unwrap()].parse().unwrap()
    }

    #[test]
    fn a_known_box_exports_density_times_volume_in_every_format() {
        let mesh = box_mesh(0.3, 0.05, 0.2);
        // Scale 2 (baked into the body): 0.6 × 0.1 × 0.4 m = 0.024 m³ of paper (800 kg/m³).
        let pose = Sim3::new(
            2.0,
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            Vector3::new(1.0, 2.0, 0.0),
        );
        let o = ObjectInput {
            id: 7,
            label: "book",
            mesh: &mesh,
            pose,
            fixed: false,
            material: None,
        };
        let scene = build(
            &[o],
            &RoomInput::default(),
            &ExportSettings::default(),
            &std::env::temp_dir(),
        )
        .unwrap();
        let s = &scene.objects[0];
        let want = 800.0 * 0.6 * 0.1 * 0.4;
        assert_eq!(s.volume.method, VolumeMethod::ClosedSurface);
        // Vertices are f32: the box is 0.3 m to f32 precision (relative 1e-7).
        assert!(
            (s.mass.mass - want).abs() < 1e-6 * want,
            "{} vs {want}",
            s.mass.mass
        );
        assert!((s.hull_report.volume_ratio - 1.0).abs() < 1e-6);
        assert!(s.containment >= 0.999, "{}", s.containment);
        // Inertia about the COM along the body axes: m/12 (b² + c²) for the box's sides.
        let (a, b, c) = (0.6, 0.1, 0.4);
        let ixx = want / 12.0 * (b * b + c * c);
        assert!(
            (s.mass.inertia[0][0] - ixx).abs() < 1e-6 * ixx,
            "{:?}",
            s.mass.inertia
        );
        let files = write_files(&scene);
        let text = |name: &str| {
            String::from_utf8(files.iter().find(|(p, _)| p == name).unwrap().1.clone()).unwrap()
        };
        let mjcf = text("scene.xml");
        assert!((attr(&mjcf, "<inertial", "mass") - want).abs() < 1e-6 * want);
        let urdf = text("objects/7_book.urdf");
        assert!((attr(&urdf, "<mass", "value") - want).abs() < 1e-6 * want);
        assert!((attr(&urdf, "<inertia", "ixx") - ixx).abs() < 1e-6 * ixx);
        let usda = text("scene.usda");
        let m: f64 = usda
            .split("float physics:mass = ")
            .nth(1)
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!((m - want).abs() < 1e-6 * want);
        let _ = a;
    }

    #[test]
    fn composite_furniture_hulls_contain_its_surface_and_the_ratio_is_bounded() {
        // A table as the synthetic benchmark builds it: a top and four legs, separate boxes.
        let mut mesh = box_mesh(1.2, 0.05, 0.8);
        for p in &mut mesh.positions {
            p[1] += 0.70;
        }
        for (x, z) in [(-0.55, -0.35), (0.55, -0.35), (-0.55, 0.35), (0.55, 0.35)] {
            let mut leg = box_mesh(0.06, 0.70, 0.06);
            for p in &mut leg.positions {
                p[0] += x;
                p[2] += z;
            }
            mesh.append(&leg);
        }
        // Canonical y up → room z up.
        let up = Sim3::new(
            1.0,
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            Vector3::zeros(),
        );
        let o = ObjectInput {
            id: 1,
            label: "table",
            mesh: &mesh,
            pose: up,
            fixed: false,
            material: None,
        };
        let s = ExportSettings::default();
        let scene = build(
            &[o],
            &RoomInput {
                walls: vec![([1.0, 0.0, 0.0], -2.0)],
            },
            &s,
            &std::env::temp_dir(),
        )
        .unwrap();
        let t = &scene.objects[0];
        assert!(t.hulls.len() >= 2, "{:?}", t.hull_report);
        assert!(t.containment >= 0.95, "containment {}", t.containment);
        assert!(
            t.hull_report.volume_ratio <= s.hulls.max_volume_ratio,
            "{:?}",
            t.hull_report
        );
        assert!(t.hull_report.within_bound);
        let want = 600.0 * (1.2 * 0.8 * 0.05 + 4.0 * 0.06 * 0.06 * 0.70);
        assert!(
            (t.mass.mass - want).abs() / want < 0.03,
            "{} vs {want}",
            t.mass.mass
        );
        // The centre of mass sits in the top-heavy part, above mid-height.
        assert!(t.room_center_of_mass()[2] > 0.4);
        assert_eq!(scene.walls.len(), 1);
        assert!((scene.walls[0].center[0] - (-2.0 - 0.1)).abs() < 1e-9);
    }

    #[test]
    fn a_flat_mesh_is_skipped_with_its_reason() {
        let mut m = box_mesh(0.5, 0.0, 0.5);
        m.indices.truncate(2);
        let o = ObjectInput {
            id: 3,
            label: "poster",
            mesh: &m,
            pose: Sim3::identity(),
            fixed: true,
            material: None,
        };
        let scene = build(
            &[o],
            &RoomInput::default(),
            &ExportSettings::default(),
            &std::env::temp_dir(),
        )
        .unwrap();
        assert!(scene.objects.is_empty());
        assert_eq!(scene.skipped.len(), 1);
        assert!(
            scene.skipped[0].reason.contains("poster"),
            "{:?}",
            scene.skipped
        );
    }
}
