//! Cross-check of the geometric metrics against an independent Python implementation
//! (numpy + scipy cKDTree, `tests/crosscheck.py`): once on the very points Rust sampled (must
//! agree to rounding), once on meshes re-sampled in Python (must agree within 2 %).

use std::fmt::Write as _;
use std::process::Command;

use nalgebra::{UnitQuaternion, Vector3};
use ras_eval::geometric::compare;
use ras_eval::sampling::{sample_meshes, Samples};
use ras_scene::{Mesh, Sim3};

fn cuboid(lo: [f32; 3], hi: [f32; 3]) -> Mesh {
    let p = |i: usize| {
        [
            if i & 1 == 0 { lo[0] } else { hi[0] },
            if i & 2 == 0 { lo[1] } else { hi[1] },
            if i & 4 == 0 { lo[2] } else { hi[2] },
        ]
    };
    Mesh {
        positions: (0..8).map(p).collect(),
        indices: vec![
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
        ],
        ..Mesh::default()
    }
}

fn write_points(path: &std::path::Path, s: &Samples) {
    let mut out = String::new();
    for (p, n) in s.points.iter().zip(&s.normals) {
        writeln!(out, "{} {} {} {} {} {}", p.x, p.y, p.z, n.x, n.y, n.z).unwrap();
    }
    std::fs::write(path, out).unwrap();
}

fn write_obj(path: &std::path::Path, meshes: &[Mesh]) {
    let mut out = String::new();
    let mut base = 1;
    for m in meshes {
        for p in &m.positions {
            writeln!(out, "v {} {} {}", p[0], p[1], p[2]).unwrap();
        }
        for t in &m.indices {
            writeln!(out, "f {} {} {}", t[0] + base, t[1] + base, t[2] + base).unwrap();
        }
        base += m.positions.len() as u32;
    }
    std::fs::write(path, out).unwrap();
}

#[test]
fn python_cross_check_agrees_within_two_percent() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/crosscheck.py");
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    // GT: a table-like pair of boxes; prediction: the same, slightly moved, rotated, scaled.
    let gt = vec![
        cuboid([0.0, 0.0, 0.0], [1.0, 0.6, 0.7]),
        cuboid([0.2, 0.1, 0.7], [0.5, 0.4, 0.9]),
    ];
    let t = Sim3::new(
        1.03,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 2f64.to_radians()),
        Vector3::new(0.02, -0.01, 0.015),
    );
    let pred: Vec<Mesh> = gt
        .iter()
        .map(|m| {
            let mut m = m.clone();
            m.transform(&t);
            m
        })
        .collect();
    let n = 20_000;
    let thr = 0.05;
    let ps = sample_meshes(&pred, n, 1).unwrap();
    let gs = sample_meshes(&gt, n, 2).unwrap();
    let rust = compare(&ps, &gs, thr).unwrap();

    let dir = tempfile::tempdir().unwrap();
    write_points(&dir.path().join("pred_points.txt"), &ps);
    write_points(&dir.path().join("gt_points.txt"), &gs);
    write_obj(&dir.path().join("pred.obj"), &pred);
    write_obj(&dir.path().join("gt.obj"), &gt);
    let out = Command::new(&py)
        .arg(script)
        .arg(dir.path())
        .arg(thr.to_string())
        .arg(n.to_string())
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run {py} ({e}): install Python 3 and `pip install numpy scipy`")
        });
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "crosscheck.py failed (needs `pip install numpy scipy`): {stdout} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let fields = [
        ("accuracy", rust.accuracy),
        ("completeness", rust.completeness),
        ("chamfer", rust.chamfer),
        ("precision", rust.precision),
        ("recall", rust.recall),
        ("fscore", rust.fscore),
        ("normal_consistency", rust.normal_consistency),
    ];
    for (set, tol) in [("same_points", 1e-4), ("resampled", 0.02)] {
        for (name, r) in fields {
            let p = v[set][name].as_f64().unwrap();
            let rel = (r - p).abs() / p.abs().max(1e-12);
            assert!(
                rel < tol,
                "{set}.{name}: rust {r} python {p} (relative {rel:.4} > {tol})"
            );
        }
    }
}
