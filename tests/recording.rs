//! `ras run --record`: a rerun recording of the small synthetic scene, read back with the
//! rerun-sdk Python package of the version ras writes with (scripts/rrd_summary.py), and
//! checked against what the run itself produced: the documented entity paths (docs/recording.md)
//! exist with as many frames, keyframes, discovery queries, tracks, objects and alignment
//! iterates as the run had, and the kept iterate is marked where the best mask IoU is.
//!
//! The read-back fails, saying why, when `python3 -c "import rerun"` does not give rerun-sdk
//! 0.36.3 (scripts/setup installs it). Built without the `record` feature, the test checks that
//! `--record` is refused with a clear message instead.

mod common;

use common::{ok, ras, root};

use std::path::Path;

#[cfg(feature = "record")]
use serde_json::Value as Json;

/// The rerun crate's version (crates/ras-rerun/Cargo.toml); the reader must match it.
#[cfg(feature = "record")]
const RERUN_VERSION: &str = "0.36.3";

fn synth(dir: &Path) -> std::path::PathBuf {
    let scene = dir.join("scene");
    ok(ras()
        .args([
            "synth",
            "--seed",
            "1",
            "--frames",
            "60",
            "--width",
            "320",
            "--height",
            "240",
            "--no-video",
            "--out",
        ])
        .arg(&scene)
        .output()
        .unwrap());
    scene
}

#[cfg(not(feature = "record"))]
#[test]
fn without_the_feature_record_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let scene = synth(dir.path());
    let out = dir.path().join("out");
    let o = ras()
        .arg("run")
        .arg(root().join("graphs/replicate.yaml"))
        .arg("--input")
        .arg(format!("video={}", scene.display()))
        .arg("--config")
        .arg(root().join("configs/synthetic.yaml"))
        .arg("--no-cache")
        .arg("-o")
        .arg(&out)
        .arg("--record")
        .arg(out.join("run.rrd"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("built without the rerun recording writer"),
        "{err}"
    );
    assert!(!out.join("run.json").exists(), "nothing ran");
}

