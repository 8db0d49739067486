//! The simulated VLM: answers discovery and relation questions from ground-truth visibility,
//! with configurable miss, synonym and hallucination rates.
//!
//! It identifies which frame it is shown by hashing the pixels (frames are lossless PNGs), so it
//! can sit behind the real OpenAI protocol, which carries images and no frame indices: the
//! server ([`crate::vlm_server`]) decodes the request's images and calls [`SimVlm`], exactly as
//! a real model would answer from the same request.
//!
//! Backends: `sim` serves it on a local port and returns the real `openai` client pointed at
//! it (so the default pipeline exercises that client end to end); `sim-inprocess` calls it
//! directly, for debugging.

use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use rand::Rng;
use ras_backends::registry::{unit, Entry, FieldError, Knobs, Role};
use ras_backends::vlm_openai::{OpenAiVlm, OpenAiVlmConfig};
use ras_backends::{BackendError, BackendRegistry, Built, RelationAnswer, Vlm};
use ras_scene::RelationKind;
use ras_scene::{Image, Mask};
use ras_synth::loader::LoadedScene;
use ras_synth::room::STRUCTURE_ID_BASE;
use serde::{Deserialize, Serialize};

use crate::vlm_server::{SimAnswerer, SimFaults, SimRequest, SimVlmServer};
use crate::{instances, require_ground_truth, rng, scene};

/// Error rates of the simulated VLM (config `backends.vlm` with `backend: sim`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimVlmConfig {
    /// The C3DR-Synth scene whose ground truth is simulated.
    pub ground_truth: PathBuf,
    /// Which preset the knobs not named here take (`easy` or `realistic`).
    pub preset: String,
    /// Settings of the `openai` client that queries the simulated server (`backend: sim`).
    pub client: Option<serde_json::Value>,
    /// Probability of missing a visible object in one answer.
    pub miss_rate: f64,
    /// Probability of naming an object by a synonym instead of its usual label.
    pub synonym_rate: f64,
    /// Probability of adding one object that is not there, per answer.
    pub hallucination_rate: f64,
    /// Extra miss probability per 20 images in one query (context overload of global queries).
    pub context_penalty: f64,
    /// Probability that a relation answer is wrong (`none`).
    pub relation_error_rate: f64,
    /// Objects covering less than this fraction of the image are not reported.
    pub min_visible_fraction: f64,
    /// Probability that a material answer names another of the offered materials. The true
    /// material of a synthetic object is its category's in `ras_simready::material` (the
    /// generator has no other notion of material). Default 0.15 from the best material
    /// classifiers' accuracy in the wild: about 85% mean class accuracy on MINC-2500 (Bell et
    /// al., "Material Recognition in the Wild with the Materials in Context Database", CVPR
    /// 2015). No figure for a general VLM was found; this assumes it is no better.
    pub material_error_rate: f64,
    /// Probability of naming a reported object in words outside the scene's vocabulary (a
    /// near-synonym or the label with a qualifier, [`crate::vocabulary`]), which no synonym
    /// list folds. Realistic 0.15: the ReplicateAnyScene paper's discovery ablation (Table 2,
    /// `tab:ablation_1`) measures a semantic redundancy rate (SRR) of 0.44 for single-frame
    /// merging with Qwen3-VL: asked frame by frame, the VLM names the same objects by different
    /// names so often that 44% of the merged categories are redundant. With `synonym_rate` 0.3
    /// over listed synonyms only, every variant is a listed one; 0.15 out-of-list names is the
    /// assumption that makes some of that redundancy unfoldable by a list, as it is for a real
    /// model. Not fitted to the 0.44 (that needs the paper's SRR definition, which it does not
    /// spell out).
    pub out_of_vocabulary_rate: f64,
    /// Probability of adding one plausible object that is not in the scene (a rug, a curtain),
    /// per answer, on top of `hallucination_rate`. Realistic 0.1: the paper's table reports
    /// recall and redundancy, not hallucination, so this is an assumption.
    pub distractor_rate: f64,
    /// Seed of every error draw.
    pub seed: u64,
}

