//! A static k-d tree over `Point3<f32>` for nearest-neighbour and radius queries.
//!
//! Deduplication, metrics and ICP all ask "how far is the closest point of another cloud?" for
//! millions of points; all-pairs search is quadratic, so every such query goes through this tree.
//!
//! Design choices, and why:
//! - Nodes store their *tight* bounding box, so pruning uses the exact box-to-query distance
//!   rather than the distance to one split plane; this prunes much better on surface-like clouds
//!   (depth maps lifted to 3D are 2-manifolds, with empty space on both sides).
//! - Splits are at the midpoint of the widest box extent (one linear partition pass per level,
//!   cheaper than a median selection); a median split is used as a fallback when the midpoint
//!   would leave one side empty or the tree gets deep, so depth stays bounded.
//! - Points are stored permuted into tree order, so a leaf is one contiguous slice; iterating the
//!   cloud in that order visits spatial neighbours consecutively ([`KdTree::points`]).

use nalgebra::Point3;

use crate::error::{GeomError, Result};

const LEAF_SIZE: usize = 16;
const NO_CHILD: u32 = u32::MAX;
/// Beyond this depth, splits switch to the median so depth is at most ~MAX_MIDPOINT_DEPTH + log2 n.
const MAX_MIDPOINT_DEPTH: usize = 48;
const STACK: usize = 128;
/// Subtrees of at most this many points end the dual traversal and are scanned point by
/// point against their candidate leaves: fewer, larger blocks cost less traversal than the
/// longer candidate lists they bring (measured: 64 is about 12% faster than leaf size 16).
const DUAL_BLOCK: u32 = 64;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    start: u32,
    end: u32,
    left: u32,
    right: u32,
}

/// A neighbour returned by a query: index into the slice given to [`KdTree::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbor {
    /// Index into the points the tree was built from.
    pub index: usize,
    /// Squared Euclidean distance to the query (squared, so queries never take a root).
    pub distance_sq: f32,
}

impl Neighbor {
    /// Euclidean distance to the query.
    pub fn distance(&self) -> f32 {
        self.distance_sq.sqrt()
    }
}

/// Outcome of [`KdTree::probe`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Probe {
    Hit(Point3<f32>, f32),
    Nearest(Point3<f32>, f32),
    Beyond,
}

/// Static 3D k-d tree. Build once, query from many threads (`&self` queries, `Sync`).
#[derive(Clone, Debug)]
pub struct KdTree {
    points: Vec<Point3<f32>>,
    original: Vec<u32>,
    nodes: Vec<Node>,
}

impl KdTree {
    /// Builds the tree. Errors on non-finite coordinates (they would break the ordering) or more
    /// than `u32::MAX` points.
    pub fn new(points: &[Point3<f32>]) -> Result<Self> {
        if points.len() >= u32::MAX as usize {
            return Err(GeomError::InvalidParameter {
                name: "points",
                reason: "more than u32::MAX points",
            });
        }
        if points
            .iter()
            .any(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
        {
            return Err(GeomError::NonFinite("k-d tree points"));
        }
        // Build on interleaved (point, index) entries so each swap moves one 16-byte value.
        let mut entries: Vec<Entry> = points
            .iter()
            .enumerate()
            .map(|(i, p)| Entry {
                p: [p.x, p.y, p.z],
                idx: i as u32,
            })
            .collect();
        let mut nodes = Vec::with_capacity(2 * points.len() / LEAF_SIZE + 1);
        if !entries.is_empty() {
            let n = entries.len();
            build(&mut entries, &mut nodes, 0, n, 0);
        }
        Ok(KdTree {
            points: entries
                .iter()
                .map(|e| Point3::new(e.p[0], e.p[1], e.p[2]))
                .collect(),
            original: entries.iter().map(|e| e.idx).collect(),
            nodes,
        })
    }

    /// Number of points indexed.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the tree indexes no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The points in tree order (spatially coherent); see [`KdTree::original_index`].
    pub fn points(&self) -> &[Point3<f32>] {
        &self.points
    }

    /// Index in the input slice of the point at tree position `pos`.
    pub fn original_index(&self, pos: usize) -> usize {
        self.original[pos] as usize
    }

    /// Tight axis-aligned bounds `(min, max)`; `None` when empty.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        self.nodes.first().map(|n| (n.lo, n.hi))
    }

