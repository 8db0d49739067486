//! Graph validation: every class of error is caught before anything runs, and each message
//! names the file, the line, the node and the port.

use std::path::Path;

use ras_engine::graph::{load_graph_str, ErrorKind, Overrides, ValidationErrors};
use ras_engine::PortType;

fn check(src: &str) -> Result<ras_engine::Plan, ValidationErrors> {
    check_with(src, &[])
}

fn check_with(
    src: &str,
    sets: &[(&str, serde_json::Value)],
) -> Result<ras_engine::Plan, ValidationErrors> {
    let reg = ras_engine::debug::registry();
    let ov = Overrides(
        sets.iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect(),
    );
    load_graph_str(src, Path::new("graphs/test.yaml"), &reg, &ov)
}

fn only_error(src: &str) -> ras_engine::graph::ValidationError {
    let errs = check(src).expect_err("graph should be invalid");
    assert_eq!(errs.0.len(), 1, "expected one error, got: {errs}");
    errs.0.into_iter().next().unwrap()
}

#[test]
fn a_valid_graph_loads_in_dependency_order() {
    let plan = check(
        "version: 1\nnodes:\n  b: { type: debug.add, inputs: { a: a.out, b: a.out } }\n  a: { type: debug.constant }\noutputs: { x: b.out }\n",
    )
    .unwrap();
    let order: Vec<&str> = plan.root.nodes.iter().map(|n| n.id.as_str()).collect();
    assert_eq!(order, ["a", "b"]);
    assert_eq!(plan.outputs[0].ty, PortType::Scalar);
}

#[test]
fn unknown_node_type_suggests_close_names() {
    let e = only_error("version: 1\nnodes:\n  a: { type: debug.constnat }\n");
    match &e.kind {
        ErrorKind::UnknownNodeType {
            type_name,
            suggestions,
        } => {
            assert_eq!(type_name, "debug.constnat");
            assert!(
                suggestions.contains(&"debug.constant".to_string()),
                "{suggestions:?}"
            );
        }
        k => panic!("wrong kind {k:?}"),
    }
    assert_eq!(e.line, Some(3));
    let msg = e.to_string();
    assert!(msg.starts_with("graphs/test.yaml:3: node `a`"), "{msg}");
}

#[test]
fn unknown_port_names_node_port_and_line() {
    let e = only_error("version: 1\nnodes:\n  a: { type: debug.constant }\n  b:\n    type: debug.delay\n    inputs:\n      x: a.out\n      y: a.out\n");
    assert!(
        matches!(&e.kind, ErrorKind::UnknownPort { port, .. } if port == "y"),
        "{e}"
    );
    assert_eq!(
        (e.node.as_deref(), e.port.as_deref(), e.line),
        (Some("b"), Some("y"), Some(8))
    );
}

#[test]
fn missing_required_input() {
    let e = only_error("version: 1\nnodes:\n  a: { type: debug.constant }\n  b: { type: debug.add, inputs: { a: a.out } }\n");
    assert!(
        matches!(&e.kind, ErrorKind::MissingInput { port, ty } if port == "b" && *ty == PortType::Scalar),
        "{e}"
    );
    assert_eq!(e.node.as_deref(), Some("b"));
    assert_eq!(e.line, Some(4));
}

#[test]
fn port_type_mismatch() {
    let e = only_error("version: 1\nnodes:\n  r: { type: debug.range }\n  b: { type: debug.delay, inputs: { x: r.list } }\n");
    match &e.kind {
        ErrorKind::TypeMismatch {
            expected,
            found,
            source,
        } => {
            assert_eq!(*expected, PortType::Scalar);
            assert_eq!(*found, PortType::list_of(PortType::Scalar));
            assert_eq!(source, "r.list");
        }
        k => panic!("wrong kind {k:?}"),
    }
    assert!(e.to_string().contains("port `x`"), "{e}");
}

#[test]
fn cycles_are_named() {
    let e = only_error(
        "version: 1\nnodes:\n  a: { type: debug.delay, inputs: { x: c.out } }\n  b: { type: debug.delay, inputs: { x: a.out } }\n  c: { type: debug.delay, inputs: { x: b.out } }\n",
    );
    match &e.kind {
        ErrorKind::Cycle { nodes } => assert_eq!(nodes, &["a", "b", "c", "a"]),
        k => panic!("wrong kind {k:?}"),
    }
}