impl Default for SimVlmConfig {
    fn default() -> Self {
        SimVlmConfig {
            ground_truth: PathBuf::new(),
            client: None,
            miss_rate: 0.15,
            synonym_rate: 0.3,
            hallucination_rate: 0.05,
            context_penalty: 0.3,
            relation_error_rate: 0.05,
            min_visible_fraction: 0.003,
            material_error_rate: 0.15,
            preset: crate::easy(),
            out_of_vocabulary_rate: 0.0,
            distractor_rate: 0.0,
            seed: 7,
        }
    }
}

impl crate::Presets for SimVlmConfig {
    /// Miss rate (0.15 per answer), listed-synonym rate and context penalty stay the `easy`
    /// ones: with them, progressive discovery's category recall on C3DR-Synth is near the
    /// paper's 91.43 (Table 2), and global video inference loses recall as the paper's 77.01
    /// does. The additions are the out-of-vocabulary names and distractors real models emit.
    fn realistic() -> Self {
        SimVlmConfig {
            preset: "realistic".into(),
            out_of_vocabulary_rate: 0.15,
            distractor_rate: 0.1,
            ..SimVlmConfig::default()
        }
    }
}

impl Knobs for SimVlmConfig {
    fn check(&self) -> Result<(), FieldError> {
        require_ground_truth(&self.ground_truth)?;
        crate::check_preset(&self.preset)?;
        unit("out_of_vocabulary_rate", self.out_of_vocabulary_rate)?;
        unit("distractor_rate", self.distractor_rate)?;
        unit("miss_rate", self.miss_rate)?;
        unit("synonym_rate", self.synonym_rate)?;
        unit("hallucination_rate", self.hallucination_rate)?;
        unit("context_penalty", self.context_penalty)?;
        unit("relation_error_rate", self.relation_error_rate)?;
        unit("min_visible_fraction", self.min_visible_fraction)?;
        unit("material_error_rate", self.material_error_rate)?;
        if let Some(c) = &self.client {
            serde_json::from_value::<OpenAiVlmConfig>(c.clone())
                .map_err(|e| FieldError::field("client", e.to_string()))?;
        }
        Ok(())
    }
}

pub(crate) fn register(reg: &mut BackendRegistry) {
    reg.register(
        Entry::new::<crate::WithPreset<SimVlmConfig>, _>(
            Role::Vlm,
            crate::NAME,
            "simulated VLM answering from a C3DR-Synth scene's ground truth, served over the OpenAI protocol and queried by the real client",
            &["ground_truth"],
            |c| Ok(Built::Vlm(served(c.0)?)),
        )
        .simulated(),
    );
    reg.register(
        Entry::new::<crate::WithPreset<SimVlmConfig>, _>(
            Role::Vlm,
            "sim-inprocess",
            "the simulated VLM called in-process (no HTTP), for debugging",
            &["ground_truth"],
            |c| Ok(Built::Vlm(shared(c.0)?)),
        )
        .simulated(),
    );
}

/// The key of one simulated VLM: its ground truth and knobs.
fn key(c: &SimVlmConfig) -> String {
    format!(
        "{}\n{} {} {} {} {} {} {} {} {} {}",
        c.ground_truth.display(),
        c.miss_rate,
        c.synonym_rate,
        c.hallucination_rate,
        c.context_penalty,
        c.relation_error_rate,
        c.min_visible_fraction,
        c.material_error_rate,
        c.out_of_vocabulary_rate,
        c.distractor_rate,
        c.seed
    )
}

/// One simulated VLM per ground truth and knobs for the life of the process (loading it reads
/// every frame of the scene).
fn shared(c: SimVlmConfig) -> Result<Arc<SimVlm>, BackendError> {
    static SIMS: OnceLock<Mutex<HashMap<String, Arc<SimVlm>>>> = OnceLock::new();
    let k = key(&c);
    let mut map = SIMS
        .get_or_init(Default::default)
        .lock()
        .expect("sim vlm cache");
    if let Some(s) = map.get(&k) {
        return Ok(s.clone());
    }
    let s = Arc::new(SimVlm::new(scene(&c.ground_truth)?, c)?);
    map.insert(k, s.clone());
    Ok(s)
}

