//! Loading external node plugins (shared libraries with the C ABI of [`ras_plugin_api::abi`]).
//!
//! A library is checked before use (its ABI version symbol first, then a manifest that must
//! parse, then the typed port layout version of each node that declares one), and is never unloaded: node tasks may still hold function pointers into it, and some
//! libraries (TLS destructors, runtime threads) cannot be unloaded safely anyway.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ras_plugin_api::abi::{
    self, AbiVersionFn, FreeFn, ManifestFn, NodeManifest, PluginManifest, RasBuffer, RunFn,
    RunStatus,
};

use crate::hash::hash_path;
use crate::node::{Node, NodeContext, NodeError, NodeInputs, NodeOutputs};
use crate::registry::{DuplicateType, Origin, Registry};

/// Why a plugin library was refused. Every variant names the library file; nothing of a refused
/// library is registered.
#[derive(Debug, thiserror::Error)]
pub enum PluginError {
    /// The dynamic loader could not open the library (missing file, unresolved symbols).
    #[error("plugin {path}: cannot load library: {message}")]
    Load {
        /// The library file.
        path: PathBuf,
        /// The loader's message.
        message: String,
    },
    /// The library lacks an entry point that `declare_plugin!` exports.
    #[error("plugin {path}: missing symbol `{symbol}` (was it built with ras_plugin_api::declare_plugin!?)")]
    Symbol {
        /// The library file.
        path: PathBuf,
        /// The missing symbol.
        symbol: String,
    },
    /// Built against another version of the C ABI; calling it would be undefined behaviour.
    #[error("plugin {path}: ABI version {found}, but this ras speaks ABI version {expected}; rebuild the plugin against the matching ras-plugin-api")]
    AbiMismatch {
        /// The library file.
        path: PathBuf,
        /// The ABI version the plugin reports.
        found: u32,
        /// [`ras_plugin_api::abi::ABI_VERSION`] of this build.
        expected: u32,
    },
    /// A node type declares a typed port layout (ras-types) other than this build's, so its
    /// values would be misread.
    #[error("plugin {path}: node type `{node}` was built against port layout version {found} (ras-types), but this ras uses layout version {expected}; rebuild the plugin against the matching ras-types")]
    LayoutMismatch {
        /// The library file.
        path: PathBuf,
        /// The node type.
        node: String,
        /// The layout version the node type declares.
        found: u32,
        /// The registry's layout version.
        expected: u32,
    },
    /// A node type declares a typed port layout, but the host registered none to compare.
    #[error("plugin {path}: node type `{node}` uses port layout version {found} (ras-types), but this ras registered no typed port layouts")]
    NoLayouts {
        /// The library file.
        path: PathBuf,
        /// The node type.
        node: String,
        /// The layout version the node type declares.
        found: u32,
    },
    /// The manifest JSON does not parse or is inconsistent.
    #[error("plugin {path}: bad manifest: {message}")]
    Manifest {
        /// The library file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A node type name is already registered (by a built-in or another plugin).
    #[error("plugin {path}: {source}")]
    Duplicate {
        /// The library file.
        path: PathBuf,
        /// Which name and which two origins.
        source: Box<DuplicateType>,
    },
}

struct Library {
    run: RunFn,
    free: FreeFn,
}

/// One node type served by a plugin library.
struct PluginNodeProxy {
    lib: Arc<Library>,
    manifest: NodeManifest,
    plugin: String,
}

impl Node for PluginNodeProxy {
    fn manifest(&self) -> &NodeManifest {
        &self.manifest
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let values: BTreeMap<String, ras_plugin_api::Value> = inputs
            .values
            .iter()
            .map(|(k, v)| (k.clone(), (**v).clone()))
            .collect();
        let req = abi::encode_request(&self.manifest.type_name, &ctx.params.0, &values);
        let mut out = RasBuffer::empty();
        // SAFETY: the library exports `ras_plugin_run` with the ABI's signature (its ABI version
        // was checked at load), `req` outlives the call, and `out` is a valid slot.
        let status = unsafe { (self.lib.run)(req.as_ptr(), req.len(), &mut out) };
        // SAFETY: the plugin filled `out` from its own allocation; copy it, then let it free it.
        let bytes = unsafe { out.as_slice().to_vec() };
        unsafe { (self.lib.free)(out) };
        let text = || String::from_utf8_lossy(&bytes).into_owned();
        match status {
            s if s == RunStatus::Ok as i32 => {
                let outputs = abi::decode_reply(&bytes).map_err(|e| {
                    NodeError::failed(format!("plugin `{}` sent a bad reply: {e}", self.plugin))
                })?;
                Ok(NodeOutputs {
                    values: outputs,
                    degraded: None,
                })
            }
            s if s == RunStatus::NodeError as i32 => Err(NodeError::failed(text())),
            s if s == RunStatus::Panic as i32 => Err(NodeError::failed(format!(
                "plugin `{}` panicked: {}",
                self.plugin,
                text()
            ))),
            s if s == RunStatus::BadRequest as i32 => Err(NodeError::failed(format!(
                "plugin `{}` refused the request: {}",
                self.plugin,
                text()
            ))),
            other => Err(NodeError::failed(format!(
                "plugin `{}` returned unknown status {other}",
                self.plugin
            ))),
        }
    }
}

/// Loads a plugin library and registers its node types. Returns the plugin's manifest.
pub fn load_plugin(path: &Path, registry: &mut Registry) -> Result<PluginManifest, PluginError> {
    let load_err = |message: String| PluginError::Load {
        path: path.into(),
        message,
    };
    // SAFETY: loading a library runs its initialisers; plugins are trusted code the user named.
    let lib = unsafe { libloading::Library::new(path) }.map_err(|e| load_err(e.to_string()))?;
    let sym = |name: &[u8]| PluginError::Symbol {
        path: path.into(),
        symbol: String::from_utf8_lossy(&name[..name.len() - 1]).into_owned(),
    };
    // SAFETY: symbol types follow the ABI; the version is checked before any other call.
    let (version, manifest_fn, run, free) = unsafe {
        let version: AbiVersionFn = *lib
            .get::<AbiVersionFn>(abi::symbols::ABI_VERSION)
            .map_err(|_| sym(abi::symbols::ABI_VERSION))?;
        let found = version();
        if found != abi::ABI_VERSION {
            return Err(PluginError::AbiMismatch {
                path: path.into(),
                found,
                expected: abi::ABI_VERSION,
            });
        }
        let manifest_fn: ManifestFn = *lib
            .get::<ManifestFn>(abi::symbols::MANIFEST)
            .map_err(|_| sym(abi::symbols::MANIFEST))?;
        let run: RunFn = *lib
            .get::<RunFn>(abi::symbols::RUN)
            .map_err(|_| sym(abi::symbols::RUN))?;
        let free: FreeFn = *lib
            .get::<FreeFn>(abi::symbols::FREE)
            .map_err(|_| sym(abi::symbols::FREE))?;
        (found, manifest_fn, run, free)
    };
    let _ = version;
    // SAFETY: as above; the buffer is returned to the plugin's own free function.
    let manifest_bytes = unsafe {
        let buf = manifest_fn();
        let bytes = buf.as_slice().to_vec();
        free(buf);
        bytes
    };
    let manifest: PluginManifest =
        serde_json::from_slice(&manifest_bytes).map_err(|e| PluginError::Manifest {
            path: path.into(),
            message: e.to_string(),
        })?;
    if manifest.abi_version != abi::ABI_VERSION {
        return Err(PluginError::AbiMismatch {
            path: path.into(),
            found: manifest.abi_version,
            expected: abi::ABI_VERSION,
        });
    }
    // Typed port layouts: every node that declares a version must declare this host's, checked
    // for all nodes before any is registered (a refused plugin leaves the registry unchanged).
    for m in &manifest.nodes {
        if let Some(found) = m.layout_version {
            match registry.layout_version() {
                Some(expected) if expected == found => {}
                Some(expected) => {
                    return Err(PluginError::LayoutMismatch {
                        path: path.into(),
                        node: m.type_name.clone(),
                        found,
                        expected,
                    })
                }
                None => {
                    return Err(PluginError::NoLayouts {
                        path: path.into(),
                        node: m.type_name.clone(),
                        found,
                    })
                }
            }
        }
    }
    // Never unloaded (see module docs).
    std::mem::forget(lib);
    let build_id = hash_path(path)
        .map(|d| d.to_hex())
        .unwrap_or_else(|_| manifest.version.clone());
    let shared = Arc::new(Library { run, free });
    for m in &manifest.nodes {
        let proxy = PluginNodeProxy {
            lib: shared.clone(),
            manifest: m.clone(),
            plugin: manifest.name.clone(),
        };
        registry
            .register(
                Arc::new(proxy),
                &build_id,
                Origin::Plugin {
                    path: path.to_path_buf(),
                    plugin: manifest.name.clone(),
                },
            )
            .map_err(|source| PluginError::Duplicate {
                path: path.into(),
                source: Box::new(source),
            })?;
    }
    Ok(manifest)
}

/// Plugin files named by `RAS_PLUGIN_PATH` (a `:`-separated list of files or folders; folders
/// contribute every shared library directly inside them).
pub fn plugins_from_env() -> Vec<PathBuf> {
    let Some(v) = std::env::var_os("RAS_PLUGIN_PATH") else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for p in std::env::split_paths(&v) {
        if p.is_dir() {
            if let Ok(rd) = std::fs::read_dir(&p) {
                let mut libs: Vec<PathBuf> = rd
                    .flatten()
                    .map(|e| e.path())
                    .filter(|f| {
                        f.extension()
                            .is_some_and(|e| e == "so" || e == "dylib" || e == "dll")
                    })
                    .collect();
                libs.sort();
                out.extend(libs);
            }
        } else if !p.as_os_str().is_empty() {
            out.push(p);
        }
    }
    out
}
