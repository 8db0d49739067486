//! Watertight volume estimate of a triangle mesh, the `V` of `mass = V × density`.
//!
//! Meshes arrive in every state: the synthetic benchmark's furniture is a union of separately
//! gridded parts (closed once coincident vertices are welded, but parts may overlap), generated
//! assets may have holes or inconsistent winding. Two estimators cover them:
//!
//! - **closed surface** (exact): after welding, every edge is used once in each direction and
//!   the connected components' bounding boxes are disjoint; the volume is the divergence
//!   theorem's `Σ a·(b×c)/6`.
//! - **column winding** (otherwise): a grid of vertical rays through the mesh's footprint; each
//!   crossing counts +1 or −1 by the sign of the triangle's normal z, and a point of a ray is
//!   inside where the count of the crossings above it is ≥ 1. Overlapping parts therefore count
//!   once (their union). Where the surface below an inside stretch is missing (a mesh open at
//!   the bottom) the ray is inside down to the mesh's lowest point, and an unbalanced ray that
//!   is never inside is filled from its lowest to its highest crossing: the watertight shell a
//!   simulator would see.
//!   The error is the grid's footprint discretisation (`resolution` columns along the longer
//!   footprint side, and at least 8 across the shorter one); heights are exact.

use serde::Serialize;

/// A point `[x, y, z]` (metres).
pub type P3 = [f64; 3];

fn sub(a: P3, b: P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: P3, b: P3) -> P3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: P3, b: P3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// How the volume was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VolumeMethod {
    /// Exact divergence-theorem volume of a closed, consistently wound mesh.
    ClosedSurface,
    /// Vertical-ray winding estimate for open or overlapping meshes.
    ColumnWinding,
}

/// A mesh's volume and how it was obtained (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct VolumeEstimate {
    /// m³.
    pub volume: f64,
    /// Which estimator gave it.
    pub method: VolumeMethod,
    /// Whether the welded mesh is closed and consistently oriented.
    pub closed: bool,
}

/// A mesh with coincident vertices merged and degenerate triangles dropped.
#[derive(Clone, Debug, Default)]
pub struct Welded {
    /// Welded vertex positions.
    pub positions: Vec<P3>,
    /// Triangles, indices into `positions`, degenerate ones dropped.
    pub triangles: Vec<[u32; 3]>,
}

/// Merges vertices closer than `tol` (on a grid of cell `tol`; two vertices within `tol` that
/// straddle a cell border stay apart, which only makes the mesh look open, never wrong).
pub fn weld(positions: &[P3], triangles: &[[u32; 3]], tol: f64) -> Welded {
    use std::collections::HashMap;
    let mut map: HashMap<[i64; 3], u32> = HashMap::new();
    let mut out = Welded::default();
    let mut remap = Vec::with_capacity(positions.len());
    for p in positions {
        let key = [
            (p[0] / tol).round() as i64,
            (p[1] / tol).round() as i64,
            (p[2] / tol).round() as i64,
        ];
        let id = *map.entry(key).or_insert_with(|| {
            out.positions.push(*p);
            (out.positions.len() - 1) as u32
        });
        remap.push(id);
    }
    for t in triangles {
        let [a, b, c] = t.map(|i| remap[i as usize]);
        if a != b && b != c && a != c {
            out.triangles.push([a, b, c]);
        }
    }
    out
}

impl Welded {
    /// Every directed edge used exactly once and its reverse exactly once.
    pub fn is_closed_oriented(&self) -> bool {
        use std::collections::HashMap;
        if self.triangles.is_empty() {
            return false;
        }
        let mut count: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                *count.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        count
            .iter()
            .all(|(&(a, b), &n)| n == 1 && count.get(&(b, a)) == Some(&1))
    }

    /// The connected components (by shared welded vertices), each re-indexed on its own
    /// vertices, in order of their first triangle.
    pub fn components(&self) -> Vec<Welded> {
        let roots = self.component_roots();
        self.regroup(&roots)
    }

