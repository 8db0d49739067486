//! Paper-style tables of several reports: one row per graph (method / ablation), columns as in
//! the paper's Table 1 (Rec, F1, PSNR, SSIM, LPIPS, MUSIQ, CD, F, NC) plus the discovery
//! columns of Table 2 (SRR, DGR), physical plausibility (largest floating gap over all
//! objects, the largest tip in the settle test, deepest interpenetration, largest settle-test
//! displacement, the share of objects moving more than 1 cm and the 90th percentile of the
//! per-object displacements, in rapier with colliders from
//! the posed meshes and in MuJoCo on the `sim/` export; the refinement stage's purpose, which
//! the paper shows only in figures) and run time. Rec, F1, F and NC are percentages like the
//! paper; CD is in metres (aligned scene Chamfer); missing values print as `-` (Markdown) or an
//! empty cell (CSV).

use crate::report::EvalReport;

/// Columns after the graph name.
const N: usize = 21;

const HEADER: [&str; N + 1] = [
    "Graph",
    "Rec",
    "F1",
    "PSNR",
    "SSIM",
    "LPIPS",
    "MUSIQ",
    "CD",
    "F",
    "NC",
    "SRR",
    "DGR",
    "Gap (mm)",
    // Largest tip (rotation of the up direction) in the rapier settle test (settle.rs).
    "Tip (°)",
    "Pen (mm)",
    "Settle (mm)",
    "Moved (%)",
    // 90th percentile of the per-object settle displacements (nearest rank): issue 18's goal
    // is 2 cm on 90% of objects, which the largest displacement alone cannot show.
    "Settle p90 (mm)",
    // Largest displacement of the `sim/` export in MuJoCo (mujoco.rs), beside rapier's.
    "MuJoCo settle (mm)",
    "MuJoCo moved (%)",
    "MuJoCo tip (°)",
    "Time (s)",
];

/// Decimal places per column (Rec..Time).
const DECIMALS: [usize; N] = [
    2, 2, 2, 3, 3, 2, 3, 2, 2, 2, 3, 1, 2, 1, 1, 1, 1, 1, 1, 2, 1,
];

/// The numbers of one report's row, in table units (percentages as 0–100).
fn values(r: &EvalReport) -> [Option<f64>; N] {
    let pct = |v: f64| Some(100.0 * v);
    let g = &r.geometric.scene.aligned;
    [
        pct(r.textual.category_recall),
        pct(r.textual.instances.f1),
        r.visual.psnr,
        r.visual.ssim,
        r.visual.lpips,
        r.visual.musiq,
        Some(g.chamfer),
        pct(g.fscore),
        pct(g.normal_consistency),
        Some(r.textual.discovery.srr),
        Some(r.textual.discovery.dgr),
        Some(1000.0 * r.physical.floating_gap.max),
        r.physical
            .settle
            .available
            .then_some(r.physical.settle.tip_degrees.max),
        Some(1000.0 * r.physical.interpenetration_per_object.max),
        r.physical
            .settle
            .available
            .then_some(1000.0 * r.physical.settle.displacement.max),
        r.physical
            .settle
            .available
            .then_some(100.0 * r.physical.settle.moved_share),
        r.physical
            .settle
            .available
            .then(|| settle_p90(&r.physical.settle))
            .flatten()
            .map(|d| 1000.0 * d),
        r.mujoco
            .prediction
            .as_ref()
            .map(|m| 1000.0 * m.max_displacement),
        r.mujoco
            .prediction
            .as_ref()
            .and_then(|m| m.moved_share)
            .map(|v| 100.0 * v),
        r.mujoco.prediction.as_ref().map(|m| m.max_tilt_degrees),
        r.timings.as_ref().map(|t| t.total_seconds),
    ]
}

/// The 90th percentile (nearest rank) of the settle test's per-object displacements; `None`
/// with no dynamic object.
fn settle_p90(s: &crate::physical::SettleReport) -> Option<f64> {
    let mut d: Vec<f64> = s.objects.iter().map(|o| o.displacement).collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    let rank = (0.9 * d.len() as f64).ceil() as usize;
    Some(d[rank.clamp(1, d.len()) - 1])
}

