//! Loading ONNX Runtime and ONNX models, with errors that name the backend and the file.
//!
//! WHY load-dynamic: the project's machines cannot download ORT's prebuilt binaries, but the
//! PyPI wheel `onnxruntime` ships `onnxruntime/capi/libonnxruntime.so.1.*`, which needs only
//! libc/libstdc++. The library is located, in order, by: the backend config's `ort_dylib`, env
//! `ORT_DYLIB_PATH`, then the installed Python package's `capi` folder. The path is checked
//! before `ort::init_from`, because ort panics (rather than erroring) on a bad path.
//!
//! ORT can be initialised only once per process; later calls reuse the first library.
//!
//! Execution providers: each ONNX backend's config has `providers`, tried in order. Unset, they
//! come from env `RAS_ORT_PROVIDERS` (comma-separated, e.g. `cuda,cpu`: one switch for every
//! backend when moving between a laptop and a GPU server), else `cpu`. `cuda` / `cuda:N` and
//! `tensorrt` / `tensorrt:N` need a libonnxruntime built with them (the PyPI wheel
//! `onnxruntime-gpu`: point `ORT_DYLIB_PATH` or `ort_dylib` at its `capi/libonnxruntime.so.*`)
//! and the CUDA libraries it links. A provider that cannot be used is
//! an error naming the backend, the file and the reason, unless a later entry (e.g. `cpu`) takes
//! over, which is logged: a silent fallback would make a GPU run quietly 100x slower.
//! [`OnnxModel::provider`] says which one a session got (`ras models check` prints it).
//!
//! Half-precision exports (common: MASt3R's and SAM3's community exporters default to fp16)
//! are accepted wherever f32 is expected: [`f32_input`] converts to the declared element type
//! and [`OnnxModel::run`] converts f16 outputs back, so backends are written once, in f32.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ort::ep::ExecutionProvider;
use ort::session::builder::SessionBuilder;
use ort::session::{Session, SessionInputValue};
use ort::value::{TensorElementType, ValueType};
use serde::{Deserialize, Serialize};

use crate::BackendError;

static ENV: OnceLock<Result<(PathBuf, ort::environment::Environment), String>> = OnceLock::new();
static INIT_LOCK: Mutex<()> = Mutex::new(());

/// Finds `libonnxruntime.so*` in the Python package's `capi` folder.
fn python_capi_dylib() -> Result<PathBuf, String> {
    let out = std::process::Command::new("python3")
        .args([
            "-c",
            "import onnxruntime,os;print(os.path.dirname(onnxruntime.__file__))",
        ])
        .output()
        .map_err(|e| format!("cannot run python3 to locate onnxruntime ({e})"))?;
    if !out.status.success() {
        return Err("python3 cannot import onnxruntime (pip install onnxruntime)".into());
    }
    let capi = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()).join("capi");
    let mut libs: Vec<PathBuf> = std::fs::read_dir(&capi)
        .map_err(|e| format!("{}: {e}", capi.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .to_string();
            (n.starts_with("libonnxruntime.so")
                || n == "libonnxruntime.dylib"
                || n == "onnxruntime.dll")
                && !n.contains("providers")
        })
        .collect();
    libs.sort();
    libs.pop()
        .ok_or_else(|| format!("no libonnxruntime in {}", capi.display()))
}

/// Resolves the ORT shared library path (see the module docs for the order).
pub fn resolve_dylib(explicit: Option<&Path>) -> Result<PathBuf, String> {
    let (p, source) = if let Some(p) = explicit {
        (p.to_path_buf(), "config `ort_dylib`")
    } else if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        (PathBuf::from(p), "env ORT_DYLIB_PATH")
    } else {
        return python_capi_dylib().map_err(|e| {
            format!("ONNX Runtime library not found: set `ort_dylib` or ORT_DYLIB_PATH, or pip install onnxruntime ({e})")
        });
    };
    if p.is_file() {
        Ok(p)
    } else {
        Err(format!(
            "ONNX Runtime library {} (from {source}) does not exist",
            p.display()
        ))
    }
}