    /// The triangles grouped by `roots` (one per triangle), each group re-indexed on its own
    /// vertices, in order of its first triangle.
    fn regroup(&self, roots: &[u32]) -> Vec<Welded> {
        let mut order: std::collections::HashMap<u32, usize> = Default::default();
        let mut out: Vec<(Welded, std::collections::HashMap<u32, u32>)> = Vec::new();
        for (t, &r) in self.triangles.iter().zip(roots) {
            let k = *order.entry(r).or_insert_with(|| {
                out.push(Default::default());
                out.len() - 1
            });
            let (w, remap) = &mut out[k];
            let t = t.map(|v| {
                *remap.entry(v).or_insert_with(|| {
                    w.positions.push(self.positions[v as usize]);
                    (w.positions.len() - 1) as u32
                })
            });
            w.triangles.push(t);
        }
        out.into_iter().map(|(w, _)| w).collect()
    }

    /// The closed, consistently wound shells of the mesh: triangles joined only across edges
    /// that exactly two of them share with opposite windings, each shell re-indexed on its own
    /// vertices, in order of their first triangle. Boxes that touch along an edge (a shelf's
    /// board meeting its side panel) weld into one component that no edge test can call
    /// closed; split at that shared edge, each box is again a closed shell of its own.
    pub fn shells(&self) -> Vec<Welded> {
        use std::collections::HashMap;
        let mut edges: HashMap<(u32, u32), (u32, usize)> = HashMap::new();
        for (i, t) in self.triangles.iter().enumerate() {
            for k in 0..3 {
                let e = edges.entry((t[k], t[(k + 1) % 3])).or_insert((0, i));
                e.0 += 1;
            }
        }
        let mut parent: Vec<usize> = (0..self.triangles.len()).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for (i, t) in self.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if let (Some(&(1, _)), Some(&(1, j))) = (edges.get(&(a, b)), edges.get(&(b, a))) {
                    let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                    if ri != rj {
                        parent[rj] = ri;
                    }
                }
            }
        }
        let roots: Vec<u32> = (0..self.triangles.len())
            .map(|i| find(&mut parent, i) as u32)
            .collect();
        self.regroup(&roots)
    }

    /// The component root of each triangle (union-find over shared vertices).
    fn component_roots(&self) -> Vec<u32> {
        let n = self.positions.len();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn find(p: &mut [u32], mut x: u32) -> u32 {
            while p[x as usize] != x {
                p[x as usize] = p[p[x as usize] as usize];
                x = p[x as usize];
            }
            x
        }
        for t in &self.triangles {
            let a = find(&mut parent, t[0]);
            for &v in &t[1..] {
                let b = find(&mut parent, v);
                if a != b {
                    parent[b as usize] = a;
                }
            }
        }
        self.triangles
            .iter()
            .map(|t| find(&mut parent, t[0]))
            .collect()
    }

    /// Bounding boxes of the connected components.
    fn component_bounds(&self) -> Vec<(P3, P3)> {
        self.components()
            .iter()
            .map(|c| {
                let mut e = ([f64::MAX; 3], [f64::MIN; 3]);
                for p in &c.positions {
                    for (k, &v) in p.iter().enumerate() {
                        e.0[k] = e.0[k].min(v);
                        e.1[k] = e.1[k].max(v);
                    }
                }
                e
            })
            .collect()
    }

    /// Divergence-theorem volume `Σ a·(b×c)/6` (m³; exact for a closed, consistently wound mesh).
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize]);
                dot(a, cross(b, c)) / 6.0
            })
            .sum()
    }
}

fn boxes_overlap(a: &(P3, P3), b: &(P3, P3)) -> bool {
    (0..3).all(|k| a.0[k] < b.1[k] && b.0[k] < a.1[k])
}