    /// The closest point to `q`; `None` on an empty tree.
    pub fn nearest(&self, q: &Point3<f32>) -> Option<Neighbor> {
        self.search_nearest(q, NO_CHILD, f32::NEG_INFINITY, f32::INFINITY)
            .map(|(pos, d)| self.neighbor(pos, d))
    }

    /// The closest point to `q` other than input index `exclude` (used for "nearest neighbour
    /// inside the same cloud"; a duplicate of `q` at another index still counts, at distance 0).
    pub fn nearest_excluding(&self, q: &Point3<f32>, exclude: usize) -> Option<Neighbor> {
        let ex = u32::try_from(exclude).unwrap_or(NO_CHILD);
        self.search_nearest(q, ex, f32::NEG_INFINITY, f32::INFINITY)
            .map(|(pos, d)| self.neighbor(pos, d))
    }

    /// The closest point within `radius` (strictly closer), if any.
    pub fn nearest_within(&self, q: &Point3<f32>, radius: f32) -> Option<Neighbor> {
        let r2 = radius * radius;
        self.search_nearest(q, NO_CHILD, f32::NEG_INFINITY, r2)
            .map(|(pos, d)| self.neighbor(pos, d))
    }

    /// Whether any point lies strictly within `radius` of `q` (stops at the first one found).
    pub fn any_within(&self, q: &Point3<f32>, radius: f32) -> bool {
        let r2 = radius * radius;
        self.search_nearest(q, NO_CHILD, r2, r2).is_some()
    }

    /// Bounded search with early exit, for "is there a point within tau?" loops.
    ///
    /// Returns `Hit(q, d²)` as soon as a point with `d² < stop_sq` is found (not necessarily
    /// the nearest), else `Nearest(q, d²)` with the exact nearest point if it is closer than
    /// `sqrt(limit_sq)`, else `Beyond` (no point within `sqrt(limit_sq)`).
    ///
    /// Why: deduplication only needs "is there a point within tau", and when there is none a
    /// lower bound on the distance lets it skip the following nearby queries; bounding the search
    /// keeps far-away queries cheap.
    pub(crate) fn probe(&self, q: &Point3<f32>, stop_sq: f32, limit_sq: f32) -> Probe {
        match self.search_nearest(q, NO_CHILD, stop_sq, limit_sq) {
            Some((pos, d)) if d < stop_sq => Probe::Hit(self.points[pos], d),
            Some((pos, d)) => Probe::Nearest(self.points[pos], d),
            None => Probe::Beyond,
        }
    }

    /// The closest point to `q`, starting from the point at tree position `hint` as the best
    /// so far; returns the answer's tree position with it, to serve as the next query's hint.
    ///
    /// Why: a sweep of queries in a tree's own order (Chamfer, F-score) asks about spatial
    /// neighbours one after another, so the previous answer is already close; starting from
    /// its distance prunes most of the tree before the first leaf. The distance found is the
    /// exact nearest distance; among points at exactly equal distance the hint wins, where a
    /// cold search would keep the first one it met.
    pub fn nearest_hinted(
        &self,
        q: &Point3<f32>,
        hint: Option<usize>,
    ) -> Option<(Neighbor, usize)> {
        let seed = hint.filter(|&h| h < self.points.len());
        self.search_nearest_from(q, NO_CHILD, f32::NEG_INFINITY, f32::INFINITY, seed)
            .map(|(pos, d)| (self.neighbor(pos, d), pos))
    }

