//! URDF writers: one single-link robot per object (`objects/<stem>.urdf`: inertial, visual,
//! one collision per hull, PyBullet's `<contact>` block for friction and restitution), a static
//! `room.urdf` (floor and wall boxes in one link), and `scene.urdf.json`, the list that
//! ManiSkill/Habitat-style loaders (and `scripts/sim_check.py`) read: each object's URDF, its
//! base pose in the room and whether it is fixed.
//!
//! Why a JSON list and not a Habitat `scene_instance.json`: Habitat's format references
//! *object configs* (`*.object_config.json`) and render assets by handle, with its own y-up
//! convention and no place for inertia or per-object URDFs; a plain list of URDF + pose is what
//! PyBullet, ManiSkill and Isaac's URDF importer consume, and converts to Habitat in a few
//! lines if needed. URDF has no scene concept, so poses live here, not in the URDFs.

use std::fmt::Write;

use crate::material::Material;
use crate::{SimObject, SimScene, Slab};

fn f(v: f64) -> String {
    format!("{v}")
}

fn xyz(v: &[f64; 3]) -> String {
    format!("{} {} {}", f(v[0]), f(v[1]), f(v[2]))
}

/// Roll-pitch-yaw (URDF fixed-axis XYZ) of a `[w, x, y, z]` quaternion.
fn rpy(q: [f64; 4]) -> [f64; 3] {
    let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[0], q[1], q[2], q[3],
    ));
    let (a, b, c) = r.euler_angles();
    [a, b, c]
}

/// The object's URDF (mesh paths relative to it: `../meshes/<stem>/...`).
pub fn object(o: &SimObject) -> String {
    let mut s = String::new();
    let m = &o.mass;
    let i = m.inertia;
    let _ = writeln!(s, "<?xml version=\"1.0\"?>\n<!-- Written by ras export.sim: object {} ({}); body frame = asset axes in the room, metres. -->", o.id, o.label.replace("--", "- -"));
    let _ = writeln!(s, "<robot name=\"obj_{}\">", o.stem);
    let _ = writeln!(
        s,
        "  <material name=\"{}_colour\"><color rgba=\"{:.3} {:.3} {:.3} 1\"/></material>",
        o.stem, o.rgba[0], o.rgba[1], o.rgba[2]
    );
    s.push_str("  <link name=\"body\">\n");
    let _ = writeln!(
        s,
        "    <contact>\n      <lateral_friction value=\"{}\"/>\n      <rolling_friction value=\"0.0001\"/>\n      <spinning_friction value=\"0.005\"/>\n      <restitution value=\"{}\"/>\n    </contact>",
        f(o.spec.dynamic_friction),
        f(o.spec.restitution)
    );
    let _ = writeln!(
        s,
        "    <inertial>\n      <origin xyz=\"{}\" rpy=\"0 0 0\"/>\n      <mass value=\"{}\"/>\n      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>\n    </inertial>",
        xyz(&m.center_of_mass),
        f(m.mass),
        f(i[0][0]),
        f(i[0][1]),
        f(i[0][2]),
        f(i[1][1]),
        f(i[1][2]),
        f(i[2][2])
    );
    let _ = writeln!(
        s,
        "    <visual>\n      <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n      <geometry><mesh filename=\"../meshes/{0}/visual.obj\"/></geometry>\n      <material name=\"{0}_colour\"/>\n    </visual>",
        o.stem
    );
    for k in 0..o.hulls.len() {
        let _ = writeln!(
            s,
            "    <collision name=\"hull_{k:02}\">\n      <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n      <geometry><mesh filename=\"../meshes/{}/hull_{k:02}.obj\"/></geometry>\n    </collision>",
            o.stem
        );
    }
    s.push_str("  </link>\n</robot>\n");
    s
}

fn slab_collision(s: &mut String, sl: &Slab) {
    let he = sl.half_extents;
    let r = rpy(sl.rotation_wxyz);
    let _ = writeln!(
        s,
        "    <collision name=\"{0}\">\n      <origin xyz=\"{1}\" rpy=\"{2}\"/>\n      <geometry><box size=\"{3}\"/></geometry>\n    </collision>\n    <visual name=\"{0}\">\n      <origin xyz=\"{1}\" rpy=\"{2}\"/>\n      <geometry><box size=\"{3}\"/></geometry>\n      <material name=\"room\"/>\n    </visual>",
        sl.name,
        xyz(&sl.center),
        xyz(&r),
        xyz(&[2.0 * he[0], 2.0 * he[1], 2.0 * he[2]])
    );
}

/// The static room: floor and walls as boxes of one link (load it with a fixed base).
pub fn room(scene: &SimScene) -> String {
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n<!-- Written by ras export.sim: static floor and walls, room frame. Load with a fixed base. -->\n<robot name=\"room\">\n");
    s.push_str("  <material name=\"room\"><color rgba=\"0.8 0.8 0.78 1\"/></material>\n  <link name=\"room\">\n");
    let _ = writeln!(
        s,
        "    <contact>\n      <lateral_friction value=\"{}\"/>\n      <restitution value=\"{}\"/>\n    </contact>",
        f(Material::Wood.props().dynamic_friction),
        f(Material::Wood.props().restitution)
    );
    // A static link still needs an inertial block for some parsers; mass 0 = static in PyBullet.
    s.push_str("    <inertial>\n      <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n      <mass value=\"0\"/>\n      <inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" izz=\"0\"/>\n    </inertial>\n");
    slab_collision(&mut s, &scene.floor);
    for w in &scene.walls {
        slab_collision(&mut s, w);
    }
    s.push_str("  </link>\n</robot>\n");
    s
}

/// `scene.urdf.json` (schema `ras.sim-urdf-scene/1`).
pub fn scene_json(scene: &SimScene) -> Vec<u8> {
    let objects: Vec<serde_json::Value> = scene
        .objects
        .iter()
        .map(|o| {
            let q = o.rotation_wxyz();
            serde_json::json!({
                "id": o.id, "label": o.label,
                "urdf": format!("objects/{}.urdf", o.stem),
                "position": o.position,
                "orientation_xyzw": [q[1], q[2], q[3], q[0]],
                "fixed": o.fixed,
                "mass": o.mass.mass,
                "material": o.spec.material.name(),
            })
        })
        .collect();
    serde_json::to_vec_pretty(&serde_json::json!({
        "schema": "ras.sim-urdf-scene/1",
        "frame": "room frame: z up, metres, floor z = 0",
        "gravity": [0.0, 0.0, -9.81],
        "room": { "urdf": "room.urdf", "fixed": true },
        "objects": objects,
    }))
    .expect("json")
}

#[cfg(test)]
mod tests {
    #[test]
    fn rpy_of_a_yaw_is_the_yaw() {
        let h = std::f64::consts::FRAC_PI_4;
        let r = super::rpy([h.cos(), 0.0, 0.0, h.sin()]);
        assert!((r[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && r[0].abs() < 1e-12);
    }
}
