//! OpenUSD writer (`scene.usda`, text layer) with the UsdPhysics schemas.
//!
//! Layout: `/World` (default prim) holds a `PhysicsScene` (gravity −z, 9.81 m/s²), physics
//! materials under `/World/PhysicsMaterials` (`PhysicsMaterialAPI`: static and dynamic
//! friction, restitution, density), static floor and wall `Cube`s with `PhysicsCollisionAPI`,
//! and one `Xform` per object with `PhysicsRigidBodyAPI` and `PhysicsMassAPI` (mass, centre of
//! mass, principal moments and axes; static objects have neither and collide as static
//! geometry). Under it, `visual` is the render mesh (no collision) and `collision/hull_NN` are
//! explicit convex hull prims (`PhysicsCollisionAPI`, `PhysicsMeshCollisionAPI` with
//! `physics:approximation = "convexHull"`, purpose `guide` so renderers hide them), each bound
//! to its physics material. Stage metadata: `metersPerUnit = 1`, `kilogramsPerUnit = 1`,
//! `upAxis = "Z"`. Geometry is inlined so the layer is self-contained.

use std::fmt::Write;

use crate::material::Material;
use crate::{SimObject, SimScene, Slab};

fn f(v: f64) -> String {
    format!("{v}")
}

fn t3(v: &[f64; 3]) -> String {
    format!("({}, {}, {})", f(v[0]), f(v[1]), f(v[2]))
}

fn points(s: &mut String, pts: &[[f64; 3]]) {
    s.push('[');
    for (i, p) in pts.iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        let _ = write!(s, "({:.6}, {:.6}, {:.6})", p[0], p[1], p[2]);
    }
    s.push(']');
}

