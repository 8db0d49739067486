//! A real stage as an external plugin: `plugins/ras-plugin-umeyama` (`plugin.solve.umeyama`, a cdylib over
//! the typed port data of `ras-types`) in place of the built-in `solve.umeyama` gives
//! bit-identical output on the full graph (every exported file byte for byte; `scene.json` but for
//! its provenance, which names the graph and the node types), and a plugin built against other port layouts is
//! refused at load with an error naming the file, the node and both versions.

mod common;

use common::{ok, ras, root, synth_small};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value as Json;

struct Libs {
    _dir: tempfile::TempDir,
    /// Built as shipped.
    good: PathBuf,
    /// Built with `layout-mismatch-for-tests`: declares layout version LAYOUT_VERSION + 1.
    mismatch: PathBuf,
}

/// Builds the plugin twice (as shipped, and with the test feature that declares other layouts)
/// in a target folder of its own (so it never waits for the lock of the build running these
/// tests), copying each library out before the next build overwrites it.
fn libs() -> &'static Libs {
    static L: OnceLock<Libs> = OnceLock::new();
    L.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let target = root().join("target/plugin-test");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let build = |features: &[&str], name: &str| {
            let status = Command::new(&cargo)
                .args(["build", "--quiet", "--offline", "-p", "ras-plugin-umeyama"])
                .args(features)
                .arg("--target-dir")
                .arg(&target)
                .current_dir(root())
                .status()
                .unwrap();
            assert!(status.success(), "building the umeyama plugin failed");
            let file = format!(
                "{}ras_plugin_umeyama{}",
                std::env::consts::DLL_PREFIX,
                std::env::consts::DLL_SUFFIX
            );
            let dest = dir.path().join(name).join(&file);
            std::fs::create_dir_all(dest.parent().unwrap()).unwrap();
            std::fs::copy(target.join("debug").join(&file), &dest).unwrap();
            dest
        };
        let good = build(&[], "good");
        let mismatch = build(&["--features", "layout-mismatch-for-tests"], "mismatch");
        Libs {
            _dir: dir,
            good,
            mismatch,
        }
    })
}

fn run_graph(graph: &str, plugin: Option<&Path>, scene: &Path, cache: &Path, out: &Path) -> Json {
    let extra: Vec<&std::ffi::OsStr> = match plugin {
        Some(p) => vec!["--plugin".as_ref(), p.as_os_str()],
        None => Vec::new(),
    };
    common::run_graph(graph, scene, cache, out, &extra)
}

/// Every output file under `dir` but the run's own report, by relative path, with its bytes.
fn outputs(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap().to_string_lossy().into_owned();
                if rel != "run.json" {
                    out.insert(rel, std::fs::read(&p).unwrap());
                }
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// The records of `run.json` whose node type is `ty`.
fn records<'a>(run: &'a Json, ty: &str) -> Vec<&'a Json> {
    run["nodes"]
        .as_array()
        .map(|a| a.iter().filter(|n| n["type"] == ty).collect())
        .unwrap_or_default()
}

