//! Area-weighted uniform surface sampling of triangle meshes.
//!
//! The geometric metrics (MonoSDF protocol) compare meshes through dense point samples; sampling
//! must be uniform *per unit area* (not per triangle or per vertex), otherwise finely tessellated
//! regions would dominate the distances. Samples carry their face normal for normal consistency.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ras_scene::Mesh;

use crate::error::{GeomError, Result};

/// Sample positions and their unit face normals, index-aligned.
pub type SurfaceSamples = (Vec<Point3<f32>>, Vec<Vector3<f32>>);

/// Samples `n` points uniformly over the surface of `mesh`, with their (unit) face normals.
///
/// Triangles are chosen with probability proportional to area, points inside a triangle with the
/// square-root barycentric trick (uniform in area). Deterministic for a given `seed`. Face
/// normals follow the winding order (counter-clockwise = front).
///
/// Errors: out-of-range indices, non-finite positions, or a mesh with zero total area.
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> Result<SurfaceSamples> {
    let count = mesh.positions.len();
    let mut cdf = Vec::with_capacity(mesh.indices.len());
    let mut total = 0.0f64;
    for (t, tri) in mesh.indices.iter().enumerate() {
        for &v in tri {
            if v as usize >= count {
                return Err(GeomError::BadIndex {
                    triangle: t,
                    vertex: v as usize,
                    count,
                });
            }
        }
        let [a, b, c] = corners(mesh, tri);
        let area = 0.5 * (b - a).cross(&(c - a)).norm();
        if !area.is_finite() {
            return Err(GeomError::NonFinite("mesh positions"));
        }
        total += area;
        cdf.push(total);
    }
    if total <= 0.0 {
        return Err(GeomError::Degenerate("mesh has zero surface area"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    for _ in 0..n {
        let x = rng.random::<f64>() * total;
        // First triangle whose cumulative area exceeds x; zero-area triangles are never chosen
        // because their cdf entry equals the previous one.
        let t = cdf.partition_point(|&c| c <= x).min(cdf.len() - 1);
        let [a, b, c] = corners(mesh, &mesh.indices[t]);
        let (r1, r2): (f64, f64) = (rng.random(), rng.random());
        let s = r1.sqrt();
        let p = a * (1.0 - s) + b * (s * (1.0 - r2)) + c * (s * r2);
        let nrm = (b - a).cross(&(c - a)).normalize();
        points.push(Point3::new(p.x as f32, p.y as f32, p.z as f32));
        normals.push(Vector3::new(nrm.x as f32, nrm.y as f32, nrm.z as f32));
    }
    Ok((points, normals))
}

fn corners(mesh: &Mesh, tri: &[u32; 3]) -> [Vector3<f64>; 3] {
    tri.map(|i| {
        let p = mesh.positions[i as usize];
        Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::box_mesh;

    #[test]
    fn samples_lie_on_the_surface_with_area_proportional_counts() {
        // Box 2 x 1 x 0.5: faces z=0 / z=0.5 have area 2 each out of 7 total.
        let mesh = box_mesh(2.0, 1.0, 0.5);
        let n = 70_000;
        let (pts, nrm) = sample_surface(&mesh, n, 42).unwrap();
        assert_eq!(pts.len(), n);
        let mut top = 0;
        for (p, nv) in pts.iter().zip(&nrm) {
            let on_face = p.x.abs() < 1e-5
                || (p.x - 2.0).abs() < 1e-5
                || p.y.abs() < 1e-5
                || (p.y - 1.0).abs() < 1e-5
                || p.z.abs() < 1e-5
                || (p.z - 0.5).abs() < 1e-5;
            assert!(on_face, "{p:?}");
            assert!((nv.norm() - 1.0).abs() < 1e-5);
            if (p.z - 0.5).abs() < 1e-5 {
                top += 1;
                // Outward normal on the top face.
                assert!(nv.z > 0.999);
            }
        }
        let frac = top as f64 / n as f64;
        assert!((frac - 2.0 / 7.0).abs() < 0.01, "{frac}");
        // Deterministic in the seed.
        assert_eq!(sample_surface(&mesh, 10, 42).unwrap().0, pts[..10].to_vec());
        assert_ne!(sample_surface(&mesh, 10, 43).unwrap().0, pts[..10].to_vec());
    }

    #[test]
    fn bad_meshes_error() {
        let mut m = box_mesh(1.0, 1.0, 1.0);
        m.indices.push([0, 1, 99]);
        assert!(matches!(
            sample_surface(&m, 5, 0),
            Err(GeomError::BadIndex { .. })
        ));
        let flat = Mesh {
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            indices: vec![[0, 1, 2]],
            ..Default::default()
        };
        assert!(sample_surface(&flat, 5, 0).is_err());
        assert!(sample_surface(&Mesh::default(), 5, 0).is_err());
    }
}