fn extent(pts: &[[f64; 3]]) -> String {
    let mut lo = [f64::MAX; 3];
    let mut hi = [f64::MIN; 3];
    for p in pts {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    format!(
        "[({:.6}, {:.6}, {:.6}), ({:.6}, {:.6}, {:.6})]",
        lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
    )
}

fn mesh_body(s: &mut String, ind: &str, pts: &[[f64; 3]], tris: &[[u32; 3]]) {
    let _ = write!(s, "{ind}point3f[] points = ");
    points(s, pts);
    s.push('\n');
    let _ = writeln!(s, "{ind}float3[] extent = {}", extent(pts));
    let _ = writeln!(
        s,
        "{ind}int[] faceVertexCounts = [{}]",
        vec!["3"; tris.len()].join(", ")
    );
    let idx: Vec<String> = tris
        .iter()
        .map(|t| format!("{}, {}, {}", t[0], t[1], t[2]))
        .collect();
    let _ = writeln!(s, "{ind}int[] faceVertexIndices = [{}]", idx.join(", "));
    let _ = writeln!(s, "{ind}uniform token orientation = \"rightHanded\"");
    let _ = writeln!(s, "{ind}uniform token subdivisionScheme = \"none\"");
}

fn material_path(m: Material) -> String {
    format!("/World/PhysicsMaterials/{}", m.name())
}

fn slab(s: &mut String, sl: &Slab) {
    let q = sl.rotation_wxyz;
    let _ = writeln!(
        s,
        "    def Cube \"{}\" (\n        prepend apiSchemas = [\"PhysicsCollisionAPI\", \"MaterialBindingAPI\"]\n    )\n    {{",
        sl.name
    );
    s.push_str("        double size = 1\n");
    let _ = writeln!(
        s,
        "        float3[] extent = [(-0.5, -0.5, -0.5), (0.5, 0.5, 0.5)]"
    );
    let _ = writeln!(
        s,
        "        color3f[] primvars:displayColor = [(0.8, 0.8, 0.78)]"
    );
    let _ = writeln!(s, "        float[] primvars:displayOpacity = [0.3]");
    let _ = writeln!(s, "        rel material:binding:physics = <{}> (\n            bindMaterialAs = \"weakerThanDescendants\"\n        )", material_path(Material::Wood));
    let _ = writeln!(s, "        double3 xformOp:translate = {}", t3(&sl.center));
    let _ = writeln!(
        s,
        "        quatd xformOp:orient = ({}, {}, {}, {})",
        f(q[0]),
        f(q[1]),
        f(q[2]),
        f(q[3])
    );
    let he = sl.half_extents;
    let _ = writeln!(
        s,
        "        double3 xformOp:scale = {}",
        t3(&[2.0 * he[0], 2.0 * he[1], 2.0 * he[2]])
    );
    s.push_str("        uniform token[] xformOpOrder = [\"xformOp:translate\", \"xformOp:orient\", \"xformOp:scale\"]\n    }\n");
}

fn object(s: &mut String, o: &SimObject) {
    let name = format!("obj_{}", o.stem);
    let schemas = if o.fixed {
        String::new()
    } else {
        "\n        prepend apiSchemas = [\"PhysicsRigidBodyAPI\", \"PhysicsMassAPI\"]\n    ".into()
    };
    let _ = writeln!(s, "    def Xform \"{name}\" ({schemas})\n    {{");
    let _ = writeln!(
        s,
        "        custom string ras:label = \"{}\"",
        o.label.replace(['"', '\\', '\n'], " ")
    );
    let _ = writeln!(s, "        custom int ras:id = {}", o.id);
    if !o.fixed {
        let m = &o.mass;
        let p = m.principal_axes_xyzw;
        let _ = writeln!(s, "        float physics:mass = {}", f(m.mass));
        let _ = writeln!(
            s,
            "        point3f physics:centerOfMass = {}",
            t3(&m.center_of_mass)
        );
        let _ = writeln!(
            s,
            "        float3 physics:diagonalInertia = {}",
            t3(&m.principal_moments)
        );
        let _ = writeln!(
            s,
            "        quatf physics:principalAxes = ({}, {}, {}, {})",
            f(p[3]),
            f(p[0]),
            f(p[1]),
            f(p[2])
        );
    }
    let q = o.rotation_wxyz();
    let _ = writeln!(s, "        double3 xformOp:translate = {}", t3(&o.position));
    let _ = writeln!(
        s,
        "        quatd xformOp:orient = ({}, {}, {}, {})",
        f(q[0]),
        f(q[1]),
        f(q[2]),
        f(q[3])
    );
    s.push_str(
        "        uniform token[] xformOpOrder = [\"xformOp:translate\", \"xformOp:orient\"]\n\n",
    );
    s.push_str("        def Mesh \"visual\"\n        {\n");
    mesh_body(s, "            ", &o.visual_positions, &o.visual_triangles);
    if o.visual_colors.len() == o.visual_positions.len() && !o.visual_colors.is_empty() {
        let c: Vec<String> = o
            .visual_colors
            .iter()
            .map(|c| format!("({:.4}, {:.4}, {:.4})", c[0], c[1], c[2]))
            .collect();
        let _ = writeln!(
            s,
            "            color3f[] primvars:displayColor = [{}] (\n                interpolation = \"vertex\"\n            )",
            c.join(", ")
        );
    } else {
        let _ = writeln!(
            s,
            "            color3f[] primvars:displayColor = [({:.4}, {:.4}, {:.4})]",
            o.rgba[0], o.rgba[1], o.rgba[2]
        );
    }
    s.push_str("        }\n\n        def Scope \"collision\"\n        {\n");
    for (k, h) in o.hulls.iter().enumerate() {
        let _ = writeln!(
            s,
            "            def Mesh \"hull_{k:02}\" (\n                prepend apiSchemas = [\"PhysicsCollisionAPI\", \"PhysicsMeshCollisionAPI\", \"MaterialBindingAPI\"]\n            )\n            {{"
        );
        mesh_body(s, "                ", &h.vertices, &h.triangles);
        s.push_str("                uniform token physics:approximation = \"convexHull\"\n");
        s.push_str("                uniform token purpose = \"guide\"\n");
        let _ = writeln!(
            s,
            "                rel material:binding:physics = <{}> (\n                    bindMaterialAs = \"weakerThanDescendants\"\n                )",
            material_path(o.spec.material)
        );
        s.push_str("            }\n");
    }
    s.push_str("        }\n    }\n\n");
}

/// The USDA layer.
pub fn write(scene: &SimScene) -> String {
    let mut s = String::new();
    s.push_str("#usda 1.0\n(\n    defaultPrim = \"World\"\n    doc = \"Written by ras export.sim: room frame, z up, metres, floor z = 0\"\n    kilogramsPerUnit = 1\n    metersPerUnit = 1\n    upAxis = \"Z\"\n)\n\n");
    s.push_str("def Xform \"World\"\n{\n");
    s.push_str("    def PhysicsScene \"PhysicsScene\"\n    {\n        vector3f physics:gravityDirection = (0, 0, -1)\n        float physics:gravityMagnitude = 9.81\n    }\n\n");
    s.push_str("    def Scope \"PhysicsMaterials\"\n    {\n");
    let mut used: Vec<Material> = scene.objects.iter().map(|o| o.spec.material).collect();
    used.push(Material::Wood);
    used.sort();
    used.dedup();
    for m in used {
        let p = m.props();
        let _ = writeln!(
            s,
            "        def Material \"{}\" (\n            prepend apiSchemas = [\"PhysicsMaterialAPI\"]\n        )\n        {{\n            float physics:density = {}\n            float physics:dynamicFriction = {}\n            float physics:restitution = {}\n            float physics:staticFriction = {}\n        }}",
            m.name(),
            f(p.density),
            f(p.dynamic_friction),
            f(p.restitution),
            f(p.static_friction)
        );
    }
    s.push_str("    }\n\n");
    slab(&mut s, &scene.floor);
    for w in &scene.walls {
        slab(&mut s, w);
    }
    s.push('\n');
    for o in &scene.objects {
        object(&mut s, o);
    }
    s.push_str("}\n");
    s
}
