//! The JSON Schema of graph files (`docs/graph.schema.json`, printed by `ras graph schema`):
//! the checked-in copy is the one the graph types generate, every shipped graph conforms to
//! it, and it refuses what the parser refuses (unknown keys, wrong shapes).

use std::path::{Path, PathBuf};

use serde_json::{json, Value};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("engine/ has a parent")
        .to_path_buf()
}

/// Every `.yaml` under `dir`, recursively, sorted.
fn yaml_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("dir entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            yaml_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "yaml" || x == "yml") {
            out.push(p);
        }
    }
}

/// Shipped graphs: everything under `graphs/`, and any example graph a plugin ships.
fn shipped_graphs() -> Vec<PathBuf> {
    let mut out = Vec::new();
    yaml_files(&root().join("graphs"), &mut out);
    for entry in std::fs::read_dir(root().join("plugins")).expect("plugins/") {
        let graphs = entry.expect("dir entry").path().join("graphs");
        if graphs.is_dir() {
            yaml_files(&graphs, &mut out);
        }
    }
    out
}

fn as_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_yaml_ng::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn errors(validator: &jsonschema::Validator, doc: &Value) -> Vec<String> {
    validator.iter_errors(doc).map(|e| e.to_string()).collect()
}

#[test]
fn checked_in_schema_is_the_generated_one() {
    let path = root().join("docs/graph.schema.json");
    let on_disk: Value = serde_json::from_str(
        &std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .expect("docs/graph.schema.json is JSON");
    assert!(
        on_disk == ras_engine::graph::json_schema(),
        "docs/graph.schema.json is stale: regenerate it with \
         `cargo run -p ras -- graph schema > docs/graph.schema.json`"
    );
}

#[test]
fn every_shipped_graph_conforms() {
    let validator =
        jsonschema::validator_for(&ras_engine::graph::json_schema()).expect("a valid schema");
    let graphs = shipped_graphs();
    assert!(
        graphs.len() >= 10,
        "found only {} graphs under graphs/",
        graphs.len()
    );
    let mut bad = Vec::new();
    for g in &graphs {
        for e in errors(&validator, &as_json(g)) {
            bad.push(format!("{}: {e}", g.display()));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn schema_refuses_what_the_parser_refuses() {
    let validator =
        jsonschema::validator_for(&ras_engine::graph::json_schema()).expect("a valid schema");
    let good = as_json(&root().join("graphs/replicate.yaml"));
    assert!(errors(&validator, &good).is_empty());

    // An unknown top-level key, an unknown node key, a missing `version`, a wrong shape: each
    // is refused by the schema exactly as `deny_unknown_fields` and serde refuse it.
    let mut top = good.clone();
    top["nodez"] = json!({});
    let mut node = good.clone();
    let first = node["nodes"]
        .as_object()
        .and_then(|m| m.keys().next().cloned())
        .expect("replicate.yaml has nodes");
    node["nodes"][first.as_str()]["typ"] = json!("geometry.estimate");
    let mut no_version = good.clone();
    no_version
        .as_object_mut()
        .expect("a mapping")
        .remove("version");
    let mut shape = good.clone();
    shape["nodes"][first.as_str()]["inputs"] = json!(["frames.out"]);
    let mut iterate = good.clone();
    iterate["nodes"][first.as_str()]["iterate"] = json!({ "times": 3, "keep_best": true });
    for (what, doc) in [
        ("unknown top-level key", &top),
        ("unknown node key", &node),
        ("missing version", &no_version),
        ("inputs as a list", &shape),
        ("unknown iterate key", &iterate),
    ] {
        assert!(
            !errors(&validator, doc).is_empty(),
            "the schema accepts a graph with an {what}"
        );
        let text = serde_yaml_ng::to_string(doc).expect("YAML");
        assert!(
            serde_yaml_ng::from_str::<ras_engine::graph::GraphFile>(&text).is_err(),
            "the parser accepts a graph with an {what}, so the schema should too"
        );
    }
}