/// The process-wide ORT environment, initialised on first use.
pub fn environment(
    explicit: Option<&Path>,
) -> Result<&'static ort::environment::Environment, String> {
    let _g = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let r = ENV.get_or_init(|| {
        let path = resolve_dylib(explicit)?;
        let builder =
            ort::init_from(&path).map_err(|e| format!("loading {}: {e}", path.display()))?;
        let env = builder
            .with_name("ras")
            .build()
            .map_err(|e| format!("ORT environment: {e}"))?;
        Ok((path, env))
    });
    match r {
        Ok((path, env)) => {
            if let Some(p) = explicit {
                if p != path {
                    tracing::warn!(
                        "ONNX Runtime already loaded from {}; ignoring {}",
                        path.display(),
                        p.display()
                    );
                }
            }
            Ok(env)
        }
        Err(e) => Err(e.clone()),
    }
}

/// Where a session runs, as written in a backend config's `providers` list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Provider {
    /// ONNX Runtime's default CPU provider (always available).
    Cpu,
    /// CUDA on this device index.
    Cuda(i32),
    /// TensorRT on this device index (ORT falls back to CUDA/CPU per node where TensorRT cannot).
    TensorRt(i32),
}

impl std::fmt::Display for Provider {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Provider::Cpu => f.write_str("cpu"),
            Provider::Cuda(d) => write!(f, "cuda:{d}"),
            Provider::TensorRt(d) => write!(f, "tensorrt:{d}"),
        }
    }
}

impl std::str::FromStr for Provider {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, dev) = match s.split_once(':') {
            Some((k, d)) => {
                let bad = || {
                    format!("execution provider `{s}`: the device after `:` must be an index >= 0")
                };
                let d = d
                    .trim()
                    .parse::<i32>()
                    .ok()
                    .filter(|d| *d >= 0)
                    .ok_or_else(bad)?;
                (k, Some(d))
            }
            None => (s, None),
        };
        match (kind.trim().to_ascii_lowercase().as_str(), dev) {
            ("cpu", None) => Ok(Provider::Cpu),
            ("cuda", d) => Ok(Provider::Cuda(d.unwrap_or(0))),
            ("tensorrt" | "trt", d) => Ok(Provider::TensorRt(d.unwrap_or(0))),
            _ => Err(format!(
                "unknown execution provider `{s}` (expected cpu, cuda, cuda:N, tensorrt or tensorrt:N)"
            )),
        }
    }
}

impl TryFrom<String> for Provider {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<Provider> for String {
    fn from(p: Provider) -> String {
        p.to_string()
    }
}

/// What a `providers` list means: itself, or when empty env `RAS_ORT_PROVIDERS`, else `[cpu]`.
pub fn effective_providers(configured: &[Provider]) -> Result<Vec<Provider>, String> {
    if !configured.is_empty() {
        return Ok(configured.to_vec());
    }
    match std::env::var("RAS_ORT_PROVIDERS") {
        Ok(v) if !v.trim().is_empty() => v
            .split(',')
            .map(|p| p.parse::<Provider>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| format!("env RAS_ORT_PROVIDERS={v:?}: {e}")),
        _ => Ok(vec![Provider::Cpu]),
    }
}

/// Registers `p` on `b`. CPU needs no registration (ORT always has it, and places there what
/// another provider cannot run).
fn register(b: &mut SessionBuilder, p: Provider) -> Result<(), String> {
    match p {
        Provider::Cpu => Ok(()),
        // The arena grows by what is asked, not by powers of two: VGGT's global attention asks
        // for single tensors of ~18 GB (16 frames), which doubling would round up to 32 GB.
        Provider::Cuda(d) => register_one(
            b,
            ort::ep::CUDA::default()
                .with_device_id(d)
                .with_arena_extend_strategy(ort::ep::ArenaExtendStrategy::SameAsRequested),
        ),
        Provider::TensorRt(d) => register_one(b, ort::ep::TensorRT::default().with_device_id(d)),
    }
}

fn register_one<E: ExecutionProvider>(b: &mut SessionBuilder, ep: E) -> Result<(), String> {
    match E::is_available() {
        Ok(true) => {}
        Ok(false) => {
            let dylib = ENV
                .get()
                .and_then(|r| r.as_ref().ok())
                .map(|(path, _)| path.display().to_string())
                .unwrap_or_default();
            return Err(format!(
                "the ONNX Runtime library {dylib} was built without {} (the onnxruntime-gpu \
                 wheel's capi/libonnxruntime.so.* has it)",
                E::NAME
            ));
        }
        Err(e) => return Err(format!("cannot list ONNX Runtime's providers: {e}")),
    }
    ep.register(b).map_err(|e| {
        format!("registration failed (are the CUDA / cuDNN libraries it needs on the library path?): {e}")
    })
}

/// An output tensor copied out of ORT, converted to f32 (bool/int outputs become numbers).
#[derive(Clone, Debug)]
pub struct OutTensor {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// Values, row-major, converted to f32.
    pub data: Vec<f32>,
}

/// A loaded model: the session (behind a mutex: `Session::run` needs `&mut`) plus its
/// input/output signature for validation.
pub struct OnnxModel {
    /// Backend name, for errors.
    pub backend: String,
    /// The ONNX file loaded.
    pub file: PathBuf,
    session: Mutex<Session>,
    /// Declared inputs (name, type with shape; dynamic axes negative).
    pub inputs: Vec<(String, ValueType)>,
    /// Declared outputs (name, type with shape).
    pub outputs: Vec<(String, ValueType)>,
    /// The execution provider the session got (the first usable one of the config's list).
    pub provider: Provider,
}

impl std::fmt::Debug for OnnxModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxModel")
            .field("backend", &self.backend)
            .field("file", &self.file)
            .finish()
    }
}

