//! Area-weighted surface samples of a whole scene (many meshes).
//!
//! MonoSDF-style metrics compare *surfaces*, so a scene's sample budget is split across its
//! meshes in proportion to their area (largest-remainder rounding, so the total is exact):
//! sampling each mesh equally would over-weight small objects and make the scene score depend
//! on how the scene is cut into objects.

use nalgebra::{Point3, Vector3};
use ras_geometry::sampling::sample_surface;
use ras_scene::{Mesh, Sim3};
use rayon::prelude::*;

use crate::error::EvalError;

/// Points with unit normals, index-aligned, plus which mesh each point came from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Samples {
    pub points: Vec<Point3<f32>>,
    pub normals: Vec<Vector3<f32>>,
    pub owner: Vec<usize>,
}

impl Samples {
    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The samples mapped by a similarity (normals rotated only).
    pub fn transformed(&self, t: &Sim3) -> Samples {
        let r = t.rotation.to_rotation_matrix();
        Samples {
            points: self
                .points
                .iter()
                .map(|p| t.apply(&p.cast::<f64>()).cast::<f32>())
                .collect(),
            normals: self
                .normals
                .iter()
                .map(|n| (r * n.cast::<f64>()).cast::<f32>())
                .collect(),
            owner: self.owner.clone(),
        }
    }

    /// The samples of mesh `owner` only.
    pub fn of(&self, owner: usize) -> Samples {
        let mut out = Samples::default();
        for i in (0..self.len()).filter(|&i| self.owner[i] == owner) {
            out.points.push(self.points[i]);
            out.normals.push(self.normals[i]);
            out.owner.push(owner);
        }
        out
    }

    /// Every `k`-th sample (a deterministic subsample for cheap ICP / plausibility checks).
    pub fn every(&self, k: usize) -> Samples {
        let k = k.max(1);
        Samples {
            points: self.points.iter().step_by(k).copied().collect(),
            normals: self.normals.iter().step_by(k).copied().collect(),
            owner: self.owner.iter().step_by(k).copied().collect(),
        }
    }
}

/// Splits `n` samples across meshes in proportion to their area (largest remainder).
pub fn allocate(areas: &[f64], n: usize) -> Vec<usize> {
    let total: f64 = areas.iter().filter(|a| a.is_finite() && **a > 0.0).sum();
    if total <= 0.0 || areas.is_empty() {
        return vec![0; areas.len()];
    }
    let exact: Vec<f64> = areas
        .iter()
        .map(|a| {
            if a.is_finite() && *a > 0.0 {
                n as f64 * a / total
            } else {
                0.0
            }
        })
        .collect();
    let mut counts: Vec<usize> = exact.iter().map(|e| e.floor() as usize).collect();
    let mut left = n.saturating_sub(counts.iter().sum());
    let mut order: Vec<usize> = (0..areas.len()).collect();
    order.sort_by(|&a, &b| {
        let fa = exact[a] - exact[a].floor();
        let fb = exact[b] - exact[b].floor();
        fb.total_cmp(&fa).then(a.cmp(&b))
    });
    for &i in order.iter().cycle().take(areas.len() * 2) {
        if left == 0 {
            break;
        }
        if exact[i] > 0.0 {
            counts[i] += 1;
            left -= 1;
        }
    }
    counts
}

/// `n` area-weighted samples over all `meshes` (already in a common frame). Meshes with zero
/// area get none. Deterministic for a seed (mesh `i` uses `seed + i`).
pub fn sample_meshes(meshes: &[Mesh], n: usize, seed: u64) -> Result<Samples, EvalError> {
    let areas: Vec<f64> = meshes.iter().map(Mesh::area).collect();
    let counts = allocate(&areas, n);
    let parts: Vec<_> = meshes
        .par_iter()
        .zip(&counts)
        .enumerate()
        .map(|(i, (m, &c))| {
            if c == 0 {
                return Ok((i, Vec::new(), Vec::new()));
            }
            let (p, nn) = sample_surface(m, c, seed.wrapping_add(i as u64))?;
            Ok((i, p, nn))
        })
        .collect::<Result<Vec<_>, ras_geometry::GeomError>>()?;
    let mut out = Samples::default();
    for (i, p, nn) in parts {
        out.owner.extend(std::iter::repeat_n(i, p.len()));
        out.points.extend(p);
        out.normals.extend(nn);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allocation_is_proportional_and_exact() {
        assert_eq!(allocate(&[1.0, 1.0, 2.0], 8), vec![2, 2, 4]);
        let c = allocate(&[1.0, 1.0, 1.0], 10);
        assert_eq!(c.iter().sum::<usize>(), 10);
        assert_eq!(allocate(&[0.0, 3.0], 5), vec![0, 5]);
        assert_eq!(allocate(&[0.0], 5), vec![0]);
    }
}
