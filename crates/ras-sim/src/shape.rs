//! Shape errors of a single-view 3D generator, applied to a ground-truth canonical mesh so that
//! the simulated asset is *not* the ground-truth mesh.
//!
//! What a generator such as SAM 3D Objects returns differs from the true object in ways that no
//! pose can undo, and each step below stands for one of them:
//!
//! 1. **Thin parts lost** ([`ShapeErrors::thin_part_thickness`]): a rod-like part (a connected
//!    component whose second-smallest extent is below the thickness: a lamp pole, a thin leg)
//!    is dropped. A coarse occupancy grid cannot hold a structure thinner than a cell or two.
//! 2. **Remeshed at another resolution** ([`ShapeErrors::remesh_cell`]): vertices are clustered
//!    on a grid (vertex-clustering decimation), so the topology, the vertex count and every
//!    detail below the cell size change.
//! 3. **Smoothed** ([`ShapeErrors::smooth_iterations`]): Taubin λ/μ smoothing on the welded
//!    mesh rounds edges and corners without the overall shrinkage of plain Laplacian smoothing.
//! 4. **Proportions perturbed** ([`ShapeErrors::proportion_error`]): an independent scale per
//!    canonical axis about the origin (bottom-centre), so the object's footprint and height are
//!    off by a few per cent while it still stands on y = 0.
//! 5. **Canonical axes off** ([`ShapeErrors::axis_error_deg`]): the mesh is rotated by a small
//!    random rotation in its own frame. [`degrade`] returns that rotation so the caller can keep
//!    the object where it is in the world (the layout compensates), as a generator whose
//!    canonical "up" is slightly wrong would: the error only shows once something trusts the
//!    canonical axes (gravity alignment in refinement).
//!
//! Unseen sides are guessed separately (`asset::guess_unseen`), before these steps, because
//! what was seen is known per ground-truth vertex.

use std::collections::HashMap;

use nalgebra::{UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;
use ras_scene::Mesh;

use crate::{gaussian, small_rotation};

/// The knobs of [`degrade`]; every one at 0 leaves the mesh as it is.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ShapeErrors {
    /// Rod-like parts thinner than this (canonical units) are dropped (0: keep all).
    pub thin_part_thickness: f64,
    /// Vertex-clustering cell (canonical units; 0: no remeshing).
    pub remesh_cell: f64,
    /// Taubin smoothing iterations (0: none).
    pub smooth_iterations: usize,
    /// Standard deviation of the per-axis relative scale error.
    pub proportion_error: f64,
    /// Standard deviation (degrees) of the rotation of the canonical axes.
    pub axis_error_deg: f64,
}

impl ShapeErrors {
    /// Whether every error is zero (the asset is the ground-truth shape).
    pub fn is_identity(&self) -> bool {
        *self == ShapeErrors::default()
    }
}

/// Applies [`ShapeErrors`] to `mesh` (canonical frame). Returns the degraded mesh and the
/// rotation `R` applied to its axes (mesh' = R · mesh), for the caller's layout to compensate.
pub fn degrade(mesh: &Mesh, e: &ShapeErrors, rng: &mut ChaCha8Rng) -> (Mesh, UnitQuaternion<f64>) {
    if e.is_identity() || mesh.indices.is_empty() {
        return (mesh.clone(), UnitQuaternion::identity());
    }
    let diag = mesh.bbox_diagonal();
    // Welding tolerance: far below any feature, above float noise of coincident corners.
    let weld = (diag * 1e-5).max(1e-7);
    let mut m = mesh.clone();
    // Textures cannot follow clustered vertices: keep colours only (the generator's texture is
    // a guess anyway).
    m.uvs.clear();
    m.texture = None;
    if e.thin_part_thickness > 0.0 {
        m = drop_thin_parts(&m, e.thin_part_thickness, weld);
    }
    if e.remesh_cell > 0.0 {
        m = cluster(&m, e.remesh_cell.max(weld));
    } else {
        m = cluster(&m, weld);
    }
    if e.smooth_iterations > 0 {
        taubin(&mut m, e.smooth_iterations);
    }
    if e.proportion_error > 0.0 {
        let s: Vec<f64> = (0..3)
            .map(|_| (1.0 + e.proportion_error * gaussian(rng)).clamp(0.5, 1.5))
            .collect();
        for p in &mut m.positions {
            for k in 0..3 {
                p[k] = (f64::from(p[k]) * s[k]) as f32;
            }
        }
    }
    let r = if e.axis_error_deg > 0.0 {
        small_rotation(rng, e.axis_error_deg)
    } else {
        UnitQuaternion::identity()
    };
    if e.axis_error_deg > 0.0 {
        for p in &mut m.positions {
            let v = r * Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            *p = [v.x as f32, v.y as f32, v.z as f32];
        }
    }
    m.normals.clear();
    (m, r)
}

/// Position key at tolerance `tol`.
fn key(p: &[f32; 3], tol: f64) -> (i64, i64, i64) {
    let q = |x: f32| (f64::from(x) / tol).floor() as i64;
    (q(p[0]), q(p[1]), q(p[2]))
}

