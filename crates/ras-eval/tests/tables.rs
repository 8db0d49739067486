//! The paper-style tables have one row per graph and the paper's columns.

mod common;

use ras_eval::{csv_table, evaluate, markdown_table, EvalOptions};

#[test]
fn tables_have_one_row_per_graph() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, pred) = (tmp.path().join("gt"), tmp.path().join("pred"));
    common::synth_scene(&gt);
    common::gt_as_prediction(&gt, &pred, &[], &[]);
    let opts = EvalOptions {
        visual: false,
        ..EvalOptions::fast()
    };
    let r = evaluate(&pred, &gt, &opts).unwrap();
    let rows = vec![("replicate".to_string(), r.clone()), ("a,b".to_string(), r)];
    let md = markdown_table(&rows);
    let lines: Vec<&str> = md.lines().collect();
    assert_eq!(lines.len(), 4, "{md}");
    assert!(
        lines[0].starts_with("| Graph | Rec | F1 | PSNR | SSIM | LPIPS | MUSIQ | CD | F | NC |")
    );
    assert!(
        lines[2].starts_with("| replicate | 100.00 | 100.00 | - |"),
        "{md}"
    );
    let csv = csv_table(&rows);
    assert!(
        csv.lines()
            .nth(2)
            .unwrap()
            .starts_with("\"a,b\",100.00,100.00,,"),
        "{csv}"
    );
    assert!(csv.lines().nth(1).unwrap().ends_with(",3.5"), "{csv}");
}

#[test]
fn mean_tables_average_each_graph_over_its_scenes() {
    let tmp = tempfile::tempdir().unwrap();
    let (gt, pred) = (tmp.path().join("gt"), tmp.path().join("pred"));
    common::synth_scene(&gt);
    let n = ras_synth::load_scene(&gt).unwrap().gt.objects.len();
    let opts = EvalOptions {
        visual: false,
        ..EvalOptions::fast()
    };
    common::gt_as_prediction(&gt, &pred, &[], &[]);
    let perfect = evaluate(&pred, &gt, &opts).unwrap();
    let pred2 = tmp.path().join("pred2");
    common::gt_as_prediction(&gt, &pred2, &[0], &[]);
    let missing_one = evaluate(&pred2, &gt, &opts).unwrap();
    let f1 = missing_one.textual.instances.f1;
    assert!(f1 < 1.0);
    let groups = vec![("replicate".to_string(), vec![perfect.clone(), missing_one])];
    let md = ras_eval::markdown_table_mean(&groups);
    let lines: Vec<&str> = md.lines().collect();
    assert_eq!(lines.len(), 3, "{md}");
    let cells: Vec<&str> = lines[2].split('|').map(str::trim).collect();
    // Cells: "", graph, Rec, F1, PSNR, ... F1 in percent is the mean of 100 and the one-missed F1.
    let want = format!("{:.2}", 50.0 * (1.0 + f1));
    assert_eq!(cells[3], want, "{md} (n = {n})");
    // PSNR is missing (visual off) in both reports, so its mean is missing too.
    assert_eq!(cells[4], "-");
    let csv = ras_eval::csv_table_mean(&groups);
    let row = csv.lines().nth(1).unwrap();
    assert!(
        row.starts_with(&format!("replicate,{},{want},,", cells[2])),
        "{csv}"
    );
}
