//! C3DR evaluation of a compositional scene (paper Section 4): textual (Rec, instance F1, SRR,
//! DGR), geometric (MonoSDF: accuracy, completeness, Chamfer, F-score at 5 cm, normal
//! consistency), visual (PSNR, SSIM; LPIPS/MUSIQ through ONNX models when configured) and
//! physical plausibility (floating, interpenetration, tilt, settle test).
//!
//! [`evaluate`] reads a prediction folder written by `ras run` (`scene.json`, `objects/*.glb`,
//! optional `run.json` and `categories.rasv|json`) and a C3DR-Synth scene folder, and returns an
//! [`EvalReport`] (JSON schema `ras.eval/1`, documented in [`report`]). [`markdown_table`] and
//! [`csv_table`] lay several reports out like the paper's tables.
//!
//! **Alignment.** The prediction is mapped into the ground-truth world by one global
//! similarity before geometric, visual and aligned-instance metrics (Umeyama on matched object
//! centres, refined by ICP on surface samples; see [`align`]). Monocular reconstruction cannot
//! observe absolute scale and the predicted room frame is only approximately the ground-truth
//! frame, so this is the standard protocol; one transform for the whole scene still penalises
//! every relative placement error. Unaligned numbers are reported alongside, and physical
//! plausibility is measured in the prediction's own room frame (it needs no ground truth).
//!
//! Modules: [`prediction`] (inputs), [`textual`], [`sampling`], [`geometric`], [`align`],
//! [`visual`], [`physical`], [`settle`], [`mujoco`] (settle in MuJoCo of the `sim/` export),
//! [`report`], [`tables`].

pub mod align;
pub mod error;
pub mod geometric;
pub mod gt_figures;
pub mod mujoco;
pub mod options;
pub mod physical;
pub mod prediction;
pub mod report;
pub mod sampling;
pub mod settle;
pub mod tables;
pub mod textual;
pub mod visual;

use std::path::Path;
use std::time::Instant;

use nalgebra::Point3;
use ras_scene::{Mesh, Sim3};

pub use error::EvalError;
pub use options::EvalOptions;
pub use report::EvalReport;
pub use tables::{
    csv_table, csv_table_mean, markdown_table, markdown_table_ci, markdown_table_mean,
    markdown_table_paired, paired_differences, PairedDifference,
};

use geometric::{
    compare, mean_metrics, sampling_floor, ObjectGeometry, SamplingFloor, SceneGeometry,
};
use physical::{Mount, PhysObject, PhysicalOptions};
use prediction::{load_prediction, Prediction};
use rayon::prelude::*;
use report::{GeometricReport, MatchOut, TextualReport, Timings};
use sampling::{sample_meshes_seeded, stream_seed, Samples, Stream};
use textual::{
    category_recall, discovery, gt_categories, match_instances, GtInstance, InstanceScores,
    PredInstance,
};

fn bounds64(m: &Mesh) -> Option<([f64; 3], [f64; 3])> {
    m.bounds()
        .map(|(a, b)| (a.map(f64::from), b.map(f64::from)))
}

fn centre(m: &Mesh) -> Point3<f64> {
    match bounds64(m) {
        Some((a, b)) => Point3::new(
            0.5 * (a[0] + b[0]),
            0.5 * (a[1] + b[1]),
            0.5 * (a[2] + b[2]),
        ),
        None => Point3::origin(),
    }
}

fn transformed(m: &Mesh, t: &Sim3) -> Mesh {
    let mut m = m.clone();
    m.transform(t);
    m
}

/// The `eval_stage_seconds` name of the MuJoCo settle test, which runs beside the other
/// stages (their seconds and its own add up to more than `eval_seconds`).
pub const MUJOCO_STAGE: &str = "mujoco settle (concurrent)";

/// Evaluates the prediction in `pred_dir` against the C3DR-Synth scene in `gt_dir`.
pub fn evaluate(
    pred_dir: &Path,
    gt_dir: &Path,
    opts: &EvalOptions,
) -> Result<EvalReport, EvalError> {
    evaluate_with(pred_dir, gt_dir, opts, None)
}

