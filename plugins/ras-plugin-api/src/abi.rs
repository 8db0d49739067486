//! The C ABI of external node plugins.
//!
//! A plugin is a shared library exporting four symbols (see [`symbols`]). Everything that crosses
//! the boundary is bytes: the manifest is JSON ([`PluginManifest`]); a run request and its reply are
//! [`Value`]s in the wire format, so no Rust layout ever crosses it and a plugin built with another
//! compiler version still works. Memory returned by the plugin is released by the plugin's own
//! `ras_plugin_free`, because host and plugin may use different allocators.
//!
//! Plugin authors do not write these functions: they implement [`PluginNode`] and call
//! [`declare_plugin!`](crate::declare_plugin), which also catches panics so that one never unwinds
//! into the host (that would abort the process).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::{PortType, Value};

/// Bumped on any incompatible change to the symbols, the request layout or the manifest schema.
/// The host refuses a plugin whose version differs, before calling anything else.
pub const ABI_VERSION: u32 = 1;

/// Exported symbol names (NUL-terminated for `dlsym`).
pub mod symbols {
    /// `extern "C" fn() -> u32`: the plugin's [`ABI_VERSION`](super::ABI_VERSION), called first.
    pub const ABI_VERSION: &[u8] = b"ras_plugin_abi_version\0";
    /// `extern "C" fn() -> RasBuffer`: the [`PluginManifest`](super::PluginManifest) as JSON.
    pub const MANIFEST: &[u8] = b"ras_plugin_manifest\0";
    /// `extern "C" fn(req, len, out) -> i32`: one node run ([`RunFn`](super::RunFn)).
    pub const RUN: &[u8] = b"ras_plugin_run\0";
    /// `extern "C" fn(RasBuffer)`: releases a buffer the plugin returned, with its own allocator.
    pub const FREE: &[u8] = b"ras_plugin_free\0";
}

/// A byte buffer owned by the plugin.
#[repr(C)]
pub struct RasBuffer {
    /// Start of the bytes (dangling, never null, for an empty buffer).
    pub ptr: *mut u8,
    /// Bytes in use.
    pub len: usize,
    /// Allocated capacity, needed to rebuild the `Vec` for freeing.
    pub cap: usize,
}

impl RasBuffer {
    /// Hands a `Vec`'s allocation over the boundary without copying; it must come back to
    /// [`RasBuffer::into_vec`] in the same library to be freed.
    pub fn from_vec(v: Vec<u8>) -> RasBuffer {
        let mut v = std::mem::ManuallyDrop::new(v);
        RasBuffer {
            ptr: v.as_mut_ptr(),
            len: v.len(),
            cap: v.capacity(),
        }
    }

    /// An empty buffer (for replies that carry nothing).
    pub fn empty() -> RasBuffer {
        RasBuffer::from_vec(Vec::new())
    }

    /// # Safety
    /// `self` must have been produced by [`RasBuffer::from_vec`] in the same library.
    pub unsafe fn into_vec(self) -> Vec<u8> {
        unsafe { Vec::from_raw_parts(self.ptr, self.len, self.cap) }
    }

    /// # Safety
    /// `ptr`/`len` must describe live memory.
    pub unsafe fn as_slice(&self) -> &[u8] {
        if self.ptr.is_null() || self.len == 0 {
            &[]
        } else {
            unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
        }
    }
}

/// Type of the `ras_plugin_abi_version` symbol.
pub type AbiVersionFn = unsafe extern "C" fn() -> u32;
/// Type of the `ras_plugin_manifest` symbol; the buffer holds manifest JSON.
pub type ManifestFn = unsafe extern "C" fn() -> RasBuffer;
/// Returns a [`RunStatus`] code; `out` receives the reply value (status 0) or a UTF-8 message.
pub type RunFn = unsafe extern "C" fn(req: *const u8, req_len: usize, out: *mut RasBuffer) -> i32;
/// Type of the `ras_plugin_free` symbol.
pub type FreeFn = unsafe extern "C" fn(buf: RasBuffer);

/// Status codes of `ras_plugin_run`.
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStatus {
    /// The reply buffer holds the output values (a wire-format `Json` value whose items are the
    /// outputs, in the order its meta names them).
    Ok = 0,
    /// The node returned an error; the buffer holds its message.
    NodeError = 1,
    /// The node panicked; the buffer holds the panic message.
    Panic = 2,
    /// The request could not be decoded or named an unknown node type.
    BadRequest = 3,
}

