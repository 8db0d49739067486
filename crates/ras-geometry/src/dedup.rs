//! Spatial-guided deduplication (paper Stage 2).
//!
//! Tracking per category produces *fragments*: the same chair may be tracked as several
//! tracks (re-identification failures, occlusions). Each track's masks are lifted to 3D; two
//! fragments of the same category are one object when one of them largely lies on the other.
//!
//! For fragment `P_i`:
//! - `r_i` = mean distance from a point of `P_i` to its nearest *other* point of `P_i`
//!   (the cloud's sampling density, so the test adapts to depth resolution and distance);
//! - `tau_i = tau_scale · r_i`;
//! - `ov(i→j)` = fraction of points `p ∈ P_i` with `d(p, P_j) < tau_i`.
//!
//! Same-category pairs with `ov(i→j) > overlap` or `ov(j→i) > overlap` are merged; union-find
//! closes the relation transitively and yields dense global instance ids.
//!
//! Performance notes (200 fragments × 50k points in about a second on 2 cores; see
//! BENCHMARKS.md):
//! - `r_i` is estimated on a deterministic, evenly strided subsample of at most
//!   [`DedupParams::radius_samples`] query points (each queried against the *full* cloud, so the
//!   estimate is unbiased; the default 2048 samples give a relative standard error of about 1%).
//!   Set it to 0 to use every point. It is computed right after each tree is built, while the
//!   tree is in cache.
//! - Pairs whose bounding boxes are farther apart than `max(tau_i, tau_j)` cannot overlap and are
//!   skipped without touching their points.
//! - The overlap fractions themselves are **exact**, counted by a dual-tree traversal
//!   ([`KdTree::count_with_neighbor_within`]): parts of `P_i` far from `P_j` are discarded a
//!   subtree at a time, and the rest scan only the nearby leaves of `P_j`.
//! - `ov(j→i)` is skipped when `ov(i→j)` alone already merges the pair (reported as `None`).
//! - A pair whose fragments are already joined through other merges is skipped: the merge
//!   relation's components are the instances wherever no two of their fragments are linked
//!   [`Link::Distinct`], whatever the order of merges; only components holding such a link
//!   have every pair evaluated, for the strongest-first merge that splits them. On the hard
//!   scene above, 64 000 of the 100 000 pairs merge, nearly all inside the 31 instances.
//! - Trees, radii and pairs are processed in parallel with rayon.
//!
//! Categories are compared as exact strings: synonym folding (sofa/couch) belongs to the
//! category registry upstream, not to geometry.
//!
//! [`deduplicate_linked`] adds what the images say about a pair, which depth cannot: two
//! fragments seen as *different* masks in one frame are two objects ([`Link::Distinct`]),
//! however close their noisy point clouds are (books side by side, chairs around a table);
//! two whose masks coincide in a frame are one object seen twice ([`Link::Same`], e.g. found
//! under two prompts). Merges are then made strongest first, and a merge that would put two
//! `Distinct` fragments into one instance is refused, so union-find's transitivity cannot
//! chain two neighbours together through a third fragment.

use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{GeomError, Result};
use crate::spatial_index::{KdTree, Probe};
use crate::union_find::UnionFind;

/// Radius (in units of tau) of the bounded search used for points that miss: large enough
/// that the resulting lower bound lets several following points skip their search.
const PROBE_REACH: f32 = 4.0;

/// Pairs evaluated together (in parallel) before the merge components are updated: small
/// enough that most pairs inside an object's component are skipped, large enough to keep
/// the threads busy.
const OVERLAP_CHUNK: usize = 64;

/// A lifted track: its category label and its 3D points (world frame).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Fragment {
    /// Category label; only fragments of one category are compared.
    pub category: String,
    /// Lifted points of the track, world frame.
    pub points: Vec<Point3<f32>>,
}

