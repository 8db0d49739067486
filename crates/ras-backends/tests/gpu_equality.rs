//! CPU vs CUDA: the same ONNX file, fed the same inputs, must give the same outputs on ONNX
//! Runtime's CPU and CUDA execution providers, within floating-point tolerance (CUDA may use
//! TF32 matrix units and other reduction orders, so bit equality is not expected).
//!
//! These tests need an NVIDIA GPU and ONNX Runtime's GPU build, so they are `#[ignore]`d with a
//! reason that `cargo test` prints: CI (CPU-only) lists them as ignored, never as passed. Run
//! them on a GPU machine (GPU.md has the whole recipe):
//!
//! ```sh
//! ORT_DYLIB_PATH=/path/to/onnxruntime/capi/libonnxruntime.so.1.32.0 \
//! RAS_GPU_EQ_FILES=models/vggt.onnx,models/mast3r.onnx \
//!   cargo test --release -p ras-backends --test gpu_equality -- --ignored --nocapture
//! ```
//!
//! With `--ignored` on a machine without a usable CUDA provider they FAIL, naming the provider
//! error: a GPU check that cannot run must not look like one that passed.
//!
//! Inputs are seeded random values: floats in [0, 1], uint8 in 0..=255, int64 in 1..=400 (token
//! ids, sizes), bools half true. Dynamic axes get 2 on axis 0 and 32 elsewhere. Every output is
//! compared by relative L2 error ||cuda - cpu|| / ||cpu|| against RAS_GPU_EQ_TOL (default 1e-2
//! for f32 models, 5e-2 where an input is f16), and must have the same shape and no NaN where
//! the CPU has none.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use ort::session::SessionInputValue;
use ort::value::TensorElementType;
use ras_backends::ort_runtime::{OnnxModel, OutTensor, Provider};

