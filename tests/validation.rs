//! The shipped graphs load within the validator's limits, with the real built-in registry.
//! (The validator's own tests, on the engine's `debug.*` nodes, are in
//! `engine/tests/validation.rs`.)

use std::path::Path;

use ras_engine::graph::{load_graph_str, Overrides};

#[test]
fn a_normal_graph_is_within_the_limits() {
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../graphs/replicate.yaml"
    ))
    .unwrap();
    let reg = ras_nodes::builtin_registry();
    load_graph_str(
        &src,
        Path::new("graphs/replicate.yaml"),
        &reg,
        &Overrides::default(),
    )
    .expect("the shipped pipeline loads");
}
