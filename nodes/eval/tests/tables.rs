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
