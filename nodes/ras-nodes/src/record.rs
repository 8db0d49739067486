//! Stage artefacts: what a node shows of its work to a recording (`ras run --record`).
//!
//! Recording is a sink, not a dependency. A node calls [`emit`] once per artefact with a
//! closure; without a recorder the closure is never called, so nothing is built, copied or
//! logged and the cost is one branch on an `Option` (`cargo bench -p ras-nodes --bench
//! record_off`). The engine carries the recorder as an opaque value
//! ([`ras_engine::Recorder`]); here it is a [`Sink`], wrapping any [`ArtefactSink`] (the .rrd
//! writer of `ras-rerun`, or a test's collector). Artefacts borrow the node's own data: a sink
//! that keeps something copies it.
//!
//! Where an artefact comes from (node id, object, iterate) is the [`Origin`]; an artefact says
//! what it is in the paper's vocabulary, never where it will be shown.

use std::sync::Arc;

use ras_engine::NodeContext;
use ras_scene::{Image, Sim3};

use crate::data::{Asset, Categories, Frames, Geometry, Object, Scene, Track, View};

/// Which node run an artefact comes from.
#[derive(Clone, Copy, Debug)]
pub struct Origin<'a> {
    /// Node id as written in the graph (`objects/view` inside a map).
    pub node: &'a str,
    /// The object id of the current fan-out element.
    pub object: Option<&'a str>,
    /// The iterate being computed inside an `iterate` scope (1 = first iteration).
    pub iteration: Option<usize>,
}

/// One dedup fragment: a track lifted to world points, and the instance it became.
#[derive(Clone, Copy, Debug)]
pub struct Fragment<'a> {
    /// Track id.
    pub track: usize,
    /// The track's label.
    pub label: &'a str,
    /// World points (the geometry's frame), evenly subsampled.
    pub points: &'a [nalgebra::Point3<f32>],
    /// The instance id it was merged into (`None`: dropped before deduplication).
    pub instance: Option<usize>,
}

/// What a node shows of its work.
#[derive(Clone, Debug)]
pub enum Artefact<'a> {
    /// `io.load_frames`: the decoded video.
    Frames(&'a Frames),
    /// `geometry.estimate`: cameras and depth of the frames it ran on.
    Geometry(&'a Geometry),
    /// `frames.space_aware_sample`: the keyframes (indices into the video).
    Keyframes(&'a [usize]),
    /// `discovery.*`: one VLM query, on frame `frame` (`None`: all keyframes at once).
    DiscoveryQuery {
        /// Keyframe queried; `None` when all keyframes went in one query.
        frame: Option<usize>,
        /// The prompt sent.
        prompt: String,
        /// The names the VLM answered.
        answer: &'a [String],
    },
    /// `discovery.*`: the final category registry.
    Categories(&'a Categories),
    /// `segment.track`: every track with its masks.
    Tracks(&'a [Track]),
    /// `dedup.spatial`, `dedup.none`: every fragment, lifted, with the instance it became.
    Fragments {
        /// Every fragment of the video.
        fragments: &'a [Fragment<'a>],
        /// The rule's parameters, to say why (`tau_scale`, `overlap`; `None` = ablation, off).
        rule: Option<(f64, f64)>,
    },
    /// `view.select`, `view.max_pixels`: the chosen view with every candidate's score.
    View(&'a View),
    /// `asset.generate`: the generated mesh and its initial pose T0, with the view's image.
    Asset {
        /// The generated asset.
        asset: &'a Asset,
        /// The conditioning view's frame.
        image: &'a Image,
    },
    /// `solve.*`: the pose of one iterate (the origin's `iteration`).
    Iterate {
        /// The iterate's pose (object → world).
        pose: &'a Sim3,
    },
    /// `align.object`: the kept pose, T0 and every iterate's mean mask IoU (T0 first).
    Aligned(&'a Object),
    /// `scene.assemble`: the scene in the room frame before refinement (room frame, walls,
    /// relations, aligned poses).
    Assembled(&'a Scene),
    /// `refine.apply_rules`, `refine.scene_graph`: the refined scene (final poses).
    Scene(&'a Scene),
}

/// Receives artefacts. Called from many worker threads at once.
pub trait ArtefactSink: Send + Sync {
    /// Receives one artefact of the node described by `origin`; must not block for long (nodes wait on it).
    fn artefact(&self, origin: &Origin<'_>, artefact: Artefact<'_>);
}

/// The recorder value the engine carries for built-in nodes (see [`ras_engine::Recorder`]).
#[derive(Clone)]
pub struct Sink(pub Arc<dyn ArtefactSink>);

impl Sink {
    /// As the engine takes it (`Executor::with_recorder`).
    pub fn into_recorder(self) -> Arc<ras_engine::Recorder> {
        Arc::new(self)
    }
}

/// Hands the artefact `make` builds to the run's recorder; without one, `make` is not called.
#[inline]
pub fn emit<'a>(ctx: &NodeContext<'_>, make: impl FnOnce() -> Artefact<'a>) {
    if let Some(sink) = ctx.recorder().and_then(|r| r.downcast_ref::<Sink>()) {
        let origin = Origin {
            node: ctx.node_id,
            object: ctx.object,
            iteration: ctx.iteration,
        };
        sink.0.artefact(&origin, make());
    }
}

/// Whether this run records (for nodes whose artefact needs work beyond borrowing).
#[inline]
pub fn recording(ctx: &NodeContext<'_>) -> bool {
    ctx.recorder().is_some_and(|r| r.is::<Sink>())
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use super::*;
    use ras_engine::params::Params;

    #[derive(Default)]
    struct Collect(Mutex<Vec<(String, Option<usize>, usize)>>);

    impl ArtefactSink for Collect {
        fn artefact(&self, origin: &Origin<'_>, artefact: Artefact<'_>) {
            if let Artefact::Keyframes(k) = artefact {
                self.0
                    .lock()
                    .unwrap()
                    .push((origin.node.to_string(), origin.iteration, k.len()));
            }
        }
    }

    #[test]
    fn without_a_recorder_nothing_is_built() {
        let params = Params::default();
        let mut built = false;
        NodeContext::standalone("keyframes", &params, |ctx| {
            assert!(!recording(ctx));
            emit(ctx, || {
                built = true;
                Artefact::Keyframes(&[])
            });
        });
        assert!(!built, "the artefact was built with no recorder");
    }

    #[test]
    fn a_recorder_gets_each_artefact_with_its_origin() {
        let params = Params::default();
        let sink = Arc::new(Collect::default());
        let rec = Sink(sink.clone()).into_recorder();
        NodeContext::standalone_recording("keyframes", &params, Some(&*rec), |ctx| {
            assert!(recording(ctx));
            emit(ctx, || Artefact::Keyframes(&[1, 5, 9]));
        });
        assert_eq!(
            *sink.0.lock().unwrap(),
            vec![("keyframes".to_string(), None, 3)]
        );
        // A recorder of another kind (a plugin host's own) is not a `Sink`: ignored.
        let other: Arc<ras_engine::Recorder> = Arc::new(42u8);
        NodeContext::standalone_recording("keyframes", &params, Some(&*other), |ctx| {
            assert!(!recording(ctx));
            emit(ctx, || panic!("built for a recorder that is not a Sink"));
        });
    }
}
