//! Textual metrics: category recall, instance precision/recall/F1, and the discovery-ablation
//! measures SRR and DGR (paper Tables 1 and 2).
//!
//! Labels are compared after [`normalise`] (case, `_`/`-` and repeated spaces folded) because
//! the exporter's file names sanitise labels and VLMs vary capitalisation; a predicted label
//! names a ground-truth category when it equals the category label or one of its synonyms.
//! Nothing fuzzier (embeddings, substrings) is used: "desk lamp" must not match "desk".

use nalgebra::Point3;
use ras_geometry::assignment::hungarian;
use ras_geometry::union_find::UnionFind;
use serde::Serialize;

use crate::error::EvalError;

/// Lower-case, `_` and `-` as spaces, whitespace collapsed, trimmed.
pub fn normalise(label: &str) -> String {
    label
        .to_lowercase()
        .replace(['_', '-'], " ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// A ground-truth category: its label and every synonym any of its instances lists.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GtCategory {
    /// Ground-truth label (the first instance's spelling).
    pub label: String,
    /// Synonyms of its instances, deduplicated after normalising.
    pub synonyms: Vec<String>,
}

impl GtCategory {
    /// Whether `name` (any case / separator) names this category.
    pub fn named_by(&self, name: &str) -> bool {
        let n = normalise(name);
        normalise(&self.label) == n || self.synonyms.iter().any(|s| normalise(s) == n)
    }
}

/// Groups `(label, synonyms)` of ground-truth instances into categories by normalised label,
/// in first-seen order.
pub fn gt_categories<'a>(
    objects: impl IntoIterator<Item = (&'a str, &'a [String])>,
) -> Vec<GtCategory> {
    let mut out: Vec<GtCategory> = Vec::new();
    for (label, syn) in objects {
        let key = normalise(label);
        let cat = match out.iter_mut().position(|c| normalise(&c.label) == key) {
            Some(i) => &mut out[i],
            None => {
                out.push(GtCategory {
                    label: label.to_string(),
                    synonyms: Vec::new(),
                });
                out.last_mut().expect("just pushed")
            }
        };
        for s in syn {
            if !cat.synonyms.iter().any(|t| normalise(t) == normalise(s)) {
                cat.synonyms.push(s.clone());
            }
        }
    }
    out
}

/// Category recall (Rec): the fraction of ground-truth categories named by at least one of
/// `names`. Returns `(recall, found labels, missed labels)`; recall is 1 for an empty ground
/// truth (nothing to find).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CategoryRecall {
    /// Share of ground-truth categories found (1 for an empty ground truth).
    pub recall: f64,
    /// Labels of the categories found, in ground-truth order.
    pub found: Vec<String>,
    /// Labels of the categories missed, in ground-truth order.
    pub missed: Vec<String>,
}

/// Category recall (Rec) of `names` against the ground-truth categories (see [`CategoryRecall`]).
pub fn category_recall(names: &[String], cats: &[GtCategory]) -> CategoryRecall {
    let (found, missed): (Vec<&GtCategory>, Vec<&GtCategory>) = cats
        .iter()
        .partition(|c| names.iter().any(|n| c.named_by(n)));
    let recall = if cats.is_empty() {
        1.0
    } else {
        found.len() as f64 / cats.len() as f64
    };
    CategoryRecall {
        recall,
        found: found.iter().map(|c| c.label.clone()).collect(),
        missed: missed.iter().map(|c| c.label.clone()).collect(),
    }
}

/// A ground-truth instance as matching sees it.
#[derive(Clone, Debug)]
pub struct GtInstance {
    /// Ground-truth label.
    pub label: String,
    /// Its synonyms (a predicted label may name any of them).
    pub synonyms: Vec<String>,
    /// World-frame bbox centre (metres).
    pub centre: Point3<f64>,
    /// Half the diagonal of the world bbox: bigger objects tolerate bigger centre errors.
    pub half_diagonal: f64,
}