/// The simulated VLM behind a local OpenAI-compatible server (one per VLM for the life of the
/// process), and the real client pointed at it.
fn served(c: SimVlmConfig) -> Result<Arc<dyn Vlm>, BackendError> {
    static SERVERS: OnceLock<Mutex<HashMap<String, SimVlmServer>>> = OnceLock::new();
    let client = c.client.clone();
    let k = key(&c);
    let sim_vlm = shared(c)?;
    let base_url = {
        let mut servers = SERVERS
            .get_or_init(Default::default)
            .lock()
            .expect("sim server cache");
        if !servers.contains_key(&k) {
            let server = SimVlmServer::start(sim_vlm, "sim-vlm", SimFaults::default())
                .map_err(|e| fail(format!("cannot start the simulated VLM server: {e}")))?;
            servers.insert(k.clone(), server);
        }
        servers[&k].base_url()
    };
    let mut oc: OpenAiVlmConfig = match client {
        Some(c) => {
            serde_json::from_value(c).map_err(|e| fail(format!("bad client config: {e}")))?
        }
        None => OpenAiVlmConfig {
            timeout_s: 30.0,
            ..OpenAiVlmConfig::default()
        },
    };
    oc.base_url = base_url;
    oc.model = "sim-vlm".into();
    Ok(Arc::new(OpenAiVlm::new(oc)?))
}

const HALLUCINATIONS: &[&str] = &["clock", "rug", "ceiling fan", "vase", "television"];

/// The simulated VLM: answers each prompt from the scene's ground truth (which frame an image
/// is, what is in it), with [`SimVlmConfig`]'s misses, hallucinations and errors.
pub struct SimVlm {
    scene: Arc<LoadedScene>,
    cfg: SimVlmConfig,
    frames: HashMap<[u8; 32], usize>,
    /// A fixed sparse sample of every frame's pixels: identifies a frame even when part of it
    /// was drawn over (the relation prompt highlights the object of interest).
    probes: Vec<Vec<u8>>,
}

/// Pixel positions probed to recognise a frame.
const PROBES: usize = 400;

fn probe_positions(w: u32, h: u32) -> impl Iterator<Item = usize> {
    (0..PROBES).map(move |k| {
        let x = (k as u64 * 7919 % w as u64) as u32;
        let y = (k as u64 * 104729 / 7 % h as u64) as u32;
        (y * w + x) as usize
    })
}

fn image_key(img: &Image) -> [u8; 32] {
    let mut h = blake3::Hasher::new();
    h.update(&img.width.to_le_bytes());
    h.update(&img.height.to_le_bytes());
    h.update(&img.data);
    *h.finalize().as_bytes()
}

impl SimVlm {
    /// Indexes the scene's frames so images in prompts can be recognised; fails if the scene's
    /// frames cannot be read.
    pub fn new(scene: Arc<LoadedScene>, cfg: SimVlmConfig) -> Result<SimVlm, BackendError> {
        let mut frames = HashMap::new();
        let mut probes = Vec::new();
        for i in 0..scene.frame_count() {
            let img =
                ras_synth::loader::read_frame(&scene.dir, i).map_err(|e| fail(e.to_string()))?;
            frames.insert(image_key(&img), i);
            probes.push(
                probe_positions(img.width, img.height)
                    .flat_map(|p| img.data[p * 3..p * 3 + 3].to_vec())
                    .collect(),
            );
        }
        Ok(SimVlm {
            scene,
            cfg,
            frames,
            probes,
        })
    }

    /// The frame an image shows, and the mask of pixels that differ from it (the highlight
    /// a relation prompt draws over the object), recovered from a possibly edited copy.
    pub fn recognise(&self, img: &Image) -> Result<(usize, Mask), BackendError> {
        let f = match self.frames.get(&image_key(img)) {
            Some(&f) => f,
            None => {
                let sample: Vec<u8> = probe_positions(img.width, img.height)
                    .flat_map(|p| {
                        img.data
                            .get(p * 3..p * 3 + 3)
                            .unwrap_or(&[0, 0, 0])
                            .to_vec()
                    })
                    .collect();
                let mut scores: Vec<(usize, usize)> = self
                    .probes
                    .iter()
                    .enumerate()
                    .map(|(i, pr)| {
                        (
                            pr.chunks(3)
                                .zip(sample.chunks(3))
                                .filter(|(a, b)| a == b)
                                .count(),
                            i,
                        )
                    })
                    .collect();
                scores.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
                let (same, best) = *scores
                    .first()
                    .ok_or_else(|| fail("scene has no frames".into()))?;
                let runner_up = scores.get(1).map(|s| s.0).unwrap_or(0);
                // A highlight may cover most of the image (a close-up of a large object), so
                // the test is relative: the frame must explain clearly more probes than any
                // other frame does.
                if same < PROBES / 20 || same * 2 < runner_up * 3 {
                    return Err(fail("image is not a frame of the simulated scene".into()));
                }
                best
            }
        };
        let orig =
            ras_synth::loader::read_frame(&self.scene.dir, f).map_err(|e| fail(e.to_string()))?;
        if (orig.width, orig.height) != (img.width, img.height) {
            return Err(fail("image size differs from the scene's frames".into()));
        }
        let data = orig
            .data
            .chunks(3)
            .zip(img.data.chunks(3))
            .map(|(a, b)| (a != b) as u8)
            .collect();
        Ok((
            f,
            Mask {
                width: img.width,
                height: img.height,
                data,
            },
        ))
    }

