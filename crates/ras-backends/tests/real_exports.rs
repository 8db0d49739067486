//! Checks against real model files, which cannot live in the repository (size, licences). Each
//! test is ignored by default and names the environment variable that points it at the files:
//!
//! ```text
//! RAS_CLIP_BPE=/path/to/bpe_simple_vocab_16e6.txt.gz \
//! RAS_SAM3_EXPORT_DIR=/path/to/sam3-export \
//! RAS_SAM3_HF_EXPORT_DIR=/path/to/sam3-transformers-export \
//! RAS_MAST3R_EXPORT_DIR=/path/to/mast3r-export \
//! RAS_VGGT_EXPORT_DIR=/path/to/vggt-export \
//!   cargo test --release -p ras-backends --test real_exports -- --ignored
//! ```
//!
//! `RAS_SAM3_EXPORT_DIR` is a `sam3_*` three-file export plus `reference.json`, written by
//! `scripts/verify_sam3_export.py` (which exports SAM3's real image model, with its trained
//! weights if given a checkpoint, and records ONNX Runtime's outputs from Python).
//! `RAS_VGGT_EXPORT_DIR` / `RAS_MAST3R_EXPORT_DIR` hold what `scripts/verify_vggt_export.py` /
//! `scripts/verify_mast3r_export.py` record from the models' own PyTorch code (frames or image
//! pair + `reference.json`), plus the ONNX export of the same weights as `vggt.onnx` /
//! `mast3r.onnx`.

use std::path::{Path, PathBuf};

use ras_backends::clip_tokenizer::ClipTokenizer;

fn env_path(var: &str) -> PathBuf {
    PathBuf::from(std::env::var_os(var).unwrap_or_else(|| panic!("set {var} (see module docs)")))
}

/// `dir/reference.json`, as the recorder scripts write it.
fn reference(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("reference.json")).unwrap()).unwrap()
}

fn png(path: &Path) -> ras_scene::Image {
    ras_backends::image_util::decode_png(&std::fs::read(path).unwrap()).unwrap()
}

/// Ids from the `sam3` package's own `SimpleTokenizer` (sam3 0.1.4, context length 32) on CLIP's
/// merges file; padding zeros omitted.
const SAM3_TOKENIZER_IDS: [(&str, &[i64]); 7] = [
    ("chair", &[49406, 4269, 49407]),
    ("coffee table", &[49406, 2453, 2175, 49407]),
    ("TV stand", &[49406, 1583, 2087, 49407]),
    ("potted plant", &[49406, 48581, 3912, 49407]),
    ("the child's bed", &[49406, 518, 2913, 568, 2722, 49407]),
    (
        "a 3-seater sofa!!",
        &[49406, 320, 274, 268, 37543, 15723, 748, 49407],
    ),
    (
        "Lamp, floor-standing",
        &[49406, 10725, 267, 4125, 268, 2862, 49407],
    ),
];

#[test]
#[ignore = "needs RAS_CLIP_BPE: CLIP's bpe_simple_vocab_16e6.txt.gz"]
fn clip_merges_file_gives_the_sam3_tokenizer_ids() {
    let t = ClipTokenizer::from_path(&env_path("RAS_CLIP_BPE")).unwrap();
    assert_eq!(t.eot(), 49407);
    for (text, want) in SAM3_TOKENIZER_IDS {
        let ids = t.encode(text, 32);
        assert_eq!(&ids[..want.len()], want, "{text}");
        assert!(ids[want.len()..].iter().all(|&i| i == 0), "{text}: {ids:?}");
    }
}

