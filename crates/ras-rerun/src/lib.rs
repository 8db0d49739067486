//! A run's stage artefacts as a rerun recording (`ras run --record OUT/run.rrd`).
//!
//! [`RrdWriter`] is an [`ArtefactSink`]: the built-in nodes hand it what they did
//! (`ras_nodes::record`), it logs that to a rerun [`RecordingStream`] whose sink is a file, and
//! [`RrdWriter::finish`] flushes the stream and renames the file from its temporary name into
//! place. No viewer is started or needed; open the file with `rerun OUT/run.rrd`.
//!
//! # Timelines
//! - `frame`: the frame's index in the decoded video (`io.load_frames`' output).
//! - `iterate`: the alignment iterate, 0 = the initial pose T0.
//!
//! Data that belongs to neither (the category registry, dedup fragments, the final scene) is
//! logged as static.
//!
//! # Entity paths (paper stages; also in `docs/recording.md`)
//!
//! | path | what | when |
//! |---|---|---|
//! | `/stage1/frames` | `Transform3D` camera → world (geometry's world frame) | `frame`, frames with geometry |
//! | `/stage1/frames/image` | `Pinhole` (video resolution) + `Image` (the frame) | `frame` |
//! | `/stage1/frames/depth` | `Pinhole` (depth resolution) + `DepthImage` (world units, `meter` = 1) | `frame`, frames with geometry |
//! | `/stage1/keyframes` | `TextLog`, one per keyframe | `frame` = the keyframe |
//! | `/stage1/keyframes/cameras` | `Points3D`: the keyframes' camera centres | static |
//! | `/stage1/discovery` | `TextLog`, one per VLM query: prompt and answer | `frame` = the queried frame (none for a whole-video query) |
//! | `/stage1/categories` | `TextDocument`: the final category registry | static |
//! | `/stage2/tracks/<track>` | `AnnotationContext` (class 1 = the track's label) static, `SegmentationImage` per observation (full frame) | `frame` |
//! | `/stage2/dedup` | `TextDocument`: the rule, each fragment's fate, each instance's tracks | static |
//! | `/stage2/dedup/fragments/<track>` | `Points3D`: the lifted fragment, coloured by the instance it was merged into (grey: dropped) | static |
//! | `/stage3/objects/<id>/view` | `TextDocument`: chosen frame, its score, every candidate's score | static |
//! | `/stage3/objects/<id>/view/candidates` | `BarChart` of the candidates' scores, in rank order | static |
//! | `/stage3/objects/<id>/view/image`, `.../view/mask` | `Image` crop of the chosen frame, `SegmentationImage` of the mask (same crop) | static |
//! | `/stage4/objects/<id>/iterates` | `Transform3D` object → world: T0, then each iterate | `iterate` |
//! | `/stage4/objects/<id>/iterates/mesh` | `Mesh3D`: the generated asset | static |
//! | `/stage4/objects/<id>/iou` | `Scalars`: mean mask IoU of T0 and each iterate | `iterate` |
//! | `/stage4/objects/<id>/kept` | `TextLog` at the kept iterate | `iterate` |
//! | `/stage5/room` | `Transform3D` room → world (with scale) | static |
//! | `/stage5/room/axes`, `/stage5/room/floor`, `/stage5/room/walls` | `Arrows3D` room axes (1 m), `LineStrips3D` floor outline at z = 0, one `LineStrips3D` rectangle per wall | static |
//! | `/stage5/relations` | `GraphNodes` (objects, floor, walls) + `GraphEdges` (directed: object → supporter) | static |
//! | `/stage5/relations/list` | `TextDocument`: every relation | static |
//! | `/stage5/assembled/objects/<id>` | `Transform3D` (room frame) + `.../mesh` `Mesh3D`: before refinement | static |
//! | `/scene` | `Transform3D` room → world | static |
//! | `/scene/objects/<id>` | `Transform3D` object → room + `.../mesh` `Mesh3D`: the final scene | static |
//!
//! `<track>` and `<id>` are the numeric ids the run uses (`tracks.json` / `scene.json`).
//! Everything before Stage 5 is in the geometry's world frame; `/stage5/room` and `/scene`
//! carry the room → world transform, so the final scene lies over the frames and fragments.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, RwLock};

use ras_nodes::data::{MaskCrop, Scene};
use ras_nodes::record::{Artefact, ArtefactSink, Origin, Sink};
use ras_scene::{Camera, Image, Mesh, Sim3};
use re_sdk::{RecordingStream, RecordingStreamBuilder};
use re_sdk_types::datatypes::ChannelDatatype;
use re_sdk_types::{archetypes as a, components as c, datatypes as d};

