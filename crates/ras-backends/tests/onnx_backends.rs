//! ONNX backends on tiny generated models (scripts/make_onnx_fixtures.py).
//! Needs python3 with `onnx` and `onnxruntime` (pip install onnx onnxruntime).

use std::path::PathBuf;
use std::sync::OnceLock;

use nalgebra::{UnitQuaternion, Vector3};
use ras_backends::mast3r_onnx::{Mast3rOnnx, Mast3rOnnxConfig};
use ras_backends::vggt_onnx::{VggtOnnx, VggtOnnxConfig};
use ras_backends::{GeometryBackend, Matcher};
use ras_scene::Image;

/// Generates the fixtures once per test binary.
fn fixtures() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("ras-onnx-fixtures-{}", std::process::id()));
        let script =
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts/make_onnx_fixtures.py");
        let out = std::process::Command::new("python3")
            .arg(&script)
            .arg(&dir)
            .output()
            .expect("python3 is required to generate ONNX fixtures");
        assert!(
            out.status.success(),
            "make_onnx_fixtures.py failed (pip install onnx onnxruntime): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        dir
    })
}

fn grey_frame(w: u32, h: u32, v: u8) -> Image {
    let mut img = Image::new(w, h, 3);
    img.data.fill(v);
    img
}

fn vggt(
    file: &str,
    f: impl FnOnce(&mut VggtOnnxConfig),
) -> Result<VggtOnnx, ras_backends::BackendError> {
    let mut cfg = VggtOnnxConfig {
        model: fixtures().join(file),
        input_width: 56,
        threads: 1,
        ..Default::default()
    };
    f(&mut cfg);
    VggtOnnx::new(cfg)
}

#[test]
fn vggt_extrinsics_variant_decodes_cameras_depth_points() {
    let v = vggt("vggt_extrinsics.onnx", |_| {}).unwrap();
    // 112x84 frames -> model 56x42 (aspect kept, 42 = 3 * 14).
    assert_eq!(v.input_size(112, 84), (56, 42));
    let frames = [grey_frame(112, 84, 51), grey_frame(112, 84, 204)];
    let est = v.estimate(&frames).unwrap();
    assert_eq!(est.cameras.len(), 2);
    let e = est.cameras[1].extrinsics_3x4();
    let want = [
        [0.0, -1.0, 0.0, 0.5],
        [1.0, 0.0, 0.0, -0.25],
        [0.0, 0.0, 1.0, 2.0],
    ];
    for r in 0..3 {
        for c in 0..4 {
            assert!((e[r][c] - want[r][c]).abs() < 1e-6, "{e:?}");
        }
    }
    // K_FIXTURE (fx 50, fy 48, cx 28, cy 21 at 56x42) scaled x2 to the frame size.
    let k = est.cameras[0].intrinsics;
    assert_eq!((k.width, k.height), (112, 84));
    assert!(
        (k.fx - 100.0).abs() < 1e-6
            && (k.fy - 96.0).abs() < 1e-6
            && (k.cx - 56.0).abs() < 1e-6
            && (k.cy - 42.0).abs() < 1e-6
    );
    // depth = 2 * mean + 1, at full frame size.
    assert_eq!((est.depth[0].width, est.depth[0].height), (112, 84));
    assert!((est.depth[0].get(5, 7) - (2.0 * 0.2 + 1.0)).abs() < 1e-5);
    assert!((est.depth[1].get(100, 80) - (2.0 * 0.8 + 1.0)).abs() < 1e-5);
    assert!((est.depth_confidence[1].get(3, 3) - 1.8).abs() < 1e-5);
    assert_eq!(est.points[0].len(), 112 * 84);
    assert!((est.points[1][500][2] - 0.8).abs() < 1e-5);
}

