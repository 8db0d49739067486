//! `solve.icp`: registers asset surface samples to the instance's lifted points from the
//! current pose (point-to-point ICP with scale), the paper's ICP-alignment ablation of Stage 4.
//!
//! When ICP fails (too few correspondences), `pose` is the starting pose: ICP's answer is then
//! "stay", which competes with T0 like any iterate (and, rendering identically, loses the tie
//! to it). ICP iterates to convergence by itself, so in an iteration scope it solves once, in iteration 0:
//! from iteration 1 on it only says `stop` (another round would restart from a converged pose).
//! That lets it replace `solve.umeyama` in the full graph's scope as it stands.

use nalgebra::Point3;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType, Value,
};
use ras_geometry::icp::{icp, IcpMethod, IcpParams};

use crate::align::data::Pose;
use crate::data::{input, Asset, Instance};

/// The `solve.icp` node type: the ICP-alignment ablation's solver (module docs).
pub struct Icp(NodeManifest);

impl Icp {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        Icp(
            NodeManifest::new("solve.icp", "2", "ICP (point-to-point, with scale) of asset surface samples to the instance's lifted points (Stage 4 ablation).")
                .input("asset", PortType::Asset, "the mesh")
                .input("instance", PortType::Instance, "the lifted point cloud")
                .input("pose", PortType::Sim3, "the starting pose")
                .optional_input("iteration", PortType::Scalar, "iteration index: ICP solves in iteration 0 and stops the scope after it")
                .output("pose", PortType::Sim3, "the registered pose (the start when ICP failed)")
                .output("stop", PortType::Scalar, "1 from iteration 1 on (ICP has solved), else 0")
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
        let Pose(start) = input(inputs, "pose")?;
        let iteration = inputs
            .get_opt("iteration")
            .and_then(|v| v.as_scalar())
            .unwrap_or(0.0);
        if iteration >= 1.0 {
            return Ok(NodeOutputs::new()
                .with("pose", Pose(start).solved_by("icp"))
                .with("stop", Value::scalar(1.0)));
        }
        let asset: Asset = input(inputs, "asset")?;
        let inst: Instance = input(inputs, "instance")?;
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
        let pose = match icp(&src, &dst, None, &start, &params) {
            Ok(res) => res.transform,
            Err(e) => {
                tracing::debug!("ICP failed, keeping the starting pose: {e}");
                start
            }
        };
        crate::record::emit(ctx, || crate::record::Artefact::Iterate { pose: &pose });
        Ok(NodeOutputs::new()
            .with("pose", Pose(pose).solved_by("icp"))
            .with("stop", Value::scalar(0.0)))
    }
}