    fn frame_of(&self, img: &Image) -> Result<usize, BackendError> {
        Ok(self.recognise(img)?.0)
    }

    /// Ground-truth objects visible in frame `f` (index into `gt.objects`), by pixel count.
    fn visible(&self, f: usize) -> Result<Vec<usize>, BackendError> {
        let ids = instances(&self.scene.dir, f).map_err(|e| fail(e.to_string()))?;
        let mut counts: HashMap<u32, usize> = HashMap::new();
        for id in ids.iter().filter(|&&i| i > 0 && i < STRUCTURE_ID_BASE) {
            *counts.entry(*id).or_default() += 1;
        }
        let min = (self.cfg.min_visible_fraction * ids.len() as f64) as usize;
        let mut out: Vec<usize> = counts
            .into_iter()
            .filter(|(_, n)| *n >= min.max(1))
            .filter_map(|(id, _)| self.scene.gt.objects.iter().position(|o| o.id == id))
            .collect();
        out.sort();
        Ok(out)
    }

    /// Whether the registry already names this object, as a speaker understands names (its
    /// own out-of-vocabulary words included: it knows a `dresser` is the cabinet).
    fn known(&self, obj: usize, registry: &[String]) -> bool {
        let o = &self.scene.gt.objects[obj];
        std::iter::once(&o.label)
            .chain(&o.synonyms)
            .any(|n| registry.iter().any(|r| r.eq_ignore_ascii_case(n)))
            || (self.cfg.out_of_vocabulary_rate > 0.0
                && registry
                    .iter()
                    .any(|r| crate::vocabulary::names_object(r, &o.label, &o.synonyms)))
    }

    fn name(&self, obj: usize, rng: &mut impl Rng) -> String {
        let o = &self.scene.gt.objects[obj];
        name_object(&self.cfg, &o.label, &o.synonyms, rng)
    }

    fn answer(
        &self,
        objects: &BTreeSet<usize>,
        registry: &[String],
        miss: f64,
        salt: &str,
    ) -> Vec<String> {
        let mut r = rng(self.cfg.seed, salt);
        let mut out = Vec::new();
        for &o in objects {
            if self.known(o, registry) || r.random::<f64>() < miss {
                continue;
            }
            let n = self.name(o, &mut r);
            if !out.contains(&n) {
                out.push(n);
            }
        }
        if r.random::<f64>() < self.cfg.hallucination_rate {
            out.push(HALLUCINATIONS[r.random_range(0..HALLUCINATIONS.len())].to_string());
        }
        if self.cfg.distractor_rate > 0.0 && r.random::<f64>() < self.cfg.distractor_rate {
            let d = crate::vocabulary::DISTRACTORS;
            let n = d[r.random_range(0..d.len())].to_string();
            if !out.contains(&n) {
                out.push(n);
            }
        }
        out
    }
}

/// How the simulated VLM names one object with this label and these listed synonyms: out of
/// the vocabulary with probability `out_of_vocabulary_rate`, else a listed synonym with
/// probability `synonym_rate`, else the label.
pub fn name_object(
    cfg: &SimVlmConfig,
    label: &str,
    synonyms: &[String],
    rng: &mut impl Rng,
) -> String {
    // Drawn only when enabled, so the `easy` random stream is what it always was.
    if cfg.out_of_vocabulary_rate > 0.0 && rng.random::<f64>() < cfg.out_of_vocabulary_rate {
        let names = crate::vocabulary::out_of_vocabulary_names(label);
        if !names.is_empty() {
            return names[rng.random_range(0..names.len())].clone();
        }
    }
    if !synonyms.is_empty() && rng.random::<f64>() < cfg.synonym_rate {
        synonyms[rng.random_range(0..synonyms.len())].clone()
    } else {
        label.to_string()
    }
}

