//! `dedup.canonical_labels`: one name per physical object, voted by the VLM over its views.
//!
//! Why this exists: discovery registers a concept once, in whichever words the VLM used the
//! first time it saw one ("dresser" for the cabinets, the broader "lamp" for a floor lamp),
//! and every instance the segmenter then finds for that prompt carries that word. A real VLM
//! says such words for about one object in seven (the `realistic` preset's
//! `out_of_vocabulary_rate`, whose source its config cites), so one unlucky first answer renames a whole
//! category; and an object found under two prompts ("cabinet" and "dresser") is two instances
//! that `dedup.spatial` must not merge, since it merges only within a category.
//!
//! So each instance is shown to the VLM in up to `views` of its views (largest masks first,
//! at least `min_frame_gap` frames apart), highlighted, and the VLM names it
//! ([`ras_backends::Vlm::name_object`], a prompt that does not reveal the current label, so
//! each view is an independent vote). Names are folded into concepts (the registry's synonym
//! sets; a leading colour, size or material word is dropped), the majority concept wins, and
//! its most frequent wording in the views becomes the label; a tie between concepts keeps the
//! discovery label. Where most
//! views say the highlighted region is no object at all, the instance is dropped (a distractor
//! the segmenter mistook for something). Instances that now share a concept go through the
//! spatial merge again ([`super::spatial::merge_fragments`]), so the two-prompt duplicates
//! become one object.
//!
//! A query the VLM cannot answer is no vote. When no view of an instance could be asked, the
//! instance keeps its label and the output is degraded (used, not cached), so a rerun asks
//! again.

use std::collections::BTreeMap;
use std::sync::Arc;

use ras_backends::BackendRegistry;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
    ResourceClass,
};
use ras_scene::Mask;
use rayon::prelude::*;

use super::spatial::{merge_fragments, renumber, MergeParams};
use crate::backends;
use crate::data::{input_list, list_value, Frames, Instance, Observation};
use crate::discovery::registry::{normalise, SYNONYMS};

/// The `dedup.canonical_labels` node type: one VLM-voted name per instance (module docs).
pub struct CanonicalLabels(NodeManifest, Arc<BackendRegistry>);

impl CanonicalLabels {
    /// The node type; its VLM is built from the run's `backends.vlm` section through `backends`.
    pub fn new(backends: Arc<BackendRegistry>) -> Self {
        CanonicalLabels(
            NodeManifest::new("dedup.canonical_labels", "2", "The VLM names each instance in several views; the majority name becomes its label, instances it calls no object are dropped, and instances that now share a name and overlap in 3D merge (Stage 2).")
                .input("instances", PortType::list_of(PortType::Instance), "deduplicated instances")
                .input("frames", PortType::Frames, "the video")
                .output("instances", PortType::list_of(PortType::Instance), "instances with voted labels, merged again")
                .param("views", ParamKind::Int { min: Some(1), max: Some(16) }, Some(serde_json::json!(5)), "views asked per instance (votes)")
                .param("min_frame_gap", ParamKind::Int { min: Some(0), max: None }, Some(serde_json::json!(10)), "frames between two asked views where the instance allows it (nearby frames are nearly the same vote)")
                .param("merge", ParamKind::Bool, Some(serde_json::json!(true)), "merge instances that now share a concept and overlap (false with the no-deduplication ablation)")
                .param("tau_scale", ParamKind::Float { min: Some(0.0), max: None }, Some(serde_json::json!(3.0)), "as dedup.spatial's, for the merge after renaming")
                .param("overlap", ParamKind::Float { min: Some(0.0), max: Some(1.0) }, Some(serde_json::json!(0.5)), "as dedup.spatial's, for the merge after renaming")
                .backend("vlm")
                .resource(ResourceClass::Net),
            backends,
        )
    }
}

/// Words that qualify a kind of object without changing it (the prompt asks the VLM to leave
/// them out; answers do not always obey).
const MODIFIERS: &[&str] = &[
    "small", "large", "big", "little", "tall", "short", "old", "new", "white", "black", "grey",
    "gray", "brown", "red", "blue", "green", "yellow", "beige", "wooden", "wood", "metal",
    "metallic", "plastic", "glass", "leather",
];