#[test]
fn vggt_pose_enc_variant_and_chunking() {
    let v = vggt("vggt_pose_enc.onnx", |c| {
        c.max_frames = 3;
        c.overlap = 1;
    })
    .unwrap();
    // Gradient frames: point_map = rgb, so overlapping frames give non-degenerate point sets.
    let frames: Vec<Image> = (0..5u32)
        .map(|i| {
            let mut img = Image::new(56, 42, 3);
            for y in 0..42 {
                for x in 0..56 {
                    let p = ((y * 56 + x) * 3) as usize;
                    img.data[p..p + 3].copy_from_slice(&[
                        (4 * x) as u8,
                        (5 * y) as u8,
                        (40 + 30 * i) as u8,
                    ]);
                }
            }
            img
        })
        .collect();
    let est = v.estimate(&frames).unwrap();
    assert_eq!(est.cameras.len(), 5);
    assert_eq!(est.depth.len(), 5);
    // POSE_ENC: t = (0.1, 0.2, 0.3), q = 90 degrees about z, fov_h 0.9, fov_w 1.1.
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
    for cam in &est.cameras {
        assert!(cam.world_to_camera.rotation.angle_to(&q) < 1e-5);
        assert!(
            (cam.world_to_camera.translation.vector - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-5
        );
        let k = cam.intrinsics;
        assert!((k.fx - 28.0 / (0.55f64).tan()).abs() < 1e-3, "{k:?}");
        assert!((k.fy - 21.0 / (0.45f64).tan()).abs() < 1e-3);
        assert!((k.cx - 28.0).abs() < 1e-9 && (k.cy - 21.0).abs() < 1e-9);
    }
    // Frame 4 came from the second chunk; its depth still follows its own pixels.
    let want = 2.0 * ((40.0 + 50.0 + 160.0) / 3.0 / 255.0) + 1.0;
    assert!(
        (est.depth[4].get(10, 10) - want).abs() < 1e-4,
        "{}",
        est.depth[4].get(10, 10)
    );
}

#[test]
fn missing_file_and_wrong_names_are_clear_errors() {
    let e = vggt("does_not_exist.onnx", |_| {})
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("vggt-onnx")
            && e.contains("does_not_exist.onnx")
            && e.contains("does not exist"),
        "{e}"
    );
    let e = vggt("wrong_names.onnx", |_| {}).err().unwrap().to_string();
    assert!(
        e.contains("vggt-onnx")
            && e.contains("wrong_names.onnx")
            && e.contains("`images`")
            && e.contains("pixels"),
        "{e}"
    );
    let e = Mast3rOnnx::new(Mast3rOnnxConfig {
        model: fixtures().join("vggt_pose_enc.onnx"),
        ..Default::default()
    })
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("mast3r-onnx") && e.contains("`img1`"), "{e}");
    // Right names, wrong rank and dtype.
    let e = vggt("wrong_shape.onnx", |_| {}).err().unwrap().to_string();
    assert!(
        e.contains("vggt-onnx") && e.contains("wrong_shape.onnx") && e.contains("`images`"),
        "{e}"
    );
    // An operator set no runtime supports: ORT's refusal, wrapped with backend and file.
    let e = vggt("future_opset.onnx", |_| {}).err().unwrap().to_string();
    assert!(
        e.contains("vggt-onnx")
            && e.contains("future_opset.onnx")
            && e.to_lowercase().contains("opset"),
        "{e}"
    );
    // A file that is not ONNX at all: ORT's parse error, wrapped with backend and file.
    let junk = fixtures().join("junk.onnx");
    std::fs::write(&junk, b"definitely not protobuf").unwrap();
    let e = vggt("junk.onnx", |_| {}).err().unwrap().to_string();
    assert!(
        e.contains("vggt-onnx") && e.contains("junk.onnx") && e.contains("cannot load"),
        "{e}"
    );
}