/// Parameters of [`deduplicate`] (paper defaults).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DedupParams {
    /// `tau_i = tau_scale · r_i` (paper: 3).
    pub tau_scale: f64,
    /// Merge when either directed overlap exceeds this (paper: 0.5).
    pub overlap: f64,
    /// Maximum number of query points used to estimate `r_i`; 0 = all points.
    pub radius_samples: usize,
    /// Maximum number of points of `P_i` used to estimate `ov(i→j)`; 0 = all points (exact, the
    /// default). A positive value trades exactness for speed on huge clouds: the sample is an
    /// even stride over the k-d tree order, i.e. spatially stratified, so 8192 samples estimate
    /// a fraction to within about ±0.5% (one standard error), which only matters for pairs
    /// within a hair of the threshold.
    pub overlap_samples: usize,
    /// Compare a pair at the larger of their two thresholds, `max(tau_i, tau_j)`, in both
    /// directions, instead of each direction at its own `tau_i` (the paper's rule, `false`).
    /// Why: a fragment seen in two close frames is dense (small `r_i`) and the same object's
    /// fragment seen from afar is sparse; at the dense one's own tau, its points find the
    /// sparse one's neighbours too rarely, and real fragments of one object stay apart
    /// (measured on a hard scene under the realistic simulation: cabinet fragments with r of
    /// 0.9 mm and 3-4 mm overlapped 6-46%).
    pub pair_tau: bool,
}

impl Default for DedupParams {
    fn default() -> Self {
        DedupParams {
            tau_scale: 3.0,
            overlap: 0.5,
            radius_samples: 2048,
            overlap_samples: 0,
            pair_tau: false,
        }
    }
}

/// Overlap of one examined same-category pair (`i < j`), for diagnostics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairOverlap {
    /// Index of the first fragment.
    pub i: usize,
    /// Index of the second fragment (`i < j`).
    pub j: usize,
    /// `ov(i→j)`.
    pub ov_ij: f64,
    /// `ov(j→i)`; `None` when it was not needed because `ov(i→j)` alone already exceeds the
    /// threshold (the merge decision is the same either way; skipping it saves about a fifth
    /// of the work on typical fragment sets).
    pub ov_ji: Option<f64>,
    /// Whether this pair alone triggers a merge.
    pub merged: bool,
}

/// Output of [`deduplicate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DedupResult {
    /// Global instance id per fragment: dense `0..num_instances`, numbered in order of each
    /// instance's first fragment.
    pub instance_ids: Vec<usize>,
    /// Number of distinct instances (`max(instance_ids) + 1`, 0 for no fragments).
    pub num_instances: usize,
    /// `r_i` per fragment (0 for fragments with fewer than 2 points).
    pub radii: Vec<f64>,
    /// `tau_i` per fragment.
    pub taus: Vec<f64>,
    /// The same-category pairs whose inflated bounding boxes intersect and whose overlap was
    /// needed, sorted by `(i, j)`: a pair whose fragments were already joined through other
    /// merges is skipped unless its component holds two fragments linked
    /// [`Link::Distinct`]. So every pair that ends in two different instances is listed, and
    /// a pair not listed either has zero overlap or lies inside one instance.
    pub overlaps: Vec<PairOverlap>,
    /// Merges refused because they would join fragments linked [`Link::Distinct`].
    pub refused: Vec<(usize, usize)>,
    /// How much of the pair work was done (where deduplication's time went).
    pub stats: DedupStats,
}

/// Pair counts of one [`deduplicate_linked`] run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DedupStats {
    /// Same-category pairs whose inflated bounding boxes intersect.
    pub candidate_pairs: usize,
    /// Of those, pairs evaluated while finding the merge components (the rest were already
    /// joined through other pairs).
    pub joining_pairs: usize,
    /// Pairs evaluated afterwards inside components holding a [`Link::Distinct`] pair.
    pub conflict_pairs: usize,
    /// Components holding a [`Link::Distinct`] pair (split by the strongest-first merge).
    pub conflicted_components: usize,
}

/// Image evidence about a pair of fragments (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Link {
    /// Seen as one mask in a common frame: one object, whatever the overlap.
    Same,
    /// Seen as separate masks in a common frame: never one object.
    Distinct,
}

/// Runs spatial-guided deduplication over `fragments` (no image evidence).
pub fn deduplicate(fragments: &[Fragment], params: &DedupParams) -> Result<DedupResult> {
    deduplicate_linked(fragments, params, &[])
}