/// Application id of every recording (what the viewer groups recordings by).
pub const APPLICATION_ID: &str = "replicate_any_scene";
/// The video frame timeline.
pub const FRAME: &str = "frame";
/// The alignment iterate timeline (0 = T0).
pub const ITERATE: &str = "iterate";

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The `.rrd` file could not be created or written.
    #[error("{}: {message}", path.display())]
    Io {
        /// The recording file.
        path: PathBuf,
        /// The operating system's or SDK's message.
        message: String,
    },
    /// The rerun SDK refused to start or flush the recording.
    #[error("rerun: {0}")]
    Rerun(String),
    /// [`RrdWriter::finish`] was called twice.
    #[error("the recording was already finished")]
    Finished,
}

/// What [`RrdWriter::finish`] wrote.
#[derive(Debug)]
pub struct Finished {
    /// The recording file.
    pub path: PathBuf,
    /// Its size.
    pub bytes: u64,
    /// Artefacts received.
    pub artefacts: usize,
    /// Log calls rerun refused (each is also a warning in the run's log); 0 normally.
    pub log_errors: usize,
    /// The first of those refusals, to show without the log.
    pub first_error: Option<String>,
}

#[derive(Default)]
struct State {
    /// Camera of each frame with geometry (for the keyframe marks).
    cameras: HashMap<usize, Camera>,
    /// Chosen-view crop per object id (the asset's view image is cropped the same way).
    crops: HashMap<usize, (u32, u32, u32, u32)>,
    /// Iterate poses per object id (to find which one `align.object` kept).
    iterates: HashMap<usize, Vec<(usize, Sim3)>>,
    /// The last scene received (assembled, then refined): logged by `finish`.
    last_scene: Option<Scene>,
    artefacts: usize,
    log_errors: usize,
    first_error: Option<String>,
}

/// Logs artefacts to an .rrd file. Share it as the run's recorder with [`RrdWriter::sink`].
pub struct RrdWriter {
    rec: RwLock<Option<RecordingStream>>,
    state: Mutex<State>,
    tmp: PathBuf,
    path: PathBuf,
}