#[test]
fn execution_providers_are_tried_in_order_and_a_missing_one_is_named() {
    use ort::ep::ExecutionProvider;
    use ras_backends::ort_runtime::effective_providers;
    use ras_backends::ort_runtime::Provider;
    // Unset: env RAS_ORT_PROVIDERS, else cpu (the device run sets it to run this file on CUDA).
    let default = effective_providers(&[]).unwrap()[0];
    let v = vggt("vggt_extrinsics.onnx", |_| {}).unwrap();
    assert!(
        v.summary().ends_with(&format!("on {default}")),
        "{}",
        v.summary()
    );
    // A later entry takes over from one this runtime lacks, and the summary says which ran.
    let v = vggt("vggt_extrinsics.onnx", |c| {
        c.providers = vec![Provider::Cuda(1), Provider::Cpu];
    })
    .unwrap();
    let cuda_here = ort::ep::CUDA::is_available().unwrap();
    if !cuda_here {
        assert!(v.summary().ends_with("on cpu"), "{}", v.summary());
        // Without a fallback, the error names the backend, the file, the provider and the fix.
        let e = vggt("vggt_extrinsics.onnx", |c| {
            c.providers = vec![Provider::Cuda(0)]
        })
        .err()
        .unwrap()
        .to_string();
        assert!(
            e.contains("vggt-onnx")
                && e.contains("vggt_extrinsics.onnx")
                && e.contains("cuda:0")
                && e.contains("CUDAExecutionProvider")
                && e.contains("onnxruntime-gpu")
                && e.contains("add `cpu`"),
            "{e}"
        );
    }
    // The config spelling, as YAML writes it.
    let cfg: VggtOnnxConfig =
        serde_json::from_str(r#"{"providers": ["cuda:1", "TensorRT", "cpu"]}"#).unwrap();
    assert_eq!(
        cfg.providers,
        vec![Provider::Cuda(1), Provider::TensorRt(0), Provider::Cpu]
    );
    let e = serde_json::from_str::<VggtOnnxConfig>(r#"{"providers": ["gpu"]}"#)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown execution provider `gpu`") && e.contains("cuda:N"),
        "{e}"
    );
    let e = serde_json::from_str::<VggtOnnxConfig>(r#"{"providers": ["cuda:-1"]}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("index >= 0"), "{e}");
}

fn texture(w: u32, h: u32) -> Image {
    let mut img = Image::new(w, h, 3);
    let mut s: u64 = 99;
    let blobs: Vec<(f32, f32, f32)> = (0..60)
        .map(|_| {
            let mut r = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 33) as f32 / (1u64 << 31) as f32
            };
            (r() * w as f32, r() * h as f32, r() * 2.0 - 1.0)
        })
        .collect();
    for y in 0..h {
        for x in 0..w {
            let mut v = 0.5f32;
            for &(bx, by, a) in &blobs {
                v += 0.4 * a * (-((x as f32 - bx).powi(2) + (y as f32 - by).powi(2)) / 12.0).exp();
            }
            let v = (v.clamp(0.0, 1.0) * 255.0) as u8;
            let i = ((y * w + x) * 3) as usize;
            img.data[i..i + 3].copy_from_slice(&[v, 255 - v, v / 2]);
        }
    }
    img
}

#[test]
fn mast3r_reciprocal_matches_recover_a_shift() {
    let m = Mast3rOnnx::new(Mast3rOnnxConfig {
        model: fixtures().join("mast3r.onnx"),
        input_width: 96,
        threads: 1,
        ..Default::default()
    })
    .unwrap();
    let a = texture(96, 64);
    let mut b = Image::new(96, 64, 3);
    b.data.fill(128);
    for y in 0..64u32 {
        for x in 8..96u32 {
            let (d, s) = (((y * 96 + x) * 3) as usize, ((y * 96 + x - 8) * 3) as usize);
            b.data[d..d + 3].copy_from_slice(&a.data[s..s + 3]);
        }
    }
    let matches = m.match_pair(&a, &b, None).unwrap();
    assert!(matches.len() >= 10, "{} matches", matches.len());
    let good = matches
        .iter()
        .filter(|p| (p.b[0] - p.a[0] - 8.0).abs() < 0.5 && (p.b[1] - p.a[1]).abs() < 0.5)
        .count();
    assert!(
        good as f64 > 0.8 * matches.len() as f64,
        "{good}/{}",
        matches.len()
    );
    assert!(matches
        .iter()
        .all(|p| p.a[0] >= 3.0 && p.a[1] >= 3.0 && p.b[0] <= 93.0 && p.b[1] <= 61.0));
}

/// Left half red, right half blue: the fixture decoders' masks are "red > 0.5".
fn half_red(w: u32, h: u32) -> Image {
    let mut img = Image::new(w, h, 3);
    for y in 0..h {
        for x in 0..w {
            let p = ((y * w + x) * 3) as usize;
            img.data[p..p + 3].copy_from_slice(if x < w / 2 {
                &[255, 10, 10]
            } else {
                &[0, 90, 200]
            });
        }
    }
    img
}

fn sam3(dir: &str) -> ras_backends::sam3_onnx::Sam3Onnx {
    use ras_backends::sam3_onnx::{Sam3Onnx, Sam3OnnxConfig};
    Sam3Onnx::new(Sam3OnnxConfig {
        dir: fixtures().join(dir),
        image_size: 16,
        threads: 1,
        ..Default::default()
    })
    .unwrap()
}