/// Runs spatial-guided deduplication over `fragments`, honouring `links` `(i, j, link)`
/// between fragment indices: `Same` pairs merge first; then pairs whose overlap exceeds the
/// threshold merge in order of decreasing overlap, unless the merge would join two fragments
/// linked `Distinct` (such pairs are listed in [`DedupResult::refused`]). Out-of-range indices
/// are ignored.
///
/// Empty fragments are allowed (they never merge); fragments with a single point have `r = 0`
/// and so `tau = 0`, which makes their own overlap 0 (the test is strict), though others may
/// still overlap onto them. Errors on invalid parameters or non-finite coordinates.
pub fn deduplicate_linked(
    fragments: &[Fragment],
    params: &DedupParams,
    links: &[(usize, usize, Link)],
) -> Result<DedupResult> {
    if !(params.tau_scale.is_finite() && params.tau_scale > 0.0) {
        return Err(GeomError::InvalidParameter {
            name: "tau_scale",
            reason: "must be positive and finite",
        });
    }
    if !(0.0..=1.0).contains(&params.overlap) {
        return Err(GeomError::InvalidParameter {
            name: "overlap",
            reason: "must be in [0, 1]",
        });
    }
    // `r_i` is computed right after its tree is built, while the tree is still in cache: done
    // as a separate pass over all 200 trees, it was bound by memory latency.
    let (trees, radii): (Vec<KdTree>, Vec<f64>) = fragments
        .par_iter()
        .map(|f| {
            let t = KdTree::new(&f.points)?;
            let r = mean_nn_distance(&t, params.radius_samples);
            Ok((t, r))
        })
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .unzip();
    let taus: Vec<f64> = radii.iter().map(|r| r * params.tau_scale).collect();

    let mut pairs = Vec::new();
    for i in 0..fragments.len() {
        let Some(bi) = trees[i].bounds() else {
            continue;
        };
        for j in i + 1..fragments.len() {
            if fragments[i].category != fragments[j].category {
                continue;
            }
            let Some(bj) = trees[j].bounds() else {
                continue;
            };
            let reach = taus[i].max(taus[j]);
            if box_gap_sq(&bi, &bj) < reach * reach {
                pairs.push((i, j));
            }
        }
    }
    let pair_overlap = |i: usize, j: usize| -> PairOverlap {
        let pair = taus[i].max(taus[j]);
        let ov = |a: usize, b: usize| {
            let tau = if params.pair_tau { pair } else { taus[a] };
            directed_overlap(&trees[a], &trees[b], tau as f32, params.overlap_samples)
        };
        let ov_ij = ov(i, j);
        let ov_ji = (ov_ij <= params.overlap).then(|| ov(j, i));
        PairOverlap {
            i,
            j,
            ov_ij,
            ov_ji,
            merged: ov_ij > params.overlap || ov_ji.is_some_and(|o| o > params.overlap),
        }
    };
    let n = fragments.len();
    let same_links = || {
        links
            .iter()
            .filter(|l| l.2 == Link::Same && l.0 < n && l.1 < n)
    };
    // Phase 1, the components of the merge relation: a pair whose fragments are already
    // joined through others cannot change them, so it is skipped. Pairs go in chunks (in
    // parallel within one), each chunk skipping what the chunks before it joined.
    let mut reach = UnionFind::new(n);
    for l in same_links() {
        reach.union(l.0, l.1);
    }
    // The overlaps of the pairs at indices `ks` (into `pairs`), in parallel.
    let evaluate = |ks: &[usize]| -> Vec<(usize, PairOverlap)> {
        ks.par_iter()
            .map(|&k| (k, pair_overlap(pairs[k].0, pairs[k].1)))
            .collect()
    };
    let mut evaluated: Vec<Option<PairOverlap>> = vec![None; pairs.len()];
    for start in (0..pairs.len()).step_by(OVERLAP_CHUNK) {
        let todo: Vec<usize> = (start..(start + OVERLAP_CHUNK).min(pairs.len()))
            .filter(|&k| !reach.connected(pairs[k].0, pairs[k].1))
            .collect();
        for (k, p) in evaluate(&todo) {
            if p.merged {
                reach.union(p.i, p.j);
            }
            evaluated[k] = Some(p);
        }
    }
    let joining = evaluated.iter().filter(|e| e.is_some()).count();
    // Phase 2: a component holding two fragments the images call distinct is split by the
    // strongest-first merge below, which needs every pair in it; elsewhere the component is
    // the instance whatever the order, so the pairs phase 1 skipped there are not needed.
    let mut conflicted = vec![false; n];
    for l in links
        .iter()
        .filter(|l| l.2 == Link::Distinct && l.0 < n && l.1 < n && l.0 != l.1)
    {
        if let (Some(a), Some(b)) = (reach.find(l.0), reach.find(l.1)) {
            if a == b {
                conflicted[a] = true;
            }
        }
    }
    let rest: Vec<usize> = (0..pairs.len())
        .filter(|&k| evaluated[k].is_none())
        .filter(|&k| reach.find(pairs[k].0).is_some_and(|r| conflicted[r]))
        .collect();
    for (k, p) in evaluate(&rest) {
        evaluated[k] = Some(p);
    }
    let stats = DedupStats {
        candidate_pairs: pairs.len(),
        joining_pairs: joining,
        conflict_pairs: rest.len(),
        conflicted_components: conflicted.iter().filter(|c| **c).count(),
    };
    let overlaps: Vec<PairOverlap> = evaluated.into_iter().flatten().collect();
    let distinct: std::collections::HashSet<(usize, usize)> = links
        .iter()
        .filter(|l| l.2 == Link::Distinct && l.0 < n && l.1 < n && l.0 != l.1)
        .map(|l| (l.0.min(l.1), l.0.max(l.1)))
        .collect();
    // Strongest evidence first: image links, then overlaps by their larger direction.
    let mut order: Vec<(f64, usize, usize)> = same_links()
        .map(|l| (f64::INFINITY, l.0, l.1))
        .chain(
            overlaps
                .iter()
                .filter(|p| p.merged)
                .map(|p| (p.ov_ij.max(p.ov_ji.unwrap_or(0.0)), p.i, p.j)),
        )
        .collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    let mut uf = UnionFind::new(n);
    let mut members: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
    let mut refused = Vec::new();
    for (_, i, j) in order {
        let (Some(ri), Some(rj)) = (uf.find(i), uf.find(j)) else {
            continue;
        };
        if ri == rj {
            continue;
        }
        let blocked = !distinct.is_empty()
            && members[ri].iter().any(|&a| {
                members[rj]
                    .iter()
                    .any(|&b| distinct.contains(&(a.min(b), a.max(b))))
            });
        if blocked {
            refused.push((i, j));
            continue;
        }
        uf.union(ri, rj);
        let root = uf.find(ri).expect("in range");
        let moved = std::mem::take(&mut members[if root == ri { rj } else { ri }]);
        members[root].extend(moved);
    }
    let instance_ids = uf.labels();
    let num_instances = instance_ids.iter().max().map_or(0, |m| m + 1);
    Ok(DedupResult {
        instance_ids,
        num_instances,
        radii,
        taus,
        overlaps,
        refused,
        stats,
    })
}