/// SAM3's real image model exported to the `sam3_*` layout, against ONNX Runtime's outputs
/// recorded from Python on the same image (`reference.json`: the prompt's tokens, every query's
/// score and mask coverage). Random weights are enough for this: the check is that ras feeds
/// the real graph what its exporter's own Python inference feeds it.
#[test]
#[ignore = "needs RAS_SAM3_EXPORT_DIR (a sam3_* export + test.png + reference.json) and RAS_CLIP_BPE"]
fn sam3_real_export_matches_the_python_reference() {
    use ras_backends::sam3_onnx::{Sam3Onnx, Sam3OnnxConfig};
    let dir = env_path("RAS_SAM3_EXPORT_DIR");
    let reference = reference(&dir);
    let s = Sam3Onnx::new(Sam3OnnxConfig {
        dir: dir.clone(),
        tokenizer: Some(env_path("RAS_CLIP_BPE")),
        score_threshold: 0.0,
        ..Default::default()
    })
    .unwrap();
    assert!(s.summary().contains("sam3_decoder.onnx"), "{}", s.summary());
    let want_tokens: Vec<i64> = json_f64s(&reference["tokens_chair"])
        .iter()
        .map(|&v| v as i64)
        .collect();
    assert_eq!(s.tokenizer().encode("chair", 32), want_tokens);

    // Differences come only from the resize to 1008x1008 (ras's bilinear vs PIL's).
    matches_reference(&s, &dir, &reference);
}

/// Segments DIR/test.png with "chair" and compares every detection's score and mask coverage
/// with `reference` (ONNX Runtime's outputs from Python on the same files).
fn matches_reference(
    s: &ras_backends::sam3_onnx::Sam3Onnx,
    dir: &Path,
    reference: &serde_json::Value,
) {
    use ras_backends::Segmenter;
    let img = png(&dir.join("test.png"));
    let start = std::time::Instant::now();
    let dets = s.segment(&img, &["chair".into()]).unwrap();
    eprintln!(
        "segment: {:.1} s, {} detections",
        start.elapsed().as_secs_f64(),
        dets.len()
    );
    let scores = json_f64s(&reference["scores"]);
    let fractions = json_f64s(&reference["mask_fraction"]);
    assert_eq!(dets.len(), scores.len());
    let (mut worst_score, mut worst_fraction) = (0f64, 0f64);
    for (k, d) in dets.iter().enumerate() {
        assert_eq!((d.mask.width, d.mask.height), (img.width, img.height));
        let f = d.mask.data.iter().filter(|&&v| v != 0).count() as f64 / d.mask.data.len() as f64;
        worst_score = worst_score.max((d.score as f64 - scores[k]).abs());
        worst_fraction = worst_fraction.max((f - fractions[k]).abs());
    }
    eprintln!("max |score - reference| = {worst_score:.2e}, max |mask coverage - reference| = {worst_fraction:.2e}");
    assert!(worst_score < 1e-3, "{worst_score}");
    assert!(worst_fraction < 0.02, "{worst_fraction}");
}