/// How a node uses the machine, so the scheduler can bound it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ResourceClass {
    /// CPU-bound work on the engine's bounded worker pool.
    #[default]
    Cpu,
    /// Work on the (single, shared) GPU or renderer.
    Gpu,
    /// Network or service calls (VLM, asset service): bounded to avoid overloading servers.
    Net,
}

/// The kind and bounds of a parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum ParamKind {
    /// An integer, optionally bounded (inclusive).
    Int {
        /// Smallest value accepted.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        min: Option<i64>,
        /// Largest value accepted.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max: Option<i64>,
    },
    /// A number (integers accepted), optionally bounded (inclusive).
    Float {
        /// Smallest value accepted.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        min: Option<f64>,
        /// Largest value accepted.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max: Option<f64>,
    },
    /// `true` or `false`.
    Bool,
    /// Any string.
    String,
    /// One string of a fixed set.
    Enum {
        /// The accepted strings.
        choices: Vec<String>,
    },
    /// Any JSON (lists, maps).
    Json,
}

/// One parameter of a node type.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamSpec {
    /// Name used under `params:` in graphs.
    pub name: String,
    /// Kind and bounds, checked at graph load.
    #[serde(flatten)]
    pub kind: ParamKind,
    /// `None` makes the parameter required.
    #[serde(default)]
    pub default: Option<serde_json::Value>,
    /// One line for `ras plugins list` and `ras graph show`.
    #[serde(default)]
    pub doc: String,
}

/// One input or output port.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PortSpec {
    /// Port name used in graphs.
    pub name: String,
    /// Exact type; references must match it (no coercion).
    #[serde(rename = "type")]
    pub ty: PortType,
    /// Inputs only: a missing required input is a validation error.
    #[serde(default = "yes")]
    pub required: bool,
    /// One line for `ras plugins list`.
    #[serde(default)]
    pub doc: String,
}

fn yes() -> bool {
    true
}

/// Everything the engine needs to validate, schedule and cache a node type.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeManifest {
    /// Dotted name used in graphs, e.g. `align.umeyama`.
    pub type_name: String,
    /// Bump whenever the node's outputs could change for the same inputs.
    pub version: String,
    /// What the node does, for `ras plugins list`.
    #[serde(default)]
    pub doc: String,
    /// Input ports, in declaration order.
    pub inputs: Vec<PortSpec>,
    /// Output ports; a run must produce every one.
    pub outputs: Vec<PortSpec>,
    /// Params with kinds, bounds and defaults.
    #[serde(default)]
    pub params: Vec<ParamSpec>,
    /// Which scheduler bound applies to its runs.
    #[serde(default)]
    pub resource: ResourceClass,
    /// `false` for nondeterministic nodes: they always run and never hit the cache.
    #[serde(default = "yes")]
    pub cacheable: bool,
    /// The config section (`backends.<name>`) that selects this node's model backend, if any.
    #[serde(default)]
    pub backend: Option<String>,
    /// The version of the typed port layouts (`ras_types::LAYOUT_VERSION`) this node reads and
    /// writes, if it uses them (`None`: only `Value`s and scalar/JSON ports). The host refuses a
    /// plugin node whose version is not its own, at load, before anything runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout_version: Option<u32>,
}