/// The rerun-sdk version `python3` imports, if any.
#[cfg(feature = "record")]
fn rerun_sdk() -> Option<String> {
    let o = std::process::Command::new("python3")
        .args(["-c", "import rerun; print(rerun.__version__)"])
        .output()
        .ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// The JSON metadata of a graph output written as NAME.rasv (its summary).
#[cfg(feature = "record")]
fn rasv_meta(path: &Path) -> Json {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ras_plugin_api::Value::decode(&bytes)
        .unwrap_or_else(|e| panic!("{}: {e:?}", path.display()))
        .meta
}

#[cfg(feature = "record")]
#[test]
fn a_recording_of_the_small_scene_has_every_stage() {
    let dir = tempfile::tempdir().unwrap();
    let scene = synth(dir.path());
    // The full method, with the intermediate results the recording is checked against as extra
    // graph outputs (an overlay changes nothing else).
    let graph = dir.path().join("replicate-outputs.yaml");
    std::fs::write(
        &graph,
        format!(
            "version: 1\nextends: {}\noutputs: {{ frames: frames.frames, geometry: geometry.geometry, \
             keyframes: keyframes.indices, discovered: categories.categories, tracks: tracks.tracks }}\n",
            root().join("graphs/replicate.yaml").display()
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let rrd = out.join("run.rrd");
    let o = ok(ras()
        .arg("run")
        .arg(&graph)
        .arg("--input")
        .arg(format!("video={}", scene.display()))
        .arg("--config")
        .arg(root().join("configs/synthetic.yaml"))
        .arg("--cache-dir")
        .arg(dir.path().join("cache"))
        .arg("-o")
        .arg(&out)
        .arg("--record")
        .arg(&rrd)
        .output()
        .unwrap());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("recording: "), "{err}");
    assert!(rrd.is_file(), "no {}", rrd.display());
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");

    // Reading back is the point of this test: without the reader it fails (CI runs
    // scripts/setup, which installs it), it does not pass on the write alone.
    match rerun_sdk() {
        Some(v) if v == RERUN_VERSION => {}
        other => panic!(
            "cannot read the recording back: `python3 -c 'import rerun'` gives rerun-sdk \
             {other:?}, not {RERUN_VERSION}; run scripts/setup (or `pip install \
             rerun-sdk=={RERUN_VERSION}`). The recording was written: {} bytes",
            std::fs::metadata(&rrd).unwrap().len()
        ),
    }
    let summary = std::process::Command::new("python3")
        .arg(root().join("scripts/rrd_summary.py"))
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        summary.status.success(),
        "rrd_summary.py failed: {}",
        String::from_utf8_lossy(&summary.stderr)
    );
    let summary: Json = serde_json::from_slice(&summary.stdout).unwrap();
    let entities = summary["entities"].as_object().unwrap();
    // Rows of ARCHETYPE at PATH, and the times of those rows on TIMELINE.
    let rows = |path: &str, archetype: &str| -> u64 {
        entities
            .get(path)
            .and_then(|e| e.get(archetype))
            .and_then(|a| a["rows"].as_u64())
            .unwrap_or_else(|| panic!("no {archetype} at {path}"))
    };
    let times = |path: &str, archetype: &str, timeline: &str| -> Vec<u64> {
        entities[path][archetype]["times"][timeline]
            .as_array()
            .unwrap_or_else(|| panic!("{archetype} at {path} has no `{timeline}` times"))
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect()
    };
    // The last path components directly under `prefix`.
    fn children<'a>(entities: &'a serde_json::Map<String, Json>, prefix: &str) -> Vec<&'a str> {
        entities
            .keys()
            .filter_map(|k| k.strip_prefix(prefix))
            .filter(|rest| !rest.contains('/'))
            .collect()
    }
    let under = |prefix: &str| children(entities, prefix);

    // Stage 1: every frame, a camera and depth for every frame with geometry, the keyframes,
    // one text entry per VLM query.
    let frames = rasv_meta(&out.join("frames.rasv"))["frames"]
        .as_u64()
        .unwrap();
    assert!(frames >= 20, "{frames} frames");
    assert_eq!(rows("/stage1/frames/image", "Image"), frames);
    assert_eq!(
        times("/stage1/frames/image", "Image", "frame"),
        (0..frames).collect::<Vec<_>>()
    );
    let with_geometry = rasv_meta(&out.join("geometry.rasv"))["frames"]
        .as_u64()
        .unwrap();
    assert_eq!(rows("/stage1/frames", "Transform3D"), with_geometry);
    assert_eq!(rows("/stage1/frames/image", "Pinhole"), with_geometry);
    assert_eq!(rows("/stage1/frames/depth", "DepthImage"), with_geometry);
    let keyframes: Vec<u64> = rasv_meta(&out.join("keyframes.rasv"))
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(keyframes.len(), 20, "the graph's N_k");
    let mut sorted = keyframes.clone();
    sorted.sort_unstable();
    assert_eq!(times("/stage1/keyframes", "TextLog", "frame"), sorted);
    assert_eq!(rows("/stage1/keyframes/cameras", "Points3D"), 1);
    let queries = rasv_meta(&out.join("discovered.rasv"))["queries"]
        .as_u64()
        .unwrap();
    // Once per keyframe, and once per close view (`frames.close_views`: at most 20 more).
    assert!(
        (20..=40).contains(&queries),
        "progressive discovery asks once per keyframe and close view: {queries}"
    );
    assert_eq!(rows("/stage1/discovery", "TextLog"), queries);
    let asked = times("/stage1/discovery", "TextLog", "frame");
    assert_eq!(asked.len() as u64, queries, "one query per frame asked");
    assert!(
        sorted.iter().all(|k| asked.contains(k)),
        "every keyframe is asked: {asked:?} vs {sorted:?}"
    );
    assert_eq!(rows("/stage1/categories", "TextDocument"), 1);

    // Stage 2: one entity per track with its label and a mask per observation; the fragments.
    let tracks = rasv_meta(&out.join("tracks.rasv"))["tracks"]
        .as_u64()
        .unwrap();
    let track_ids = under("/stage2/tracks/");
    assert_eq!(track_ids.len() as u64, tracks, "{track_ids:?}");
    for t in &track_ids {
        let path = format!("/stage2/tracks/{t}");
        assert_eq!(rows(&path, "AnnotationContext"), 1);
        assert!(rows(&path, "SegmentationImage") >= 1);
    }
    let fragments = under("/stage2/dedup/fragments/");
    assert!(
        !fragments.is_empty() && fragments.iter().all(|f| track_ids.contains(f)),
        "fragments {fragments:?} of tracks {track_ids:?}"
    );
    assert_eq!(rows("/stage2/dedup", "TextDocument"), 1);

    // Stages 3 and 4, per object of scene.json: the chosen view, T0 and every iterate on the
    // `iterate` timeline with its IoU, the kept iterate marked where the IoU is best.
    let scene: Json =
        serde_json::from_slice(&std::fs::read(out.join("scene.json")).unwrap()).unwrap();
    let objects = scene["objects"].as_array().unwrap();
    assert!(objects.len() >= 2, "{} objects", objects.len());
    let mut ids: Vec<String> = objects.iter().map(|o| o["id"].to_string()).collect();
    ids.sort();
    let mut recorded: Vec<String> = under("/scene/objects/")
        .into_iter()
        .map(str::to_string)
        .collect();
    recorded.sort();
    assert_eq!(recorded, ids, "/scene/objects/<id> = scene.json's objects");
    let mut iterates_total = 0;
    for o in objects {
        let id = o["id"].to_string();
        let ious: Vec<f64> = o["iou_history"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(!ious.is_empty());
        iterates_total += ious.len() - 1;
        assert_eq!(
            rows(&format!("/stage3/objects/{id}/view"), "TextDocument"),
            1
        );
        assert_eq!(
            rows(&format!("/stage3/objects/{id}/view/image"), "Image"),
            1
        );
        assert_eq!(
            rows(
                &format!("/stage3/objects/{id}/view/mask"),
                "SegmentationImage"
            ),
            1
        );
        assert_eq!(
            rows(&format!("/stage3/objects/{id}/view/candidates"), "BarChart"),
            1
        );
        let n = ious.len() as u64;
        let it = format!("/stage4/objects/{id}/iterates");
        assert_eq!(
            times(&it, "Transform3D", "iterate"),
            (0..n).collect::<Vec<_>>(),
            "object {id}: T0 and {} iterates",
            n - 1
        );
        assert_eq!(rows(&format!("{it}/mesh"), "Mesh3D"), 1);
        let iou = format!("/stage4/objects/{id}/iou");
        assert_eq!(
            times(&iou, "Scalars", "iterate"),
            (0..n).collect::<Vec<_>>()
        );
        // keep: best_by(iou), the first best on ties.
        let best = ious
            .iter()
            .enumerate()
            .fold(0, |b, (i, v)| if *v > ious[b] { i } else { b });
        assert_eq!(
            times(&format!("/stage4/objects/{id}/kept"), "TextLog", "iterate"),
            vec![best as u64],
            "object {id}: IoUs {ious:?}"
        );
        assert_eq!(rows(&format!("/scene/objects/{id}"), "Transform3D"), 1);
        assert_eq!(rows(&format!("/scene/objects/{id}/mesh"), "Mesh3D"), 1);
        assert_eq!(
            rows(&format!("/stage5/assembled/objects/{id}/mesh"), "Mesh3D"),
            1
        );
    }
    assert!(iterates_total > 0, "no object iterated");

    // Stage 5: the room frame, its walls, the scene graph.
    assert_eq!(rows("/stage5/room", "Transform3D"), 1);
    assert_eq!(rows("/stage5/room/walls", "LineStrips3D"), 1);
    assert_eq!(rows("/stage5/relations", "GraphNodes"), 1);
    assert_eq!(rows("/stage5/relations", "GraphEdges"), 1);
    eprintln!(
        "recording: {frames} frames ({with_geometry} with geometry), {} keyframes, {queries} \
         queries, {tracks} tracks, {} fragments, {} objects, {iterates_total} iterates",
        keyframes.len(),
        fragments.len(),
        objects.len()
    );
}

#[cfg(feature = "record")]
#[test]
fn a_folder_as_the_recording_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = ras()
        .arg("run")
        .arg(root().join("graphs/replicate.yaml"))
        .arg("--input")
        .arg(format!("video={}", dir.path().display()))
        .arg("--config")
        .arg(root().join("configs/synthetic.yaml"))
        .arg("--no-cache")
        .arg("-o")
        .arg(&out)
        .arg("--record")
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("--record"), "{err}");
    assert!(!out.join("run.json").exists(), "nothing ran");
}
