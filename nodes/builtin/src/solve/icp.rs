//! `solve.icp`: registers asset surface samples to the instance's lifted points from the
//! current pose (point-to-point ICP with scale), the paper's ICP-alignment ablation of Stage 4.
//!
//! When ICP fails (too few correspondences), `stop` is 1 and `pose` is the current pose.

use nalgebra::Point3;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};
use ras_geometry::icp::{icp, IcpMethod, IcpParams};

use crate::align::data::Pose;
use crate::data::{input, Asset, Instance, PortData};

pub struct Icp(NodeManifest);

impl Icp {
    pub fn new() -> Self {
        Icp(
            NodeManifest::new("solve.icp", "1", "ICP (point-to-point, with scale) of asset surface samples to the instance's lifted points (Stage 4 ablation).")
                .input("asset", PortType::Asset, "the mesh")
                .input("instance", PortType::Instance, "the lifted point cloud")
                .input("pose", PortType::Sim3, "the starting pose")
                .output("pose", PortType::Sim3, "the registered pose, or the start when ICP failed")
                .output("stop", PortType::Scalar, "1 when ICP failed, else 0")
                .param("samples", ParamKind::Int { min: Some(3), max: None }, Some(serde_json::json!(4000)), "surface samples of the asset")
                .param("max_iterations", ParamKind::Int { min: Some(1), max: Some(10000) }, Some(serde_json::json!(30)), "ICP iterations")
                .param("max_distance", ParamKind::Float { min: Some(0.0), max: None }, Some(serde_json::json!(0.3)), "correspondence distance as a fraction of the object's size"),
        )
    }
}

impl Default for Icp {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Icp {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let asset: Asset = input(inputs, "asset")?;
        let inst: Instance = input(inputs, "instance")?;
        let Pose(start) = input(inputs, "pose")?;
        let (src, _) =
            ras_geometry::sampling::sample_surface(&asset.mesh, ctx.params.usize("samples")?, 1)
                .map_err(|e| NodeError::failed(format!("sampling: {e}")))?;
        let dst: Vec<Point3<f32>> = inst
            .points
            .iter()
            .map(|p| Point3::new(p[0], p[1], p[2]))
            .collect();
        let params = IcpParams {
            method: IcpMethod::PointToPoint,
            with_scale: true,
            max_iterations: ctx.params.usize("max_iterations")?,
            tolerance: 1e-6,
            max_correspondence_distance: ctx.params.f64("max_distance")?
                * (asset.mesh.bbox_diagonal() * start.scale),
        };
        let (pose, stop) = match icp(&src, &dst, None, &start, &params) {
            Ok(res) => (res.transform, 0.0),
            Err(_) => (start, 1.0),
        };
        if stop == 0.0 {
            crate::record::emit(ctx, || crate::record::Artefact::Iterate { pose: &pose });
        }
        Ok(NodeOutputs::new()
            .with("pose", Pose(pose).to_value())
            .with("stop", Value::scalar(stop)))
    }
}