#[test]
fn the_umeyama_plugin_gives_bit_identical_output_to_the_builtin() {
    let libs = libs();
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    synth_small(&scene, 1, 60);
    // One cache: the plugin run reuses every node upstream of the alignment scope, whose key
    // names the plugin's node type and library, so Stage 4 recomputes with the plugin.
    let cache = dir.path().join("cache");
    let builtin_out = dir.path().join("builtin");
    let plugin_out = dir.path().join("plugin");
    let builtin = run_graph("graphs/replicate.yaml", None, &scene, &cache, &builtin_out);
    let plugin = run_graph(
        "graphs/examples/umeyama-plugin.yaml",
        Some(&libs.good),
        &scene,
        &cache,
        &plugin_out,
    );
    // The alignment scopes ran again under the plugin graph (not cache hits of the built-in's),
    // their solver the plugin's node, not the built-in.
    let status = |run: &Json, ty: &str| {
        records(run, ty)
            .iter()
            .map(|n| n["status"].as_str().unwrap_or_default().to_string())
            .collect::<Vec<_>>()
    };
    let scopes = status(&plugin, "iterate");
    assert!(!scopes.is_empty(), "no alignment scope in {plugin}");
    assert!(
        scopes.iter().all(|s| s == "computed"),
        "the plugin graph's alignment scopes were not all computed: {scopes:?}"
    );
    assert_eq!(status(&builtin, "iterate").len(), scopes.len());
    let solves = status(&plugin, "plugin.solve.umeyama");
    assert!(
        !solves.is_empty() && solves.iter().all(|s| s == "computed"),
        "plugin solver records: {solves:?}"
    );
    assert!(status(&plugin, "solve.umeyama").is_empty());
    assert_eq!(
        status(&builtin, "solve.umeyama").len(),
        solves.len(),
        "the two solvers ran a different number of times"
    );
    let (a, b) = (outputs(&builtin_out), outputs(&plugin_out));
    assert!(a.contains_key("scene.json"), "{:?}", a.keys());
    assert!(
        a.keys().any(|k| k.ends_with(".glb")),
        "no glb among {:?}",
        a.keys()
    );
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "the two runs wrote different files"
    );
    for (name, bytes) in &a {
        if name == "scene.json" {
            continue;
        }
        assert!(
            &b[name] == bytes,
            "{name} differs between the built-in and the plugin solver"
        );
    }
    // scene.json names the graph and the node types that made it in its provenance; all else in
    // it (every pose, relation, room, file name) is identical.
    let scene = |m: &BTreeMap<String, Vec<u8>>| -> Json {
        serde_json::from_slice(&m["scene.json"]).unwrap()
    };
    let (mut sa, mut sb) = (scene(&a), scene(&b));
    let (pa, pb) = (sa["provenance"].take(), sb["provenance"].take());
    assert!(sa["objects"].as_array().is_some_and(|o| !o.is_empty()));
    assert!(
        sa == sb,
        "scene.json differs between the built-in and the plugin solver"
    );
    assert!(pa["nodes"].get("solve.umeyama").is_some(), "{pa}");
    assert!(pb["nodes"].get("plugin.solve.umeyama").is_some(), "{pb}");
    assert!(pb["nodes"].get("solve.umeyama").is_none(), "{pb}");
}

#[test]
fn a_plugin_built_against_other_port_layouts_is_refused_clearly() {
    let libs = libs();
    // The shipped build loads and lists its node.
    let list = String::from_utf8(
        ok(ras()
            .args(["plugins", "list", "--plugin"])
            .arg(&libs.good)
            .output()
            .unwrap())
        .stdout,
    )
    .unwrap();
    assert!(list.contains("plugin.solve.umeyama"), "{list}");
    // The other build is refused at load, before any graph is read or any node runs.
    for args in [vec!["plugins", "list"], vec!["graph", "check"]] {
        let mut c = ras();
        c.args(&args);
        if args[0] == "graph" {
            c.arg(root().join("graphs/examples/umeyama-plugin.yaml"));
        }
        let out = c.arg("--plugin").arg(&libs.mismatch).output().unwrap();
        assert!(
            !out.status.success(),
            "{args:?} accepted the mismatched plugin"
        );
        let err = String::from_utf8_lossy(&out.stderr);
        let found = format!("port layout version {}", ras_types::LAYOUT_VERSION + 1);
        let expected = format!("this ras uses layout version {}", ras_types::LAYOUT_VERSION);
        for needle in [
            libs.mismatch.to_string_lossy().as_ref(),
            "node type `plugin.solve.umeyama`",
            &found,
            &expected,
        ] {
            assert!(
                err.contains(needle),
                "{args:?}: `{needle}` missing from: {err}"
            );
        }
    }
}