    fn neighbor(&self, pos: usize, d: f32) -> Neighbor {
        Neighbor {
            index: self.original[pos] as usize,
            distance_sq: d,
        }
    }

    fn search_nearest(
        &self,
        q: &Point3<f32>,
        exclude: u32,
        stop_sq: f32,
        limit_sq: f32,
    ) -> Option<(usize, f32)> {
        self.search_nearest_from(q, exclude, stop_sq, limit_sq, None)
    }

    /// [`Self::search_nearest`] with an optional starting candidate (a tree position that is
    /// not `exclude`): the search then only looks for points strictly closer than it.
    fn search_nearest_from(
        &self,
        q: &Point3<f32>,
        exclude: u32,
        stop_sq: f32,
        limit_sq: f32,
        seed: Option<usize>,
    ) -> Option<(usize, f32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let qa = [q.x, q.y, q.z];
        let mut best_d = limit_sq;
        let mut best: Option<usize> = None;
        if let Some(pos) = seed.filter(|&p| self.original[p] != exclude) {
            let p = &self.points[pos];
            let (dx, dy, dz) = (p.x - qa[0], p.y - qa[1], p.z - qa[2]);
            let dd = dx * dx + dy * dy + dz * dz;
            if dd < best_d {
                best_d = dd;
                best = Some(pos);
                if dd < stop_sq {
                    return Some((pos, dd));
                }
            }
        }
        let mut stack = [(0u32, 0f32); STACK];
        let mut sp = 0;
        let root_d = box_dist_sq(&self.nodes[0], &qa);
        if root_d >= best_d {
            return best.map(|pos| (pos, best_d));
        }
        stack[0] = (0, root_d);
        sp += 1;
        while sp > 0 {
            sp -= 1;
            let (id, d) = stack[sp];
            if d >= best_d {
                continue;
            }
            let node = &self.nodes[id as usize];
            if node.left == NO_CHILD {
                for pos in node.start as usize..node.end as usize {
                    let p = &self.points[pos];
                    let dx = p.x - qa[0];
                    let dy = p.y - qa[1];
                    let dz = p.z - qa[2];
                    let dd = dx * dx + dy * dy + dz * dz;
                    if dd < best_d && self.original[pos] != exclude {
                        best_d = dd;
                        best = Some(pos);
                        if dd < stop_sq {
                            return Some((pos, dd));
                        }
                    }
                }
                continue;
            }
            let dl = box_dist_sq(&self.nodes[node.left as usize], &qa);
            let dr = box_dist_sq(&self.nodes[node.right as usize], &qa);
            // Push the farther child first so the nearer one is popped next.
            let (near, dn, far, df) = if dl <= dr {
                (node.left, dl, node.right, dr)
            } else {
                (node.right, dr, node.left, dl)
            };
            if df < best_d && sp < STACK {
                stack[sp] = (far, df);
                sp += 1;
            }
            if dn < best_d && sp < STACK {
                stack[sp] = (near, dn);
                sp += 1;
            }
        }
        best.map(|pos| (pos, best_d))
    }

    /// All points strictly within `radius` of `q`, unordered.
    pub fn within_radius(&self, q: &Point3<f32>, radius: f32) -> Vec<Neighbor> {
        let mut out = Vec::new();
        if self.nodes.is_empty() || radius.is_nan() || radius <= 0.0 {
            return out;
        }
        let qa = [q.x, q.y, q.z];
        let r2 = radius * radius;
        let mut stack = vec![0u32];
        while let Some(id) = stack.pop() {
            let node = &self.nodes[id as usize];
            if box_dist_sq(node, &qa) >= r2 {
                continue;
            }
            if node.left == NO_CHILD {
                for pos in node.start as usize..node.end as usize {
                    let d = (self.points[pos] - q).norm_squared();
                    if d < r2 {
                        out.push(self.neighbor(pos, d));
                    }
                }
            } else {
                stack.push(node.left);
                stack.push(node.right);
            }
        }
        out
    }