/// [`evaluate`], keeping the ground truth's figures in `store` (see
/// [`mujoco::FigureStore`]): a second evaluation against the same ground truth skips
/// exporting and simulating it.
///
/// The MuJoCo settle test runs on its own thread beside the in-process metrics: it is mostly
/// a Python subprocess, so the two overlap even on two cores.
pub fn evaluate_with(
    pred_dir: &Path,
    gt_dir: &Path,
    opts: &EvalOptions,
    store: Option<&dyn mujoco::FigureStore>,
) -> Result<EvalReport, EvalError> {
    let t0 = Instant::now();
    opts.validate()?;
    let pred = load_prediction(pred_dir)?;
    let gt = ras_synth::loader::load_scene(gt_dir)?;
    for (o, m) in gt.gt.objects.iter().zip(&gt.meshes) {
        prediction::validate_mesh(m, &gt_dir.join(&o.mesh))?;
    }
    // Only a store needs the digest (hashing every mesh buffer costs a little).
    let digest = store
        .map(|_| gt_figures::ground_truth_digest(&gt))
        .unwrap_or_default();
    let (report, settled) = std::thread::scope(|s| {
        let settle = opts.settle.then(|| {
            s.spawn(|| {
                let _span = tracing::info_span!("mujoco_settle").entered();
                let t = Instant::now();
                let r = mujoco::settle(pred_dir, &gt, &digest, opts.settle_seconds, store);
                (r, t.elapsed().as_secs_f64())
            })
        });
        let reference = store.map(|s| (s, &digest));
        let report = evaluate_loaded_with(&pred, &gt, opts, t0, reference);
        let settled = settle.map(|h| {
            h.join().unwrap_or_else(|_| {
                let m = mujoco::MujocoReport::not_run("the MuJoCo settle test panicked");
                (m, 0.0)
            })
        });
        (report, settled)
    });
    let mut report = report?;
    if let Some((m, seconds)) = settled {
        report.mujoco = m;
        // Overlapped with the stages above, so not a lap of theirs: its own line.
        tracing::debug!(stage = MUJOCO_STAGE, seconds);
        report.eval_stage_seconds.push(report::StageTime {
            stage: MUJOCO_STAGE.into(),
            seconds,
        });
        report.eval_seconds = t0.elapsed().as_secs_f64();
    }
    Ok(report)
}

/// [`evaluate`] on already-loaded inputs (lets callers evaluate in-memory predictions).
pub fn evaluate_loaded(
    pred: &Prediction,
    gt: &ras_synth::loader::LoadedScene,
    opts: &EvalOptions,
    started: Instant,
) -> Result<EvalReport, EvalError> {
    evaluate_loaded_with(pred, gt, opts, started, None)
}

/// Bumped whenever the sampling floor changes for the same inputs (part of its
/// [`mujoco::FigureStore`] key).
pub const SAMPLING_FLOOR_VERSION: u32 = 1;

