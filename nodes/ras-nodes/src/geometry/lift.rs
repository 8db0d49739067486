//! `geometry.lift`: lifts both sides of every match to world space, the real pixel with the
//! real depth and the rendered pixel with the rendered depth (paper Stage 4). Matches whose
//! depth is missing on either side are dropped.

use ras_engine::{Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, PortType};

use crate::align::data::{AlignViews, Parts, PointPairs, Renders, ViewMatches};
use crate::align::render_match_optimize::lift_matches;
use crate::data::{input, PortData};

/// The `geometry.lift` node type: both sides of every match to world points (module docs).
pub struct Lift(NodeManifest);

impl Lift {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        Lift(
            NodeManifest::new("geometry.lift", "1", "Lifts matched pixels to 3D point pairs: real depth on the real side, rendered depth on the rendered side.")
                .input("matches", PortType::Matches, "per view: (real pixel, rendered pixel)")
                .input("renders", PortType::Renders, "rendered depth")
                .input("views", PortType::AlignViews, "real depth and cameras")
                .output("pairs", PortType::PointPairs, "world points: rendered (src) and real (dst)"),
        )
    }
}

impl Default for Lift {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for Lift {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, _ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let matches: ViewMatches = input(inputs, "matches")?;
        // Depth only, on both sides (and the cameras, which always come).
        let depth = Parts {
            depth: true,
            ..Parts::default()
        };
        let renders = Renders::from_value_parts(inputs.get("renders")?, "renders", depth)?;
        let views = AlignViews::from_value_parts(inputs.get("views")?, "views", depth)?;
        let n = views.views.len();
        if matches.0.len() != n || renders.views.len() != n {
            return Err(NodeError::input(
                "matches",
                format!(
                    "{} match lists and {} renderings for {n} views",
                    matches.0.len(),
                    renders.views.len()
                ),
            ));
        }
        let (mut src, mut dst) = (Vec::new(), Vec::new());
        for (i, (v, out)) in views.views.iter().zip(&renders.views).enumerate() {
            lift_matches(
                &v.camera,
                &v.depth,
                &out.depth,
                &crate::align::data::view_matches(&matches, i),
                &mut src,
                &mut dst,
            );
        }
        let pairs = PointPairs {
            src: src.iter().map(|p| [p.x, p.y, p.z]).collect(),
            dst: dst.iter().map(|p| [p.x, p.y, p.z]).collect(),
        };
        Ok(NodeOutputs::new().with("pairs", pairs.to_value()))
    }
}