/// A name without leading modifiers (never emptied: "glass" alone stays "glass").
pub fn strip_modifiers(name: &str) -> String {
    let n = ras_backends::vlm_prompts::normalise_label(name);
    let mut words: Vec<&str> = n.split(' ').collect();
    while words.len() > 1 && MODIFIERS.contains(&words[0]) {
        words.remove(0);
    }
    words.join(" ")
}

/// The concept a name denotes: its registry synonym set, else the modifier-free name.
pub fn concept(name: &str) -> String {
    let bare = normalise(&strip_modifiers(name));
    match SYNONYMS
        .iter()
        .position(|set| set.iter().any(|s| normalise(s) == bare))
    {
        Some(i) => format!("set:{i}"),
        None => format!("name:{bare}"),
    }
}

/// The outcome of one instance's vote.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// The label to use (the discovery label when the vote does not overturn it).
    Label(String),
    /// Most answers say the highlighted region is no object.
    NotAnObject,
    /// No view could be asked: the label stays, and the result must not be cached.
    Unasked,
}

/// Decides an instance's label from the VLM's answers (`None` = "no object"), its discovery
/// label breaking ties.
pub fn vote(current: &str, answers: &[Option<String>]) -> Verdict {
    if answers.is_empty() {
        return Verdict::Unasked;
    }
    let none = answers.iter().filter(|a| a.is_none()).count();
    if 2 * none > answers.len() {
        return Verdict::NotAnObject;
    }
    // concept → (votes, wording → count), in first-answer order for determinism.
    let mut tally: BTreeMap<String, (usize, BTreeMap<String, usize>)> = BTreeMap::new();
    for a in answers.iter().flatten() {
        let e = tally.entry(concept(a)).or_default();
        e.0 += 1;
        *e.1.entry(strip_modifiers(a)).or_default() += 1;
    }
    let mine = concept(current);
    let best = tally.values().map(|e| e.0).max().unwrap_or(0);
    let winners: Vec<_> = tally.iter().filter(|(_, e)| e.0 == best).collect();
    let winner = match winners.iter().find(|(k, _)| **k == mine) {
        // The discovery concept holds (or ties for) the majority: it stays, in the views'
        // most frequent wording (a qualified "white table lamp" becomes "table lamp").
        Some(w) => *w,
        None if winners.len() == 1 => winners[0],
        // A tie between other concepts: no majority overturns the discovery label.
        None => return Verdict::Label(current.to_string()),
    };
    let words = &winner.1 .1;
    let top = words.values().max().copied().unwrap_or(0);
    // The most frequent wording; among equals the discovery label's own (bare) wording, then
    // the registry set's first word, then the shortest.
    let own = strip_modifiers(current);
    let set = winner
        .0
        .strip_prefix("set:")
        .and_then(|i| i.parse::<usize>().ok());
    let label = words
        .iter()
        .filter(|(_, n)| **n == top)
        .map(|(w, _)| w.clone())
        .min_by_key(|w| {
            let rank = set
                .and_then(|i| {
                    SYNONYMS[i]
                        .iter()
                        .position(|s| normalise(s) == normalise(w))
                })
                .unwrap_or(usize::MAX);
            (*w != own, rank, w.len(), w.clone())
        })
        .unwrap_or_else(|| current.to_string());
    Verdict::Label(label)
}

/// The observations to ask about: largest masks first, `gap` frames apart where possible.
pub fn pick_views(observations: &[Observation], views: usize, gap: usize) -> Vec<&Observation> {
    let mut by_area: Vec<&Observation> = observations.iter().collect();
    by_area.sort_by_key(|o| (std::cmp::Reverse(o.mask.area()), o.frame));
    let mut out: Vec<&Observation> = Vec::new();
    for o in &by_area {
        if out.len() == views {
            break;
        }
        if out.iter().all(|c| c.frame.abs_diff(o.frame) >= gap) {
            out.push(o);
        }
    }
    for o in &by_area {
        if out.len() == views {
            break;
        }
        if !out.iter().any(|c| c.frame == o.frame) {
            out.push(o);
        }
    }
    out
}