impl RrdWriter {
    /// Starts a recording that [`finish`](Self::finish) puts at `path`; until then it is
    /// written to a temporary name beside it (`.run.rrd.<pid>.tmp`), removed if the writer is
    /// dropped unfinished.
    pub fn create(path: impl AsRef<Path>) -> Result<Arc<RrdWriter>, Error> {
        let path = path.as_ref().to_path_buf();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "run.rrd".into());
        let dir = path.parent().filter(|p| !p.as_os_str().is_empty());
        let dir = dir
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        if !dir.is_dir() {
            return Err(Error::Io {
                path: dir,
                message: "no such folder".into(),
            });
        }
        let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
        let rec = RecordingStreamBuilder::new(APPLICATION_ID)
            .save(&tmp)
            .map_err(|e| Error::Rerun(e.to_string()))?;
        Ok(Arc::new(RrdWriter {
            rec: RwLock::new(Some(rec)),
            state: Mutex::new(State::default()),
            tmp,
            path,
        }))
    }

    /// The recorder value for `Executor::with_recorder` (via `Sink::into_recorder`).
    pub fn sink(self: &Arc<Self>) -> Sink {
        Sink(self.clone())
    }

    /// Where the recording will be.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes everything logged, closes the file and renames it into place. Artefacts that
    /// arrive later are ignored.
    pub fn finish(&self) -> Result<Finished, Error> {
        let rec = self
            .rec
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .take()
            .ok_or(Error::Finished)?;
        let scene = self.state().last_scene.take();
        if let Some(scene) = scene {
            rec.reset_time();
            let mut log = Log {
                rec: &rec,
                errors: Vec::new(),
            };
            log_scene(&mut log, &scene);
            if !log.errors.is_empty() {
                let mut st = self.state();
                st.log_errors += log.errors.len();
                if st.first_error.is_none() {
                    st.first_error = log.errors.into_iter().next();
                }
            }
        }
        rec.flush_blocking()
            .map_err(|e| Error::Rerun(e.to_string()))?;
        drop(rec);
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::Io {
            path: self.path.clone(),
            message: e.to_string(),
        })?;
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        let st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        Ok(Finished {
            path: self.path.clone(),
            bytes,
            artefacts: st.artefacts,
            log_errors: st.log_errors,
            first_error: st.first_error.clone(),
        })
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Drop for RrdWriter {
    fn drop(&mut self) {
        let unfinished = self
            .rec
            .get_mut()
            .map(|r| r.take().is_some())
            .unwrap_or(true);
        if unfinished {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

impl ArtefactSink for RrdWriter {
    fn artefact(&self, origin: &Origin<'_>, artefact: Artefact<'_>) {
        let Some(rec) = self
            .rec
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            .cloned()
        else {
            return;
        };
        self.state().artefacts += 1;
        // Times are per thread in rerun; each artefact sets its own.
        rec.reset_time();
        let mut log = Log {
            rec: &rec,
            errors: Vec::new(),
        };
        self.log_artefact(&mut log, origin, artefact);
        rec.reset_time();
        if !log.errors.is_empty() {
            let mut st = self.state();
            st.log_errors += log.errors.len();
            if st.first_error.is_none() {
                st.first_error = log.errors.into_iter().next();
            }
        }
    }
}

/// One artefact's log calls, collecting errors instead of stopping at the first.
struct Log<'a> {
    rec: &'a RecordingStream,
    errors: Vec<String>,
}

impl Log<'_> {
    fn log(&mut self, path: &str, what: &impl re_sdk::AsComponents) {
        if let Err(e) = self.rec.log(path, what) {
            warn(path, &e);
            self.errors.push(format!("{path}: {e}"));
        }
    }
    fn fixed(&mut self, path: &str, what: &impl re_sdk::AsComponents) {
        if let Err(e) = self.rec.log_static(path, what) {
            warn(path, &e);
            self.errors.push(format!("{path}: {e}"));
        }
    }
    fn frame(&self, f: usize) {
        self.rec.set_time_sequence(FRAME, f as i64);
    }
    fn iterate(&self, i: usize) {
        self.rec.set_time_sequence(ITERATE, i as i64);
    }
}

fn warn(path: &str, e: &dyn std::fmt::Display) {
    eprintln!("warning: recording {path}: {e}");
}

impl RrdWriter {
    fn log_artefact(&self, log: &mut Log<'_>, origin: &Origin<'_>, artefact: Artefact<'_>) {
        match artefact {
            Artefact::Frames(frames) => {
                for (i, img) in frames.images.iter().enumerate() {
                    log.frame(i);
                    if let Some(image) = image(img) {
                        log.log("/stage1/frames/image", &image);
                    }
                }
            }
            Artefact::Geometry(g) => {
                for (slot, &f) in g.frames.iter().enumerate() {
                    log.frame(f);
                    let cam = &g.cameras[slot];
                    log.log("/stage1/frames", &rigid(&cam.world_to_camera.inverse()));
                    let k = &cam.intrinsics;
                    log.log("/stage1/frames/image", &pinhole(cam, k.width, k.height));
                    if let Some(depth) = g.depth.get(slot) {
                        log.log(
                            "/stage1/frames/depth",
                            &pinhole(cam, depth.width, depth.height),
                        );
                        let bytes: Vec<u8> =
                            depth.data.iter().flat_map(|v| v.to_le_bytes()).collect();
                        log.log(
                            "/stage1/frames/depth",
                            &a::DepthImage::from_data_type_and_bytes(
                                bytes,
                                [depth.width, depth.height],
                                ChannelDatatype::F32,
                            )
                            .with_meter(1.0f32),
                        );
                    }
                }
                let mut st = self.state();
                for (slot, &f) in g.frames.iter().enumerate() {
                    st.cameras.insert(f, g.cameras[slot]);
                }
            }
            Artefact::Keyframes(keys) => {
                for (n, &f) in keys.iter().enumerate() {
                    log.frame(f);
                    log.log(
                        "/stage1/keyframes",
                        &a::TextLog::new(format!(
                            "keyframe {} of {} (frame {f})",
                            n + 1,
                            keys.len()
                        )),
                    );
                }
                log.rec.reset_time();
                let centres: Vec<(String, [f32; 3])> = {
                    let st = self.state();
                    keys.iter()
                        .filter_map(|f| st.cameras.get(f).map(|c| (f, c.center())))
                        .map(|(f, p)| (format!("{f}"), [p.x as f32, p.y as f32, p.z as f32]))
                        .collect()
                };
                if !centres.is_empty() {
                    log.fixed(
                        "/stage1/keyframes/cameras",
                        &a::Points3D::new(centres.iter().map(|(_, p)| *p))
                            .with_labels(centres.iter().map(|(l, _)| l.as_str()))
                            .with_colors([c::Color::from_rgb(255, 200, 0)]),
                    );
                }
            }
            Artefact::DiscoveryQuery {
                frame,
                prompt,
                answer,
            } => {
                let at = match frame {
                    Some(f) => {
                        log.frame(f);
                        format!("frame {f}")
                    }
                    None => "all keyframes".to_string(),
                };
                log.log(
                    "/stage1/discovery",
                    &a::TextLog::new(format!(
                        "query on {at} ({}): {}\n\nprompt:\n{prompt}",
                        origin.node,
                        if answer.is_empty() {
                            "(nothing new)".to_string()
                        } else {
                            answer.join(", ")
                        }
                    )),
                );
            }
            Artefact::Categories(cats) => {
                let mut text = format!(
                    "# Categories ({}; {} queries, {} raw answers)\n\n",
                    cats.list.len(),
                    cats.queries,
                    cats.raw_answers
                );
                for cat in &cats.list {
                    text.push_str(&format!(
                        "- **{}** (first seen in frame {}){}\n",
                        cat.label,
                        cat.first_frame,
                        if cat.synonyms.is_empty() {
                            String::new()
                        } else {
                            format!("; synonyms: {}", cat.synonyms.join(", "))
                        }
                    ));
                }
                log.fixed("/stage1/categories", &markdown(text));
            }
            Artefact::Tracks(tracks) => {
                for t in tracks {
                    let path = format!("/stage2/tracks/{}", t.id);
                    log.fixed(
                        &path,
                        &a::AnnotationContext::new([(
                            1u16,
                            format!("{} #{}", t.label, t.id).as_str(),
                            palette(t.id),
                        )]),
                    );
                    for o in &t.observations {
                        log.frame(o.frame);
                        let (w, h) = (o.mask.frame_width, o.mask.frame_height);
                        log.log(&path, &segmentation(&full_frame(&o.mask), w, h));
                    }
                    log.rec.reset_time();
                }
            }
            Artefact::Fragments { fragments, rule } => {
                let mut text = match rule {
                    Some((tau, overlap)) => format!(
                        "# Deduplication\n\nRule: merge two fragments of one category when more \
                         than {overlap} of either's points lie within τ = {tau}·r of the other's.\n\n"
                    ),
                    None => "# Deduplication off\n\nEvery track is its own instance.\n\n".into(),
                };
                let mut by_instance: std::collections::BTreeMap<usize, Vec<String>> =
                    Default::default();
                for f in fragments {
                    let path = format!("/stage2/dedup/fragments/{}", f.track);
                    let colour = match f.instance {
                        Some(i) => palette(i),
                        None => d::Rgba32::from_rgb(128, 128, 128),
                    };
                    log.fixed(
                        &path,
                        &a::Points3D::new(f.points.iter().map(|p| [p.x, p.y, p.z]))
                            .with_colors([colour])
                            .with_radii([c::Radius::new_ui_points(2.0)]),
                    );
                    match f.instance {
                        Some(i) => {
                            text.push_str(&format!(
                                "- track {} ({}): {} points → instance {i}\n",
                                f.track,
                                f.label,
                                f.points.len()
                            ));
                            by_instance
                                .entry(i)
                                .or_default()
                                .push(format!("{} ({})", f.track, f.label));
                        }
                        None => text.push_str(&format!(
                            "- track {} ({}): {} points → dropped (its instance was seen in too few frames)\n",
                            f.track,
                            f.label,
                            f.points.len()
                        )),
                    }
                }
                text.push_str("\n## Instances\n\n");
                for (i, tracks) in by_instance {
                    text.push_str(&format!("- instance {i}: tracks {}\n", tracks.join(", ")));
                }
                log.fixed("/stage2/dedup", &markdown(text));
            }
            Artefact::View(view) => {
                let id = view.instance;
                let mut text = format!(
                    "# Object {id} ({}): chosen view\n\nframe {}, score {:.4} ({})\n\n| rank | frame | score |\n|---|---|---|\n",
                    view.label, view.frame, view.score, origin.node
                );
                for (n, (f, s)) in view.candidates.iter().enumerate() {
                    text.push_str(&format!("| {} | {f} | {s:.4} |\n", n + 1));
                }
                let path = format!("/stage3/objects/{id}/view");
                log.fixed(&path, &markdown(text));
                let scores: Vec<f64> = view.candidates.iter().map(|(_, s)| *s).collect();
                if !scores.is_empty() {
                    log.fixed(
                        &format!("{path}/candidates"),
                        &a::BarChart::new(d::TensorData::new(
                            vec![scores.len() as u64],
                            d::TensorBuffer::F64(scores.into()),
                        )),
                    );
                }
                log.fixed(
                    &format!("/stage3/objects/{id}"),
                    &a::AnnotationContext::new([(
                        1u16,
                        format!("{} #{id}", view.label).as_str(),
                        palette(id),
                    )]),
                );
                let m = &view.mask;
                log.fixed(
                    &format!("{path}/mask"),
                    &segmentation(&m.data, m.width, m.height),
                );
                self.state()
                    .crops
                    .insert(id, (m.x0, m.y0, m.width, m.height));
            }
            Artefact::Asset { asset, image: img } => {
                let id = asset.id;
                let crop = self.state().crops.get(&id).copied();
                let shown = match crop {
                    Some((x0, y0, w, h)) => crop_image(img, x0, y0, w, h),
                    None => Some(img.clone()),
                };
                if let Some(im) = shown.as_ref().and_then(image) {
                    log.fixed(&format!("/stage3/objects/{id}/view/image"), &im);
                }
                let path = format!("/stage4/objects/{id}/iterates");
                log.fixed(&format!("{path}/mesh"), &mesh3d(&asset.mesh));
                log.iterate(0);
                log.log(&path, &similarity(&asset.initial_pose));
            }
            Artefact::Iterate { pose } => {
                let (Some(object), Some(i)) = (origin.object, origin.iteration) else {
                    return;
                };
                log.iterate(i);
                log.log(
                    &format!("/stage4/objects/{object}/iterates"),
                    &similarity(pose),
                );
                if let Ok(id) = object.parse::<usize>() {
                    self.state()
                        .iterates
                        .entry(id)
                        .or_default()
                        .push((i, *pose));
                }
            }
            Artefact::Aligned(obj) => {
                let id = obj.id;
                for (i, iou) in obj.iou_history.iter().enumerate() {
                    log.iterate(i);
                    log.log(
                        &format!("/stage4/objects/{id}/iou"),
                        &a::Scalars::single(*iou),
                    );
                }
                // The kept iterate is the one whose pose the object has (T0 = 0).
                let iterates = self.state().iterates.remove(&id).unwrap_or_default();
                let kept = if same_pose(&obj.pose, &obj.initial_pose) {
                    Some(0)
                } else {
                    iterates
                        .iter()
                        .find(|(_, p)| same_pose(p, &obj.pose))
                        .map(|(i, _)| *i)
                };
                if let Some(k) = kept {
                    log.iterate(k);
                    let iou = obj.iou_history.get(k).copied().unwrap_or(f64::NAN);
                    log.log(
                        &format!("/stage4/objects/{id}/kept"),
                        &a::TextLog::new(format!(
                            "object {id} ({}): kept iterate {k} of {}, mean mask IoU {iou:.4} ({})",
                            obj.label,
                            obj.iou_history.len().saturating_sub(1),
                            obj.alignment
                        )),
                    );
                }
            }
            Artefact::Assembled(scene) => {
                log_objects(log, "/stage5/assembled/objects", scene);
                self.state().last_scene = Some(scene.clone());
            }
            Artefact::Scene(scene) => {
                self.state().last_scene = Some(scene.clone());
            }
        }
    }
}

/// Objects of a scene under `root` (`/stage5/assembled/objects`, `/scene/objects`).
fn log_objects(log: &mut Log<'_>, root: &str, scene: &Scene) {
    for o in &scene.objects {
        let path = format!("{root}/{}", o.id);
        log.fixed(&path, &similarity(&o.pose));
        log.fixed(&format!("{path}/mesh"), &mesh3d(&o.mesh));
    }
}

/// The final scene: room frame, walls, relations and `/scene`. Logged once, by
/// [`RrdWriter::finish`], from the last scene of the run (the refined one; the assembled one
/// when nothing refined it), so every static entity has one row and `/scene/objects` holds
/// exactly the final objects.
fn log_scene(log: &mut Log<'_>, scene: &Scene) {
    let room_to_world = scene.world_to_room.inverse();
    log.fixed("/stage5/room", &similarity(&room_to_world));
    log.fixed("/scene", &similarity(&room_to_world));
    log.fixed(
        "/stage5/room/axes",
        &a::Arrows3D::from_vectors([[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
            .with_colors([
                c::Color::from_rgb(230, 60, 60),
                c::Color::from_rgb(60, 200, 60),
                c::Color::from_rgb(60, 90, 230),
            ])
            .with_labels(["x", "y", "z (up)"]),
    );
    // Extent of the room: objects and cameras, in the room frame.
    let mut lo = [f64::MAX; 3];
    let mut hi = [f64::MIN; 3];
    let mut grow = |p: [f64; 3]| {
        for (k, v) in p.into_iter().enumerate() {
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    };
    for o in &scene.objects {
        if let Some((a, b)) = o.mesh.bounds() {
            for corner in 0..8 {
                let q = [
                    if corner & 1 == 0 { a[0] } else { b[0] },
                    if corner & 2 == 0 { a[1] } else { b[1] },
                    if corner & 4 == 0 { a[2] } else { b[2] },
                ];
                let p = o.pose.apply(&nalgebra::Point3::new(
                    q[0] as f64,
                    q[1] as f64,
                    q[2] as f64,
                ));
                grow([p.x, p.y, p.z]);
            }
        }
    }
    for cam in &scene.cameras {
        let p = cam.center();
        grow([p.x, p.y, p.z]);
    }
    if lo[0] <= hi[0] {
        let z = 0.0f32;
        let (x0, y0, x1, y1) = (lo[0] as f32, lo[1] as f32, hi[0] as f32, hi[1] as f32);
        log.fixed(
            "/stage5/room/floor",
            &a::LineStrips3D::new([[
                [x0, y0, z],
                [x1, y0, z],
                [x1, y1, z],
                [x0, y1, z],
                [x0, y0, z],
            ]])
            .with_colors([c::Color::from_rgb(160, 160, 160)]),
        );
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let half = ((hi[0] - lo[0]).hypot(hi[1] - lo[1]) / 2.0).max(0.5);
        let top = hi[2].max(2.5) as f32;
        let strips: Vec<Vec<[f32; 3]>> = scene
            .walls
            .iter()
            .map(|w| {
                let n = w.normal;
                // The point of the wall nearest the room's centre, and the wall's direction.
                let dist = n[0] * centre[0] + n[1] * centre[1] - w.offset;
                let p = [centre[0] - dist * n[0], centre[1] - dist * n[1]];
                let t = [-n[1], n[0]];
                let a = [(p[0] - half * t[0]) as f32, (p[1] - half * t[1]) as f32];
                let b = [(p[0] + half * t[0]) as f32, (p[1] + half * t[1]) as f32];
                vec![
                    [a[0], a[1], 0.0],
                    [b[0], b[1], 0.0],
                    [b[0], b[1], top],
                    [a[0], a[1], top],
                    [a[0], a[1], 0.0],
                ]
            })
            .collect();
        log.fixed(
            "/stage5/room/walls",
            &a::LineStrips3D::new(strips).with_colors([c::Color::from_rgb(120, 160, 220)]),
        );
    }
    // The scene graph.
    let node = |id: usize| format!("object {id}");
    let mut nodes: Vec<(String, String)> = scene
        .objects
        .iter()
        .map(|o| (node(o.id), format!("{} #{}", o.label, o.id)))
        .collect();
    let mut edges = Vec::new();
    let mut text = "# Relations\n\n".to_string();
    for r in &scene.relations {
        let label = scene
            .objects
            .iter()
            .find(|o| o.id == r.object)
            .map(|o| o.label.as_str())
            .unwrap_or("?");
        text.push_str(&format!(
            "- {label} #{} {:?} {}{}\n",
            r.object,
            r.relation,
            r.target,
            r.target_object
                .map(|t| format!(" (#{t})"))
                .unwrap_or_default()
        ));
        let target = match (r.target_object, r.target.as_str()) {
            (Some(t), _) => node(t),
            (None, "") => continue,
            (None, other) => {
                let t = other.to_string();
                if !nodes.iter().any(|(n, _)| *n == t) {
                    nodes.push((t.clone(), t.clone()));
                }
                t
            }
        };
        edges.push((node(r.object), target));
    }
    log.fixed(
        "/stage5/relations",
        &a::GraphNodes::new(nodes.iter().map(|(n, _)| n.as_str()))
            .with_labels(nodes.iter().map(|(_, l)| l.as_str())),
    );
    log.fixed(
        "/stage5/relations",
        &a::GraphEdges::new(edges.iter().map(|(s, t)| (s.as_str(), t.as_str())))
            .with_directed_edges(),
    );
    log.fixed("/stage5/relations/list", &markdown(text));
    log_objects(log, "/scene/objects", scene);
}

fn markdown(text: String) -> a::TextDocument {
    a::TextDocument::new(text).with_media_type(c::MediaType::markdown())
}

/// A distinct, stable colour per id.
fn palette(id: usize) -> d::Rgba32 {
    // Golden-ratio hue steps; saturated, bright.
    let h = (id as f64 * 0.618_033_988_75).fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    let q = |v: f64| (40.0 + v * 200.0) as u8;
    d::Rgba32::from_rgb(q(r), q(g), q(b))
}

fn image(img: &Image) -> Option<a::Image> {
    let res = [img.width, img.height];
    match img.channels {
        1 => Some(a::Image::from_l8(img.data.clone(), res)),
        3 => Some(a::Image::from_rgb24(img.data.clone(), res)),
        4 => Some(a::Image::from_rgba32(img.data.clone(), res)),
        _ => None,
    }
}

fn crop_image(img: &Image, x0: u32, y0: u32, w: u32, h: u32) -> Option<Image> {
    if x0 + w > img.width || y0 + h > img.height {
        return None;
    }
    let ch = img.channels as usize;
    let mut data = Vec::with_capacity((w * h) as usize * ch);
    for y in y0..y0 + h {
        let start = ((y * img.width + x0) as usize) * ch;
        data.extend_from_slice(img.data.get(start..start + w as usize * ch)?);
    }
    Some(Image {
        width: w,
        height: h,
        channels: img.channels,
        data,
    })
}

/// A crop's mask as a full-frame 0/1 image.
fn full_frame(m: &MaskCrop) -> Vec<u8> {
    let (fw, fh) = (m.frame_width as usize, m.frame_height as usize);
    let mut out = vec![0u8; fw * fh];
    for y in 0..m.height as usize {
        let fy = m.y0 as usize + y;
        if fy >= fh {
            break;
        }
        for x in 0..m.width as usize {
            let fx = m.x0 as usize + x;
            if fx < fw && m.data.get(y * m.width as usize + x).copied().unwrap_or(0) != 0 {
                out[fy * fw + fx] = 1;
            }
        }
    }
    out
}

/// A 0/1 (or 0/255) mask as class ids 0/1.
fn segmentation(mask: &[u8], w: u32, h: u32) -> a::SegmentationImage {
    let data: Vec<u8> = mask.iter().map(|&v| u8::from(v != 0)).collect();
    a::SegmentationImage::new(
        c::ImageBuffer::from(data),
        c::ImageFormat::segmentation([w, h], ChannelDatatype::U8),
    )
}

fn pinhole(cam: &Camera, w: u32, h: u32) -> a::Pinhole {
    let k = cam.intrinsics.scaled(w, h);
    a::Pinhole::from_focal_length_and_resolution([k.fx as f32, k.fy as f32], [w as f32, h as f32])
        .with_principal_point([k.cx as f32, k.cy as f32])
}

fn quat(q: &nalgebra::UnitQuaternion<f64>) -> d::Quaternion {
    d::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32])
}

fn rigid(t: &nalgebra::Isometry3<f64>) -> a::Transform3D {
    let v = t.translation.vector;
    a::Transform3D::from_translation_rotation(
        [v.x as f32, v.y as f32, v.z as f32],
        quat(&t.rotation),
    )
}

fn similarity(s: &Sim3) -> a::Transform3D {
    let v = s.translation;
    a::Transform3D::from_translation_rotation_scale(
        [v.x as f32, v.y as f32, v.z as f32],
        quat(&s.rotation),
        c::Scale3D::uniform(s.scale as f32),
    )
}

fn same_pose(a: &Sim3, b: &Sim3) -> bool {
    (a.to_matrix() - b.to_matrix()).abs().max() <= 1e-9
}

fn mesh3d(m: &Mesh) -> a::Mesh3D {
    let mut out = a::Mesh3D::new(m.positions.iter().copied())
        .with_triangle_indices(m.indices.iter().map(|t| d::UVec3D::new(t[0], t[1], t[2])));
    if m.normals.len() == m.positions.len() {
        out = out.with_vertex_normals(m.normals.iter().copied());
    }
    if m.colors.len() == m.positions.len() {
        let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        out = out.with_vertex_colors(
            m.colors
                .iter()
                .map(|c| c::Color::from_rgb(q(c[0]), q(c[1]), q(c[2]))),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_frame_places_the_crop() {
        let m = MaskCrop {
            frame_width: 4,
            frame_height: 3,
            x0: 1,
            y0: 1,
            width: 2,
            height: 2,
            data: vec![1, 0, 1, 1],
        };
        assert_eq!(
            full_frame(&m),
            vec![0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0],
            "row-major, the crop at (1, 1)"
        );
    }

    #[test]
    fn crops_and_colours() {
        let img = Image {
            width: 3,
            height: 2,
            channels: 1,
            data: vec![1, 2, 3, 4, 5, 6],
        };
        assert_eq!(crop_image(&img, 1, 0, 2, 2).unwrap().data, vec![2, 3, 5, 6]);
        assert!(crop_image(&img, 2, 0, 2, 2).is_none(), "out of the image");
        assert_ne!(palette(0), palette(1));
    }

    /// Every artefact kind once, as a small run would send them: rerun accepts every log call.
    #[test]
    fn every_artefact_logs_without_errors() {
        use nalgebra::{Point3, UnitQuaternion, Vector3};
        use ras_nodes::data::*;
        use ras_scene::{FloatMap, Intrinsics};
        let dir = tempfile::tempdir().unwrap();
        let w = RrdWriter::create(dir.path().join("run.rrd")).unwrap();
        let at = |node: &'static str| Origin {
            node,
            object: None,
            iteration: None,
        };
        let (fw, fh) = (8u32, 6u32);
        let frames = Frames {
            images: (0..3)
                .map(|i| Image {
                    width: fw,
                    height: fh,
                    channels: 3,
                    data: vec![i as u8 * 40; (fw * fh * 3) as usize],
                })
                .collect(),
            source_index: vec![0, 1, 2],
            fps: 10.0,
        };
        w.artefact(&at("frames"), Artefact::Frames(&frames));
        let k = Intrinsics::from_fov(fw, fh, 60.0);
        let cam = |x: f64| {
            Camera::look_at(
                k,
                Point3::new(x, -3.0, 1.5),
                Point3::new(0.0, 0.0, 0.5),
                Vector3::z(),
            )
        };
        let geometry = Geometry {
            frames: vec![0, 2],
            cameras: vec![cam(0.0), cam(1.0)],
            depth: vec![FloatMap::new(4, 3), FloatMap::new(4, 3)],
            confidence: vec![],
            backend: "test".into(),
        };
        w.artefact(&at("geometry"), Artefact::Geometry(&geometry));
        w.artefact(&at("keyframes"), Artefact::Keyframes(&[0, 2]));
        let answer = vec!["chair".to_string()];
        w.artefact(
            &at("categories"),
            Artefact::DiscoveryQuery {
                frame: Some(0),
                prompt: "what is new?".into(),
                answer: &answer,
            },
        );
        w.artefact(
            &at("global"),
            Artefact::DiscoveryQuery {
                frame: None,
                prompt: "all frames".into(),
                answer: &[],
            },
        );
        let mask = MaskCrop {
            frame_width: fw,
            frame_height: fh,
            x0: 2,
            y0: 1,
            width: 3,
            height: 2,
            data: vec![1; 6],
        };
        let tracks = vec![Track {
            id: 7,
            label: "chair".into(),
            observations: vec![Observation {
                frame: 1,
                mask: mask.clone(),
                score: 0.9,
            }],
        }];
        w.artefact(&at("tracks"), Artefact::Tracks(&tracks));
        let pts = [Point3::new(0.0f32, 0.0, 0.0), Point3::new(0.1, 0.0, 0.0)];
        let fragments = [
            ras_nodes::record::Fragment {
                track: 7,
                label: "chair",
                points: &pts,
                instance: Some(1),
            },
            ras_nodes::record::Fragment {
                track: 8,
                label: "chair",
                points: &pts,
                instance: None,
            },
        ];
        w.artefact(
            &at("instances"),
            Artefact::Fragments {
                fragments: &fragments,
                rule: Some((3.0, 0.5)),
            },
        );
        let view = View {
            instance: 1,
            label: "chair".into(),
            frame: 1,
            mask,
            score: 0.5,
            candidates: vec![(1, 0.5), (2, 0.25)],
        };
        w.artefact(&at("objects/view"), Artefact::View(&view));
        let mesh = Mesh {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            normals: vec![[0.0, 0.0, 1.0]; 3],
            colors: vec![[0.5, 0.5, 0.5]; 3],
            indices: vec![[0, 1, 2]],
            ..Default::default()
        };
        let t0 = Sim3::new(1.0, UnitQuaternion::identity(), Vector3::new(0.0, 0.0, 0.1));
        let asset = Asset {
            id: 1,
            label: "chair".into(),
            mesh: mesh.clone(),
            initial_pose: t0,
            view_frame: 1,
            backend: "test".into(),
        };
        w.artefact(
            &at("objects/asset"),
            Artefact::Asset {
                asset: &asset,
                image: &frames.images[1],
            },
        );
        let t1 = Sim3::new(1.1, UnitQuaternion::identity(), Vector3::new(0.0, 0.0, 0.2));
        let it = Origin {
            node: "objects/align/solve",
            object: Some("1"),
            iteration: Some(1),
        };
        w.artefact(&it, Artefact::Iterate { pose: &t1 });
        let object = Object {
            id: 1,
            label: "chair".into(),
            mesh,
            pose: t1,
            initial_pose: t0,
            view_frame: 1,
            iou_history: vec![0.4, 0.6],
            alignment: "visual".into(),
        };
        w.artefact(&at("objects/pose"), Artefact::Aligned(&object));
        let scene = Scene {
            objects: vec![object],
            relations: vec![Relation {
                object: 1,
                relation: RelationKind::SupportedBy,
                target_object: None,
                target: "floor".into(),
                reason: String::new(),
            }],
            world_to_room: Sim3::identity(),
            walls: vec![Plane {
                normal: [1.0, 0.0, 0.0],
                offset: -2.0,
            }],
            cameras: vec![cam(0.0)],
            camera_frames: vec![0],
            refinement: "rules".into(),
        };
        w.artefact(&at("layout"), Artefact::Assembled(&scene));
        w.artefact(&at("scene"), Artefact::Scene(&scene));
        let done = w.finish().unwrap();
        assert_eq!(done.artefacts, 13);
        assert_eq!(done.log_errors, 0, "{:?}", done.first_error);
        assert!(done.bytes > 1000, "{} bytes", done.bytes);
    }

    #[test]
    fn a_recording_is_renamed_into_place_only_when_finished() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.rrd");
        let w = RrdWriter::create(&path).unwrap();
        let origin = Origin {
            node: "keyframes",
            object: None,
            iteration: None,
        };
        w.artefact(&origin, Artefact::Keyframes(&[0, 4]));
        assert!(
            !path.exists(),
            "only the temporary file exists before finish"
        );
        let done = w.finish().unwrap();
        assert_eq!(done.artefacts, 1);
        assert_eq!(done.log_errors, 0, "{:?}", done.first_error);
        assert!(done.bytes > 0 && path.is_file());
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(
            names,
            vec![std::ffi::OsString::from("run.rrd")],
            "no leftovers"
        );
        assert!(matches!(w.finish(), Err(Error::Finished)));
        // Dropped unfinished: the temporary file goes.
        let other = RrdWriter::create(dir.path().join("b.rrd")).unwrap();
        drop(other);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