#[test]
fn sam3_export_layout_tokenizer_wiring_and_prompt_inputs() {
    use ras_backends::Segmenter;
    // The `sam3_*` layout: CLIP merges-file tokenizer (ids by CLIP's construction: "red</w>"
    // is merge 1 -> 513, "chair</w>" merge 5 -> 517, SOT 518, EOT 519), zero padding.
    let s = sam3("sam3");
    let toks = s.tokenizer().encode("Red  CHAIR", 32);
    assert_eq!(&toks[..4], &[518, 513, 517, 519]);
    assert!(toks[4..].iter().all(|&t| t == 0) && toks.len() == 32);

    // The score rises with the number of real tokens (via language_mask <- text_attention_mask)
    // and is gated by box_masks = true and box_labels = 1: "red" (3 tokens) is below the
    // threshold, "red chair" (4) above.
    let img = half_red(40, 30);
    let dets = s
        .segment(&img, &["red".into(), "red chair".into()])
        .unwrap();
    assert_eq!(
        dets.len(),
        1,
        "{:?}",
        dets.iter().map(|d| (&d.label, d.score)).collect::<Vec<_>>()
    );
    let d = &dets[0];
    assert_eq!(d.label, "red chair");
    assert!((d.score - 1.0 / (1.0 + (-0.5f32).exp())).abs() < 1e-5);
    // The export's pixel boxes use a baked-in size, so the box is the mask's extent; the mask
    // came at the frame's size (original_height/width = 30/40) with no resize by ras.
    assert_eq!(d.bbox, [0.0, 0.0, 20.0, 30.0]);
    assert_eq!((d.mask.width, d.mask.height), (40, 30));
    assert!(d.mask.get(5, 5) && d.mask.get(18, 25) && !d.mask.get(22, 5) && !d.mask.get(39, 29));
}

#[test]
fn sam3_later_exporter_revision_with_a_fixed_box_slot() {
    use ras_backends::Segmenter;
    // 16 padded boxes (every box_masks true, every label 1) or the score is gated to 0.
    let s = sam3("sam3-newer");
    let dets = s
        .segment(&half_red(40, 30), &["red".into(), "red chair".into()])
        .unwrap();
    assert_eq!(dets.len(), 1);
    let d = &dets[0];
    assert!((d.score - 1.0 / (1.0 + (-0.5f32).exp())).abs() < 1e-5);
    // Normalised boxes are used as they are; probabilities thresholded at 0.5.
    assert_eq!(d.bbox, [10.0, 7.5, 30.0, 22.5]);
    assert!(d.mask.get(5, 5) && !d.mask.get(22, 5));
}

#[test]
fn sam3_transformers_layout_eot_padding_attention_mask_and_presence() {
    use ras_backends::Segmenter;
    let s = sam3("sam3-transformers");
    // tokenizer.json with the same vocabulary gives the same ids as the merges file.
    assert_eq!(
        &s.tokenizer().encode("red chair", 32)[..4],
        &[518, 513, 517, 519]
    );
    assert_eq!(s.tokenizer().real_len("red chair", 32), 4);
    let img = half_red(40, 30);
    let dets = s
        .segment(&img, &["red".into(), "red chair".into()])
        .unwrap();
    // Query 1 (logit -8) never passes; query 0 passes only for 4 real tokens AND EOT padding
    // (else -20) AND presence from input_boxes_labels = -10 (else sigmoid(-10)).
    assert_eq!(
        dets.len(),
        1,
        "{:?}",
        dets.iter().map(|d| (&d.label, d.score)).collect::<Vec<_>>()
    );
    let d = &dets[0];
    assert_eq!(d.label, "red chair");
    let sig = |x: f32| 1.0 / (1.0 + (-x).exp());
    assert!((d.score - sig(0.5) * sig(10.0)).abs() < 1e-5, "{}", d.score);
    assert_eq!(d.bbox, [10.0, 7.5, 30.0, 22.5]);
    // The image went in as x / 127.5 - 1: the mask logits (10 * (red - 0.5)) split the halves.
    assert!(d.mask.get(5, 5) && !d.mask.get(22, 5) && !d.mask.get(39, 29));
}

#[test]
fn sam3_missing_export_lists_the_layouts() {
    use ras_backends::sam3_onnx::{Sam3Onnx, Sam3OnnxConfig};
    let e = Sam3Onnx::new(Sam3OnnxConfig {
        dir: fixtures().clone(),
        ..Default::default()
    })
    .err()
    .unwrap()
    .to_string();
    assert!(
        e.contains("sam3-onnx")
            && e.contains("sam3_image_encoder.onnx")
            && e.contains("vision-encoder.onnx")
            && e.contains("does not exist")
            && e.contains("mast3r.onnx"),
        "{e}"
    );
    // Explicit names that mix the layouts: the decoder's inputs cannot be wired.
    let e = Sam3Onnx::new(Sam3OnnxConfig {
        dir: fixtures().clone(),
        image_encoder: Some("sam3-transformers/vision-encoder.onnx".into()),
        language_encoder: Some("sam3-transformers/text-encoder.onnx".into()),
        decoder: Some("sam3/sam3_decoder.onnx".into()),
        tokenizer: Some(fixtures().join("sam3-transformers/tokenizer.json")),
        ..Default::default()
    })
    .err()
    .unwrap()
    .to_string();
    assert!(
        e.contains("sam3_decoder.onnx")
            && e.contains("decoder input `vision_pos_enc_2`")
            && e.contains("fpn_feat_0"),
        "{e}"
    );
}