/// Mean nearest-neighbour distance (excluding the point itself), on at most `samples` evenly
/// strided query points (0 = all).
pub fn mean_nn_distance(tree: &KdTree, samples: usize) -> f64 {
    let n = tree.len();
    if n < 2 {
        return 0.0;
    }
    let m = if samples == 0 { n } else { samples.min(n) };
    let pts = tree.points();
    let mut sum = 0.0f64;
    for k in 0..m {
        // Tree order is spatially sorted, so a stride over it samples the whole cloud evenly.
        let pos = ((k as u128 * n as u128) / m as u128) as usize;
        if let Some(nn) = tree.nearest_excluding(&pts[pos], tree.original_index(pos)) {
            sum += f64::from(nn.distance());
        }
    }
    sum / m as f64
}

/// `ov(src→dst)`: fraction of `src` points with a `dst` point strictly within `tau`; exact when
/// `samples == 0` or `samples >= src.len()`, else estimated on `samples` strided points.
pub fn directed_overlap(src: &KdTree, dst: &KdTree, tau: f32, samples: usize) -> f64 {
    let n = src.len();
    let Some(bd) = dst.bounds() else { return 0.0 };
    if n == 0 || tau.is_nan() || tau <= 0.0 {
        return 0.0;
    }
    if samples == 0 || samples >= n {
        return src.count_with_neighbor_within(dst, tau) as f64 / n as f64;
    }
    let tau2 = tau * tau;
    // Safety margin on the lower-bound shortcut so f32 rounding never flips a decision.
    let tau_lb = tau * (1.0 + 1e-5);
    let witness2 = 0.16 * tau2;
    let reach = PROBE_REACH * tau;
    let reach2 = reach * reach;
    let mut last_hit: Option<Point3<f32>> = None;
    let mut last_miss: Option<(Point3<f32>, f32)> = None;
    let mut count = 0usize;
    let all = src.points();
    let m = samples;
    for k in 0..m {
        let p = &all[((k as u128 * n as u128) / m as u128) as usize];
        if point_box_dist_sq(p, &bd) >= tau2 {
            continue;
        }
        if let Some(h) = last_hit {
            if (h - p).norm_squared() < tau2 {
                count += 1;
                continue;
            }
        }
        if let Some((m, d)) = last_miss {
            if d - (p - m).norm() >= tau_lb {
                continue;
            }
        }
        // Stop the search only at a witness well inside tau: a witness close to p is likely to
        // serve the next (nearby) point too, which keeps the shortcut above effective. The
        // search radius is bounded at PROBE_REACH·tau: beyond it only a lower bound is needed.
        match dst.probe(p, witness2, reach2) {
            Probe::Hit(q, _) => {
                count += 1;
                last_hit = Some(q);
            }
            Probe::Nearest(q, d2) if d2 < tau2 => {
                count += 1;
                last_hit = Some(q);
            }
            Probe::Nearest(_, d2) => last_miss = Some((*p, d2.sqrt())),
            Probe::Beyond => last_miss = Some((*p, reach)),
        }
    }
    count as f64 / m as f64
}