#[test]
fn a_cycle_through_a_map_body_is_found() {
    let e = only_error(
        "version: 1\nnodes:\n  r: { type: debug.range }\n  m:\n    map: r.list\n    as: it\n    nodes:\n      d: { type: debug.add, inputs: { a: $it, b: s.out } }\n    outputs: { v: d.out }\n  s: { type: debug.sum, inputs: { items: m.v } }\n",
    );
    assert!(
        matches!(&e.kind, ErrorKind::Cycle { nodes } if nodes.contains(&"m".to_string()) && nodes.contains(&"s".to_string())),
        "{e}"
    );
}

#[test]
fn duplicate_node_ids() {
    let errs = check("version: 1\nnodes:\n  a: { type: debug.constant }\n  a: { type: debug.constant, params: { value: 2 } }\n").unwrap_err();
    let e = errs
        .0
        .iter()
        .find(|e| e.kind == ErrorKind::DuplicateNode)
        .expect("duplicate reported");
    assert_eq!((e.node.as_deref(), e.line), (Some("a"), Some(4)));
}

#[test]
fn bad_and_unknown_params() {
    let e =
        only_error("version: 1\nnodes:\n  r:\n    type: debug.range\n    params:\n      n: -3\n");
    assert!(matches!(&e.kind, ErrorKind::Param(_)), "{e}");
    assert_eq!(e.line, Some(6));
    assert!(e.to_string().contains("`n`"), "{e}");
    let e = only_error(
        "version: 1\nnodes:\n  r:\n    type: debug.range\n    params:\n      count: 3\n",
    );
    assert!(
        e.to_string().contains("unknown param `count`") && e.to_string().contains("n"),
        "{e}"
    );
    let e = only_error("version: 1\nnodes:\n  r: { type: debug.range, params: { n: fast } }\n");
    assert!(e.to_string().contains("expected an integer"), "{e}");
}

#[test]
fn graph_params_and_overrides() {
    let src = "version: 1\nparams: { n: 3 }\nnodes:\n  r: { type: debug.range, params: { n: $n } }\n  m:\n    map: r.list\n    as: it\n    nodes:\n      d: { type: debug.delay, inputs: { x: $it }, params: { ms: 5 } }\n    outputs: { v: d.out }\n";
    let plan = check_with(
        src,
        &[
            ("n", serde_json::json!(7)),
            ("m.d.ms", serde_json::json!(9)),
        ],
    )
    .unwrap();
    let text = plan.to_text();
    assert!(
        text.contains("{\"n\":7}") && text.contains("{\"ms\":9}"),
        "{text}"
    );
    let errs = check_with(src, &[("m.nope.ms", serde_json::json!(1))]).unwrap_err();
    assert!(errs.to_string().contains("no node `m.nope`"), "{errs}");
    let errs = check("version: 1\nnodes:\n  r: { type: debug.range, params: { n: $missing } }\n")
        .unwrap_err();
    assert!(
        matches!(errs.kinds()[0], ErrorKind::UnknownGraphParam { .. }),
        "{errs}"
    );
}

#[test]
fn bad_references() {
    let e =
        only_error("version: 1\nnodes:\n  b: { type: debug.delay, inputs: { x: nowhere.out } }\n");
    assert!(e.to_string().contains("no node `nowhere`"), "{e}");
    let e = only_error("version: 1\nnodes:\n  a: { type: debug.constant }\n  b: { type: debug.delay, inputs: { x: a.value } }\n");
    assert!(
        e.to_string().contains("has no output `value`") && e.to_string().contains("out"),
        "{e}"
    );
    let e = only_error("version: 1\nnodes:\n  b: { type: debug.delay, inputs: { x: $video } }\n");
    assert!(
        e.to_string()
            .contains("no graph input, map element or iterate state named `video`"),
        "{e}"
    );
}