    /// The `k` nearest points, closest first.
    pub fn k_nearest(&self, q: &Point3<f32>, k: usize) -> Vec<Neighbor> {
        let mut best: Vec<(f32, usize)> = Vec::with_capacity(k + 1);
        if self.nodes.is_empty() || k == 0 {
            return Vec::new();
        }
        let qa = [q.x, q.y, q.z];
        let mut stack = vec![(0u32, box_dist_sq(&self.nodes[0], &qa))];
        while let Some((id, d)) = stack.pop() {
            let bound = if best.len() == k {
                best[k - 1].0
            } else {
                f32::INFINITY
            };
            if d >= bound {
                continue;
            }
            let node = &self.nodes[id as usize];
            if node.left == NO_CHILD {
                for pos in node.start as usize..node.end as usize {
                    let dd = (self.points[pos] - q).norm_squared();
                    let bound = if best.len() == k {
                        best[k - 1].0
                    } else {
                        f32::INFINITY
                    };
                    if dd < bound {
                        let at = best.partition_point(|e| e.0 <= dd);
                        best.insert(at, (dd, pos));
                        best.truncate(k);
                    }
                }
            } else {
                let dl = box_dist_sq(&self.nodes[node.left as usize], &qa);
                let dr = box_dist_sq(&self.nodes[node.right as usize], &qa);
                if dl <= dr {
                    stack.push((node.right, dr));
                    stack.push((node.left, dl));
                } else {
                    stack.push((node.left, dl));
                    stack.push((node.right, dr));
                }
            }
        }
        best.into_iter()
            .map(|(d, pos)| self.neighbor(pos, d))
            .collect()
    }
}

impl KdTree {
    /// How many points of `self` have a point of `other` strictly within `radius`. Exact.
    ///
    /// Why a dual-tree traversal rather than one query per point: deduplication asks this for
    /// every same-category fragment pair, millions of points each time. Descending both trees
    /// together discards whole subtrees of `self` that are farther than `radius` from all of
    /// `other` (most of a partly overlapping fragment) with one box test, and each leaf of
    /// `self` then scans only the few leaves of `other` near it instead of descending from the
    /// root for each point.
    ///
    /// Pruning compares box-to-box distances with the same float expression as point
    /// distances; rounding is monotonic, so a box distance never exceeds the distance of two
    /// points inside the boxes and no neighbour is lost.
    pub fn count_with_neighbor_within(&self, other: &KdTree, radius: f32) -> usize {
        if self.nodes.is_empty() || other.nodes.is_empty() || radius.is_nan() || radius <= 0.0 {
            return 0;
        }
        let r2 = radius * radius;
        let mut cands = vec![0u32];
        let mut scratch = DualScratch::default();
        self.dual_count(other, 0, &mut cands, 0, r2, &mut scratch)
    }

    /// Counts for the subtree `s` of `self`; `cands[from..]` are the parent's candidate nodes
    /// of `other`, and this level appends (then drops) its own filtered list after them.
    fn dual_count(
        &self,
        other: &KdTree,
        s: u32,
        cands: &mut Vec<u32>,
        from: usize,
        r2: f32,
        scratch: &mut DualScratch,
    ) -> usize {
        let sn = self.nodes[s as usize];
        let start = cands.len();
        let size = sn.end - sn.start;
        for k in from..start {
            let d = cands[k];
            let dn = &other.nodes[d as usize];
            if box_box_dist_sq(&sn, dn) >= r2 {
                continue;
            }
            // Keep candidates no larger than this node, so lists stay short as both descend.
            if dn.left != NO_CHILD && dn.end - dn.start > size {
                for c in [dn.left, dn.right] {
                    if box_box_dist_sq(&sn, &other.nodes[c as usize]) < r2 {
                        cands.push(c);
                    }
                }
            } else {
                cands.push(d);
            }
        }
        let end = cands.len();
        let count = if start == end {
            0
        } else if sn.left == NO_CHILD || size <= DUAL_BLOCK {
            self.block_count(other, &sn, &cands[start..end], r2, scratch)
        } else {
            self.dual_count(other, sn.left, cands, start, r2, scratch)
                + self.dual_count(other, sn.right, cands, start, r2, scratch)
        };
        cands.truncate(start);
        count
    }

