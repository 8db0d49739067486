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
    /// Sample positions (frame of the meshes as given).
    pub points: Vec<Point3<f32>>,
    /// Unit normals, one per point.
    pub normals: Vec<Vector3<f32>>,
    /// Index of the mesh each point was drawn from (into the slice given to the sampler).
    pub owner: Vec<usize>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no samples.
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

/// Splits `n` samples across meshes in proportion to their area (largest remainder; ties go
/// to the lower index).
pub fn allocate(areas: &[f64], n: usize) -> Vec<usize> {
    let order: Vec<u64> = (0..areas.len() as u64).collect();
    allocate_by(areas, n, &order)
}

/// [`allocate`] with ties of the remainder broken by `tiebreak` (lower first) instead of the
/// position, so equal-area meshes (four identical chairs) get the same counts in any order.
pub fn allocate_by(areas: &[f64], n: usize, tiebreak: &[u64]) -> Vec<usize> {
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
        fb.total_cmp(&fa).then(tiebreak[a].cmp(&tiebreak[b]))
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

/// Which sample set a random stream feeds. Prediction and ground truth (and the extra
/// ground-truth set that measures the sampling floor) draw from different streams.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stream {
    /// Samples of the predicted scene.
    ScenePrediction,
    /// Samples of the ground-truth scene.
    SceneGroundTruth,
    /// A second, independent sampling of the ground truth (the sampling floor).
    SceneGroundTruthFloor,
    /// Per-object samples of a predicted object.
    ObjectPrediction,
    /// Per-object samples of a ground-truth object.
    ObjectGroundTruth,
}

/// SplitMix64 finaliser: a bijective 64-bit mix with full avalanche.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of one object's samples: a hash of (stream, object id, evaluation seed).
///
/// Why a hash of the id and not `seed + index`: with index-based seeds, predicted mesh `i` and
/// ground-truth mesh `i + 1` drew identical streams, so a prediction that keeps the ground
/// truth's topology got near-identical samples and a Chamfer distance below the sampling
/// floor. Keying by id also makes every metric independent of the order objects are listed in.
pub fn stream_seed(stream: Stream, object_id: u64, seed: u64) -> u64 {
    mix(mix(mix(seed) ^ stream as u64) ^ object_id)
}

/// `n` area-weighted samples over all `meshes` (already in a common frame). Meshes with zero
/// area get none. Mesh `i` draws its own stream `mix(seed, i)`; use [`sample_meshes_seeded`]
/// with [`stream_seed`] to key streams by object id instead of position.
pub fn sample_meshes(meshes: &[Mesh], n: usize, seed: u64) -> Result<Samples, EvalError> {
    let seeds: Vec<u64> = (0..meshes.len() as u64)
        .map(|i| mix(mix(seed) ^ i))
        .collect();
    sample_meshes_seeded(meshes, n, &seeds)
}

/// [`sample_meshes`] with one seed per mesh (`seeds[i]` for `meshes[i]`).
pub fn sample_meshes_seeded(
    meshes: &[Mesh],
    n: usize,
    seeds: &[u64],
) -> Result<Samples, EvalError> {
    assert_eq!(meshes.len(), seeds.len(), "one seed per mesh");
    let areas: Vec<f64> = meshes.iter().map(Mesh::area).collect();
    let counts = allocate_by(&areas, n, seeds);
    // Concatenated in the order of the seeds, not of the list, so subsamples taken by position
    // (`every`) are the same whatever order the objects came in.
    let mut order: Vec<usize> = (0..meshes.len()).collect();
    order.sort_by_key(|&i| (seeds[i], i));
    let parts: Vec<_> = order
        .par_iter()
        .map(|&i| {
            if counts[i] == 0 {
                return Ok((i, Vec::new(), Vec::new()));
            }
            let (p, nn) = sample_surface(&meshes[i], counts[i], seeds[i])?;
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

    #[test]
    fn streams_differ_by_side_and_id() {
        let a = stream_seed(Stream::ScenePrediction, 3, 0);
        assert_ne!(a, stream_seed(Stream::SceneGroundTruth, 3, 0));
        assert_ne!(a, stream_seed(Stream::ScenePrediction, 4, 0));
        assert_ne!(a, stream_seed(Stream::ScenePrediction, 3, 1));
        // The old scheme's collision: prediction i with seed s+1 vs ground truth i+1 with s.
        assert_ne!(
            stream_seed(Stream::ScenePrediction, 0, 1),
            stream_seed(Stream::SceneGroundTruth, 1, 0)
        );
    }
}