/// Column means over several reports (one graph on several scenes). A column is missing in the
/// mean when it is missing in any report, so a mean never silently covers fewer scenes.
fn mean_values(reports: &[EvalReport]) -> [Option<f64>; N] {
    let mut out = [None; N];
    if reports.is_empty() {
        return out;
    }
    let all: Vec<[Option<f64>; N]> = reports.iter().map(values).collect();
    for (k, o) in out.iter_mut().enumerate() {
        let col: Option<Vec<f64>> = all.iter().map(|v| v[k]).collect();
        *o = col.map(|c| c.iter().sum::<f64>() / c.len() as f64);
    }
    out
}

/// Two-sided 95% Student t quantiles `t(0.975, df)` for df = 1..=30 (standard table values);
/// beyond 30 degrees of freedom the normal quantile 1.96 is within 2%.
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
];

/// Half-width of the 95% confidence interval of the mean of `x` (Student t, sample standard
/// deviation); `None` for fewer than two values, where no interval exists.
pub fn ci95_half_width(x: &[f64]) -> Option<f64> {
    let n = x.len();
    if n < 2 {
        return None;
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let t = T975.get(n - 2).copied().unwrap_or(1.96);
    Some(t * (var / n as f64).sqrt())
}

/// Column 95% CI half-widths over several reports; missing where any report lacks the value
/// (as [`mean_values`]) or there is one report.
fn ci_values(reports: &[EvalReport]) -> [Option<f64>; N] {
    let mut out = [None; N];
    let all: Vec<[Option<f64>; N]> = reports.iter().map(values).collect();
    for (k, o) in out.iter_mut().enumerate() {
        let col: Option<Vec<f64>> = all.iter().map(|v| v[k]).collect();
        *o = col.and_then(|c| ci95_half_width(&c));
    }
    out
}

fn cells(v: &[Option<f64>; N]) -> [Option<String>; N] {
    let mut out: [Option<String>; N] = Default::default();
    for (k, o) in out.iter_mut().enumerate() {
        let d = DECIMALS[k];
        *o = v[k].map(|x| format!("{x:.d$}"));
    }
    out
}

fn markdown(rows: &[(String, [Option<f64>; N])]) -> String {
    let mut out = format!("| {} |\n|", HEADER.join(" | "));
    out.push_str(&" --- |".repeat(HEADER.len()));
    out.push('\n');
    for (name, v) in rows {
        let c: Vec<String> = cells(v)
            .into_iter()
            .map(|v| v.unwrap_or_else(|| "-".into()))
            .collect();
        out.push_str(&format!(
            "| {} | {} |\n",
            name.replace('|', "\\|"),
            c.join(" | ")
        ));
    }
    out
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn csv(rows: &[(String, [Option<f64>; N])]) -> String {
    let mut out = HEADER.join(",");
    out.push('\n');
    for (name, v) in rows {
        let c: Vec<String> = cells(v)
            .into_iter()
            .map(|v| v.unwrap_or_default())
            .collect();
        out.push_str(&format!("{},{}\n", csv_field(name), c.join(",")));
    }
    out
}

fn single(rows: &[(String, EvalReport)]) -> Vec<(String, [Option<f64>; N])> {
    rows.iter().map(|(n, r)| (n.clone(), values(r))).collect()
}

fn means(groups: &[(String, Vec<EvalReport>)]) -> Vec<(String, [Option<f64>; N])> {
    groups
        .iter()
        .map(|(n, rs)| (n.clone(), mean_values(rs)))
        .collect()
}

/// A GitHub-flavoured Markdown table, one row per `(graph name, report)`.
pub fn markdown_table(rows: &[(String, EvalReport)]) -> String {
    markdown(&single(rows))
}

/// The same table as CSV (header row first).
pub fn csv_table(rows: &[(String, EvalReport)]) -> String {
    csv(&single(rows))
}

/// One row per graph, each cell the mean over that graph's reports (one per scene), like the
/// paper's tables, which average over the benchmark's scenes.
pub fn markdown_table_mean(groups: &[(String, Vec<EvalReport>)]) -> String {
    markdown(&means(groups))
}

/// [`markdown_table_mean`] as CSV.
pub fn csv_table_mean(groups: &[(String, Vec<EvalReport>)]) -> String {
    csv(&means(groups))
}

/// Like [`markdown_table_mean`], each cell `mean ± h` where `[mean − h, mean + h]` is the 95%
/// confidence interval of the mean over the graph's scenes (Student t with n − 1 degrees of
/// freedom), and a final column `n` (scenes per row). With one scene a cell is the mean alone.
/// Why: the scenes are random draws of a preset, so a difference between two rows smaller
/// than their intervals is not evidence that one graph is better.
pub fn markdown_table_ci(groups: &[(String, Vec<EvalReport>)]) -> String {
    let mut out = format!("| {} | n |\n|", HEADER.join(" | "));
    out.push_str(&" --- |".repeat(HEADER.len() + 1));
    out.push('\n');
    for (name, reports) in groups {
        let m = mean_values(reports);
        let h = ci_values(reports);
        let c: Vec<String> = (0..N)
            .map(|k| {
                let d = DECIMALS[k];
                match (m[k], h[k]) {
                    (Some(m), Some(h)) => format!("{m:.d$} ± {h:.d$}"),
                    (Some(m), None) => format!("{m:.d$}"),
                    (None, _) => "-".into(),
                }
            })
            .collect();
        out.push_str(&format!(
            "| {} | {} | {} |\n",
            name.replace('|', "\\|"),
            c.join(" | "),
            reports.len()
        ));
    }
    out
}

/// Which way each column improves (Rec..Time): `Some(true)` higher is better, `Some(false)`
/// lower is better, `None` no direction. From the paper's arrows (Tables 1, 2: Rec, F1, PSNR,
/// SSIM, MUSIQ, F, NC, DGR up; LPIPS, CD, SRR, Time down) and, for the physical columns (rapier's
/// and MuJoCo's alike: a sim-ready scene must settle in the simulator users load), the
/// refinement stage's purpose.
const HIGHER_IS_BETTER: [Option<bool>; N] = [
    Some(true),
    Some(true),
    Some(true),
    Some(true),
    Some(false),
    Some(true),
    Some(false),
    Some(true),
    Some(true),
    Some(false),
    Some(true),
    Some(false),
    Some(false),
    Some(false),
    Some(false),
    Some(false),
    Some(false),
    Some(false),
    Some(false),
    Some(false),
    Some(false),
];

/// Each graph against the first (the reference row), scene by scene: every cell is the mean
/// of the per-scene difference `graph − reference` ± its 95% CI (Student t over the paired
/// differences), marked `worse` or `better` when the interval excludes 0 in that direction.
///
/// Why paired: the scenes of a preset differ far more from each other than two graphs differ
/// on one scene, so the per-graph intervals of [`markdown_table_ci`] overlap even when a graph
/// loses on every scene; the difference on the same scene removes the scene's own spread.
/// Rows need the same scenes in the same order as the reference (as `ras bench run` makes
/// them); a graph with another count of scenes gets a row saying so instead of numbers.
pub fn markdown_table_paired(groups: &[(String, Vec<EvalReport>)]) -> String {
    let rows: Vec<(String, Vec<[Option<f64>; N]>)> = groups
        .iter()
        .map(|(n, rs)| (n.clone(), rs.iter().map(values).collect()))
        .collect();
    paired(&rows)
}

/// The verdict of one paired cell: the 95% interval of the mean difference excludes 0.
fn verdict(k: usize, m: f64, h: f64) -> Option<&'static str> {
    let up = HIGHER_IS_BETTER[k]?;
    if m - h > 0.0 {
        Some(if up { "better" } else { "worse" })
    } else if m + h < 0.0 {
        Some(if up { "worse" } else { "better" })
    } else {
        None
    }
}

/// Column `k` of `all − base`, scene by scene: (mean, 95% half-width, verdict); `None` where a
/// scene lacks the value (a mean never silently covers fewer scenes).
fn paired_cell(
    all: &[[Option<f64>; N]],
    base: &[[Option<f64>; N]],
    k: usize,
) -> Option<(f64, Option<f64>, Option<&'static str>)> {
    let d: Vec<f64> = all
        .iter()
        .zip(base)
        .map(|(v, b)| Some(v[k]? - b[k]?))
        .collect::<Option<_>>()?;
    if d.is_empty() {
        return None;
    }
    let m = d.iter().sum::<f64>() / d.len() as f64;
    let h = ci95_half_width(&d);
    Some((m, h, h.and_then(|h| verdict(k, m, h))))
}

fn paired(groups: &[(String, Vec<[Option<f64>; N]>)]) -> String {
    let mut out = format!("| {} | n |\n|", HEADER.join(" | "));
    out.push_str(&" --- |".repeat(HEADER.len() + 1));
    out.push('\n');
    let Some((_, base)) = groups.first() else {
        return out;
    };
    for (name, all) in &groups[1..] {
        let name = name.replace('|', "\\|");
        if all.len() != base.len() {
            out.push_str(&format!(
                "| {name} | not paired: {} scenes vs the reference's {} |{}\n",
                all.len(),
                base.len(),
                " |".repeat(N)
            ));
            continue;
        }
        let c: Vec<String> = (0..N)
            .map(|k| {
                let dec = DECIMALS[k];
                match paired_cell(all, base, k) {
                    None => "-".into(),
                    Some((m, None, _)) => format!("{m:+.dec$}"),
                    Some((m, Some(h), v)) => {
                        let v = v.map(|v| format!(" {v}")).unwrap_or_default();
                        format!("{m:+.dec$} ± {h:.dec$}{v}")
                    }
                }
            })
            .collect();
        out.push_str(&format!("| {name} | {} | {} |\n", c.join(" | "), all.len()));
    }
    out
}

/// One cell of the paired comparison (`paired.json`, schema `ras.paired/1`): `graph − reference`
/// on column `metric` (the table's header, in its units), mean over `n` scenes ± `ci95` (the 95%
/// Student t half-width; absent for one scene), and `verdict` `"worse"` / `"better"` where that
/// interval excludes 0 in the column's direction (absent otherwise, or where the column has none).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairedDifference {
    /// Graph (table row) compared with the reference.
    pub graph: String,
    /// Column header, as in the table.
    pub metric: String,
    /// Mean of `graph − reference` over the paired scenes, in the column's units.
    pub mean: f64,
    /// 95% Student t half-width of `mean`; absent for one scene.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ci95: Option<f64>,
    /// Number of paired scenes.
    pub n: usize,
    /// `"worse"` / `"better"` where the interval excludes 0 in the column's direction.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub verdict: Option<String>,
}