/// xorshift64*: deterministic inputs without a dependency.
struct Rng(u64);
impl Rng {
    fn bits(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn unit(&mut self) -> f32 {
        (self.bits() >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn inputs(model: &OnnxModel, seed: u64) -> Vec<(String, SessionInputValue<'static>)> {
    let mut rng = Rng(seed | 1);
    let mut out = Vec::new();
    for (name, vt) in &model.inputs {
        let shape: Vec<usize> = vt
            .tensor_shape()
            .map(|s| {
                s.iter()
                    .enumerate()
                    .map(|(i, &d)| match (d, i) {
                        (d, _) if d > 0 => d as usize,
                        (_, 0) => 2,
                        _ => 32,
                    })
                    .collect()
            })
            .unwrap_or_default();
        let n: usize = shape.iter().product();
        let v = match vt.tensor_type() {
            Some(TensorElementType::Float32 | TensorElementType::Float16) => {
                let d: Vec<f32> = (0..n).map(|_| rng.unit()).collect();
                ras_backends::ort_runtime::f32_input(model, name, shape, d).unwrap()
            }
            Some(TensorElementType::Uint8) => {
                let d: Vec<u8> = (0..n).map(|_| (rng.bits() >> 56) as u8).collect();
                ras_backends::ort_runtime::u8_input(model, name, shape, d).unwrap()
            }
            Some(TensorElementType::Int64) => {
                let d: Vec<i64> = (0..n).map(|_| 1 + (rng.bits() % 400) as i64).collect();
                ras_backends::ort_runtime::i64_input(model, name, shape, d).unwrap()
            }
            Some(TensorElementType::Bool) => {
                let d: Vec<bool> = (0..n).map(|_| rng.bits() >> 63 == 1).collect();
                let t = ort::value::Tensor::from_array((shape, d)).unwrap();
                (name.clone(), t.into())
            }
            other => panic!(
                "{}: input `{name}` of type {other:?} is not supported by this test",
                model.file.display()
            ),
        };
        out.push(v);
    }
    out
}

fn rel_l2(a: &[f32], b: &[f32]) -> f64 {
    let (mut num, mut den) = (0f64, 0f64);
    for (&x, &y) in a.iter().zip(b) {
        num += (x as f64 - y as f64).powi(2);
        den += (y as f64).powi(2);
    }
    (num / den.max(1e-30)).sqrt()
}

/// Runs `file` on CPU and CUDA with the same inputs; returns one line per output, or the
/// failures.
fn compare(file: &Path) -> Result<Vec<String>, Vec<String>> {
    let cpu = OnnxModel::load("gpu-equality", file, None, 0, &[Provider::Cpu])
        .unwrap_or_else(|e| panic!("{e}"));
    let cuda = OnnxModel::load("gpu-equality", file, None, 0, &[Provider::Cuda(0)])
        .unwrap_or_else(|e| panic!("CUDA provider needed for this test: {e}"));
    assert_eq!(cuda.provider, Provider::Cuda(0));
    let half = cpu
        .inputs
        .iter()
        .any(|(_, vt)| vt.tensor_type() == Some(TensorElementType::Float16));
    let tol: f64 = std::env::var("RAS_GPU_EQ_TOL")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if half { 5e-2 } else { 1e-2 });
    let t = std::time::Instant::now();
    let a: HashMap<String, OutTensor> = cpu.run(inputs(&cpu, 7)).unwrap();
    let cpu_s = t.elapsed().as_secs_f64();
    let _ = cuda.run(inputs(&cuda, 7)).unwrap(); // warm-up (kernel selection)
    let t = std::time::Instant::now();
    let b: HashMap<String, OutTensor> = cuda.run(inputs(&cuda, 7)).unwrap();
    let cuda_s = t.elapsed().as_secs_f64();
    let (mut ok, mut bad) = (Vec::new(), Vec::new());
    let name = file.file_name().unwrap().to_string_lossy().to_string();
    let mut names: Vec<&String> = a.keys().collect();
    names.sort();
    for k in names {
        let (x, y) = (&a[k], &b[k]);
        if x.shape != y.shape {
            bad.push(format!(
                "{name} `{k}`: shape cpu {:?} vs cuda {:?}",
                x.shape, y.shape
            ));
            continue;
        }
        let cpu_finite = x.data.iter().all(|v| v.is_finite());
        let cuda_nan = y.data.iter().any(|v| v.is_nan());
        let e = rel_l2(&y.data, &x.data);
        let max = x
            .data
            .iter()
            .zip(&y.data)
            .map(|(p, q)| (p - q).abs())
            .fold(0f32, f32::max);
        let line = format!(
            "{name} `{k}` {:?}: rel L2 {e:.2e}, max |diff| {max:.2e} (tol {tol:.0e}; cpu {cpu_s:.2} s, cuda {cuda_s:.3} s)",
            x.shape
        );
        if (cpu_finite && cuda_nan) || e.is_nan() || e > tol {
            bad.push(line);
        } else {
            ok.push(line);
        }
    }
    if bad.is_empty() {
        Ok(ok)
    } else {
        Err(bad.into_iter().chain(ok).collect())
    }
}

fn check_all(files: &[PathBuf]) {
    let mut failures = Vec::new();
    for f in files {
        match compare(f) {
            Ok(lines) => lines.iter().for_each(|l| println!("ok   {l}")),
            Err(lines) => {
                lines.iter().for_each(|l| println!("FAIL {l}"));
                failures.extend(lines);
            }
        }
    }
    assert!(
        failures.is_empty(),
        "CPU and CUDA disagree:\n{}",
        failures.join("\n")
    );
}

#[test]
#[ignore = "needs an NVIDIA GPU and onnxruntime-gpu (ORT_DYLIB_PATH); run with --ignored on a GPU machine, see GPU.md"]
fn fixture_models_agree_on_cpu_and_cuda() {
    let dir = std::env::temp_dir().join(format!("ras-gpu-eq-fixtures-{}", std::process::id()));
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts/make_onnx_fixtures.py");
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(&dir)
        .output()
        .expect("python3 with onnx is needed to make the fixtures");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let files: Vec<PathBuf> = [
        "vggt_extrinsics.onnx",
        "vggt_pose_enc.onnx",
        "mast3r.onnx",
        "mast3r_community.onnx",
        "lpips.onnx",
        "musiq.onnx",
    ]
    .iter()
    .map(|f| dir.join(f))
    .collect();
    check_all(&files);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[ignore = "needs an NVIDIA GPU, onnxruntime-gpu (ORT_DYLIB_PATH) and RAS_GPU_EQ_FILES (real exports); see GPU.md"]
fn real_exports_agree_on_cpu_and_cuda() {
    let files = std::env::var("RAS_GPU_EQ_FILES").expect(
        "set RAS_GPU_EQ_FILES to a comma-separated list of ONNX exports (e.g. the VGGT, MASt3R \
         and SAM3 image-encoder files that scripts/gpu/export_models.py writes)",
    );
    let files: Vec<PathBuf> = files
        .split(',')
        .filter(|f| !f.trim().is_empty())
        .map(|f| PathBuf::from(f.trim()))
        .collect();
    assert!(!files.is_empty(), "RAS_GPU_EQ_FILES is empty");
    check_all(&files);
}
