//! A sample external node plugin.
//!
//! Build it with `cargo build -p ras-plugin-sample`, then run graphs with
//! `ras run --plugin target/debug/libras_plugin_sample.so …` or list its nodes with
//! `ras plugins list --plugin …`. It exists to show the plugin API and to let the tests load a
//! real shared library: `sample.scale` multiplies a scalar, `sample.panic` panics (the host must
//! report a node failure, not crash).

use std::collections::BTreeMap;

use ras_plugin_api::abi::{NodeManifest, ParamKind, PluginNode};
use ras_plugin_api::{declare_plugin, PortType, Value};

/// `sample.scale`: `out = x * factor`, the smallest useful node (a Scalar in, a Scalar out).
pub struct Scale;

impl PluginNode for Scale {
    fn manifest(&self) -> NodeManifest {
        NodeManifest::new(
            "sample.scale",
            "1",
            "Multiplies a scalar by `factor` (sample plugin).",
        )
        .input("x", PortType::Scalar, "value")
        .output("out", PortType::Scalar, "x * factor")
        .param(
            "factor",
            ParamKind::Float {
                min: None,
                max: None,
            },
            Some(serde_json::json!(2.0)),
            "multiplier",
        )
    }

    fn run(
        &self,
        params: &serde_json::Map<String, serde_json::Value>,
        inputs: &BTreeMap<String, Value>,
    ) -> Result<BTreeMap<String, Value>, String> {
        let x = inputs
            .get("x")
            .and_then(Value::as_scalar)
            .ok_or("input `x` is not a scalar")?;
        let f = params
            .get("factor")
            .and_then(|v| v.as_f64())
            .ok_or("param `factor` missing")?;
        Ok([("out".to_string(), Value::scalar(x * f))].into())
    }
}

/// `sample.panic`: panics on every run, so tests can check a plugin panic never unwinds into
/// the host (it becomes a node error).
pub struct Panics;

impl PluginNode for Panics {
    fn manifest(&self) -> NodeManifest {
        NodeManifest::new(
            "sample.panic",
            "1",
            "Panics inside the plugin (sample plugin).",
        )
        .input("x", PortType::Scalar, "ignored")
        .output("out", PortType::Scalar, "never produced")
    }

    fn run(
        &self,
        _params: &serde_json::Map<String, serde_json::Value>,
        _inputs: &BTreeMap<String, Value>,
    ) -> Result<BTreeMap<String, Value>, String> {
        panic!("sample.panic panicked on purpose")
    }
}

declare_plugin!("sample", env!("CARGO_PKG_VERSION"), [Scale, Panics]);