impl NodeManifest {
    /// A manifest with no ports or params, CPU-bound, cacheable; add the rest with the builder
    /// methods.
    pub fn new(type_name: &str, version: &str, doc: &str) -> NodeManifest {
        NodeManifest {
            type_name: type_name.to_string(),
            version: version.to_string(),
            doc: doc.to_string(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            params: Vec::new(),
            resource: ResourceClass::Cpu,
            cacheable: true,
            backend: None,
            layout_version: None,
        }
    }

    /// Adds a required input port.
    pub fn input(mut self, name: &str, ty: PortType, doc: &str) -> Self {
        self.inputs.push(PortSpec {
            name: name.into(),
            ty,
            required: true,
            doc: doc.into(),
        });
        self
    }

    /// Adds an input port the graph may leave unconnected.
    pub fn optional_input(mut self, name: &str, ty: PortType, doc: &str) -> Self {
        self.inputs.push(PortSpec {
            name: name.into(),
            ty,
            required: false,
            doc: doc.into(),
        });
        self
    }

    /// Adds an output port.
    pub fn output(mut self, name: &str, ty: PortType, doc: &str) -> Self {
        self.outputs.push(PortSpec {
            name: name.into(),
            ty,
            required: true,
            doc: doc.into(),
        });
        self
    }

    /// Adds a param; `default: None` makes it required.
    pub fn param(
        mut self,
        name: &str,
        kind: ParamKind,
        default: Option<serde_json::Value>,
        doc: &str,
    ) -> Self {
        self.params.push(ParamSpec {
            name: name.into(),
            kind,
            default,
            doc: doc.into(),
        });
        self
    }

    /// Sets the resource class (default CPU).
    pub fn resource(mut self, r: ResourceClass) -> Self {
        self.resource = r;
        self
    }

    /// Marks the node nondeterministic: it always runs and is never cached.
    pub fn uncached(mut self) -> Self {
        self.cacheable = false;
        self
    }

    /// Names the config section (`backends.<section>`) that picks this node's backend; its
    /// contents and model digests then enter the node's cache key.
    pub fn backend(mut self, section: &str) -> Self {
        self.backend = Some(section.to_string());
        self
    }

    /// Declares that the node reads or writes the typed port layouts of version `version`
    /// (pass `ras_types::LAYOUT_VERSION`).
    pub fn layout_version(mut self, version: u32) -> Self {
        self.layout_version = Some(version);
        self
    }
}

/// The manifest a plugin library returns.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PluginManifest {
    /// Plugin name, shown by `ras plugins list`.
    pub name: String,
    /// Plugin version (informational; each node type carries its own version for the cache).
    pub version: String,
    /// The ABI version the plugin was built with (must equal the host's).
    pub abi_version: u32,
    /// Every node type the library provides.
    pub nodes: Vec<NodeManifest>,
}

/// What a plugin author implements for each node type.
pub trait PluginNode: Send + Sync {
    /// Type name, ports, params; read once at load.
    fn manifest(&self) -> NodeManifest;
    /// `params` are already validated and defaulted by the host.
    fn run(
        &self,
        params: &serde_json::Map<String, serde_json::Value>,
        inputs: &BTreeMap<String, Value>,
    ) -> Result<BTreeMap<String, Value>, String>;
}

/// Builds a run request (host side).
pub fn encode_request(
    node_type: &str,
    params: &serde_json::Map<String, serde_json::Value>,
    inputs: &BTreeMap<String, Value>,
) -> Vec<u8> {
    let meta = serde_json::json!({
        "node_type": node_type,
        "params": params,
        "inputs": inputs.keys().collect::<Vec<_>>(),
    });
    Value {
        ty: PortType::Json,
        meta,
        blobs: vec![],
        items: inputs.values().cloned().collect(),
    }
    .encode()
}

/// A decoded run request (plugin side).
pub struct Request {
    /// The node type to run (a library may provide several).
    pub node_type: String,
    /// Validated params, defaults filled in.
    pub params: serde_json::Map<String, serde_json::Value>,
    /// Input port -> value, connected ports only.
    pub inputs: BTreeMap<String, Value>,
}

/// Parses a run request (plugin side); the inverse of [`encode_request`].
pub fn decode_request(bytes: &[u8]) -> Result<Request, String> {
    let v = Value::decode(bytes).map_err(|e| e.to_string())?;
    let node_type = v.meta["node_type"]
        .as_str()
        .ok_or("request lacks node_type")?
        .to_string();
    let params = v.meta["params"].as_object().cloned().unwrap_or_default();
    let names = v.meta["inputs"].as_array().ok_or("request lacks inputs")?;
    if names.len() != v.items.len() {
        return Err("request input names and values differ in count".into());
    }
    let mut inputs = BTreeMap::new();
    for (n, item) in names.iter().zip(v.items) {
        inputs.insert(
            n.as_str().ok_or("input name is not a string")?.to_string(),
            item,
        );
    }
    Ok(Request {
        node_type,
        params,
        inputs,
    })
}

/// Encodes a reply (plugin side).
pub fn encode_reply(outputs: &BTreeMap<String, Value>) -> Vec<u8> {
    let meta = serde_json::json!({ "outputs": outputs.keys().collect::<Vec<_>>() });
    Value {
        ty: PortType::Json,
        meta,
        blobs: vec![],
        items: outputs.values().cloned().collect(),
    }
    .encode()
}

