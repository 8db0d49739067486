//! The method end to end on a small C3DR-Synth scene with the simulated backends: the full
//! graph and two ablations run, export files open in standard tools, alignment improves poses,
//! refinement leaves supported objects in contact, and reruns are fully cached.

mod common;

use common::{root, synth_small};

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value as Json;

struct Fixture {
    _dir: tempfile::TempDir,
    scene: PathBuf,
    cache: PathBuf,
    full: PathBuf,
}

/// One small scene (fewer, smaller frames than the `small` preset, to keep the test quick) and
/// one full-graph run, shared by the tests below.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let scene = dir.path().join("scene");
        synth_small(&scene, 1, 60);
        let cache = dir.path().join("cache");
        let full = dir.path().join("full");
        run_graph("graphs/replicate.yaml", &scene, &cache, &full);
        Fixture {
            _dir: dir,
            scene,
            cache,
            full,
        }
    })
}

fn run_graph(graph: &str, scene: &Path, cache: &Path, out: &Path) -> Json {
    common::run_graph(graph, scene, cache, out, &[])
}

fn scene_json(dir: &Path) -> Json {
    serde_json::from_slice(&std::fs::read(dir.join("scene.json")).unwrap()).unwrap()
}

fn gt(scene: &Path) -> Json {
    serde_json::from_slice(&std::fs::read(scene.join("gt/scene.json")).unwrap()).unwrap()
}

#[test]
fn full_graph_reconstructs_most_objects_with_valid_exports() {
    let f = fixture();
    let pred = scene_json(&f.full);
    let objects = pred["objects"].as_array().unwrap();
    let gt_count = gt(&f.scene)["objects"].as_array().unwrap().len();
    assert!(
        objects.len() * 10 >= gt_count * 7,
        "only {} of {gt_count} objects reconstructed",
        objects.len()
    );
    assert!(
        objects.len() <= gt_count + 2,
        "{} objects for {gt_count} in the scene: deduplication failed",
        objects.len()
    );
    for o in objects {
        let file = o["file"].as_str().unwrap();
        let name = file.strip_prefix("objects/").unwrap();
        assert!(
            name.ends_with(".glb")
                && name
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '.'),
            "{name}"
        );
        assert!(f.full.join(file).exists());
        assert_eq!(o["pose"]["matrix"].as_array().unwrap().len(), 4);
    }
    assert!(pred["relations"]
        .as_array()
        .unwrap()
        .iter()
        .any(|r| r["relation"] == "supported_by"));
    assert!(f.full.join("previews/view0.png").exists());
    let prov = &pred["provenance"];
    assert_eq!(
        prov["graph_hash"].as_str().map(str::len),
        Some(64),
        "{prov}"
    );
    assert_eq!(prov["nodes"]["match.correspondences"]["version"], "1");
    assert_eq!(
        prov["backends"]["vlm"]["backend"], "sim",
        "provenance names the (simulated) backends"
    );
    // glTF 2.0 that validates (Khronos validator, installed by scripts/setup).
    let dir = std::env::var("GLTF_VALIDATOR_DIR").unwrap_or_else(|_| {
        root()
            .join(".tools/node_modules/gltf-validator")
            .display()
            .to_string()
    });
    if std::env::var_os("RAS_SKIP_GLTF_VALIDATOR").is_none() {
        assert!(Path::new(&dir).exists(), "the glTF validator is missing at {dir}: run scripts/setup (or set RAS_SKIP_GLTF_VALIDATOR=1)");
        let mut files = vec![f.full.join("scene.glb")];
        files.extend(
            objects
                .iter()
                .map(|o| f.full.join(o["file"].as_str().unwrap())),
        );
        let out = Command::new("node")
            .arg(root().join("crates/ras-synth/tests/validate_gltf.js"))
            .args(&files)
            .env("GLTF_VALIDATOR_DIR", &dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "glTF validation failed:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn alignment_improves_the_initial_poses() {
    let pred = scene_json(&fixture().full);
    let objects = pred["objects"].as_array().unwrap();
    let (mut before, mut after) = (0.0, 0.0);
    for o in objects {
        let h: Vec<f64> = o["iou_history"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(h.len() >= 2, "{o}");
        before += h[0];
        after += h.iter().cloned().fold(f64::MIN, f64::max);
    }
    let n = objects.len() as f64;
    assert!(
        after / n > before / n + 0.1,
        "mean IoU {:.3} -> {:.3}: alignment did not converge",
        before / n,
        after / n
    );
}

#[test]
fn ablations_rewire_params_and_share_upstream_work() {
    let f = fixture();
    let out = f.full.parent().unwrap().join("no-align");
    let run = run_graph("graphs/ablations/no-align.yaml", &f.scene, &f.cache, &out);
    let nodes = run["nodes"].as_array().unwrap();
    // Everything up to the asset generator is shared with the full graph through the cache.
    for id in [
        "frames",
        "geometry",
        "keyframes",
        "categories",
        "tracks",
        "instances",
        "objects/view",
        "objects/asset",
    ] {
        assert!(
            nodes
                .iter()
                .filter(|n| n["id"] == id)
                .all(|n| n["status"] == "cached"),
            "{id} was recomputed: {run}"
        );
    }
    let pred = scene_json(&out);
    for o in pred["objects"].as_array().unwrap() {
        assert_eq!(o["alignment"], "none");
        assert_eq!(o["iou_history"].as_array().unwrap().len(), 1);
    }
}

#[test]
fn refinement_leaves_floor_objects_on_the_floor() {
    let f = fixture();
    let pred = scene_json(&f.full);
    let rel: Vec<&Json> = pred["relations"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["relation"] == "supported_by" && r["target"] == "floor")
        .collect();
    assert!(!rel.is_empty());
    for r in rel {
        let o = pred["objects"]
            .as_array()
            .unwrap()
            .iter()
            .find(|o| o["id"] == r["object"])
            .unwrap();
        let glb = std::fs::read(f.full.join(o["file"].as_str().unwrap())).unwrap();
        let mesh = ras_scene::gltf::read_glb(&glb).unwrap().meshes.remove(0).1;
        let m: Vec<Vec<f64>> = serde_json::from_value(o["pose"]["matrix"].clone()).unwrap();
        let lowest = mesh
            .positions
            .iter()
            .map(|p| {
                m[2][0] * p[0] as f64 + m[2][1] * p[1] as f64 + m[2][2] * p[2] as f64 + m[2][3]
            })
            .fold(f64::MAX, f64::min);
        assert!(
            lowest.abs() < 1e-6,
            "object {} floats or sinks by {lowest}",
            o["id"]
        );
    }
}

#[test]
fn rerunning_the_full_graph_computes_nothing() {
    let f = fixture();
    let out = f.full.parent().unwrap().join("rerun");
    let run = run_graph("graphs/replicate.yaml", &f.scene, &f.cache, &out);
    let nodes = run["nodes"].as_array().unwrap();
    assert!(nodes.iter().all(|n| n["status"] == "cached"), "{run}");
    assert_eq!(
        std::fs::read(out.join("scene.json")).unwrap(),
        std::fs::read(f.full.join("scene.json")).unwrap()
    );
}

/// Tiles of a preview grid (2-pixel gaps), row-major, each as RGB pixels.
fn tiles(img: &ras_scene::Image, cols: u32, rows: u32, w: u32, h: u32) -> Vec<Vec<[u8; 3]>> {
    let mut out = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            let (ox, oy) = (2 + c * (w + 2), 2 + r * (h + 2));
            let mut t = Vec::new();
            for y in oy..oy + h {
                for x in ox..ox + w {
                    let i = ((y * img.width + x) * 3) as usize;
                    t.push([img.data[i], img.data[i + 1], img.data[i + 2]]);
                }
            }
            out.push(t);
        }
    }
    out
}