    fn block_count(
        &self,
        other: &KdTree,
        sn: &Node,
        cands: &[u32],
        r2: f32,
        scratch: &mut DualScratch,
    ) -> usize {
        // Expand the candidates to leaves of `other` near this leaf.
        scratch.stack.clear();
        scratch.leaves.clear();
        scratch.stack.extend_from_slice(cands);
        while let Some(d) = scratch.stack.pop() {
            let dn = &other.nodes[d as usize];
            if box_box_dist_sq(sn, dn) >= r2 {
                continue;
            }
            if dn.left == NO_CHILD {
                scratch.leaves.push(d);
            } else {
                scratch.stack.push(dn.left);
                scratch.stack.push(dn.right);
            }
        }
        let mut count = 0;
        let mut witness: Option<[f32; 3]> = None;
        for p in &self.points[sn.start as usize..sn.end as usize] {
            let q = [p.x, p.y, p.z];
            if let Some(w) = witness {
                if dist_sq(&w, &q) < r2 {
                    count += 1;
                    continue;
                }
            }
            'leaves: for &l in &scratch.leaves {
                let ln = &other.nodes[l as usize];
                if box_dist_sq(ln, &q) >= r2 {
                    continue;
                }
                for o in &other.points[ln.start as usize..ln.end as usize] {
                    let w = [o.x, o.y, o.z];
                    if dist_sq(&w, &q) < r2 {
                        count += 1;
                        witness = Some(w);
                        break 'leaves;
                    }
                }
            }
        }
        count
    }
}

/// Reused buffers of [`KdTree::count_with_neighbor_within`] (no allocation per leaf).
#[derive(Default)]
struct DualScratch {
    stack: Vec<u32>,
    leaves: Vec<u32>,
}

/// Squared distance, summed in x, y, z order like [`box_dist_sq`] and [`box_box_dist_sq`] (the
/// pruning argument relies on the same expression).
#[inline]
fn dist_sq(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

#[inline]
fn box_box_dist_sq(a: &Node, b: &Node) -> f32 {
    let mut d = 0.0;
    for k in 0..3 {
        let v = (b.lo[k] - a.hi[k]).max(a.lo[k] - b.hi[k]).max(0.0);
        d += v * v;
    }
    d
}

#[derive(Clone, Copy, Debug)]
struct Entry {
    p: [f32; 3],
    idx: u32,
}

fn build(
    entries: &mut [Entry],
    nodes: &mut Vec<Node>,
    start: usize,
    end: usize,
    depth: usize,
) -> u32 {
    let (lo, hi) = bbox(&entries[start..end]);
    let id = nodes.len() as u32;
    nodes.push(Node {
        lo,
        hi,
        start: start as u32,
        end: end as u32,
        left: NO_CHILD,
        right: NO_CHILD,
    });
    let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
        0
    } else if ext[1] >= ext[2] {
        1
    } else {
        2
    };
    if end - start <= LEAF_SIZE || ext[axis] <= 0.0 {
        return id;
    }
    let mut mid = if depth < MAX_MIDPOINT_DEPTH {
        partition(&mut entries[start..end], axis, lo[axis] + 0.5 * ext[axis]) + start
    } else {
        start
    };
    if mid == start || mid == end {
        mid = start + (end - start) / 2;
        entries[start..end]
            .select_nth_unstable_by(mid - start, |a, b| a.p[axis].total_cmp(&b.p[axis]));
    }
    let left = build(entries, nodes, start, mid, depth + 1);
    let right = build(entries, nodes, mid, end, depth + 1);
    nodes[id as usize].left = left;
    nodes[id as usize].right = right;
    id
}

