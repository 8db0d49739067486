//! Paper-style tables of several reports: one row per graph (method / ablation), columns as in
//! the paper's Table 1 (Rec, F1, PSNR, SSIM, LPIPS, MUSIQ, CD, F, NC) plus the discovery
//! columns of Table 2 (SRR, DGR) and run time. Rec, F1, F and NC are percentages like the
//! paper; CD is in metres (aligned scene Chamfer); missing values print as `-` (Markdown) or an
//! empty cell (CSV).

use crate::report::EvalReport;

const HEADER: [&str; 13] = [
    "Graph", "Rec", "F1", "PSNR", "SSIM", "LPIPS", "MUSIQ", "CD", "F", "NC", "SRR", "DGR",
    "Time (s)",
];

fn cells(r: &EvalReport) -> [Option<String>; 12] {
    let pct = |v: f64| Some(format!("{:.2}", 100.0 * v));
    let f = |v: Option<f64>, d: usize| v.map(|x| format!("{x:.d$}"));
    let g = &r.geometric.scene.aligned;
    [
        pct(r.textual.category_recall),
        pct(r.textual.instances.f1),
        f(r.visual.psnr, 2),
        f(r.visual.ssim, 3),
        f(r.visual.lpips, 3),
        f(r.visual.musiq, 2),
        f(Some(g.chamfer), 3),
        pct(g.fscore),
        pct(g.normal_consistency),
        f(Some(r.textual.discovery.srr), 2),
        f(Some(r.textual.discovery.dgr), 3),
        f(r.timings.as_ref().map(|t| t.total_seconds), 1),
    ]
}

/// A GitHub-flavoured Markdown table, one row per `(graph name, report)`.
pub fn markdown_table(rows: &[(String, EvalReport)]) -> String {
    let mut out = format!("| {} |\n|", HEADER.join(" | "));
    out.push_str(&" --- |".repeat(HEADER.len()));
    out.push('\n');
    for (name, r) in rows {
        let c: Vec<String> = cells(r)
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

/// The same table as CSV (header row first).
pub fn csv_table(rows: &[(String, EvalReport)]) -> String {
    let mut out = HEADER.join(",");
    out.push('\n');
    for (name, r) in rows {
        let c: Vec<String> = cells(r)
            .into_iter()
            .map(|v| v.unwrap_or_default())
            .collect();
        out.push_str(&format!("{},{}\n", csv_field(name), c.join(",")));
    }
    out
}