/// A predicted instance as matching sees it (centre already in the ground-truth frame).
#[derive(Clone, Debug)]
pub struct PredInstance {
    /// The prediction's label.
    pub label: String,
    /// Bbox centre mapped into the ground-truth world (metres).
    pub centre: Point3<f64>,
}

/// One accepted predicted ↔ ground-truth pair.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct InstancePair {
    /// Index into the predicted instances.
    pub pred: usize,
    /// Index into the ground-truth instances.
    pub gt: usize,
    /// Centre distance (metres).
    pub distance: f64,
}

/// Whether a predicted label may match a ground-truth instance.
pub fn label_compatible(pred: &str, gt: &GtInstance) -> bool {
    let n = normalise(pred);
    normalise(&gt.label) == n || gt.synonyms.iter().any(|s| normalise(s) == n)
}

/// Optimal one-to-one matching (Hungarian on centre distance) among label-compatible pairs
/// whose centre distance is below `max(min_threshold, half diagonal of the GT bbox)`; pass
/// `f64::INFINITY` as `min_threshold` to accept any label-compatible pair.
///
/// The objective is lexicographic: as many allowed pairs as possible, then the smallest total
/// distance. Why Hungarian and not greedy: greedy nearest-first matching depends on the
/// visiting order and can steal a neighbour's partner, lowering F1 for no fault of the
/// prediction.
///
/// Why per component: no allowed pair joins two connected components of the bipartite graph
/// of allowed pairs, so the optimum is the union of each component's optimum. Components are
/// small (one label, one neighbourhood), which keeps matching near linear in the number of
/// objects instead of the cubic cost of one dense matrix.
pub fn match_instances(
    pred: &[PredInstance],
    gt: &[GtInstance],
    min_threshold: f64,
) -> Result<Vec<InstancePair>, EvalError> {
    if pred.is_empty() || gt.is_empty() {
        return Ok(Vec::new());
    }
    // Labels normalised once (not per pair).
    let gt_names: Vec<Vec<String>> = gt
        .iter()
        .map(|g| {
            std::iter::once(&g.label)
                .chain(&g.synonyms)
                .map(|l| normalise(l))
                .collect()
        })
        .collect();
    let mut by_name: std::collections::HashMap<&str, Vec<usize>> = Default::default();
    for (j, names) in gt_names.iter().enumerate() {
        for n in names {
            let v = by_name.entry(n.as_str()).or_default();
            if v.last() != Some(&j) {
                v.push(j);
            }
        }
    }
    // Allowed edges (pred, gt, distance).
    let mut edges: Vec<(usize, usize, f64)> = Vec::new();
    for (i, p) in pred.iter().enumerate() {
        let Some(cands) = by_name.get(normalise(&p.label).as_str()) else {
            continue;
        };
        for &j in cands {
            let g = &gt[j];
            let d = (p.centre - g.centre).norm();
            if d.is_finite() && d < min_threshold.max(g.half_diagonal) {
                edges.push((i, j, d));
            }
        }
    }
    // Connected components (union-find over pred rows 0..n and GT columns n..n+m).
    let n = pred.len();
    let mut uf = UnionFind::new(n + gt.len());
    for &(i, j, _) in &edges {
        uf.union(i, n + j);
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<(usize, usize, f64)>> =
        Default::default();
    for &e in &edges {
        groups
            .entry(uf.find(e.0).expect("row index in range"))
            .or_default()
            .push(e);
    }
    let mut out = Vec::new();
    for es in groups.values() {
        let mut rows: Vec<usize> = es.iter().map(|e| e.0).collect();
        let mut cols: Vec<usize> = es.iter().map(|e| e.1).collect();
        rows.sort_unstable();
        rows.dedup();
        cols.sort_unstable();
        cols.dedup();
        let (r, c) = (rows.len(), cols.len());
        let max_allowed = es.iter().map(|e| e.2).fold(0.0f64, f64::max);
        // Forbidden pairs cost more than any sum of allowed ones, so the optimum never trades
        // an allowed pair for them; they are dropped afterwards.
        let forbidden = (max_allowed + 1.0) * (r + c) as f64 * 10.0;
        let mut cost = vec![forbidden; r * c];
        let mut allowed = vec![f64::NAN; r * c];
        for &(i, j, d) in es {
            let (a, b) = (
                rows.binary_search(&i).expect("row of an edge"),
                cols.binary_search(&j).expect("column of an edge"),
            );
            cost[a * c + b] = d;
            allowed[a * c + b] = d;
        }
        let asg = hungarian(&cost, r, c)?;
        for (a, b) in asg.pairs {
            let d = allowed[a * c + b];
            if d.is_finite() {
                out.push(InstancePair {
                    pred: rows[a],
                    gt: cols[b],
                    distance: d,
                });
            }
        }
    }
    out.sort_by_key(|p| p.pred);
    Ok(out)
}

/// Instance precision / recall / F1 from match counts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct InstanceScores {
    /// Accepted one-to-one matches.
    pub matched: usize,
    /// Predicted instances.
    pub predicted: usize,
    /// Ground-truth instances.
    pub ground_truth: usize,
    /// `matched / predicted` (0 for no predictions).
    pub precision: f64,
    /// `matched / ground_truth` (0 for an empty ground truth).
    pub recall: f64,
    /// Harmonic mean of precision and recall (0 when both are 0).
    pub f1: f64,
}