fn fail(message: String) -> BackendError {
    BackendError::Failed {
        backend: "sim-vlm".into(),
        message,
    }
}

impl Vlm for SimVlm {
    fn name(&self) -> &str {
        "sim-vlm"
    }

    fn discover(&self, image: &Image, registry: &[String]) -> Result<Vec<String>, BackendError> {
        let f = self.frame_of(image)?;
        let vis: BTreeSet<usize> = self.visible(f)?.into_iter().collect();
        Ok(self.answer(
            &vis,
            registry,
            self.cfg.miss_rate,
            &format!("discover/{f}/{}", registry.len()),
        ))
    }

    fn discover_video(&self, images: &[Image]) -> Result<Vec<String>, BackendError> {
        let mut vis = BTreeSet::new();
        let mut frames = Vec::new();
        for img in images {
            let f = self.frame_of(img)?;
            frames.push(f);
            vis.extend(self.visible(f)?);
        }
        let miss =
            (self.cfg.miss_rate + self.cfg.context_penalty * images.len() as f64 / 20.0).min(0.95);
        Ok(self.answer(&vis, &[], miss, &format!("video/{frames:?}")))
    }

    fn relation(
        &self,
        image: &Image,
        mask: &Mask,
        _label: &str,
        others: &[String],
    ) -> Result<RelationAnswer, BackendError> {
        let f = self.frame_of(image)?;
        self.relation_in(f, mask, others)
    }

    fn material(
        &self,
        image: &Image,
        mask: &Mask,
        _label: &str,
        choices: &[String],
    ) -> Result<String, BackendError> {
        let f = self.frame_of(image)?;
        self.material_in(f, mask, choices)
    }

    fn name_object(&self, image: &Image, mask: &Mask) -> Result<Option<String>, BackendError> {
        let f = self.frame_of(image)?;
        self.name_in(f, mask)
    }
}

impl SimVlm {
    /// The material of the object under `mask` in frame `f`: its category's, or with
    /// probability `material_error_rate` another of `choices`.
    pub fn material_in(
        &self,
        f: usize,
        mask: &Mask,
        choices: &[String],
    ) -> Result<String, BackendError> {
        let first = choices
            .first()
            .ok_or_else(|| fail("a material query offered no materials".into()))?;
        let Some((gt_id, _)) =
            crate::object_under(&self.scene, f, mask).map_err(|e| fail(e.to_string()))?
        else {
            return Ok(first.clone());
        };
        let label = self
            .scene
            .gt
            .objects
            .iter()
            .find(|o| o.id == gt_id)
            .map(|o| o.label.clone())
            .ok_or_else(|| fail("unknown ground-truth id".into()))?;
        let truth = ras_simready::material::rule_for(&label).0.material.name();
        let truth = choices
            .iter()
            .find(|c| c.as_str() == truth)
            .unwrap_or(first);
        let mut r = rng(self.cfg.seed, &format!("material/{f}/{gt_id}"));
        let others: Vec<&String> = choices.iter().filter(|c| *c != truth).collect();
        if !others.is_empty() && r.random::<f64>() < self.cfg.material_error_rate {
            return Ok(others[r.random_range(0..others.len())].clone());
        }
        Ok(truth.clone())
    }

    /// The name of the object under `mask` in frame `f`: drawn by [`name_object`], the same
    /// naming model as discovery's answers (listed synonyms at `synonym_rate`, names outside
    /// the vocabulary at `out_of_vocabulary_rate`, whose doc cites its figure), independently
    /// per frame and object (another view is another look). `None` when no object lies under
    /// the mask (the prompt's "not a single object" answer).
    ///
    /// Per-view draws are independent here; a real model shown two similar views of one
    /// object may repeat an odd name, so voting over views helps it less than it helps this
    /// simulation. Neither hallucination nor distractors apply: the question is about one
    /// highlighted region, not a list.
    pub fn name_in(&self, f: usize, mask: &Mask) -> Result<Option<String>, BackendError> {
        let Some((gt_id, _)) =
            crate::object_under(&self.scene, f, mask).map_err(|e| fail(e.to_string()))?
        else {
            return Ok(None);
        };
        let Some(obj) = self.scene.gt.objects.iter().position(|o| o.id == gt_id) else {
            return Err(fail("unknown ground-truth id".into()));
        };
        let mut r = rng(self.cfg.seed, &format!("name/{f}/{gt_id}"));
        Ok(Some(self.name(obj, &mut r)))
    }