fn point_box_dist_sq(p: &Point3<f32>, b: &([f32; 3], [f32; 3])) -> f32 {
    let mut d = 0.0;
    for k in 0..3 {
        let v = (b.0[k] - p[k]).max(0.0).max(p[k] - b.1[k]);
        d += v * v;
    }
    d
}

fn box_gap_sq(a: &([f32; 3], [f32; 3]), b: &([f32; 3], [f32; 3])) -> f64 {
    let mut d = 0.0;
    for k in 0..3 {
        let v = f64::from((a.0[k] - b.1[k]).max(b.0[k] - a.1[k]).max(0.0));
        d += v * v;
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Regular grid on z = 0 over `[x0, x1) × [0, 0.5)` with spacing 1 cm (so r = 1 cm exactly).
    fn strip(cat: &str, x0: f32, x1: f32) -> Fragment {
        let h = 0.01;
        let nx = ((x1 - x0) / h).round() as usize;
        let mut points = Vec::new();
        for ix in 0..nx {
            for iy in 0..50 {
                points.push(Point3::new(x0 + ix as f32 * h, iy as f32 * h, 0.0));
            }
        }
        Fragment {
            category: cat.into(),
            points,
        }
    }

    /// Points on a unit sphere with azimuth in `[a0, a1)` degrees (fragment of one object).
    fn sphere_arc(seed: u64, cat: &str, centre: [f32; 3], a0: f32, a1: f32, n: usize) -> Fragment {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut points = Vec::with_capacity(n);
        while points.len() < n {
            let z: f32 = rng.random_range(-1.0..1.0);
            let az: f32 = rng.random_range(a0..a1);
            let s = (1.0 - z * z).sqrt();
            let (sa, ca) = az.to_radians().sin_cos();
            points.push(Point3::new(
                centre[0] + s * ca,
                centre[1] + s * sa,
                centre[2] + z,
            ));
        }
        Fragment {
            category: cat.into(),
            points,
        }
    }

    #[test]
    fn radius_of_regular_grid_is_its_spacing() {
        let f = strip("a", 0.0, 0.5);
        let t = KdTree::new(&f.points).unwrap();
        assert!((mean_nn_distance(&t, 0) - 0.01).abs() < 1e-6);
        assert!((mean_nn_distance(&t, 100) - 0.01).abs() < 1e-6);
    }

    #[test]
    fn directed_overlap_matches_brute_force() {
        let a = sphere_arc(1, "x", [0.0; 3], 0.0, 200.0, 1500);
        let b = sphere_arc(2, "x", [0.3, 0.0, 0.0], 90.0, 300.0, 1200);
        let (ta, tb) = (
            KdTree::new(&a.points).unwrap(),
            KdTree::new(&b.points).unwrap(),
        );
        for tau in [0.01f32, 0.05, 0.2] {
            let brute = a
                .points
                .iter()
                .filter(|p| b.points.iter().any(|q| (*p - q).norm_squared() < tau * tau))
                .count() as f64
                / a.points.len() as f64;
            assert_eq!(directed_overlap(&ta, &tb, tau, 0), brute, "tau {tau}");
            assert!((directed_overlap(&ta, &tb, tau, 500) - brute).abs() < 0.05);
        }
    }

    #[test]
    fn fragments_of_one_object_merge() {
        let frags = vec![
            sphere_arc(1, "chair", [0.0; 3], 0.0, 180.0, 4000),
            sphere_arc(2, "chair", [0.0; 3], 72.0, 252.0, 4000),
            sphere_arc(3, "chair", [0.0; 3], 144.0, 324.0, 4000),
        ];
        let res = deduplicate(&frags, &DedupParams::default()).unwrap();
        assert_eq!(res.instance_ids, vec![0, 0, 0]);
        assert_eq!(res.num_instances, 1);
        let p01 = res.overlaps.iter().find(|p| (p.i, p.j) == (0, 1)).unwrap();
        // 108° of a 180° arc is shared: overlap ≈ 0.6 plus a thin tau-wide margin.
        assert!(p01.ov_ij > 0.55 && p01.ov_ij < 0.75, "{p01:?}");
    }

    #[test]
    fn nearby_same_category_objects_stay_apart() {
        // 2 cm gap: closer than tau = 3 cm, so the pair is examined, yet only a sliver overlaps.
        let frags = vec![strip("box", 0.0, 0.6), strip("box", 0.61, 1.2)];
        let res = deduplicate(&frags, &DedupParams::default()).unwrap();
        assert_eq!(res.instance_ids, vec![0, 1]);
        assert_eq!(res.overlaps.len(), 1);
        let p = res.overlaps[0];
        assert!(p.ov_ij > 0.0 && p.ov_ij < 0.1, "{p:?}");
        assert!(!p.merged);
        // Far apart: the bounding-box test prunes the pair entirely.
        let far = vec![strip("box", 0.0, 0.6), strip("box", 2.0, 2.6)];
        let res = deduplicate(&far, &DedupParams::default()).unwrap();
        assert!(res.overlaps.is_empty());
        assert_eq!(res.num_instances, 2);
    }

    #[test]
    fn different_categories_never_merge() {
        let a = strip("table", 0.0, 0.6);
        let mut b = a.clone();
        b.category = "chair".into();
        let res = deduplicate(&[a.clone(), b, a], &DedupParams::default()).unwrap();
        assert_eq!(res.instance_ids, vec![0, 1, 0]);
        assert!(res.overlaps.iter().all(|p| (p.i, p.j) == (0, 2)));
    }

    #[test]
    fn transitivity_through_union_find() {
        // A–B and B–C overlap by ~70%, A–C by ~40%: A and C join only through B.
        let frags = vec![
            strip("sofa", 0.0, 1.0),
            strip("lamp", 5.0, 5.5),
            strip("sofa", 0.3, 1.3),
            strip("sofa", 0.6, 1.6),
        ];
        let res = deduplicate(&frags, &DedupParams::default()).unwrap();
        assert_eq!(res.instance_ids, vec![0, 1, 0, 0]);
        let ac = res.overlaps.iter().find(|p| (p.i, p.j) == (0, 3)).unwrap();
        assert!(
            !ac.merged && ac.ov_ij < 0.5 && ac.ov_ji.unwrap() < 0.5,
            "{ac:?}"
        );
    }

    #[test]
    fn pair_tau_lets_a_dense_fragment_meet_a_sparse_one() {
        // Half a strip sampled at 2 mm (close-up) and the whole strip at 1 cm (from afar),
        // 5 mm apart: at its own tau (6 mm) a third of the dense points are near a sparse one,
        // at the pair's (3 cm) all are; the other way only half of the sparse points can be.
        let sparse = strip("cab", 0.0, 1.2);
        let dense = Fragment {
            category: "cab".into(),
            points: (0..300)
                .flat_map(|ix| {
                    (0..250).map(move |iy| Point3::new(ix as f32 * 0.002, iy as f32 * 0.002, 0.005))
                })
                .collect(),
        };
        let frags = vec![dense, sparse];
        let own = deduplicate(
            &frags,
            &DedupParams {
                overlap: 0.9,
                ..Default::default()
            },
        )
        .unwrap();
        let pair = deduplicate(
            &frags,
            &DedupParams {
                overlap: 0.9,
                pair_tau: true,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(own.num_instances, 2, "{:?}", own.overlaps);
        assert_eq!(pair.num_instances, 1, "{:?}", pair.overlaps);
    }

    #[test]
    fn image_links_override_and_constrain_the_overlap() {
        // A–B and B–C overlap by ~70%: alone they chain into one instance.
        let frags = vec![
            strip("book", 0.0, 1.0),
            strip("book", 0.3, 1.3),
            strip("book", 0.6, 1.6),
            strip("book", 5.0, 5.5),
        ];
        let chained = deduplicate(&frags, &DedupParams::default()).unwrap();
        assert_eq!(chained.instance_ids, vec![0, 0, 0, 1]);
        // A and C were seen as two masks in one frame: B joins one of them (the stronger
        // overlap), never both.
        let res =
            deduplicate_linked(&frags, &DedupParams::default(), &[(0, 2, Link::Distinct)]).unwrap();
        let ids = &res.instance_ids;
        assert_ne!(ids[0], ids[2]);
        assert!(ids[1] == ids[0] || ids[1] == ids[2], "{ids:?}");
        assert_eq!(res.num_instances, 3);
        assert_eq!(res.refused.len(), 1);
        // Two far-apart fragments seen as one mask merge whatever the geometry says.
        let res =
            deduplicate_linked(&frags, &DedupParams::default(), &[(0, 3, Link::Same)]).unwrap();
        assert_eq!(res.instance_ids, vec![0, 0, 0, 0]);
        // Out-of-range links are ignored.
        let res =
            deduplicate_linked(&frags, &DedupParams::default(), &[(0, 9, Link::Distinct)]).unwrap();
        assert_eq!(res.instance_ids, chained.instance_ids);
    }

    /// The paper's rule spelled out: every same-category pair's overlap, then strongest-first
    /// merges that never join two `Distinct` fragments (what `deduplicate_linked` must equal,
    /// however many pairs it skips).
    fn every_pair_reference(
        frags: &[Fragment],
        p: &DedupParams,
        links: &[(usize, usize, Link)],
    ) -> Vec<usize> {
        let trees: Vec<KdTree> = frags
            .iter()
            .map(|f| KdTree::new(&f.points).unwrap())
            .collect();
        let taus: Vec<f64> = trees
            .iter()
            .map(|t| p.tau_scale * mean_nn_distance(t, p.radius_samples))
            .collect();
        let mut order: Vec<(f64, usize, usize)> = links
            .iter()
            .filter(|l| l.2 == Link::Same)
            .map(|l| (f64::INFINITY, l.0, l.1))
            .collect();
        for i in 0..frags.len() {
            for j in i + 1..frags.len() {
                if frags[i].category != frags[j].category {
                    continue;
                }
                let tau = |a: usize| {
                    if p.pair_tau {
                        taus[i].max(taus[j])
                    } else {
                        taus[a]
                    }
                };
                let a = directed_overlap(&trees[i], &trees[j], tau(i) as f32, 0);
                let b = directed_overlap(&trees[j], &trees[i], tau(j) as f32, 0);
                if a.max(b) > p.overlap {
                    // The same weight the implementation sorts by: ov(j→i) only when needed.
                    let w = if a > p.overlap { a } else { a.max(b) };
                    order.push((w, i, j));
                }
            }
        }
        order.sort_by(|a, b| b.0.total_cmp(&a.0).then((a.1, a.2).cmp(&(b.1, b.2))));
        let distinct: Vec<(usize, usize)> = links
            .iter()
            .filter(|l| l.2 == Link::Distinct)
            .map(|l| (l.0, l.1))
            .collect();
        let mut set: Vec<usize> = (0..frags.len()).collect();
        for (_, i, j) in order {
            let (si, sj) = (set[i], set[j]);
            if si == sj {
                continue;
            }
            let blocked = distinct
                .iter()
                .any(|&(a, b)| (set[a] == si && set[b] == sj) || (set[a] == sj && set[b] == si));
            if !blocked {
                for s in set.iter_mut() {
                    if *s == sj {
                        *s = si;
                    }
                }
            }
        }
        let mut label = std::collections::HashMap::new();
        set.iter()
            .map(|s| {
                let next = label.len();
                *label.entry(*s).or_insert(next)
            })
            .collect()
    }

    #[test]
    fn skipping_joined_pairs_changes_no_instance() {
        // Four chairs, two of them 30 cm apart (their fragments chain across), each seen as 40
        // overlapping arcs, and a lamp: 161 fragments, thousands of pairs, most inside one
        // chair. Links: the touching chairs seen apart in a frame (a conflict to resolve in
        // the strongest-first order), two arcs of one chair seen as one mask.
        let mut frags = Vec::new();
        let mut owner = Vec::new();
        for (c, centre) in [
            [0.0, 0.0, 0.0],
            [0.3, 0.0, 0.0],
            [6.0, 0.0, 0.0],
            [0.0, 6.0, 0.0],
        ]
        .into_iter()
        .enumerate()
        {
            for k in 0..40 {
                let a0 = (k * 37 % 360) as f32;
                frags.push(sphere_arc(
                    k as u64 + 100 * c as u64,
                    "chair",
                    centre,
                    a0,
                    a0 + 120.0,
                    300,
                ));
                owner.push(c);
            }
        }
        frags.push(sphere_arc(7, "lamp", [0.0, 0.0, 0.0], 0.0, 360.0, 500));
        owner.push(9);
        let links = vec![
            (3, 45, Link::Distinct),
            (0, 39, Link::Same),
            (80, 121, Link::Distinct),
        ];
        for pair_tau in [false, true] {
            let p = DedupParams {
                pair_tau,
                ..DedupParams::default()
            };
            for l in [&[][..], &links[..]] {
                let got = deduplicate_linked(&frags, &p, l).unwrap();
                assert_eq!(
                    got.instance_ids,
                    every_pair_reference(&frags, &p, l),
                    "pair_tau {pair_tau}"
                );
                // The Distinct link between the two near chairs had to be resolved.
                assert_eq!(got.refused.is_empty(), l.is_empty(), "{:?}", got.refused);
                // The skip is real: far fewer pairs than the 12 720 same-category ones.
                assert!(got.overlaps.len() < 6000, "{}", got.overlaps.len());
            }
        }
        // Far-apart chairs never merge; arcs of one chair always do.
        let got = deduplicate_linked(&frags, &DedupParams::default(), &links).unwrap();
        for a in 0..frags.len() {
            for b in 0..frags.len() {
                if owner[a] >= 2 && owner[b] != owner[a] {
                    assert_ne!(got.instance_ids[a], got.instance_ids[b]);
                }
            }
        }
    }

    #[test]
    fn edge_cases() {
        let empty = Fragment {
            category: "a".into(),
            points: vec![],
        };
        let single = Fragment {
            category: "a".into(),
            points: vec![Point3::new(0.0, 0.0, 0.0)],
        };
        let res = deduplicate(
            &[empty, single, strip("a", 0.0, 0.2)],
            &DedupParams::default(),
        )
        .unwrap();
        assert_eq!(res.radii[0], 0.0);
        assert_eq!(res.radii[1], 0.0);
        // The grid strip contains the single point, so ov(strip→single) is tiny but the single
        // point's own overlap is 0 (tau = 0): no merge.
        assert_eq!(res.num_instances, 3);
        assert!(deduplicate(&[], &DedupParams::default())
            .unwrap()
            .instance_ids
            .is_empty());
        let bad = DedupParams {
            overlap: 1.5,
            ..Default::default()
        };
        assert!(deduplicate(&[], &bad).is_err());
        let nan = Fragment {
            category: "a".into(),
            points: vec![Point3::new(f32::NAN, 0.0, 0.0)],
        };
        assert!(matches!(
            deduplicate(&[nan], &DedupParams::default()),
            Err(GeomError::NonFinite(_))
        ));
    }
}