/// Share of a tile's pixels unlike its top-left one (the background of a render).
fn drawn(t: &[[u8; 3]]) -> f64 {
    t.iter().filter(|p| **p != t[0]).count() as f64 / t.len() as f64
}

#[test]
fn previews_show_the_room_and_every_object() {
    let f = fixture();
    let png = |name: &str| {
        let path = f.full.join("previews").join(name);
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        ras_backends::image_util::decode_png(&bytes).unwrap()
    };
    // Overview: 2 × 2 tiles of 240 rows, as wide as the video's 4:3 asks.
    let overview = png("overview.png");
    let (w, h) = (320, 240);
    assert_eq!((overview.width, overview.height), (2 * w + 6, 2 * h + 6));
    for (k, t) in tiles(&overview, 2, 2, w, h).iter().enumerate() {
        let d = drawn(t);
        assert!(d > 0.02, "overview tile {k}: {:.1}% drawn", d * 100.0);
    }
    // Contact sheet: one row per object of scene.json (crop | mask | asset), 240-pixel tiles.
    let n = scene_json(&f.full)["objects"].as_array().unwrap().len() as u32;
    assert!(n >= 2);
    let sheet = png("objects.png");
    assert_eq!(
        (sheet.width, sheet.height),
        (3 * 240 + 8, n * 240 + (n + 1) * 2)
    );
    for (k, t) in tiles(&sheet, 3, n, 240, 240).iter().enumerate() {
        let (row, col) = (k / 3, k % 3);
        let d = drawn(t);
        assert!(
            d > 0.05,
            "object row {row} tile {col}: {:.1}% drawn",
            d * 100.0
        );
        if col == 1 {
            let white = t.iter().filter(|p| **p == [255; 3]).count();
            let black = t.iter().filter(|p| **p == [0; 3]).count();
            assert!(
                white > 0 && black > 0,
                "object row {row}: the mask is black and white"
            );
        }
    }
}