    /// The relation of the object under `mask` in frame `f`, from ground truth. A supporting
    /// object is named as the prompt's list of scene objects names it when one of those names
    /// is the supporter's label or a synonym (a real VLM, shown the list, answers in its
    /// terms); otherwise by its ground-truth label.
    pub fn relation_in(
        &self,
        f: usize,
        mask: &Mask,
        others: &[String],
    ) -> Result<RelationAnswer, BackendError> {
        let none = RelationAnswer {
            relation: RelationKind::None,
            target: String::new(),
        };
        let Some((gt_id, _)) =
            crate::object_under(&self.scene, f, mask).map_err(|e| fail(e.to_string()))?
        else {
            return Ok(none);
        };
        let mut r = rng(self.cfg.seed, &format!("relation/{f}/{gt_id}"));
        if r.random::<f64>() < self.cfg.relation_error_rate {
            return Ok(none);
        }
        let o = self
            .scene
            .gt
            .objects
            .iter()
            .find(|o| o.id == gt_id)
            .ok_or_else(|| fail("unknown ground-truth id".into()))?;
        let kind = o.relations.first().map_or(RelationKind::None, |r| r.kind());
        let rel = serde_json::to_value(o.relations.first()).unwrap_or_default();
        let target = match rel.get("target") {
            Some(serde_json::Value::String(s)) => s.clone(),
            Some(t) => t
                .get("object")
                .and_then(|id| id.as_u64())
                .and_then(|id| self.scene.gt.objects.iter().find(|x| x.id as u64 == id))
                .map(|x| {
                    let norm = ras_backends::vlm_prompts::normalise_label;
                    let names: Vec<String> = std::iter::once(&x.label)
                        .chain(&x.synonyms)
                        .map(|n| norm(n))
                        .collect();
                    others
                        .iter()
                        .find(|o| names.contains(&norm(o)))
                        .cloned()
                        .unwrap_or_else(|| x.label.clone())
                })
                .unwrap_or_default(),
            None if kind.is_wall_mount() => "wall".into(),
            None => String::new(),
        };
        Ok(RelationAnswer {
            relation: kind,
            target,
        })
    }
}

/// Serves [`SimVlm`] over the OpenAI protocol: decodes what the real client sent (prompt kind
/// from the prompt text, frames and highlights from the images) and answers in JSON.
impl SimAnswerer for SimVlm {
    fn answer(&self, req: &SimRequest) -> Result<String, String> {
        use ras_backends::vlm_prompts::{parse_prompt, PromptKind};
        let kind =
            parse_prompt(&req.text).ok_or("the simulated VLM does not understand this prompt")?;
        let first = req.images.first().ok_or("no image in the request")?;
        let json = match kind {
            PromptKind::Discover { registry } => {
                serde_json::json!({ "objects": self.discover(first, &registry).map_err(|e| e.to_string())? })
            }
            PromptKind::DiscoverVideo { .. } => {
                serde_json::json!({ "objects": self.discover_video(&req.images).map_err(|e| e.to_string())? })
            }
            PromptKind::Relation { others, .. } => {
                let (f, mask) = self.recognise(first).map_err(|e| e.to_string())?;
                let a = self
                    .relation_in(f, &mask, &others)
                    .map_err(|e| e.to_string())?;
                serde_json::json!({ "relation": a.relation, "target": a.target })
            }
            PromptKind::Material { choices, .. } => {
                let (f, mask) = self.recognise(first).map_err(|e| e.to_string())?;
                let m = self
                    .material_in(f, &mask, &choices)
                    .map_err(|e| e.to_string())?;
                serde_json::json!({ "material": m })
            }
            PromptKind::Name => {
                let (f, mask) = self.recognise(first).map_err(|e| e.to_string())?;
                let n = self.name_in(f, &mask).map_err(|e| e.to_string())?;
                serde_json::json!({ "name": n.unwrap_or_else(|| "none".into()) })
            }
        };
        Ok(json.to_string())
    }
}