#[test]
fn vggt_community_export_uses_explicit_matrices_and_static_size() {
    // Static 56x42 input; `input_width` 518 is overridden by the export.
    let v = vggt("vggt_community.onnx", |c| c.input_width = 518).unwrap();
    assert_eq!(v.input_size(112, 84), (56, 42));
    let est = v.estimate(&[grey_frame(112, 84, 51)]).unwrap();
    // EXTRINSICS, not the (different) pose_encoding output.
    let e = est.cameras[0].extrinsics_3x4();
    assert!(
        (e[0][1] + 1.0).abs() < 1e-6 && (e[2][3] - 2.0).abs() < 1e-6,
        "{e:?}"
    );
    assert!((est.cameras[0].intrinsics.fx - 100.0).abs() < 1e-6);
    assert!((est.depth[0].get(5, 7) - 1.4).abs() < 1e-5);
}

#[test]
fn vggt_static_export_pads_a_frame_of_another_aspect_like_vggt() {
    // A square frame into the static 56x42 export: VGGT's "pad" mode puts a 42x42 resize of
    // it in the middle (7 white columns each side) instead of squashing it to 56x42.
    let v = vggt("vggt_community.onnx", |_| {}).unwrap();
    let l = v.layout(84, 84);
    assert_eq!(
        (l.content_width, l.content_height, l.left, l.top),
        (42, 42, 7, 0)
    );
    let est = v.estimate(&[grey_frame(84, 84, 0)]).unwrap();
    let k = est.cameras[0].intrinsics;
    // K_FIXTURE (fx 50, fy 48, cx 28, cy 21 at 56x42): cx loses the 7 padding columns, then
    // everything doubles from 42x42 to 84x84. A squash would give fx = 50 * 84 / 56 = 75.
    assert!(
        (k.fx - 100.0).abs() < 1e-9 && (k.fy - 96.0).abs() < 1e-9,
        "{k:?}"
    );
    assert!(
        (k.cx - 42.0).abs() < 1e-9 && (k.cy - 42.0).abs() < 1e-9,
        "{k:?}"
    );
    // depth = 2 * mean(rgb) + 1: 1.0 on the black frame, 3.0 on the white padding, which must
    // not leak into any frame pixel.
    let d = &est.depth[0];
    assert_eq!((d.width, d.height), (84, 84));
    let worst = d.data.iter().map(|x| (x - 1.0).abs()).fold(0f32, f32::max);
    assert!(worst < 1e-6, "padding leaked: {worst}");
}

#[test]
fn mast3r_community_export_fp16_and_true_shape() {
    let m = Mast3rOnnx::new(Mast3rOnnxConfig {
        model: fixtures().join("mast3r_community.onnx"),
        threads: 1,
        ..Default::default()
    })
    .unwrap();
    // Static 64x64: a 128x128 frame is halved, so a 16 px shift is 8 model px (one grid step).
    assert_eq!(m.input_size(128, 128), (64, 64));
    let a = texture(128, 128);
    let mut b = Image::new(128, 128, 3);
    b.data.fill(128);
    for y in 0..128u32 {
        for x in 16..128u32 {
            let (d, s) = (
                ((y * 128 + x) * 3) as usize,
                ((y * 128 + x - 16) * 3) as usize,
            );
            b.data[d..d + 3].copy_from_slice(&a.data[s..s + 3]);
        }
    }
    // A wrong true_shape would zero the descriptors (every match degenerate).
    let matches = m.match_pair(&a, &b, None).unwrap();
    let good = matches
        .iter()
        .filter(|p| (p.b[0] - p.a[0] - 16.0).abs() < 1.0 && (p.b[1] - p.a[1]).abs() < 1.0)
        .count();
    assert!(
        good >= 10 && good as f64 > 0.8 * matches.len() as f64,
        "{good}/{}",
        matches.len()
    );
}