fn json_f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("expected a list, got {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// SAM3 as implemented in `transformers` (Sam3Model), exported to the three-file
/// `vision-encoder` / `text-encoder` / `geo-encoder-mask-decoder` layout, against ONNX Runtime's
/// outputs recorded from Python (`reference.json`: input_ids, attention_mask, every query's
/// score and its mask coverage after bilinear upsampling of the logits to the frame).
#[test]
#[ignore = "needs RAS_SAM3_HF_EXPORT_DIR (a transformers-layout export + tokenizer.json + test.png + reference.json)"]
fn sam3_transformers_export_matches_the_python_reference() {
    use ras_backends::sam3_onnx::{Sam3Onnx, Sam3OnnxConfig};
    let dir = env_path("RAS_SAM3_HF_EXPORT_DIR");
    let reference = reference(&dir);
    let s = Sam3Onnx::new(Sam3OnnxConfig {
        dir: dir.clone(),
        score_threshold: 0.0,
        ..Default::default()
    })
    .unwrap();
    assert!(
        s.summary().contains("vision-encoder.onnx"),
        "{}",
        s.summary()
    );
    let ids: Vec<i64> = json_f64s(&reference["input_ids"])
        .iter()
        .map(|&v| v as i64)
        .collect();
    let t = s.tokenizer();
    assert_eq!(t.encode_padded("chair", 32, t.eot()), ids);
    let real = json_f64s(&reference["attention_mask"]).iter().sum::<f64>() as usize;
    assert_eq!(t.real_len("chair", 32), real);

    matches_reference(&s, &dir, &reference);
}

/// MASt3R's real architecture (the released ViT-L/BaseDecoder 512 configuration) exported in
/// the community exporter's layout, against MASt3R's own PyTorch code on the same pair: the
/// model's descriptors, then `mast3r.fast_nn.fast_reciprocal_NNs(subsample 8, dist='dot')` and
/// the demo's 3 px border filter (`reference.json`: `image_a`, `image_b`, `matches` as
/// `[xa, ya, xb, yb]` model pixels). The pair is at the model's 512x512, so no resize is
/// involved and ras must find the same matches up to float rounding of the descriptors.
#[test]
#[ignore = "needs RAS_MAST3R_EXPORT_DIR (mast3r.onnx + the pair + reference.json)"]
fn mast3r_real_export_matches_mast3rs_own_matcher() {
    use ras_backends::mast3r_onnx::{Mast3rOnnx, Mast3rOnnxConfig};
    use ras_backends::Matcher;
    let dir = env_path("RAS_MAST3R_EXPORT_DIR");
    let reference = reference(&dir);
    let load = |key: &str| png(&dir.join(reference[key].as_str().unwrap()));
    let (a, b) = (load("image_a"), load("image_b"));
    let start = std::time::Instant::now();
    let m = Mast3rOnnx::new(Mast3rOnnxConfig {
        model: dir.join("mast3r.onnx"),
        ..Default::default()
    })
    .unwrap();
    eprintln!(
        "{} (loaded in {:.1} s)",
        m.summary(),
        start.elapsed().as_secs_f64()
    );
    assert_eq!(m.input_size(a.width, a.height), (a.width, a.height));
    let start = std::time::Instant::now();
    let got = m.match_pair(&a, &b, None).unwrap();
    eprintln!(
        "match_pair: {:.1} s, {} matches",
        start.elapsed().as_secs_f64(),
        got.len()
    );
    let got: std::collections::BTreeSet<[i64; 4]> = got
        .iter()
        .map(|p| {
            // Pixel centres back to MASt3R's integer pixel coordinates.
            [p.a[0], p.a[1], p.b[0], p.b[1]].map(|v| (v - 0.5).round() as i64)
        })
        .collect();
    let want: std::collections::BTreeSet<[i64; 4]> = reference["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            let v = json_f64s(m);
            [v[0], v[1], v[2], v[3]].map(|x| x as i64)
        })
        .collect();
    let common = got.intersection(&want).count();
    eprintln!(
        "reference {} matches, ras {}, in common {common}",
        want.len(),
        got.len()
    );
    assert!(!want.is_empty());
    assert!(
        common as f64 >= 0.95 * want.len() as f64,
        "{common}/{}",
        want.len()
    );
    assert!(got.len() as f64 <= 1.05 * want.len() as f64 + 1.0);
}

