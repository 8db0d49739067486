//! Stage 4's robust Umeyama solver as an external node plugin: `plugin.solve.umeyama`.
//!
//! A real stage served from a shared library: it reads and writes the typed port data of
//! `ras-types` (`PointPairs`, `Sim3` poses, `AlignViews`) and calls the very function the built-in
//! `solve.umeyama` calls (`ras_geometry::robust::pose_update_from_pairs`), so a graph that uses it
//! in place of the built-in gives bit-identical output (`tests/plugins.rs`,
//! `graphs/examples/umeyama-plugin.yaml`).
//!
//! Build it with `cargo build -p ras-plugin-umeyama` and run graphs with
//! `ras run --plugin target/debug/libras_plugin_umeyama.so graphs/examples/umeyama-plugin.yaml …`.
//!
//! What the built-in does and this does not: record the iterate for `ras run --record` (the
//! recorder is the engine's and does not cross the plugin boundary).

use std::collections::BTreeMap;

use ras_plugin_api::abi::{NodeManifest, ParamKind, PluginNode};
use ras_plugin_api::{declare_plugin, PortType, Value};
use ras_types::{input, AlignViews, Parts, PointPairs, Pose};

/// The layout version this library declares: ras-types' own, or (test feature) another one.
const LAYOUT: u32 = if cfg!(feature = "layout-mismatch-for-tests") {
    ras_types::LAYOUT_VERSION + 1
} else {
    ras_types::LAYOUT_VERSION
};

/// `plugin.solve.umeyama`: T(i) = robust Umeyama similarity of the point pairs composed onto
/// T(i-1); `stop` is 1 when too few pairs survive.
pub struct Umeyama;

impl PluginNode for Umeyama {
    fn manifest(&self) -> NodeManifest {
        NodeManifest::new(
            "plugin.solve.umeyama",
            "1",
            "Robust Umeyama similarity from 3D point pairs, composed onto the current pose (Stage 4), as an external plugin.",
        )
        .input("pairs", PortType::PointPairs, "rendered (src) and real (dst) world points")
        .input("pose", PortType::Sim3, "the current pose T(i-1)")
        .input("views", PortType::AlignViews, "the object's size (inlier threshold)")
        .optional_input("iteration", PortType::Scalar, "iteration index (seeds RANSAC)")
        .output("pose", PortType::Sim3, "T(i), or T(i-1) when nothing could be solved")
        .output("stop", PortType::Scalar, "1 when too few pairs survived, else 0")
        .param(
            "inlier_fraction",
            ParamKind::Float {
                min: Some(0.0),
                max: None,
            },
            Some(serde_json::json!(0.03)),
            "RANSAC inlier threshold as a fraction of the object's size",
        )
        .layout_version(LAYOUT)
    }

    fn run(
        &self,
        params: &serde_json::Map<String, serde_json::Value>,
        inputs: &BTreeMap<String, Value>,
    ) -> Result<BTreeMap<String, Value>, String> {
        let err = |e: ras_types::PortError| e.to_string();
        let pairs: PointPairs = input(inputs, "pairs").map_err(err)?;
        let Pose(current) = input(inputs, "pose").map_err(err)?;
        // Only the object's size: no view's image, depth or mask.
        let views = AlignViews::from_value_parts(
            ras_types::input_value(inputs, "views").map_err(err)?,
            "views",
            Parts::default(),
        )
        .map_err(err)?;
        let iteration = inputs
            .get("iteration")
            .and_then(Value::as_scalar)
            .unwrap_or(0.0) as u64;
        let inlier_fraction = params
            .get("inlier_fraction")
            .and_then(serde_json::Value::as_f64)
            .ok_or("param `inlier_fraction` missing")?;
        let (pose, stop) = match ras_geometry::robust::pose_update_from_pairs(
            &pairs.src,
            &pairs.dst,
            &current,
            inlier_fraction,
            views.mesh_diagonal,
            iteration,
        ) {
            Some(next) => (next, 0.0),
            None => (current, 1.0),
        };
        Ok([
            ("pose".to_string(), Pose(pose).solved_by("visual")),
            ("stop".to_string(), Value::scalar(stop)),
        ]
        .into())
    }
}

declare_plugin!("umeyama", env!("CARGO_PKG_VERSION"), [Umeyama]);
