//! Checks against real model files, which cannot live in the repository (size, licences). Each
//! test is ignored by default and names the environment variable that points it at the files:
//!
//! ```text
//! RAS_CLIP_BPE=/path/to/bpe_simple_vocab_16e6.txt.gz \
//! RAS_SAM3_EXPORT_DIR=/path/to/sam3-export \
//! RAS_SAM3_HF_EXPORT_DIR=/path/to/sam3-transformers-export \
//!   cargo test --release -p ras-backends --test real_exports -- --ignored
//! ```
//!
//! `RAS_SAM3_EXPORT_DIR` is a `sam3_*` three-file export plus `reference.json`, written by
//! `scripts/verify_sam3_export.py` (which exports SAM3's real image model, with its trained
//! weights if given a checkpoint, and records ONNX Runtime's outputs from Python).

use std::path::PathBuf;

use ras_backends::clip_tokenizer::ClipTokenizer;

fn env_path(var: &str) -> PathBuf {
    PathBuf::from(std::env::var_os(var).unwrap_or_else(|| panic!("set {var} (see module docs)")))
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
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("reference.json")).unwrap())
            .unwrap();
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
    dir: &std::path::Path,
    reference: &serde_json::Value,
) {
    use ras_backends::Segmenter;
    let img = ras_backends::image_util::decode_png(&std::fs::read(dir.join("test.png")).unwrap())
        .unwrap();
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
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("reference.json")).unwrap())
            .unwrap();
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