/// VGGT's real architecture (VGGT-1B's configuration) exported in the community exporter's
/// layout (static 518x518, `pose_encoding` + decoded `extrinsics` / `intrinsics` + maps),
/// against VGGT's own PyTorch code on the same frames (`reference.json`): its
/// `load_and_preprocess_images(mode="pad")`, the model's forward pass, and
/// `pose_encoding_to_extri_intri`, with depth, confidences and world points at sample pixels
/// (model coordinates). The 518x392 frames need no resize, only VGGT's white padding to the
/// square, which ras must reproduce and undo.
#[test]
#[ignore = "needs RAS_VGGT_EXPORT_DIR (vggt.onnx + frames/ + reference.json)"]
fn vggt_real_export_matches_vggts_own_code() {
    use ras_backends::vggt_onnx::{VggtOnnx, VggtOnnxConfig};
    use ras_backends::GeometryBackend;
    let dir = env_path("RAS_VGGT_EXPORT_DIR");
    let r = reference(&dir);
    let frames: Vec<_> = r["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| png(&dir.join("frames").join(f.as_str().unwrap())))
        .collect();
    let start = std::time::Instant::now();
    let v = VggtOnnx::new(VggtOnnxConfig {
        model: dir.join("vggt.onnx"),
        ..Default::default()
    })
    .unwrap();
    eprintln!(
        "{} (loaded in {:.1} s)",
        v.summary(),
        start.elapsed().as_secs_f64()
    );
    let (top, left) = (
        r["pad_top"].as_u64().unwrap() as u32,
        r["pad_left"].as_u64().unwrap() as u32,
    );
    let l = v.layout(frames[0].width, frames[0].height);
    assert_eq!((l.width, l.height), (518, 518));
    assert_eq!((l.top, l.left), (top, left), "{l:?}");
    assert_eq!(
        (l.content_width, l.content_height),
        (frames[0].width, frames[0].height)
    );
    let start = std::time::Instant::now();
    let est = v.estimate(&frames).unwrap();
    eprintln!(
        "estimate: {:.1} s for {} frames",
        start.elapsed().as_secs_f64(),
        frames.len()
    );

    // Relative error, absolute below 1 (world points of random weights are ~0.05).
    // Measured on the 1.26B-parameter random-weight export: cameras 1.6e-6, maps 8e-8.
    let close = |got: f64, want: f64, tol: f64, what: &str| {
        let err = (got - want).abs() / want.abs().max(1.0);
        assert!(err < tol, "{what}: {got} vs {want} (rel {err:.2e})");
        err
    };
    let (mut cam_err, mut map_err) = (0f64, 0f64);
    for (k, cam) in est.cameras.iter().enumerate() {
        let e = cam.extrinsics_3x4();
        let want_e = &r["extrinsic"][k];
        for row in 0..3 {
            let w = json_f64s(&want_e[row]);
            for col in 0..4 {
                cam_err = cam_err.max(close(e[row][col], w[col], 1e-4, "extrinsic"));
            }
        }
        // VGGT's intrinsics are for the padded 518x518 input: the frame's principal point is
        // `pad_top` / `pad_left` pixels less, and there is no rescale.
        let kk = &r["intrinsic"][k];
        let (fx, fy) = (json_f64s(&kk[0])[0], json_f64s(&kk[1])[1]);
        let (cx, cy) = (json_f64s(&kk[0])[2], json_f64s(&kk[1])[2]);
        let i = cam.intrinsics;
        cam_err = cam_err.max(close(i.fx, fx, 1e-4, "fx"));
        cam_err = cam_err.max(close(i.fy, fy, 1e-4, "fy"));
        cam_err = cam_err.max(close(i.cx, cx - left as f64, 1e-9, "cx"));
        cam_err = cam_err.max(close(i.cy, cy - top as f64, 1e-9, "cy"));
        let samples = r["samples_per_frame"][k]["samples"].as_array().unwrap();
        assert!(samples.len() >= 50);
        for s in samples {
            let (x, y) = (
                s["x"].as_u64().unwrap() as u32 - left,
                s["y"].as_u64().unwrap() as u32 - top,
            );
            let f = |key: &str| s[key].as_f64().unwrap();
            // Measured: 8e-8. Random weights make these maps nearly constant, so the camera
            // check above is the sharper one.
            let tol = 1e-5;
            map_err = map_err.max(close(
                est.depth[k].get(x, y) as f64,
                f("depth"),
                tol,
                "depth",
            ));
            map_err = map_err.max(close(
                est.depth_confidence[k].get(x, y) as f64,
                f("depth_conf"),
                tol,
                "depth_conf",
            ));
            map_err = map_err.max(close(
                est.point_confidence[k].get(x, y) as f64,
                f("world_points_conf"),
                tol,
                "world_points_conf",
            ));
            let p = est.points[k][(y * frames[k].width + x) as usize];
            let w = json_f64s(&s["world_point"]);
            for c in 0..3 {
                map_err = map_err.max(close(p[c] as f64, w[c], tol, "world_point"));
            }
        }
    }
    eprintln!("max relative error: cameras {cam_err:.2e}, maps {map_err:.2e}");
}