/// [`evaluate_loaded`], reading and keeping the ground truth's renders and sampling floor in
/// a store, with the ground truth's content digest ([`gt_figures::ground_truth_digest`]).
pub fn evaluate_loaded_with(
    pred: &Prediction,
    gt: &ras_synth::loader::LoadedScene,
    opts: &EvalOptions,
    started: Instant,
    reference: Option<(&dyn mujoco::FigureStore, &[u8; 32])>,
) -> Result<EvalReport, EvalError> {
    let _span = tracing::info_span!("eval", objects = pred.objects.len()).entered();
    opts.validate()?;
    if pred.objects.is_empty() {
        return Err(EvalError::Empty("the prediction has no objects".into()));
    }
    if gt.gt.objects.is_empty() {
        return Err(EvalError::Empty("the ground truth has no objects".into()));
    }
    prediction::check_unique_ids(pred)?;
    let mut stage = StageTimer::new();
    // Meshes in their frames: prediction in its room frame, GT in the world.
    let pred_room: Vec<Mesh> = pred.objects.par_iter().map(|o| o.posed_mesh()).collect();
    let gt_poses = gt.poses();
    let gt_world: Vec<Mesh> = gt
        .meshes
        .par_iter()
        .zip(&gt_poses)
        .map(|(m, p)| transformed(m, p))
        .collect();
    let pred_ids: Vec<u64> = pred.objects.iter().map(|o| o.id).collect();
    let gt_ids: Vec<u64> = gt.gt.objects.iter().map(|o| u64::from(o.id)).collect();
    let seeds = |stream: Stream, ids: &[u64]| -> Vec<u64> {
        ids.iter()
            .map(|&id| stream_seed(stream, id, opts.seed))
            .collect()
    };

    // Scene samples: one independent stream per side and object (see sampling.rs).
    let pred_s = sample_meshes_seeded(
        &pred_room,
        opts.scene_samples,
        &seeds(Stream::ScenePrediction, &pred_ids),
    )?;
    let gt_s = sample_meshes_seeded(
        &gt_world,
        opts.scene_samples,
        &seeds(Stream::SceneGroundTruth, &gt_ids),
    )?;
    if pred_s.is_empty() || gt_s.is_empty() {
        return Err(EvalError::Empty("a scene has zero surface area".into()));
    }
    stage.lap("scene sampling");

    // Instances for matching.
    let gt_inst: Vec<GtInstance> = gt
        .gt
        .objects
        .iter()
        .zip(&gt_world)
        .map(|(o, m)| {
            let (a, b) = bounds64(m).unwrap_or(([0.0; 3], [0.0; 3]));
            let diag =
                ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
            GtInstance {
                label: o.label.clone(),
                synonyms: o.synonyms.clone(),
                centre: centre(m),
                half_diagonal: 0.5 * diag,
            }
        })
        .collect();
    let pred_inst_room: Vec<PredInstance> = pred
        .objects
        .iter()
        .zip(&pred_room)
        .map(|(o, m)| PredInstance {
            label: o.label.clone(),
            centre: centre(m),
        })
        .collect();

    // Alignment.
    let (t_align, alignment) = align::align(
        &pred_inst_room,
        &gt_inst,
        &pred_s,
        &gt_s,
        opts.match_min_distance,
        &opts.align,
    )?;
    let pred_s_aligned = pred_s.transformed(&t_align);
    stage.lap("alignment");

    // Textual.
    let cats = gt_categories(
        gt.gt
            .objects
            .iter()
            .map(|o| (o.label.as_str(), o.synonyms.as_slice())),
    );
    let object_labels: Vec<String> = pred.objects.iter().map(|o| o.label.clone()).collect();
    let rec = category_recall(&object_labels, &cats);
    // Centres of the aligned meshes (a similarity maps bbox centres only approximately, so
    // they are recomputed from the moved vertices).
    let pred_inst_aligned: Vec<PredInstance> = pred
        .objects
        .par_iter()
        .zip(&pred_room)
        .map(|(o, m)| PredInstance {
            label: o.label.clone(),
            centre: centre(&transformed(m, &t_align)),
        })
        .collect();
    let matches = match_instances(&pred_inst_aligned, &gt_inst, opts.match_min_distance)?;
    let matches_unaligned = match_instances(&pred_inst_room, &gt_inst, opts.match_min_distance)?;
    let (names, source, queries) = match (&opts.categories, &pred.categories) {
        (Some(c), _) => (c.clone(), "caller".to_string(), None),
        (None, Some(c)) => (c.labels.clone(), c.source.clone(), c.queries),
        (None, None) => {
            let mut distinct: Vec<String> = Vec::new();
            for l in &object_labels {
                if !distinct
                    .iter()
                    .any(|d| textual::normalise(d) == textual::normalise(l))
                {
                    distinct.push(l.clone());
                }
            }
            (distinct, "object labels".to_string(), None)
        }
    };
    let textual = TextualReport {
        gt_categories: cats.len(),
        category_recall: rec.recall,
        categories_found: rec.found,
        categories_missed: rec.missed,
        instances: InstanceScores::new(matches.len(), pred.objects.len(), gt_inst.len()),
        instances_unaligned: InstanceScores::new(
            matches_unaligned.len(),
            pred.objects.len(),
            gt_inst.len(),
        ),
        matches: matches
            .iter()
            .map(|m| MatchOut {
                pred_id: pred.objects[m.pred].id,
                pred_label: pred.objects[m.pred].label.clone(),
                gt_id: gt.gt.objects[m.gt].id,
                gt_label: gt.gt.objects[m.gt].label.clone(),
                distance: m.distance,
            })
            .collect(),
        discovery: discovery(&names, &cats, &source, queries),
        match_threshold: format!(
            "aligned centre distance < max({} m, half GT bbox diagonal); label equal to the GT label or a synonym (case/separator-insensitive)",
            opts.match_min_distance
        ),
    };
    stage.lap("matching");

    // Geometric.
    let gt_area: f64 = gt_world.iter().map(Mesh::area).sum();
    // The ground truth against an independent sampling of itself: ground truth only, so
    // kept in the store under its content, the sample count, the seed and the threshold.
    let floor_key = reference.map(|(_, digest)| {
        let mut k = gt_figures::KeyHasher::new("sampling floor");
        k.part(&SAMPLING_FLOOR_VERSION.to_le_bytes())
            .part(digest)
            .part(&(opts.scene_samples as u64).to_le_bytes())
            .part(&opts.seed.to_le_bytes())
            .part(&opts.fscore_threshold.to_le_bytes());
        k.finish()
    });
    let store = reference.map(|(s, _)| s);
    let stored_floor = floor_key.and_then(|k| gt_figures::load_json(store, &k));
    let floor_cached = stored_floor.is_some();
    let floor = match stored_floor {
        Some(f) => f,
        None => {
            let t = Instant::now();
            let gt_floor_s = sample_meshes_seeded(
                &gt_world,
                opts.scene_samples,
                &seeds(Stream::SceneGroundTruthFloor, &gt_ids),
            )?;
            let f = compare(&gt_floor_s, &gt_s, opts.fscore_threshold)?;
            if let Some(k) = floor_key {
                gt_figures::save_json(store, &k, &f, t.elapsed().as_secs_f64());
            }
            f
        }
    };
    stage.lap("scene geometry: sampling floor");
    let aligned = compare(&pred_s_aligned, &gt_s, opts.fscore_threshold)?;
    stage.lap("scene geometry: aligned");
    let scene = SceneGeometry {
        aligned,
        unaligned: compare(&pred_s, &gt_s, opts.fscore_threshold)?,
        samples: opts.scene_samples,
        sampling_floor: SamplingFloor {
            chamfer: floor.chamfer,
            fscore: floor.fscore,
            normal_consistency: floor.normal_consistency,
            estimate: sampling_floor(gt_area, opts.scene_samples),
            cached: floor_cached,
        },
        threshold: opts.fscore_threshold,
    };
    stage.lap("scene geometry: unaligned");
    // Per-object samples (room frame), shared by per-object geometry and plausibility.
    let obj_samples: Vec<Samples> = pred_room
        .par_iter()
        .zip(&pred_ids)
        .map(|(m, &id)| {
            sample_meshes_seeded(
                std::slice::from_ref(m),
                opts.object_samples,
                &[stream_seed(Stream::ObjectPrediction, id, opts.seed)],
            )
        })
        .collect::<Result<_, _>>()?;
    let per_object: Vec<ObjectGeometry> = matches
        .par_iter()
        .map(|m| -> Result<Option<ObjectGeometry>, EvalError> {
            let p = obj_samples[m.pred].transformed(&t_align);
            let g = sample_meshes_seeded(
                std::slice::from_ref(&gt_world[m.gt]),
                opts.object_samples,
                &[stream_seed(
                    Stream::ObjectGroundTruth,
                    gt_ids[m.gt],
                    opts.seed,
                )],
            )?;
            if p.is_empty() || g.is_empty() {
                return Ok(None);
            }
            Ok(Some(ObjectGeometry {
                pred_id: pred.objects[m.pred].id,
                gt_id: gt.gt.objects[m.gt].id,
                label: gt.gt.objects[m.gt].label.clone(),
                metrics: compare(&p, &g, opts.fscore_threshold)?,
                sampling_floor: sampling_floor(gt_world[m.gt].area(), opts.object_samples),
            }))
        })
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .flatten()
        .collect();
    let per_object_mean = mean_metrics(&per_object.iter().map(|o| o.metrics).collect::<Vec<_>>());
    let geometric = GeometricReport {
        scene,
        per_object,
        per_object_mean,
    };
    stage.lap("object geometry");

    // Visual.
    let visual = if opts.visual {
        let pred_pairs: Vec<(&Mesh, Sim3)> =
            pred.objects.iter().map(|o| (&o.mesh, o.pose)).collect();
        let gt_pairs: Vec<(&Mesh, Sim3)> = gt.meshes.iter().zip(gt_poses.iter().copied()).collect();
        visual::evaluate_visual(&visual::VisualInputs {
            pred: &pred_pairs,
            alignment: t_align,
            gt: &gt_pairs,
            cameras: &gt.cameras,
            stride: opts.view_stride,
            width: opts.render_width,
            height: opts.render_height,
            lpips_onnx: opts.lpips_onnx.as_deref(),
            musiq_onnx: opts.musiq_onnx.as_deref(),
            unaligned: opts.unaligned_visual,
            reference,
        })
    } else {
        visual::VisualReport {
            unavailable: Some(format!(
                "visual metrics disabled; {}",
                visual::LPIPS_MUSIQ_NOTE
            )),
            ..Default::default()
        }
    };
    stage.lap("visual");

    // Physical (prediction room frame); wall mounts from the matched ground truth first.
    let mut gt_mount: Vec<Option<Mount>> = vec![None; pred.objects.len()];
    for m in &matches {
        gt_mount[m.pred] = Some(gt_object_mount(&gt.gt.objects[m.gt]));
    }
    let mounts = physical::mounts(&pred_ids, &gt_mount, &pred.relations);
    let phys_objects: Vec<PhysObject> = pred
        .objects
        .par_iter()
        .zip(&pred_room)
        .zip(obj_samples)
        .map(|((o, m), samples)| {
            let (cmin, cmax) = bounds64(&o.mesh).unwrap_or(([0.0; 3], [0.0; 3]));
            let (min, max) = bounds64(m).unwrap_or(([0.0; 3], [0.0; 3]));
            PhysObject {
                id: o.id,
                label: o.label.clone(),
                pose: o.pose,
                canonical_min: cmin,
                canonical_max: cmax,
                min,
                max,
                samples,
                vertices: m
                    .positions
                    .iter()
                    .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                    .collect(),
                triangles: m.indices.clone(),
            }
        })
        .collect();
    let popts = PhysicalOptions {
        settle: opts.settle,
        settle_seconds: opts.settle_seconds,
        ..PhysicalOptions::default()
    };
    let mut physical = physical::evaluate_physical(&phys_objects, &mounts, &pred.walls, &popts);
    stage.lap("physical");
    physical.settle = settle::settle(&phys_objects, &mounts, &pred.walls, &popts);
    stage.lap("settle");

    Ok(EvalReport {
        schema: report::SCHEMA.into(),
        prediction: pred.dir.display().to_string(),
        ground_truth: gt.dir.display().to_string(),
        options: opts.clone(),
        textual,
        geometric,
        visual,
        physical,
        alignment,
        timings: pred.run.as_ref().map(Timings::from),
        mujoco: mujoco::MujocoReport::not_run("not run (in-memory prediction or settle disabled)"),
        eval_seconds: started.elapsed().as_secs_f64(),
        eval_stage_seconds: stage.into_map(),
    })
}

/// How a ground-truth object is held, from its relations.
fn gt_object_mount(o: &ras_synth::formats::ObjectJson) -> Mount {
    use ras_synth::scene::Relation;
    let mut mount = Mount::Resting;
    for r in &o.relations {
        match r {
            Relation::EmbeddedIn { .. } => return Mount::Embedded,
            Relation::AttachedTo { .. } => mount = Mount::Attached,
            Relation::SupportedBy { .. } => {}
        }
    }
    mount
}

/// Wall-clock seconds of each evaluation stage (where the time goes; `eval_stage_seconds`).
struct StageTimer {
    last: Instant,
    laps: Vec<(String, f64)>,
}

impl StageTimer {
    fn new() -> Self {
        StageTimer {
            last: Instant::now(),
            laps: Vec::new(),
        }
    }

    fn lap(&mut self, name: &str) {
        let now = Instant::now();
        self.laps
            .push((name.to_string(), (now - self.last).as_secs_f64()));
        tracing::debug!(stage = name, seconds = (now - self.last).as_secs_f64());
        self.last = now;
    }

    fn into_map(self) -> Vec<report::StageTime> {
        self.laps
            .into_iter()
            .map(|(stage, seconds)| report::StageTime { stage, seconds })
            .collect()
    }
}
