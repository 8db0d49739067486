//! Built-in node types, one per file, grouped by the stage of the method they belong to.
//!
//! | stage | node types |
//! | --- | --- |
//! | input | `io.load_frames` |
//! | geometry | `geometry.estimate`, `frames.space_aware_sample`, `frames.close_views` |
//! | 1 discovery | `discovery.progressive` (ablations: `discovery.single_frame`, `discovery.global`) |
//! | 2 deduplication | `segment.track`, `dedup.spatial` (ablation: `dedup.none`), `dedup.canonical_labels` |
//! | 3 generation | `view.select` (ablation: `view.max_pixels`), `asset.generate` |
//! | 4 alignment | `align.views`, `asset.initial_pose`, `render.views`, `match.correspondences`, `geometry.lift`, `solve.umeyama`, `solve.icp`, `score.mask_iou`, `align.object` (and the coarse `align.render_match_optimize`) |
//! | 5 refinement | `refine.room_frame`, `refine.infer_relations`, `scene.assemble`, `refine.apply_rules` (ablation: `refine.scene_graph`) |
//! | export | `export.scene`, `export.sim` |
//!
//! An ablation is a rewiring: it wires another node type in, or removes one, never flips a switch
//! inside a node (`graphs/ablations/`).
//!
//! `debug.*` nodes are small arithmetic and control nodes used to test and benchmark the engine
//! (cache behaviour, concurrency, failure handling); they are documented and stable so that users
//! can use them to try the engine too. Model-backed nodes name a `backends.<section>` in their
//! manifest and get their backend from the backend registry they were registered with.
//!
//! **Invariant:** nodes know nothing of ground truth or of the simulation. No port carries a
//! scene path or a ground-truth id, and no node names a backend: the simulated backends
//! (crate `ras-sim`) are registry entries like the real ones, wired in by the binary.

use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::Registry;

pub mod align;
pub mod asset;
pub mod backends;
pub mod data;
pub mod dedup;
pub mod discovery;
pub mod export;
pub mod frames;
pub mod geometry;
pub mod io;
pub mod matching;
pub mod record;
pub mod refine;
pub mod render;
pub mod scene;
pub mod score;
pub mod segment;
pub mod solve;
pub mod view;

/// Identity of this build of the built-in nodes (see build.rs), part of every cache key.
pub const BUILD_ID: &str = env!("RAS_NODES_BUILD_ID");

/// Registers every built-in node type; model-backed nodes build their backends from `backends`.
pub fn register_all(reg: &mut Registry, backends: Arc<BackendRegistry>) {
    // Plugin nodes that read or write typed port data must speak these layouts.
    reg.set_layout_version(ras_types::LAYOUT_VERSION);
    ras_engine::debug::register(reg, BUILD_ID);
    let id = BUILD_ID;
    let b = || backends.clone();
    reg.builtin(io::load_frames::LoadFrames::new(), id);
    reg.builtin(geometry::estimate::Estimate::new(b()), id);
    reg.builtin(frames::space_aware_sample::SpaceAwareSample::new(), id);
    reg.builtin(frames::close_views::CloseViews::new(), id);
    reg.builtin(discovery::progressive::Progressive::new(b()), id);
    reg.builtin(discovery::single_frame::SingleFrame::new(b()), id);
    reg.builtin(discovery::global::Global::new(b()), id);
    reg.builtin(segment::track::Track::new(b()), id);
    reg.builtin(dedup::spatial::Spatial::new(), id);
    reg.builtin(dedup::none::NoDedup::new(), id);
    reg.builtin(dedup::labels::CanonicalLabels::new(b()), id);
    reg.builtin(view::select::Select::new(), id);
    reg.builtin(view::max_pixels::MaxPixels::new(), id);
    reg.builtin(asset::generate::Generate::new(b()), id);
    reg.builtin(
        align::render_match_optimize::RenderMatchOptimize::new(b()),
        id,
    );
    reg.builtin(align::views::Views::new(), id);
    reg.builtin(asset::initial_pose::InitialPose::new(), id);
    reg.builtin(render::views::RenderViews::new(b()), id);
    reg.builtin(matching::correspondences::Correspondences::new(b()), id);
    reg.builtin(geometry::lift::Lift::new(), id);
    reg.builtin(solve::umeyama::Umeyama::new(), id);
    reg.builtin(solve::icp::Icp::new(), id);
    reg.builtin(score::mask_iou::MaskIou::new(), id);
    reg.builtin(align::assemble_object::AssembleObject::new(), id);
    reg.builtin(refine::room_frame::RoomFrame::new(), id);
    reg.builtin(refine::infer_relations::InferRelations::new(b()), id);
    reg.builtin(refine::materials::QueryMaterials::new(b()), id);
    reg.builtin(scene::assemble::Assemble::new(), id);
    reg.builtin(refine::apply_rules::ApplyRules::new(), id);
    reg.builtin(refine::scene_graph::SceneGraphOnly::new(), id);
    reg.builtin(export::scene::ExportScene::new(), id);
    reg.builtin(export::previews::ExportPreviews::new(), id);
    reg.builtin(export::sim::ExportSim::new(), id);
}

/// A registry with every built-in node type and the real backends of `ras-backends`.
pub fn builtin_registry() -> Registry {
    builtin_registry_with(Arc::new(BackendRegistry::builtin()))
}

/// A registry with every built-in node type, whose backends come from `backends`.
pub fn builtin_registry_with(backends: Arc<BackendRegistry>) -> Registry {
    let mut r = Registry::new();
    register_all(&mut r, backends);
    r
}
