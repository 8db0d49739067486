//! `render.views`: renders the asset at a pose in every alignment view (RGB, depth, mask),
//! the "render T(i-1)" step of Stage 4 and the input of its IoU score.
//!
//! Colour is rendered only when it is looked at (`rgb: auto`: when the configured matcher
//! reads pixels), as the coarse node does: depth and masks are the same either way, and
//! colour readback is most of a CPU rasteriser's time.

use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};
use ras_render::RenderOptions;

use crate::align::data::{AlignViews, Parts, Pose, RenderedView, Renders};
use crate::data::{input, PortData};

/// The `render.views` node type: the asset rendered in every alignment view (module docs).
pub struct RenderViews(NodeManifest, Arc<BackendRegistry>);

impl RenderViews {
    /// The node type; the run's `backends.match` matcher (through `backends`) says whether colour is rendered.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        RenderViews(
            NodeManifest::new(
                "render.views",
                "1",
                "Renders the asset at a pose in every alignment view: RGB, depth and mask.",
            )
            .input("asset", PortType::Asset, "the mesh")
            .input("pose", PortType::Sim3, "object -> world")
            .input("views", PortType::AlignViews, "the cameras")
            .output("renders", PortType::Renders, "one rendering per view")
            .param(
                "rgb",
                ParamKind::Enum {
                    choices: vec!["auto".into(), "always".into(), "never".into()],
                },
                Some(serde_json::json!("auto")),
                "render colour: auto = when the configured matcher looks at pixels",
            )
            .backend("match")
            .resource(ResourceClass::Gpu),
            backends,
        )
    }
}

impl Node for RenderViews {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let Pose(pose) = input(inputs, "pose")?;
        // The cameras only.
        let views = AlignViews::from_value_parts(inputs.get("views")?, "views", Parts::default())?;
        let r = crate::render::renderer()?;
        let handle = crate::render::upload_asset(&r, inputs.get("asset")?, "asset")?;
        let cams: Vec<_> = views.views.iter().map(|v| v.camera).collect();
        let want_rgb = match ctx.params.str("rgb")? {
            "always" => true,
            "never" => false,
            _ => crate::backends::matcher(&self.1, ctx)?.uses_images(),
        };
        let opts = RenderOptions {
            want_rgb,
            ..RenderOptions::default()
        };
        let outs = r
            .render_handles(&[(handle, pose, 1)], &cams, &opts)
            .map_err(|e| NodeError::failed(format!("render: {e}")))?;
        let renders = Renders {
            pose,
            views: outs
                .into_iter()
                .map(|o| RenderedView {
                    mask: o.mask(1),
                    rgb: o.rgb,
                    depth: o.depth,
                })
                .collect(),
        };
        Ok(NodeOutputs::new().with("renders", renders.to_value()))
    }
}