/// Decodes a reply (host side).
pub fn decode_reply(bytes: &[u8]) -> Result<BTreeMap<String, Value>, String> {
    let v = Value::decode(bytes).map_err(|e| e.to_string())?;
    let names = v.meta["outputs"].as_array().ok_or("reply lacks outputs")?;
    if names.len() != v.items.len() {
        return Err("reply output names and values differ in count".into());
    }
    let mut out = BTreeMap::new();
    for (n, item) in names.iter().zip(v.items) {
        out.insert(
            n.as_str().ok_or("output name is not a string")?.to_string(),
            item,
        );
    }
    Ok(out)
}

/// Implementation detail of [`declare_plugin!`]: runs one request against a node list.
#[doc(hidden)]
pub fn dispatch(nodes: &[Box<dyn PluginNode>], req: &[u8]) -> (RunStatus, Vec<u8>) {
    let request = match decode_request(req) {
        Ok(r) => r,
        Err(e) => return (RunStatus::BadRequest, e.into_bytes()),
    };
    let Some(node) = nodes
        .iter()
        .find(|n| n.manifest().type_name == request.node_type)
    else {
        return (
            RunStatus::BadRequest,
            format!("unknown node type `{}`", request.node_type).into_bytes(),
        );
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        node.run(&request.params, &request.inputs)
    }));
    match result {
        Ok(Ok(outputs)) => (RunStatus::Ok, encode_reply(&outputs)),
        Ok(Err(msg)) => (RunStatus::NodeError, msg.into_bytes()),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "non-string panic payload".to_string());
            (RunStatus::Panic, msg.into_bytes())
        }
    }
}

/// Declares a plugin library: `declare_plugin!("name", "version", [NodeA, NodeB]);` where each
/// entry is an expression of a type implementing [`PluginNode`].
#[macro_export]
macro_rules! declare_plugin {
    ($name:expr, $version:expr, [$($node:expr),* $(,)?]) => {
        fn __ras_plugin_nodes() -> &'static [Box<dyn $crate::abi::PluginNode>] {
            static NODES: std::sync::OnceLock<Vec<Box<dyn $crate::abi::PluginNode>>> = std::sync::OnceLock::new();
            NODES.get_or_init(|| vec![$(Box::new($node)),*])
        }

        /// The ABI version this plugin was built with (the host checks it before anything else).
        #[unsafe(no_mangle)]
        pub extern "C" fn ras_plugin_abi_version() -> u32 {
            $crate::abi::ABI_VERSION
        }

        /// The plugin manifest as JSON (empty if building it panicked); free with
        /// `ras_plugin_free`.
        #[unsafe(no_mangle)]
        pub extern "C" fn ras_plugin_manifest() -> $crate::abi::RasBuffer {
            let r = std::panic::catch_unwind(|| {
                let m = $crate::abi::PluginManifest {
                    name: $name.to_string(),
                    version: $version.to_string(),
                    abi_version: $crate::abi::ABI_VERSION,
                    nodes: __ras_plugin_nodes().iter().map(|n| n.manifest()).collect(),
                };
                serde_json::to_vec(&m).unwrap_or_default()
            });
            $crate::abi::RasBuffer::from_vec(r.unwrap_or_default())
        }

        /// Runs one node on a wire-format request; returns a `RunStatus` code and writes the
        /// reply (or a message) to `out`, to be freed with `ras_plugin_free`.
        ///
        /// # Safety
        /// `req` must point to `req_len` readable bytes and `out` to a writable buffer slot.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn ras_plugin_run(
            req: *const u8,
            req_len: usize,
            out: *mut $crate::abi::RasBuffer,
        ) -> i32 {
            let bytes = if req.is_null() { &[][..] } else { unsafe { std::slice::from_raw_parts(req, req_len) } };
            let (status, reply) = std::panic::catch_unwind(|| $crate::abi::dispatch(__ras_plugin_nodes(), bytes))
                .unwrap_or(($crate::abi::RunStatus::Panic, b"panic while dispatching".to_vec()));
            unsafe { out.write($crate::abi::RasBuffer::from_vec(reply)) };
            status as i32
        }

        /// Frees a buffer this library returned, with this library's allocator.
        ///
        /// # Safety
        /// `buf` must come from this library.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn ras_plugin_free(buf: $crate::abi::RasBuffer) {
            drop(unsafe { buf.into_vec() });
        }
    };
}