/// Branch-free Lomuto partition: entries with coordinate `< split` first; returns their count.
///
/// Why branch-free: on point clouds the comparison outcome is unpredictable, and mispredicted
/// branches dominated the build time.
fn partition(e: &mut [Entry], axis: usize, split: f32) -> usize {
    let mut store = 0;
    for i in 0..e.len() {
        let less = e[i].p[axis] < split;
        e.swap(i, store);
        store += less as usize;
    }
    store
}

fn bbox(entries: &[Entry]) -> ([f32; 3], [f32; 3]) {
    // Comparisons rather than `f32::min`: coordinates are finite (checked in `new`), and this
    // form compiles to plain SIMD min/max, which matters because it runs at every level.
    let mut lo = [f32::INFINITY; 4];
    let mut hi = [f32::NEG_INFINITY; 4];
    for e in entries {
        let v = [e.p[0], e.p[1], e.p[2], 0.0];
        for k in 0..4 {
            lo[k] = if v[k] < lo[k] { v[k] } else { lo[k] };
            hi[k] = if v[k] > hi[k] { v[k] } else { hi[k] };
        }
    }
    ([lo[0], lo[1], lo[2]], [hi[0], hi[1], hi[2]])
}

#[inline]
fn box_dist_sq(n: &Node, q: &[f32; 3]) -> f32 {
    let mut d = 0.0;
    for ((lo, hi), x) in n.lo.iter().zip(&n.hi).zip(q) {
        let v = (lo - x).max(0.0).max(x - hi);
        d += v * v;
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cloud(seed: u64, n: usize) -> Vec<Point3<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-0.1..0.1),
                )
            })
            .collect()
    }

    fn brute_nearest(pts: &[Point3<f32>], q: &Point3<f32>, skip: usize) -> (usize, f32) {
        pts.iter()
            .enumerate()
            .filter(|(i, _)| *i != skip)
            .map(|(i, p)| (i, (p - q).norm_squared()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap()
    }

    #[test]
    fn nearest_matches_brute_force() {
        let pts = cloud(1, 3000);
        let tree = KdTree::new(&pts).unwrap();
        let queries = cloud(2, 300);
        for q in &queries {
            let nn = tree.nearest(q).unwrap();
            let (_, d) = brute_nearest(&pts, q, usize::MAX);
            assert_eq!(nn.distance_sq, d);
            assert_eq!((pts[nn.index] - q).norm_squared(), d);
        }
        for i in (0..pts.len()).step_by(97) {
            let nn = tree.nearest_excluding(&pts[i], i).unwrap();
            assert_ne!(nn.index, i);
            assert_eq!(nn.distance_sq, brute_nearest(&pts, &pts[i], i).1);
        }
    }

    #[test]
    fn hinted_nearest_is_exact_for_any_hint() {
        let pts = cloud(7, 3000);
        let tree = KdTree::new(&pts).unwrap();
        let queries = cloud(8, 400);
        let mut prev = None;
        for (k, q) in queries.iter().enumerate() {
            let (_, d) = brute_nearest(&pts, q, usize::MAX);
            // The previous answer (a sweep), a far-off arbitrary point, and no hint.
            for hint in [prev, Some((k * 7919) % pts.len()), None] {
                let (nn, pos) = tree.nearest_hinted(q, hint).unwrap();
                assert_eq!(nn.distance_sq, d, "hint {hint:?}");
                assert_eq!(tree.original_index(pos), nn.index);
            }
            prev = tree.nearest_hinted(q, prev).map(|f| f.1);
        }
        // Far outside the cloud's box, where the hint alone may already beat the root box.
        let far = Point3::new(10.0f32, -10.0, 10.0);
        let (_, d) = brute_nearest(&pts, &far, usize::MAX);
        for hint in [Some(0), Some(pts.len() - 1), None] {
            assert_eq!(tree.nearest_hinted(&far, hint).unwrap().0.distance_sq, d);
        }
        assert!(tree.nearest_hinted(&queries[0], Some(usize::MAX)).is_some());
        assert!(KdTree::new(&[])
            .unwrap()
            .nearest_hinted(&queries[0], Some(0))
            .is_none());
    }

    #[test]
    fn radius_and_knn_match_brute_force() {
        let pts = cloud(3, 2000);
        let tree = KdTree::new(&pts).unwrap();
        for q in cloud(4, 50).iter() {
            let mut got: Vec<usize> = tree.within_radius(q, 0.1).iter().map(|n| n.index).collect();
            got.sort_unstable();
            let want: Vec<usize> = (0..pts.len())
                .filter(|&i| (pts[i] - q).norm_squared() < 0.01)
                .collect();
            assert_eq!(got, want);
            assert_eq!(tree.any_within(q, 0.1), !want.is_empty());
            assert_eq!(tree.nearest_within(q, 0.1).is_some(), !want.is_empty());

            let knn = tree.k_nearest(q, 7);
            let mut all: Vec<f32> = pts.iter().map(|p| (p - q).norm_squared()).collect();
            all.sort_by(f32::total_cmp);
            let d: Vec<f32> = knn.iter().map(|n| n.distance_sq).collect();
            assert_eq!(d, all[..7].to_vec());
        }
    }

    #[test]
    fn dual_count_matches_brute_force() {
        let a = cloud(5, 2500);
        let mut b = cloud(6, 1800);
        for p in &mut b {
            p.x += 0.7;
        }
        let (ta, tb) = (KdTree::new(&a).unwrap(), KdTree::new(&b).unwrap());
        for r in [0.005f32, 0.03, 0.1, 0.5, 3.0] {
            let brute = a
                .iter()
                .filter(|p| b.iter().any(|q| (*p - q).norm_squared() < r * r))
                .count();
            assert_eq!(ta.count_with_neighbor_within(&tb, r), brute, "r {r}");
        }
        // Very different sizes on both sides exercise the candidate splitting.
        let small = KdTree::new(&a[..40]).unwrap();
        let brute = b
            .iter()
            .filter(|p| a[..40].iter().any(|q| (*p - q).norm_squared() < 0.04))
            .count();
        assert_eq!(tb.count_with_neighbor_within(&small, 0.2), brute);
        assert_eq!(
            KdTree::new(&[])
                .unwrap()
                .count_with_neighbor_within(&tb, 1.0),
            0
        );
        assert_eq!(ta.count_with_neighbor_within(&tb, 0.0), 0);
    }

    #[test]
    fn degenerate_clouds() {
        let empty = KdTree::new(&[]).unwrap();
        assert!(empty.nearest(&Point3::origin()).is_none());
        assert!(empty.within_radius(&Point3::origin(), 1.0).is_empty());
        // Many identical points must not recurse forever.
        let same = vec![Point3::new(1.0f32, 2.0, 3.0); 1000];
        let t = KdTree::new(&same).unwrap();
        assert_eq!(t.nearest(&Point3::origin()).unwrap().distance_sq, 14.0);
        assert_eq!(t.within_radius(&same[0], 0.5).len(), 1000);
        // Exponentially spaced points exercise the median fallback.
        let expo: Vec<_> = (0..200)
            .map(|i| Point3::new(2f32.powi(-i / 2), 0.0, 0.0))
            .collect();
        let t = KdTree::new(&expo).unwrap();
        assert_eq!(
            t.nearest(&Point3::new(1.0, 0.0, 0.0)).unwrap().distance_sq,
            0.0
        );
        assert!(KdTree::new(&[Point3::new(f32::NAN, 0.0, 0.0)]).is_err());
    }
}