impl Node for CanonicalLabels {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let instances: Vec<Instance> = input_list(inputs, "instances")?;
        let views = ctx.params.usize("views")?;
        let gap = ctx.params.usize("min_frame_gap")?;
        let asked: Vec<Vec<(usize, Mask)>> = instances
            .iter()
            .map(|i| {
                pick_views(&i.observations, views, gap)
                    .into_iter()
                    .map(|o| (o.frame, o.mask.to_mask()))
                    .collect()
            })
            .collect();
        let needed: std::collections::BTreeSet<usize> =
            asked.iter().flatten().map(|(f, _)| *f).collect();
        let frames =
            Frames::from_value_frames(inputs.get("frames")?, "frames", |f| needed.contains(&f))?;
        for &f in &needed {
            if frames.images.get(f).is_none_or(|i| i.data.is_empty()) {
                return Err(NodeError::input(
                    "frames",
                    format!("an instance was seen in frame {f}, which the video lacks"),
                ));
            }
        }
        let vlm = backends::vlm(&self.1, ctx)?;
        ctx.check_cancelled()?;
        // Queries of all instances at once: the client bounds how many are in flight.
        let answers: Vec<(Vec<Option<String>>, usize)> = asked
            .par_iter()
            .map(|views| {
                let mut got = Vec::new();
                let mut failed = 0;
                for (f, mask) in views {
                    match vlm.name_object(&frames.images[*f], mask) {
                        Ok(a) => got.push(a),
                        Err(e) => {
                            tracing::warn!(frame = f, "no name from the VLM: {e}");
                            failed += 1;
                        }
                    }
                }
                (got, failed)
            })
            .collect();
        let mut unasked = Vec::new();
        let mut dropped = Vec::new();
        let mut renamed = Vec::new();
        let mut kept = Vec::new();
        for (mut inst, (got, _)) in instances.into_iter().zip(answers) {
            match vote(&inst.label, &got) {
                Verdict::Unasked => {
                    unasked.push(format!("{} `{}`", inst.id, inst.label));
                    kept.push(inst);
                }
                Verdict::NotAnObject => dropped.push(format!("{} `{}`", inst.id, inst.label)),
                Verdict::Label(l) => {
                    if l != inst.label {
                        renamed.push(format!("{} `{}` → `{l}`", inst.id, inst.label));
                        inst.label = l;
                    }
                    kept.push(inst);
                }
            }
        }
        tracing::info!(
            renamed = renamed.len(),
            dropped = dropped.len(),
            "canonical labels: renamed [{}]; dropped as no object [{}]",
            renamed.join(", "),
            dropped.join(", ")
        );
        let max_points = kept.iter().map(|i| i.points.len()).max().unwrap_or(1);
        let merged = if !ctx.params.bool("merge")? {
            renumber(kept)
        } else {
            merge_fragments(
                kept,
                &MergeParams {
                    tau_scale: ctx.params.f64("tau_scale")?,
                    overlap: ctx.params.f64("overlap")?,
                    max_points,
                    pair_tau: true,
                },
                concept,
            )
            .map_err(|e| NodeError::failed(format!("deduplication after renaming: {e}")))?
        };
        for i in merged
            .iter()
            .filter(|_| tracing::enabled!(tracing::Level::DEBUG))
        {
            let n = i.points.len().max(1) as f32;
            let c = i.points.iter().fold([0.0f32; 3], |a, p| {
                [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]
            });
            tracing::debug!(
                "instance {} `{}`: tracks {:?}, {} frames, {} points, centre {:?}",
                i.id,
                i.label,
                i.track_ids,
                i.observations.len(),
                i.points.len(),
                c
            );
        }
        let out = NodeOutputs::new().with("instances", list_value(&merged));
        Ok(if unasked.is_empty() {
            out
        } else {
            out.degrade(format!(
                "the VLM answered no naming query for {} instances ({}); they keep their discovery labels",
                unasked.len(),
                unasked.join(", ")
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(x: &str) -> Option<String> {
        Some(x.to_string())
    }

    #[test]
    fn concepts_fold_synonyms_and_modifiers_but_not_different_things() {
        assert_eq!(concept("Mug"), concept("cup"));
        assert_eq!(concept("wooden chair"), concept("chair"));
        assert_eq!(concept("small white box"), concept("box"));
        assert_ne!(concept("floor lamp"), concept("table lamp"));
        assert_ne!(concept("dresser"), concept("cabinet"));
        assert_eq!(strip_modifiers("glass"), "glass");
        assert_eq!(strip_modifiers("glass bottle"), "bottle");
    }

    #[test]
    fn the_majority_renames_an_out_of_vocabulary_label() {
        // Discovery said "dresser"; the views mostly say cabinet (one says cupboard, a listed
        // synonym of the same concept, one says dresser again).
        let v = vote(
            "dresser",
            &[
                s("cabinet"),
                s("cupboard"),
                s("dresser"),
                s("cabinet"),
                s("storage cabinet"),
            ],
        );
        assert_eq!(v, Verdict::Label("cabinet".into()));
        // A broad discovery word is narrowed.
        assert_eq!(
            vote("lamp", &[s("floor lamp"), s("floor lamp"), s("lamp")]),
            Verdict::Label("floor lamp".into())
        );
        // Qualified answers count for the bare concept and are named without the qualifier.
        assert_eq!(
            vote("carton", &[s("wooden box"), s("box"), s("carton")]),
            Verdict::Label("box".into())
        );
    }

    #[test]
    fn ties_and_agreement_keep_the_discovery_label() {
        assert_eq!(
            vote("chair", &[s("chair"), s("stool")]),
            Verdict::Label("chair".into())
        );
        assert_eq!(
            vote("chair", &[s("stool"), s("bench"), s("chair")]),
            Verdict::Label("chair".into())
        );
        // The views' wording wins within the concept; a tie keeps the discovery wording.
        assert_eq!(
            vote("mug", &[s("cup"), s("cup")]),
            Verdict::Label("cup".into())
        );
        assert_eq!(
            vote("mug", &[s("cup"), s("mug")]),
            Verdict::Label("mug".into())
        );
        assert_eq!(
            vote(
                "white table lamp",
                &[s("table lamp"), s("desk lamp"), s("table lamp")]
            ),
            Verdict::Label("table lamp".into())
        );
    }

    #[test]
    fn most_views_saying_no_object_drop_it_and_no_answer_is_unasked() {
        assert_eq!(vote("rug", &[None, None, s("rug")]), Verdict::NotAnObject);
        assert_eq!(vote("rug", &[None, s("rug")]), Verdict::Label("rug".into()));
        assert_eq!(vote("rug", &[]), Verdict::Unasked);
    }

    #[test]
    fn views_are_the_largest_masks_spread_over_the_video() {
        use crate::data::MaskCrop;
        let obs = |frame: usize, side: u32| {
            let mut m = Mask::new(64, 64);
            for y in 0..side {
                for x in 0..side {
                    m.data[(y * 64 + x) as usize] = 1;
                }
            }
            Observation {
                frame,
                mask: MaskCrop::from_mask(&m).unwrap(),
                score: 1.0,
            }
        };
        let all = vec![obs(0, 10), obs(1, 30), obs(2, 29), obs(20, 5), obs(40, 20)];
        let frames: Vec<usize> = pick_views(&all, 3, 10).iter().map(|o| o.frame).collect();
        assert_eq!(frames, vec![1, 40, 20]);
        // Fewer well-spread views than asked: the nearby ones fill up.
        let frames: Vec<usize> = pick_views(&all, 5, 10).iter().map(|o| o.frame).collect();
        assert_eq!(frames, vec![1, 40, 20, 2, 0]);
    }
}