/// Column-winding volume (see the module docs).
pub fn column_winding_volume(w: &Welded, resolution: usize) -> f64 {
    if w.triangles.is_empty() {
        return 0.0;
    }
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for p in &w.positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let (ex, ey) = (hi[0] - lo[0], hi[1] - lo[1]);
    if ex <= 0.0 || ey <= 0.0 || hi[2] <= lo[2] {
        return 0.0;
    }
    // At least `ACROSS` columns across the footprint's short side: with `resolution` along the
    // long side only, a painting's 3.5 cm deep frame got three columns and its volume came out
    // 3 to 6 times too small. The column count stays within `4 resolution²`.
    const ACROSS: f64 = 8.0;
    let res = resolution.max(1) as f64;
    let cell = (ex.max(ey) / res)
        .min(ex.min(ey) / ACROSS)
        .max((ex * ey / (4.0 * res * res)).sqrt());
    let nx = ((ex / cell).ceil() as usize).max(1);
    let ny = ((ey / cell).ceil() as usize).max(1);
    let (cx, cy) = (ex / nx as f64, ey / ny as f64);
    // Bucket triangles by the columns their footprint covers.
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); nx * ny];
    for (ti, t) in w.triangles.iter().enumerate() {
        let [a, b, c] = t.map(|i| w.positions[i as usize]);
        let x0 = a[0].min(b[0]).min(c[0]);
        let x1 = a[0].max(b[0]).max(c[0]);
        let y0 = a[1].min(b[1]).min(c[1]);
        let y1 = a[1].max(b[1]).max(c[1]);
        let i0 = (((x0 - lo[0]) / cx - 0.5).ceil().max(0.0)) as usize;
        let i1 = (((x1 - lo[0]) / cx - 0.5).floor() as isize).min(nx as isize - 1);
        let j0 = (((y0 - lo[1]) / cy - 0.5).ceil().max(0.0)) as usize;
        let j1 = (((y1 - lo[1]) / cy - 0.5).floor() as isize).min(ny as isize - 1);
        if i1 < 0 || j1 < 0 {
            continue;
        }
        for j in j0..=j1 as usize {
            for i in i0..=i1 as usize {
                buckets[j * nx + i].push(ti as u32);
            }
        }
    }
    // Globally flipped winding must not read as "everything outside".
    let orient = if w.signed_volume() < 0.0 { -1 } else { 1 };
    let mut total = 0.0;
    let mut hits: Vec<(f64, i32, u32)> = Vec::new();
    let mut run: Vec<u32> = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let px = lo[0] + (i as f64 + 0.5) * cx;
            let py = lo[1] + (j as f64 + 0.5) * cy;
            hits.clear();
            for &ti in &buckets[j * nx + i] {
                let [a, b, c] = w.triangles[ti as usize].map(|v| w.positions[v as usize]);
                // 2D barycentric test of (px, py) in the projected triangle.
                let d = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
                if d.abs() < 1e-18 {
                    continue; // vertical triangle: parallel to the ray
                }
                let u = ((px - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (py - a[1])) / d;
                let v = ((b[0] - a[0]) * (py - a[1]) - (px - a[0]) * (b[1] - a[1])) / d;
                // Inclusive test; a ray through an edge shared by two triangles hits both
                // at the same height with the same sign, and the duplicate is dropped below.
                if u < -1e-12 || v < -1e-12 || u + v > 1.0 + 1e-12 {
                    continue;
                }
                let z = a[2] + u * (b[2] - a[2]) + v * (c[2] - a[2]);
                hits.push((z, if d > 0.0 { 1 } else { -1 }, ti));
            }
            if hits.is_empty() {
                continue;
            }
            hits.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
            dedup_shared(&mut hits, &w.triangles, &mut run);
            let balance: i32 = hits.iter().map(|h| h.1).sum();
            // Walk downwards: count = Σ signs of the crossings above (orientation-corrected).
            let mut count = 0;
            let mut len = 0.0;
            for k in (0..hits.len()).rev() {
                count += orient * hits[k].1;
                if count >= 1 {
                    // Inside down to the next crossing, or to the bottom of the mesh when the
                    // surface below is missing (meshes open at the bottom, as unseen
                    // undersides of generated assets are).
                    let below = if k > 0 { hits[k - 1].0 } else { lo[2] };
                    len += hits[k].0 - below;
                }
            }
            if balance != 0 && len == 0.0 && hits.len() >= 2 {
                len = hits.last().unwrap().0 - hits[0].0;
            }
            total += len * cx * cy;
        }
    }
    total
}