impl OnnxModel {
    /// Loads `file`; `threads` = 0 leaves ORT's default intra-op thread count; `providers` are
    /// tried in order (empty: see [`effective_providers`]).
    pub fn load(
        backend: &str,
        file: &Path,
        ort_dylib: Option<&Path>,
        threads: usize,
        providers: &[Provider],
    ) -> Result<Self, BackendError> {
        let err = |message: String| BackendError::Model {
            backend: backend.into(),
            file: file.to_path_buf(),
            message,
        };
        if !file.is_file() {
            return Err(err("model file does not exist".into()));
        }
        let env = environment(ort_dylib).map_err(&err)?;
        let list = effective_providers(providers).map_err(&err)?;
        // One whole session build per provider: some failures (a device index that does not
        // exist, a CUDA library that does not load) only surface when the session is created.
        let mut failed: Vec<String> = Vec::new();
        let mut built = None;
        for &p in &list {
            let mut b = Session::builder(env).map_err(|e| err(format!("session builder: {e}")))?;
            if threads > 0 {
                b = b
                    .with_intra_threads(threads)
                    .map_err(|e| err(format!("threads: {e}")))?;
            }
            if let Err(e) = register(&mut b, p) {
                failed.push(format!("{p}: {e}"));
                continue;
            }
            match b.commit_from_file(file) {
                Ok(s) => {
                    built = Some((s, p));
                    break;
                }
                Err(e) if p == Provider::Cpu => {
                    return Err(err(format!("ONNX Runtime cannot load it: {e}")))
                }
                Err(e) => failed.push(format!("{p}: ONNX Runtime cannot load it there: {e}")),
            }
        }
        let Some((session, provider)) = built else {
            return Err(err(format!(
                "no execution provider in {:?} could be used ({}); add `cpu` to `providers` to \
                 fall back",
                list.iter().map(|p| p.to_string()).collect::<Vec<_>>(),
                failed.join("; ")
            )));
        };
        if !failed.is_empty() {
            tracing::warn!(
                backend,
                file = %file.display(),
                "execution provider {provider} used instead of: {}",
                failed.join("; ")
            );
        }
        let inputs = session
            .inputs()
            .iter()
            .map(|o| (o.name().to_string(), o.dtype().clone()))
            .collect();
        let outputs = session
            .outputs()
            .iter()
            .map(|o| (o.name().to_string(), o.dtype().clone()))
            .collect();
        Ok(OnnxModel {
            backend: backend.into(),
            file: file.to_path_buf(),
            session: Mutex::new(session),
            inputs,
            outputs,
            provider,
        })
    }

    /// A [`BackendError::Model`] naming this backend and file.
    pub fn err(&self, message: String) -> BackendError {
        BackendError::Model {
            backend: self.backend.clone(),
            file: self.file.clone(),
            message,
        }
    }

