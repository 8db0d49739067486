//! MuJoCo MJCF writer (`scene.xml`).
//!
//! One `<body>` per object with a `<freejoint>` (static objects have none, which welds them to
//! the world), an explicit `<inertial>` (mass from the watertight volume, inertia from the
//! hulls; `inertiafromgeom="false"` so MuJoCo does not recompute it from the inflated hulls),
//! one mesh geom per convex hull (MuJoCo collides a mesh geom through its convex hull, so each
//! hull is exactly one convex collider) and the visual mesh as a geom that collides with
//! nothing (`contype = conaffinity = 0`, group 2; hulls are group 3, hidden by default in the
//! viewer). The floor is a plane at z = 0, walls are static boxes. Friction is the material's
//! dynamic coefficient (MuJoCo takes the larger of the two geoms'); MuJoCo has no restitution
//! coefficient (contacts are soft constraints), so restitution lives in the USD and URDF
//! exports only.

use std::fmt::Write;

use crate::material::Material;
use crate::{SimScene, Slab};

fn f(v: f64) -> String {
    // Shortest round-trip form; never exponent notation.
    format!("{v}")
}

fn v3(v: &[f64; 3]) -> String {
    format!("{} {} {}", f(v[0]), f(v[1]), f(v[2]))
}

fn v4(v: &[f64; 4]) -> String {
    format!("{} {} {} {}", f(v[0]), f(v[1]), f(v[2]), f(v[3]))
}

fn rgba(c: &[f64; 4]) -> String {
    format!("{:.3} {:.3} {:.3} {:.3}", c[0], c[1], c[2], c[3])
}

fn slab_geom(s: &mut String, slab: &Slab, friction: f64, rgba_: &str) {
    let _ = writeln!(
        s,
        r#"    <geom name="{}" type="box" pos="{}" quat="{}" size="{}" friction="{} 0.005 0.0001" rgba="{rgba_}" group="1"/>"#,
        slab.name,
        v3(&slab.center),
        v4(&slab.rotation_wxyz),
        v3(&slab.half_extents),
        f(friction)
    );
}

/// The MJCF document; mesh files are relative to `sim/meshes/`.
pub fn write(scene: &SimScene) -> String {
    let mut s = String::new();
    let floor_mu = Material::Wood.props().dynamic_friction;
    s.push_str("<mujoco model=\"ras-scene\">\n");
    s.push_str("  <!-- Written by ras export.sim: room frame, z up, metres, floor z = 0. -->\n");
    s.push_str("  <compiler angle=\"radian\" meshdir=\"meshes\" autolimits=\"true\" inertiafromgeom=\"false\"/>\n");
    s.push_str(
        "  <option timestep=\"0.002\" gravity=\"0 0 -9.81\" integrator=\"implicitfast\"/>\n",
    );
    s.push_str("  <size memory=\"256M\"/>\n");
    s.push_str("  <visual><global offwidth=\"1280\" offheight=\"960\"/></visual>\n");
    s.push_str("  <default>\n");
    s.push_str("    <default class=\"visual\"><geom type=\"mesh\" contype=\"0\" conaffinity=\"0\" group=\"2\"/></default>\n");
    s.push_str("    <default class=\"collision\"><geom type=\"mesh\" group=\"3\" rgba=\"0.9 0.4 0.2 0.5\"/></default>\n");
    s.push_str("  </default>\n");
    s.push_str("  <asset>\n");
    s.push_str("    <texture name=\"grid\" type=\"2d\" builtin=\"checker\" rgb1=\".55 .5 .45\" rgb2=\".45 .4 .35\" width=\"256\" height=\"256\"/>\n");
    s.push_str(
        "    <material name=\"floor\" texture=\"grid\" texrepeat=\"4 4\" texuniform=\"true\"/>\n",
    );
    for o in &scene.objects {
        let _ = writeln!(
            s,
            r#"    <mesh name="{0}_visual" file="{0}/visual.obj" inertia="shell"/>"#,
            o.stem
        );
        for k in 0..o.hulls.len() {
            let _ = writeln!(
                s,
                r#"    <mesh name="{0}_hull_{k:02}" file="{0}/hull_{k:02}.obj"/>"#,
                o.stem
            );
        }
    }
    s.push_str("  </asset>\n  <worldbody>\n");
    s.push_str("    <light name=\"sun\" directional=\"true\" pos=\"0 0 6\" dir=\"0 0 -1\" diffuse=\".8 .8 .8\"/>\n");
    let _ = writeln!(
        s,
        r#"    <geom name="floor" type="plane" size="0 0 0.05" material="floor" friction="{} 0.005 0.0001" group="1"/>"#,
        f(floor_mu)
    );
    for w in &scene.walls {
        slab_geom(&mut s, w, floor_mu, "0.8 0.8 0.8 0.15");
    }
    for o in &scene.objects {
        let _ = writeln!(
            s,
            r#"    <body name="{}" pos="{}" quat="{}">"#,
            o.stem,
            v3(&o.position),
            v4(&o.rotation_wxyz())
        );
        if !o.fixed {
            let _ = writeln!(s, r#"      <freejoint name="{}_free"/>"#, o.stem);
        }
        let fi = o.mass.full_inertia();
        let _ = writeln!(
            s,
            r#"      <inertial pos="{}" mass="{}" fullinertia="{} {} {} {} {} {}"/>"#,
            v3(&o.mass.center_of_mass),
            f(o.mass.mass),
            f(fi[0]),
            f(fi[1]),
            f(fi[2]),
            f(fi[3]),
            f(fi[4]),
            f(fi[5])
        );
        let _ = writeln!(
            s,
            r#"      <geom name="{0}_visual" class="visual" mesh="{0}_visual" rgba="{1}"/>"#,
            o.stem,
            rgba(&o.rgba)
        );
        for k in 0..o.hulls.len() {
            let _ = writeln!(
                s,
                r#"      <geom name="{0}_hull_{k:02}" class="collision" mesh="{0}_hull_{k:02}" friction="{1} 0.005 0.0001"/>"#,
                o.stem,
                f(o.spec.dynamic_friction)
            );
        }
        s.push_str("    </body>\n");
    }
    s.push_str("  </worldbody>\n</mujoco>\n");
    s
}