/// Drops the repeats of one crossing from sorted `(z, sign, triangle)` hits: a ray through an
/// edge or a vertex hits every triangle there at the same height with the same sign. Only
/// triangles that share a vertex are one crossing; two overlapping parts whose faces are
/// coplanar (a painting's canvas and its frame, both starting at its bottom) cross there twice,
/// and merging those had left the canvas out of the painting's volume.
fn dedup_shared(hits: &mut Vec<(f64, i32, u32)>, triangles: &[[u32; 3]], run: &mut Vec<u32>) {
    let shares = |a: u32, b: u32| {
        let (ta, tb) = (triangles[a as usize], triangles[b as usize]);
        ta.iter().any(|v| tb.contains(v))
    };
    let mut out = 0;
    let mut start = 0;
    for k in 0..hits.len() {
        let h = hits[k];
        if k == 0 || h.1 != hits[start].1 || (h.0 - hits[start].0).abs() >= 1e-9 {
            start = k;
            run.clear();
        }
        if run.iter().any(|&t| shares(t, h.2)) {
            continue;
        }
        run.push(h.2);
        hits[out] = h;
        out += 1;
    }
    hits.truncate(out);
}

/// The watertight volume estimate of a mesh (see the module docs).
pub fn estimate(positions: &[P3], triangles: &[[u32; 3]], resolution: usize) -> VolumeEstimate {
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for p in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let diag = if positions.is_empty() {
        1.0
    } else {
        dot(sub(hi, lo), sub(hi, lo)).sqrt().max(1e-9)
    };
    let w = weld(positions, triangles, 1e-6 * diag);
    let closed = w.is_closed_oriented();
    if closed {
        let comps = w.component_bounds();
        let disjoint = comps
            .iter()
            .enumerate()
            .all(|(i, a)| comps[i + 1..].iter().all(|b| !boxes_overlap(a, b)));
        if disjoint {
            return VolumeEstimate {
                volume: w.signed_volume().abs(),
                method: VolumeMethod::ClosedSurface,
                closed,
            };
        }
    }
    VolumeEstimate {
        volume: column_winding_volume(&w, resolution),
        method: VolumeMethod::ColumnWinding,
        closed,
    }
}