#[test]
fn map_element_types_flow_into_the_body_and_out_as_lists() {
    let e = only_error(
        "version: 1\nnodes:\n  r: { type: debug.range }\n  m:\n    map: r.list\n    as: it\n    nodes:\n      s: { type: debug.sum, inputs: { items: $it } }\n    outputs: { v: s.out }\n",
    );
    assert!(
        matches!(&e.kind, ErrorKind::TypeMismatch { expected, found, .. } if *expected == PortType::list_of(PortType::Scalar) && *found == PortType::Scalar),
        "{e}"
    );
    assert_eq!(e.node.as_deref(), Some("m/s"));
    let e = only_error("version: 1\nnodes:\n  a: { type: debug.constant }\n  m:\n    map: a.out\n    as: it\n    nodes:\n      d: { type: debug.delay, inputs: { x: $it } }\n    outputs: { v: d.out }\n");
    assert!(e.to_string().contains("not a List"), "{e}");
}

#[test]
fn syntax_errors_and_versions() {
    let errs = check("version: 1\nnodes:\n  a: { type: debug.constant\n").unwrap_err();
    assert!(matches!(errs.kinds()[0], ErrorKind::Syntax(_)));
    assert!(errs.0[0].line.is_some(), "{errs}");
    let errs = check("version: 1\nnodes:\n  a: { type: debug.constant, typo: 1 }\n").unwrap_err();
    assert!(errs.to_string().contains("typo"), "{errs}");
    let errs = check("version: 2\nnodes: {}\n").unwrap_err();
    assert!(matches!(errs.kinds()[0], ErrorKind::UnsupportedVersion(2)));
}

#[test]
fn all_errors_are_reported_at_once() {
    let errs = check("version: 1\nnodes:\n  a: { type: nope.a }\n  b: { type: nope.b }\n  c: { type: debug.add }\n").unwrap_err();
    assert_eq!(errs.0.len(), 4, "{errs}");
}

#[test]
fn duplicate_param_keys_are_errors() {
    let errs = check(
        "version: 1\nnodes:\n  r:\n    type: debug.range\n    params:\n      n: 3\n      n: 4\n",
    )
    .unwrap_err();
    let e = errs
        .0
        .iter()
        .find(|e| matches!(&e.kind, ErrorKind::DuplicateKey { key } if key == "params.n"))
        .unwrap_or_else(|| panic!("duplicate param reported: {errs}"));
    assert_eq!((e.node.as_deref(), e.line), (Some("r"), Some(7)));
    // Flow style and graph-level params too.
    let errs = check("version: 1\nparams: { k: 1, k: 2 }\nnodes:\n  r: { type: debug.range, params: { n: 1, n: 2 } }\n").unwrap_err();
    assert_eq!(
        errs.0
            .iter()
            .filter(|e| matches!(e.kind, ErrorKind::DuplicateKey { .. }))
            .count(),
        2,
        "{errs}"
    );
}

/// Hostile input costs milliseconds: before the limits, 80 KB of nested `{a: ` took 296 s and
/// 11 GB, and 200 KB of `[` took 94 s. (The bound is 1000x the measured time; it only catches
/// a return to super-linear behaviour.)
#[test]
fn deep_and_oversized_graphs_are_refused_before_parsing() {
    let cases = [
        (
            "nested flow maps",
            format!("version: 1\nnodes: {}", "{a: ".repeat(20_000)),
        ),
        (
            "nested flow lists",
            format!("version: 1\nnodes: {}", "[".repeat(200_000)),
        ),
        (
            "nested block maps",
            (0..200).fold("version: 1\nnodes:\n".to_string(), |s, d| {
                s + &" ".repeat(2 * d + 2) + "a:\n"
            }),
        ),
        (
            "oversized",
            format!(
                "version: 1\nnodes:\n{}",
                "  # padding padding padding padding padding padding padding\n".repeat(80_000)
            ),
        ),
    ];
    for (what, src) in cases {
        let t = std::time::Instant::now();
        let errs = check(&src).expect_err(what);
        let elapsed = t.elapsed();
        assert!(
            matches!(errs.0[0].kind, ErrorKind::TooLarge(_)),
            "{what}: {errs}"
        );
        assert!(elapsed.as_secs_f64() < 1.0, "{what}: took {elapsed:?}");
    }
    // Files are refused by size before they are read.
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.yaml");
    std::fs::write(&big, vec![b'#'; 5 << 20]).unwrap();
    let reg = ras_engine::debug::registry();
    let errs = ras_engine::graph::load_graph(&big, &reg, &Overrides::default()).unwrap_err();
    assert!(errs.to_string().contains("limited to 4 MiB"), "{errs}");
    assert!(errs.to_string().contains("big.yaml"), "{errs}");
}
