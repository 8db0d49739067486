//! `cargo run -p ras-eval --release --example eval -- PRED_DIR GT_DIR [--fast] [--json OUT]`:
//! evaluates one prediction and prints the paper-style row (and optionally writes the report).

use std::path::PathBuf;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: eval PRED_DIR GT_DIR [--fast] [--json OUT]");
        std::process::exit(2);
    }
    let opts = if args.iter().any(|a| a == "--fast") {
        ras_eval::EvalOptions::fast()
    } else {
        ras_eval::EvalOptions::default()
    };
    let json_out = args
        .iter()
        .position(|a| a == "--json")
        .and_then(|i| args.get(i + 1))
        .map(PathBuf::from);
    match ras_eval::evaluate(args[0].as_ref(), args[1].as_ref(), &opts) {
        Ok(r) => {
            if let Some(p) = json_out {
                let bytes = serde_json::to_vec_pretty(&r).unwrap_or_default();
                if let Err(e) = std::fs::write(&p, bytes) {
                    eprintln!("cannot write {}: {e}", p.display());
                }
            }
            print!(
                "{}",
                ras_eval::markdown_table(&[(args[0].clone(), r.clone())])
            );
            println!("eval seconds: {:.2}", r.eval_seconds);
        }
        Err(e) => {
            eprintln!("evaluation failed: {e}");
            std::process::exit(1);
        }
    }
}