/// Deterministic, area-weighted surface samples (a low-discrepancy sequence per triangle
/// budget), for containment checks.
pub fn surface_samples(positions: &[P3], triangles: &[[u32; 3]], n: usize) -> Vec<P3> {
    let areas: Vec<f64> = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let x = cross(sub(b, a), sub(c, a));
            0.5 * dot(x, x).sqrt()
        })
        .collect();
    let total: f64 = areas.iter().sum();
    if total <= 0.0 || n == 0 {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(n);
    let mut acc = 0.0;
    let mut next = 0usize;
    // Stratified over the cumulative area: sample k sits at area (k + 0.5) / n.
    for (t, a) in triangles.iter().zip(&areas) {
        acc += a / total;
        while next < n && (next as f64 + 0.5) / n as f64 <= acc {
            let k = next as f64;
            // R2 sequence for the barycentric coordinates.
            let (mut u, mut v) = (
                (0.5 + k * 0.754_877_666).fract(),
                (0.5 + k * 0.569_840_291).fract(),
            );
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            let [p0, p1, p2] = t.map(|i| positions[i as usize]);
            out.push([
                p0[0] + u * (p1[0] - p0[0]) + v * (p2[0] - p0[0]),
                p0[1] + u * (p1[1] - p0[1]) + v * (p2[1] - p0[1]),
                p0[2] + u * (p1[2] - p0[2]) + v * (p2[2] - p0[2]),
            ]);
            next += 1;
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// An axis-aligned box as 12 outward triangles (8 shared vertices).
    pub fn box_mesh(min: P3, max: P3) -> (Vec<P3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for k in 0..8 {
            p.push([
                if k & 1 == 0 { min[0] } else { max[0] },
                if k & 2 == 0 { min[1] } else { max[1] },
                if k & 4 == 0 { min[2] } else { max[2] },
            ]);
        }
        let t = vec![
            [0, 2, 1],
            [1, 2, 3], // z-
            [4, 5, 6],
            [5, 7, 6], // z+
            [0, 1, 4],
            [1, 5, 4], // y-
            [2, 6, 3],
            [3, 6, 7], // y+
            [0, 4, 2],
            [2, 4, 6], // x-
            [1, 3, 5],
            [3, 7, 5], // x+
        ];
        (p, t)
    }

    /// Meshes `parts` (boxes) into one vertex and triangle list.
    pub fn boxes(parts: &[(P3, P3)]) -> (Vec<P3>, Vec<[u32; 3]>) {
        let (mut p, mut t) = (Vec::new(), Vec::new());
        for &(lo, hi) in parts {
            let (bp, bt) = box_mesh(lo, hi);
            let base = p.len() as u32;
            p.extend(bp);
            t.extend(bt.iter().map(|x| x.map(|i| i + base)));
        }
        (p, t)
    }

    #[test]
    fn boxes_touching_along_an_edge_are_two_closed_shells() {
        // A shelf's side panel and a board meeting it along one edge weld into one component
        // that is not closed (that edge has four triangles).
        let (p, t) = boxes(&[
            ([0.0, 0.0, 0.0], [1.0, 1.0, 1.0]),
            ([1.0, 1.0, 0.0], [2.0, 2.0, 1.0]),
        ]);
        let w = weld(&p, &t, 1e-9);
        assert_eq!(w.positions.len(), 14, "the shared edge's two vertices weld");
        let comps = w.components();
        assert_eq!(comps.len(), 1);
        assert!(!comps[0].is_closed_oriented());
        let shells = comps[0].shells();
        assert_eq!(shells.len(), 2);
        for s in &shells {
            assert!(s.is_closed_oriented());
            assert!((s.signed_volume() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn coplanar_faces_of_overlapping_parts_are_separate_crossings() {
        // A painting: a canvas as tall as the frame, whose bottom and top bars share its bottom
        // and top planes. Union: two 0.1 m bars plus the canvas between them, 0.4 m³.
        let (p, t) = boxes(&[
            ([0.0, 0.0, 0.0], [1.0, 1.0, 0.1]),
            ([0.0, 0.0, 0.9], [1.0, 1.0, 1.0]),
            ([0.25, 0.25, 0.0], [0.75, 0.75, 1.0]),
        ]);
        let e = estimate(&p, &t, 64);
        assert_eq!(e.method, VolumeMethod::ColumnWinding);
        assert!((e.volume - 0.4).abs() < 1e-9, "{}", e.volume);
    }

    #[test]
    fn a_closed_box_is_exact() {
        let (p, t) = box_mesh([0.0, 0.0, 0.0], [1.0, 0.5, 0.2]);
        let e = estimate(&p, &t, 64);
        assert_eq!(e.method, VolumeMethod::ClosedSurface);
        assert!((e.volume - 0.1).abs() < 1e-12, "{}", e.volume);
    }

    #[test]
    fn overlapping_parts_count_once_and_holes_are_filled() {
        // Two unit boxes overlapping by half: union 1.5, sum 2.
        let (mut p, mut t) = box_mesh([0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
        let (p2, t2) = box_mesh([0.5, 0.0, 0.0], [1.5, 1.0, 1.0]);
        let base = p.len() as u32;
        p.extend(p2);
        t.extend(t2.iter().map(|x| x.map(|i| i + base)));
        let e = estimate(&p, &t, 120);
        assert_eq!(e.method, VolumeMethod::ColumnWinding);
        assert!((e.volume - 1.5).abs() < 0.02, "{}", e.volume);
        // A box with its bottom removed is filled to a full box.
        let (p, mut t) = box_mesh([0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
        t.drain(0..2);
        let e = estimate(&p, &t, 64);
        assert!(!e.closed);
        assert!((e.volume - 1.0).abs() < 0.03, "{}", e.volume);
    }

    #[test]
    fn samples_lie_on_the_surface_and_cover_it() {
        let (p, t) = box_mesh([0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
        let s = surface_samples(&p, &t, 600);
        assert_eq!(s.len(), 600);
        let on_face = |q: &P3| q.iter().any(|&c| c.abs() < 1e-9 || (c - 1.0).abs() < 1e-9);
        assert!(s.iter().all(on_face));
        let top = s.iter().filter(|q| (q[2] - 1.0).abs() < 1e-9).count();
        assert!((80..=120).contains(&top), "{top}");
    }
}