fn rgb_frame(w: u32, h: u32, rgb: [u8; 3]) -> Image {
    let mut img = Image::new(w, h, 3);
    for px in img.data.chunks_mut(3) {
        px.copy_from_slice(&rgb);
    }
    img
}

#[test]
fn lpips_onnx_scales_to_minus_one_one_and_keeps_channel_order() {
    use ras_backends::perceptual_onnx::LpipsOnnx;
    let m = LpipsOnnx::new(&fixtures().join("lpips.onnx"), None).unwrap();
    let a = rgb_frame(20, 12, [51, 10, 200]);
    assert_eq!(m.distance(&a, &a).unwrap(), 0.0);
    // The fixture measures the red channel only: green/blue differences must not count, and the
    // red difference is (204 - 51) / 127.5 = 1.2 in LPIPS's [-1, 1] scale.
    let b = rgb_frame(20, 12, [204, 250, 0]);
    let d = m.distance(&a, &b).unwrap();
    assert!((d - 1.44).abs() < 1e-5, "{d}");
    let err = m
        .distance(&a, &rgb_frame(10, 12, [0; 3]))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("lpips-onnx") && err.contains("differ in size"),
        "{err}"
    );
}

#[test]
fn musiq_onnx_resizes_to_a_static_input_and_scales_to_unit_range() {
    use ras_backends::perceptual_onnx::MusiqOnnx;
    let m = MusiqOnnx::new(&fixtures().join("musiq.onnx"), None).unwrap();
    // 64x48 is resized to the export's static 32x32; a uniform image keeps its mean.
    let s = m.score(&rgb_frame(64, 48, [51, 255, 255])).unwrap();
    assert!((s - 20.0).abs() < 1e-3, "{s}");
}

#[test]
fn perceptual_backends_name_themselves_and_the_file_on_a_wrong_model() {
    use ras_backends::perceptual_onnx::{LpipsOnnx, MusiqOnnx};
    let f = fixtures().join("wrong_names.onnx");
    let e = LpipsOnnx::new(&f, None).err().unwrap().to_string();
    assert!(
        e.contains("lpips-onnx") && e.contains("wrong_names.onnx") && e.contains("in0"),
        "{e}"
    );
    let e = MusiqOnnx::new(&f, None).err().unwrap().to_string();
    assert!(e.contains("musiq-onnx") && e.contains("image"), "{e}");
    let e = MusiqOnnx::new(&fixtures().join("absent.onnx"), None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("does not exist"), "{e}");
}

#[test]
fn vggt_static_frame_count_moves_the_last_chunk_back_instead_of_padding() {
    let v = vggt("vggt_static_frames.onnx", |c| {
        c.max_frames = 32; // overridden by the export's 4 frames
        c.overlap = 1;
    })
    .unwrap();
    assert_eq!(v.chunks(4).unwrap(), vec![(0, 4)]);
    assert_eq!(v.chunks(10).unwrap(), vec![(0, 4), (3, 7), (6, 10)]);
    // 9 frames: a 4-frame chunk at 6 would need frames 6..10; it moves back to 5..9.
    assert_eq!(v.chunks(9).unwrap(), vec![(0, 4), (3, 7), (5, 9)]);
    let e = v.chunks(3).unwrap_err().to_string();
    assert!(e.contains("exactly 4 frames") && e.contains("has 3"), "{e}");
    let frames: Vec<Image> = (0..9u32)
        .map(|i| {
            let mut img = Image::new(56, 42, 3);
            for y in 0..42 {
                for x in 0..56 {
                    let p = ((y * 56 + x) * 3) as usize;
                    img.data[p..p + 3].copy_from_slice(&[
                        (4 * x) as u8,
                        (5 * y) as u8,
                        (20 + 25 * i) as u8,
                    ]);
                }
            }
            img
        })
        .collect();
    let est = v.estimate(&frames).unwrap();
    assert_eq!(est.cameras.len(), 9);
    // Frame 8 came from the moved-back chunk (aligned on its 2 shared frames); its depth still
    // follows its own pixels.
    let want = 2.0 * ((40.0 + 50.0 + 220.0) / 3.0 / 255.0) + 1.0;
    assert!(
        (est.depth[8].get(10, 10) - want).abs() < 1e-4,
        "{}",
        est.depth[8].get(10, 10)
    );
    // overlap >= the static frame count cannot be aligned.
    let e = vggt("vggt_static_frames.onnx", |c| c.overlap = 4)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("exactly 4 frames"), "{e}");
}