impl InstanceScores {
    /// The scores of `matched` matches among `predicted` and `ground_truth` instances.
    pub fn new(matched: usize, predicted: usize, ground_truth: usize) -> Self {
        let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        let precision = ratio(matched, predicted);
        let recall = ratio(matched, ground_truth);
        let f1 = if precision + recall > 0.0 {
            2.0 * precision * recall / (precision + recall)
        } else {
            0.0
        };
        InstanceScores {
            matched,
            predicted,
            ground_truth,
            precision,
            recall,
            f1,
        }
    }
}

/// Discovery-ablation measures of a category list (paper Table 2).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DiscoveryScores {
    /// Where the names came from: a categories file, the caller, or the object labels.
    pub source: String,
    /// Names in the list.
    pub names: usize,
    /// Concepts after collapsing synonyms of one GT category (and exact repeats).
    pub distinct_concepts: usize,
    /// Rec of this list.
    pub recall: f64,
    /// Semantic redundancy rate: `(names - distinct_concepts) / names`; 0 for no names.
    pub srr: f64,
    /// Discovery gain ratio: `distinct_concepts / GT categories` (see [`discovery`]).
    pub dgr: f64,
    /// VLM queries made, when the categories output recorded them.
    pub queries: Option<u64>,
    /// `distinct_concepts / queries`, when queries are known.
    pub concepts_per_query: Option<f64>,
}