/// Union-find root.
fn root(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Drops connected components (vertices welded by position) whose second-smallest bbox extent
/// is below `thickness`; the component with the largest bbox is always kept.
fn drop_thin_parts(m: &Mesh, thickness: f64, weld: f64) -> Mesh {
    let n = m.positions.len();
    let mut parent: Vec<usize> = (0..n).collect();
    let mut first: HashMap<(i64, i64, i64), usize> = HashMap::new();
    for (i, p) in m.positions.iter().enumerate() {
        let k = key(p, weld);
        let j = *first.entry(k).or_insert(i);
        let (a, b) = (root(&mut parent, i), root(&mut parent, j));
        parent[a] = b;
    }
    for t in &m.indices {
        let a = root(&mut parent, t[0] as usize);
        for &v in &t[1..] {
            let b = root(&mut parent, v as usize);
            if a != b {
                parent[b] = a;
            }
        }
    }
    let mut lo: HashMap<usize, [f32; 3]> = HashMap::new();
    let mut hi: HashMap<usize, [f32; 3]> = HashMap::new();
    for (i, p) in m.positions.iter().enumerate() {
        let r = root(&mut parent, i);
        let l = lo.entry(r).or_insert(*p);
        let h = hi.entry(r).or_insert(*p);
        for k in 0..3 {
            l[k] = l[k].min(p[k]);
            h[k] = h[k].max(p[k]);
        }
    }
    let extent = |r: &usize| -> [f64; 3] {
        let (l, h) = (lo[r], hi[r]);
        let mut e = [0.0; 3];
        for k in 0..3 {
            e[k] = f64::from(h[k] - l[k]);
        }
        e.sort_by(f64::total_cmp);
        e
    };
    let largest = lo
        .keys()
        .copied()
        .max_by(|a, b| {
            let (ea, eb) = (extent(a), extent(b));
            (ea[0] + ea[1] + ea[2])
                .total_cmp(&(eb[0] + eb[1] + eb[2]))
                .then(b.cmp(a))
        })
        .unwrap_or(0);
    let thin: std::collections::HashSet<usize> = lo
        .keys()
        .copied()
        .filter(|r| *r != largest && extent(r)[1] < thickness)
        .collect();
    if thin.is_empty() {
        return m.clone();
    }
    let mut out = m.clone();
    out.indices = m
        .indices
        .iter()
        .filter(|t| !thin.contains(&root(&mut parent, t[0] as usize)))
        .copied()
        .collect();
    out
}

/// Vertex clustering on a grid of `cell`: one vertex per occupied cell (mean position and
/// colour), triangles remapped, degenerate and repeated triangles dropped, unused vertices gone.
fn cluster(m: &Mesh, cell: f64) -> Mesh {
    let mut id: HashMap<(i64, i64, i64), u32> = HashMap::new();
    let mut sum: Vec<[f64; 3]> = Vec::new();
    let mut col: Vec<[f64; 3]> = Vec::new();
    let mut count: Vec<f64> = Vec::new();
    let mut map = vec![u32::MAX; m.positions.len()];
    let used: std::collections::HashSet<u32> = m.indices.iter().flatten().copied().collect();
    for (i, p) in m.positions.iter().enumerate() {
        if !used.contains(&(i as u32)) {
            continue;
        }
        let next = id.len() as u32;
        let c = *id.entry(key(p, cell)).or_insert(next);
        if c as usize == sum.len() {
            sum.push([0.0; 3]);
            col.push([0.0; 3]);
            count.push(0.0);
        }
        for k in 0..3 {
            sum[c as usize][k] += f64::from(p[k]);
            if let Some(cc) = m.colors.get(i) {
                col[c as usize][k] += f64::from(cc[k]);
            }
        }
        count[c as usize] += 1.0;
        map[i] = c;
    }
    let mut seen = std::collections::HashSet::new();
    let mut indices = Vec::new();
    for t in &m.indices {
        let a = [map[t[0] as usize], map[t[1] as usize], map[t[2] as usize]];
        if a[0] == a[1] || a[1] == a[2] || a[0] == a[2] {
            continue;
        }
        // The same triangle either way round is kept once per winding.
        let mut s = a;
        let rot = (0..3).min_by_key(|&k| s[k]).unwrap_or(0);
        s.rotate_left(rot);
        if seen.insert(s) {
            indices.push(a);
        }
    }
    let positions = sum
        .iter()
        .zip(&count)
        .map(|(s, n)| [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32])
        .collect();
    let colors = if m.colors.is_empty() {
        Vec::new()
    } else {
        col.iter()
            .zip(&count)
            .map(|(c, n)| [(c[0] / n) as f32, (c[1] / n) as f32, (c[2] / n) as f32])
            .collect()
    };
    Mesh {
        positions,
        normals: Vec::new(),
        colors,
        uvs: Vec::new(),
        indices,
        texture: None,
    }
}

/// Taubin smoothing (λ = 0.5, μ = -0.53) with uniform weights over the triangle graph.
fn taubin(m: &mut Mesh, iterations: usize) {
    let n = m.positions.len();
    let mut nbrs: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in &m.indices {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            nbrs[a as usize].push(b);
            nbrs[b as usize].push(a);
        }
    }
    for v in &mut nbrs {
        v.sort_unstable();
        v.dedup();
    }
    for _ in 0..iterations {
        for f in [0.5f64, -0.53] {
            let old = m.positions.clone();
            for (i, nb) in nbrs.iter().enumerate() {
                if nb.is_empty() {
                    continue;
                }
                let mut c = [0.0f64; 3];
                for &j in nb {
                    for k in 0..3 {
                        c[k] += f64::from(old[j as usize][k]);
                    }
                }
                for k in 0..3 {
                    let x = f64::from(old[i][k]);
                    m.positions[i][k] = (x + f * (c[k] / nb.len() as f64 - x)) as f32;
                }
            }
        }
    }
}
