//! Shared helpers for the unit tests (random transforms, point clouds, simple meshes).

use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::Rng;
use ras_scene::{Mesh, Sim3};

/// Standard normal sample (Box–Muller), so tests need no extra distribution crate.
pub fn gaussian<R: Rng>(rng: &mut R) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

pub fn random_sim3<R: Rng>(rng: &mut R) -> Sim3 {
    let axis = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
    let angle = rng.random_range(0.1..3.0);
    let rotation = UnitQuaternion::from_scaled_axis(axis.normalize() * angle);
    let scale = rng.random_range(0.3..3.0);
    let translation = Vector3::new(
        rng.random_range(-5.0..5.0),
        rng.random_range(-5.0..5.0),
        rng.random_range(-5.0..5.0),
    );
    Sim3::new(scale, rotation, translation)
}

pub fn random_points<R: Rng>(rng: &mut R, n: usize, extent: f64) -> Vec<Point3<f64>> {
    (0..n)
        .map(|_| {
            Point3::new(
                rng.random_range(-extent..extent),
                rng.random_range(-extent..extent),
                rng.random_range(-extent..extent),
            )
        })
        .collect()
}

pub fn assert_sim3_close(a: &Sim3, b: &Sim3, tol: f64) {
    assert!(
        (a.scale - b.scale).abs() <= tol * b.scale.max(1.0),
        "scale {} vs {}",
        a.scale,
        b.scale
    );
    assert!(
        a.rotation.angle_to(&b.rotation) <= tol,
        "rotation differs by {}",
        a.rotation.angle_to(&b.rotation)
    );
    assert!(
        (a.translation - b.translation).norm() <= tol * b.translation.norm().max(1.0),
        "translation {:?} vs {:?}",
        a.translation,
        b.translation
    );
}

/// Axis-aligned box mesh `[0,sx]x[0,sy]x[0,sz]` with outward-facing triangles.
pub fn box_mesh(sx: f32, sy: f32, sz: f32) -> Mesh {
    let positions = vec![
        [0.0, 0.0, 0.0],
        [sx, 0.0, 0.0],
        [sx, sy, 0.0],
        [0.0, sy, 0.0],
        [0.0, 0.0, sz],
        [sx, 0.0, sz],
        [sx, sy, sz],
        [0.0, sy, sz],
    ];
    let indices = vec![
        [0, 2, 1],
        [0, 3, 2],
        [4, 5, 6],
        [4, 6, 7],
        [0, 1, 5],
        [0, 5, 4],
        [2, 3, 7],
        [2, 7, 6],
        [1, 2, 6],
        [1, 6, 5],
        [0, 4, 7],
        [0, 7, 3],
    ];
    Mesh {
        positions,
        indices,
        ..Default::default()
    }
}