/// SRR and DGR of a list of discovered category names.
///
/// The paper does not define either formula. SRR follows its wording ("semantic redundancy"):
/// a name is redundant when an earlier name already denotes the same concept — the same GT
/// category (label or synonym), or, for names outside the GT vocabulary, the same normalised
/// string. DGR is defined here as distinct concepts / GT categories: it exceeds 1 when the
/// open-vocabulary discovery names more salient kinds of thing than the benchmark annotates,
/// ignores duplicates (so it cannot be gamed by synonyms), and reproduces the ordering of the
/// paper's Table 2 (Global < Single Frame ≈ Ours). Queries are reported beside it because
/// "gain per query" is the other natural reading.
pub fn discovery(
    names: &[String],
    cats: &[GtCategory],
    source: &str,
    queries: Option<u64>,
) -> DiscoveryScores {
    let mut concepts: Vec<String> = Vec::new();
    for n in names {
        let key = match cats.iter().position(|c| c.named_by(n)) {
            Some(i) => format!("gt:{i}"),
            None => format!("name:{}", normalise(n)),
        };
        if !concepts.contains(&key) {
            concepts.push(key);
        }
    }
    let distinct = concepts.len();
    let srr = if names.is_empty() {
        0.0
    } else {
        (names.len() - distinct) as f64 / names.len() as f64
    };
    let dgr = if cats.is_empty() {
        0.0
    } else {
        distinct as f64 / cats.len() as f64
    };
    DiscoveryScores {
        source: source.to_string(),
        names: names.len(),
        distinct_concepts: distinct,
        recall: category_recall(names, cats).recall,
        srr,
        dgr,
        queries,
        concepts_per_query: queries
            .filter(|&q| q > 0)
            .map(|q| distinct as f64 / q as f64),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gt(label: &str, syn: &[&str], x: f64) -> GtInstance {
        GtInstance {
            label: label.into(),
            synonyms: syn.iter().map(|s| s.to_string()).collect(),
            centre: Point3::new(x, 0.0, 0.0),
            half_diagonal: 0.3,
        }
    }

    fn pred(label: &str, x: f64) -> PredInstance {
        PredInstance {
            label: label.into(),
            centre: Point3::new(x, 0.0, 0.0),
        }
    }

    #[test]
    fn normalisation_folds_case_and_separators() {
        assert_eq!(normalise("  Table_Lamp "), "table lamp");
        assert_eq!(normalise("work-desk"), "work desk");
    }

    #[test]
    fn crafted_prediction_gives_exact_f1() {
        // GT: desk, chair, lamp, book. Prediction: desk (synonym), chair, "sofa" where the lamp
        // is (wrong label), book missing. 2 matches, 3 predicted, 4 GT:
        // P = 2/3, R = 1/2, F1 = 2PR/(P+R) = (2/3)/(7/6) = 4/7.
        let g = vec![
            gt("desk", &["work desk"], 0.0),
            gt("chair", &[], 2.0),
            gt("table lamp", &["desk lamp"], 4.0),
            gt("book", &[], 6.0),
        ];
        let p = vec![
            pred("Work_Desk", 0.1),
            pred("chair", 2.2),
            pred("sofa", 4.0),
        ];
        let m = match_instances(&p, &g, 0.5).unwrap();
        assert_eq!(m.len(), 2);
        let s = InstanceScores::new(m.len(), p.len(), g.len());
        assert!((s.f1 - 4.0 / 7.0).abs() < 1e-12, "{s:?}");
        // Too far away (1 m > max(0.5, 0.3)) does not match even with the right label.
        let far = match_instances(&[pred("chair", 3.0)], &g, 0.5).unwrap();
        assert!(far.is_empty());
    }

    #[test]
    fn hungarian_beats_greedy() {
        // Greedy would give p0 (x = 0.45) to g1 (x = 0.5, distance 0.05) and leave p1 (x = 0.9)
        // unmatched (0.9 from g0); the optimum matches both.
        let g = vec![gt("chair", &[], 0.0), gt("chair", &[], 0.5)];
        let p = vec![pred("chair", 0.45), pred("chair", 0.9)];
        let m = match_instances(&p, &g, 0.5).unwrap();
        assert_eq!(m.len(), 2);
    }

    #[test]
    fn recall_srr_dgr_known_values() {
        let syn = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let (s1, s2, s3) = (syn(&["couch"]), syn(&[]), syn(&["desk lamp"]));
        let cats = gt_categories([
            ("sofa", s1.as_slice()),
            ("table", s2.as_slice()),
            ("lamp", s3.as_slice()),
            ("sofa", s2.as_slice()),
        ]);
        assert_eq!(cats.len(), 3);
        let names = syn(&["Sofa", "couch", "lamp", "plant"]);
        let r = category_recall(&names, &cats);
        assert!((r.recall - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(r.missed, vec!["table".to_string()]);
        // Concepts: sofa (x2: sofa, couch), lamp, plant -> 3 distinct of 4 names.
        let d = discovery(&names, &cats, "test", Some(6));
        assert_eq!(d.distinct_concepts, 3);
        assert!((d.srr - 0.25).abs() < 1e-12);
        assert!((d.dgr - 1.0).abs() < 1e-12);
        assert_eq!(d.concepts_per_query, Some(0.5));
    }
}