/// What [`markdown_table_paired`] prints, as data: every graph after the first against the
/// first, column by column. Graphs with another count of scenes than the reference and cells
/// a scene lacks are left out. Why: a test or a script asks "does this ablation lose beyond
/// the interval?" of these, not of a rendered table.
pub fn paired_differences(groups: &[(String, Vec<EvalReport>)]) -> Vec<PairedDifference> {
    let rows: Vec<(&str, Vec<[Option<f64>; N]>)> = groups
        .iter()
        .map(|(n, rs)| (n.as_str(), rs.iter().map(values).collect()))
        .collect();
    let Some((_, base)) = rows.first() else {
        return vec![];
    };
    let mut out = Vec::new();
    for (name, all) in rows.iter().skip(1) {
        if all.len() != base.len() {
            continue;
        }
        for k in 0..N {
            if let Some((mean, ci95, v)) = paired_cell(all, base, k) {
                out.push(PairedDifference {
                    graph: name.to_string(),
                    metric: HEADER[k + 1].to_string(),
                    mean,
                    ci95,
                    n: all.len(),
                    verdict: v.map(str::to_string),
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ci_half_width_matches_the_t_interval() {
        assert_eq!(ci95_half_width(&[]), None);
        assert_eq!(ci95_half_width(&[3.0]), None);
        // Mean 2, sample sd 1, n = 3: t(0.975, 2) * 1 / sqrt(3).
        let h = ci95_half_width(&[1.0, 2.0, 3.0]).unwrap();
        assert!((h - 4.303 / 3f64.sqrt()).abs() < 1e-12, "{h}");
        assert_eq!(ci95_half_width(&[5.0, 5.0, 5.0]), Some(0.0));
        // Large n uses the normal quantile.
        let x: Vec<f64> = (0..100).map(|i| (i % 2) as f64).collect();
        let sd = (25.0f64 / 99.0).sqrt(); // sample sd of 50 zeros and 50 ones
        let want = 1.96 * sd / 10.0;
        assert!((ci95_half_width(&x).unwrap() - want).abs() < 1e-3);
    }

    #[test]
    fn settle_p90_is_the_nearest_rank_percentile_of_the_objects() {
        let report = |mm: &[f64]| crate::physical::SettleReport {
            available: true,
            objects: mm
                .iter()
                .map(|&d| crate::physical::SettledObject {
                    displacement: d / 1000.0,
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        };
        // Ten objects, one thrown 300 mm: the largest is 300, 90% of them move at most 9 mm.
        let ten = report(&[300.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        assert!((settle_p90(&ten).unwrap() - 0.009).abs() < 1e-12);
        // Eleven: the 10th of 11 sorted values (rank ceil(9.9) = 10).
        let eleven = report(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]);
        assert!((settle_p90(&eleven).unwrap() - 0.010).abs() < 1e-12);
        assert_eq!(settle_p90(&report(&[])), None);
    }

    #[test]
    fn paired_differences_mark_a_graph_that_loses_on_every_scene() {
        // Scenes differ a lot (F1 60..95); the ablation is 2 points lower on each scene, so
        // its own interval overlaps the reference's, but the paired one excludes 0.
        let row = |f1: f64, cd: f64| {
            let mut v = [None; N];
            v[1] = Some(f1);
            v[6] = Some(cd);
            v
        };
        let full: Vec<_> = [60.0, 80.0, 95.0, 70.0]
            .iter()
            .map(|&f| row(f, 0.02))
            .collect();
        let ablation: Vec<_> = [58.0, 78.5, 92.5, 68.0]
            .iter()
            .map(|&f| row(f, 0.02))
            .collect();
        let noisy: Vec<_> = [62.0, 77.0, 96.0, 69.0]
            .iter()
            .map(|&f| row(f, 0.02))
            .collect();
        let t = paired(&[
            ("full".into(), full.clone()),
            ("ablation".into(), ablation.clone()),
            ("noisy".into(), noisy),
            ("short".into(), full[..2].to_vec()),
        ]);
        let line = |name: &str| {
            t.lines()
                .find(|l| l.starts_with(&format!("| {name} |")))
                .unwrap()
                .to_string()
        };
        let a = line("ablation");
        assert!(a.contains("-2.00 ± ") && a.contains(" worse"), "{a}");
        // Equal CD on every scene: a zero difference, no verdict.
        assert!(a.contains("+0.000 ± 0.000 |"), "{a}");
        let n = line("noisy");
        assert!(!n.contains("worse") && !n.contains("better"), "{n}");
        assert!(line("short").contains("not paired: 2 scenes vs the reference's 4"));
        assert!(!t.contains("| full |"));
        // The per-graph intervals of the same numbers overlap (why the paired table exists).
        let f1 = |v: &[[Option<f64>; N]]| v.iter().map(|r| r[1].unwrap()).collect::<Vec<_>>();
        let hf = ci95_half_width(&f1(&full)).unwrap();
        assert!(76.25 - hf < 74.25, "full 76.25 ± {hf} vs ablation 74.25");
        // paired.json's cells are the same computation.
        let (m, h, v) = paired_cell(&ablation, &full, 1).unwrap();
        assert!((m + 2.0).abs() < 1e-12 && h.unwrap() < 2.0, "{m} {h:?}");
        assert_eq!(v, Some("worse"));
        assert_eq!(paired_cell(&ablation, &full, 6).unwrap().2, None);
        assert_eq!(
            paired_cell(&ablation, &full, 0),
            None,
            "a column no scene has"
        );
    }
}