    fn names(list: &[(String, ValueType)]) -> String {
        list.iter()
            .map(|(n, t)| format!("{n}: {t}"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// `name [d0,d1,..] type` of an input, `?` for dynamic axes: for human summaries.
    pub fn describe_input(&self, name: &str) -> String {
        self.inputs
            .iter()
            .find(|(n, _)| n == name)
            .map(|(n, vt)| {
                let dims: Vec<String> = vt
                    .tensor_shape()
                    .map(|s| {
                        s.iter()
                            .map(|&d| if d < 0 { "?".into() } else { d.to_string() })
                            .collect()
                    })
                    .unwrap_or_default();
                let ty = vt
                    .tensor_type()
                    .map(|t| t.to_string())
                    .unwrap_or_else(|| "?".into());
                format!("{n} [{}] {ty}", dims.join(","))
            })
            .unwrap_or_else(|| format!("{name} (absent)"))
    }

    /// Whether the export declares output `name` (to pick between export layouts).
    pub fn has_output(&self, name: &str) -> bool {
        self.outputs.iter().any(|(n, _)| n == name)
    }

    /// Whether the export declares input `name`.
    pub fn has_input(&self, name: &str) -> bool {
        self.inputs.iter().any(|(n, _)| n == name)
    }

    /// Checks that input `name` exists with element type `ty` and rank `rank`, and that every
    /// dimension given in `dims` (index, size) is either that size or dynamic. Returns the
    /// declared shape (-1 for dynamic axes).
    pub fn expect_input(
        &self,
        name: &str,
        ty: TensorElementType,
        rank: usize,
        dims: &[(usize, i64)],
    ) -> Result<Vec<i64>, BackendError> {
        let Some((_, vt)) = self.inputs.iter().find(|(n, _)| n == name) else {
            return Err(self.err(format!(
                "expected an input named `{name}`; the model has inputs [{}]",
                Self::names(&self.inputs)
            )));
        };
        self.check(name, vt, ty, rank, dims)
    }

    /// As [`Self::expect_input`], for outputs.
    pub fn expect_output(
        &self,
        name: &str,
        ty: TensorElementType,
        rank: &[usize],
    ) -> Result<Vec<i64>, BackendError> {
        self.expect_output_of(name, &[ty], rank)
    }

    /// As [`Self::expect_output`], accepting any of `types` (e.g. masks as f32 or bool).
    pub fn expect_output_of(
        &self,
        name: &str,
        types: &[TensorElementType],
        rank: &[usize],
    ) -> Result<Vec<i64>, BackendError> {
        let Some((_, vt)) = self.outputs.iter().find(|(n, _)| n == name) else {
            return Err(self.err(format!(
                "expected an output named `{name}`; the model has outputs [{}]",
                Self::names(&self.outputs)
            )));
        };
        let r = vt.tensor_shape().map(|s| s.len()).unwrap_or(0);
        if !rank.contains(&r) {
            return Err(self.err(format!("output `{name}` is {vt}; expected rank {rank:?}")));
        }
        let ty = vt
            .tensor_type()
            .filter(|t| types.contains(t))
            .unwrap_or(types[0]);
        self.check(name, vt, ty, r, &[])
    }

    fn check(
        &self,
        name: &str,
        vt: &ValueType,
        ty: TensorElementType,
        rank: usize,
        dims: &[(usize, i64)],
    ) -> Result<Vec<i64>, BackendError> {
        let (Some(t), Some(shape)) = (vt.tensor_type(), vt.tensor_shape()) else {
            return Err(self.err(format!("`{name}` is {vt}, not a tensor")));
        };
        let float_ok = ty == TensorElementType::Float32 && t == TensorElementType::Float16;
        if (t != ty && !float_ok) || shape.len() != rank {
            return Err(self.err(format!("`{name}` is {vt}; expected {ty} with rank {rank}")));
        }
        for &(i, d) in dims {
            if shape[i] >= 0 && shape[i] != d {
                return Err(self.err(format!(
                    "`{name}` has size {} on axis {i}; expected {d} (shape {vt})",
                    shape[i]
                )));
            }
        }
        Ok(shape.to_vec())
    }

    /// Runs the model and hands back its outputs as ORT values, in the model's output order:
    /// for feeding another model without copying or converting them.
    pub fn run_values(
        &self,
        inputs: Vec<(String, SessionInputValue<'_>)>,
    ) -> Result<Vec<(String, ort::value::DynValue)>, BackendError> {
        let mut session = self.session.lock().unwrap_or_else(|e| e.into_inner());
        let outputs = session
            .run(inputs)
            .map_err(|e| self.err(format!("inference failed: {e}")))?;
        Ok(outputs
            .into_iter()
            .map(|(n, v)| (n.to_string(), v))
            .collect())
    }

    /// Runs the model and copies every output out as f32.
    pub fn run(
        &self,
        inputs: Vec<(String, SessionInputValue<'_>)>,
    ) -> Result<HashMap<String, OutTensor>, BackendError> {
        let mut session = self.session.lock().unwrap_or_else(|e| e.into_inner());
        let outputs = session
            .run(inputs)
            .map_err(|e| self.err(format!("inference failed: {e}")))?;
        let mut out = HashMap::new();
        for (name, value) in outputs.iter() {
            let conv = |e: ort::Error| self.err(format!("output `{name}`: {e}"));
            let t = if let Ok((s, d)) = value.try_extract_tensor::<f32>() {
                OutTensor {
                    shape: s.iter().map(|&x| x as usize).collect(),
                    data: d.to_vec(),
                }
            } else if let Ok((s, d)) = value.try_extract_tensor::<half::f16>() {
                OutTensor {
                    shape: s.iter().map(|&x| x as usize).collect(),
                    data: d.iter().map(|h| h.to_f32()).collect(),
                }
            } else if let Ok((s, d)) = value.try_extract_tensor::<bool>() {
                OutTensor {
                    shape: s.iter().map(|&x| x as usize).collect(),
                    data: d.iter().map(|&b| b as u8 as f32).collect(),
                }
            } else if let Ok((s, d)) = value.try_extract_tensor::<i64>() {
                OutTensor {
                    shape: s.iter().map(|&x| x as usize).collect(),
                    data: d.iter().map(|&b| b as f32).collect(),
                }
            } else {
                let (s, d) = value.try_extract_tensor::<u8>().map_err(conv)?;
                OutTensor {
                    shape: s.iter().map(|&x| x as usize).collect(),
                    data: d.iter().map(|&b| b as f32).collect(),
                }
            };
            out.insert(name.to_string(), t);
        }
        Ok(out)
    }
}

/// Takes output `name` from a run's outputs, or errors naming it.
pub fn take(
    model: &OnnxModel,
    outs: &mut HashMap<String, OutTensor>,
    name: &str,
) -> Result<OutTensor, BackendError> {
    outs.remove(name)
        .ok_or_else(|| model.err(format!("inference produced no output `{name}`")))
}

/// Helper: an owned float tensor input, converted to f16 when the model declares `name` so.
pub fn f32_input(
    model: &OnnxModel,
    name: &str,
    shape: Vec<usize>,
    data: Vec<f32>,
) -> Result<(String, SessionInputValue<'static>), BackendError> {
    let e = |e: ort::Error| model.err(format!("input `{name}`: {e}"));
    let half = model
        .inputs
        .iter()
        .any(|(n, vt)| n == name && vt.tensor_type() == Some(TensorElementType::Float16));
    let v: SessionInputValue<'static> = if half {
        let d: Vec<half::f16> = data.into_iter().map(half::f16::from_f32).collect();
        ort::value::Tensor::from_array((shape, d))
            .map_err(e)?
            .into()
    } else {
        ort::value::Tensor::from_array((shape, data))
            .map_err(e)?
            .into()
    };
    Ok((name.to_string(), v))
}

/// A u8 tensor input `name` of `shape` (row-major `data`), for [`OnnxModel::run`].
pub fn u8_input(
    model: &OnnxModel,
    name: &str,
    shape: Vec<usize>,
    data: Vec<u8>,
) -> Result<(String, SessionInputValue<'static>), BackendError> {
    let t = ort::value::Tensor::from_array((shape, data))
        .map_err(|e| model.err(format!("input `{name}`: {e}")))?;
    Ok((name.to_string(), t.into()))
}

/// An i64 tensor input `name` of `shape` (row-major `data`), for [`OnnxModel::run`].
pub fn i64_input(
    model: &OnnxModel,
    name: &str,
    shape: Vec<usize>,
    data: Vec<i64>,
) -> Result<(String, SessionInputValue<'static>), BackendError> {
    let t = ort::value::Tensor::from_array((shape, data))
        .map_err(|e| model.err(format!("input `{name}`: {e}")))?;
    Ok((name.to_string(), t.into()))
}
