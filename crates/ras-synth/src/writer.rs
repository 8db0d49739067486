//! Renders a [`SynthScene`] and writes its folder (layout in [`crate::formats`]).
//!
//! Why atomic: benchmarks and caches treat an existing scene folder as complete. Everything is
//! written into `<out>.tmp-<pid>` and renamed to `<out>` only at the end, so a killed run
//! leaves an obviously temporary folder, never a half scene under the final name.
//! Why deterministic: scene folders are content-hashed by the engine's cache; the same seed
//! must give byte-identical files (no timestamps, stable JSON key order, fixed PNG settings).

use crate::error::SynthError;
use crate::formats::*;
use crate::furniture::Mount;
use crate::scene::{SynthScene, GENERATOR_VERSION};
use image::ImageEncoder;
use ras_render::{MeshHandle, RenderOptions, Renderer};
use ras_scene::gltf::{write_glb, GltfNode, GltfScene};
use ras_scene::{Camera, Image, Sim3};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Views rendered and encoded per batch (bounds memory: ~3.5 MB per 640x480 view).
const BATCH: usize = 16;

/// What [`write_scene`] produced.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthSummary {
    /// The scene folder written.
    pub out: PathBuf,
    /// Frames rendered.
    pub frames: usize,
    /// Objects in the ground truth.
    pub objects: usize,
    /// Whether `video.mp4` was written.
    pub video: bool,
    /// Wall-clock seconds spent writing.
    pub seconds: f64,
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), SynthError> {
    std::fs::write(path, bytes).map_err(SynthError::io(path))
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), SynthError> {
    let mut bytes = serde_json::to_vec_pretty(v).map_err(|source| SynthError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    bytes.push(b'\n');
    write_file(path, &bytes)
}

fn png(
    path: &Path,
    data: &[u8],
    w: u32,
    h: u32,
    color: image::ExtendedColorType,
) -> Result<(), SynthError> {
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(data, w, h, color)
    .map_err(|e| SynthError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    write_file(path, &out)
}

/// Writes a 16-bit grey PNG (the encoder wants native-endian u16 bytes).
fn png16(path: &Path, values: &[u16], w: u32, h: u32) -> Result<(), SynthError> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_ne_bytes()).collect();
    png(path, &bytes, w, h, image::ExtendedColorType::L16)
}

fn mount_name(m: Mount) -> &'static str {
    match m {
        Mount::Floor => "floor",
        Mount::Small => "small",
        Mount::Wall => "wall",
        Mount::Embedded => "embedded",
    }
}

fn pose_json(p: &Sim3) -> PoseJson {
    PoseJson::from(p)
}

/// The `cameras.json` content of a scene.
pub fn cameras_file(cameras: &[Camera], fps: u32) -> CamerasFile {
    CamerasFile {
        schema: CAMERAS_SCHEMA.into(),
        version: SCHEMA_VERSION,
        convention: "OpenCV pinhole, no distortion; world_to_camera maps world (metres, z up) \
                     to camera (x right, y down, z forward); pixel centres at (u+0.5, v+0.5)"
            .into(),
        fps,
        frames: cameras
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let k = &c.intrinsics;
                FrameCamera {
                    index: i,
                    image: frame_path("frames", i),
                    intrinsics: IntrinsicsJson {
                        fx: k.fx,
                        fy: k.fy,
                        cx: k.cx,
                        cy: k.cy,
                        width: k.width,
                        height: k.height,
                    },
                    world_to_camera: c.extrinsics_3x4(),
                }
            })
            .collect(),
    }
}

/// The `gt/scene.json` content of a scene.
pub fn scene_file(scene: &SynthScene) -> SceneFile {
    SceneFile {
        schema: SCENE_SCHEMA.into(),
        version: SCHEMA_VERSION,
        generator: GeneratorJson {
            name: "ras-synth".into(),
            crate_version: env!("CARGO_PKG_VERSION").into(),
            generator_version: GENERATOR_VERSION,
            seed: scene.seed,
            preset: scene.preset.name().into(),
        },
        frames: "world: metres, z up, floor z = 0; assets: y up, +z front, +x right, origin at \
                 bbox bottom-centre; pose maps asset -> world"
            .into(),
        depth_encoding: "depth/*.png: uint16 millimetres of camera-space z, 0 = no hit; \
                         instances/*.png: uint16 ids, objects 1..N, structure >= 1000, 0 = none"
            .into(),
        frame_count: scene.cameras.len(),
        room: RoomJson {
            width: scene.room.width,
            depth: scene.room.depth,
            height: scene.room.height,
            floor_z: 0.0,
            walls: scene
                .room
                .walls
                .iter()
                .map(|w| WallJson {
                    index: w.index,
                    id: w.id,
                    normal: w.normal,
                    offset: w.offset,
                    length: w.length,
                })
                .collect(),
        },
        structure: scene
            .structure
            .iter()
            .map(|s| StructureJson {
                id: s.id,
                name: s.name.clone(),
            })
            .collect(),
        objects: scene
            .objects
            .iter()
            .map(|o| ObjectJson {
                id: o.id,
                label: o.label().into(),
                synonyms: o
                    .category
                    .synonyms()
                    .iter()
                    .map(|s| s.to_string())
                    .collect(),
                mount: mount_name(o.mount()).into(),
                mesh: format!("gt/objects/{}.glb", object_stem(o.id, o.label())),
                pose: pose_json(&o.pose),
                canonical_bbox: o.canonical_bbox,
                world_bbox: o.world_bbox(),
                relations: o.relations.clone(),
            })
            .collect(),
    }
}

/// `gt/scene.glb`: a root node turning the room's z-up frame into glTF's y-up (so viewers show
/// it upright), with one child per structure element (world-space mesh) and per object
/// (canonical mesh, node matrix = pose). Node `extras` carry ids and labels.
pub fn scene_gltf(scene: &SynthScene) -> GltfScene {
    let mut g = GltfScene::default();
    let z_up_to_y_up = Sim3::new(
        1.0,
        nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::x_axis(),
            -std::f64::consts::FRAC_PI_2,
        ),
        nalgebra::Vector3::zeros(),
    );
    let mut root = GltfNode::with_pose("room", None, &z_up_to_y_up);
    root.extras = serde_json::json!({"frame": "children are in the room frame (metres, z up)"});
    g.nodes.push(root);
    for s in &scene.structure {
        g.meshes.push((s.name.clone(), s.mesh.clone()));
        let mut n =
            GltfNode::with_pose(s.name.clone(), Some(g.meshes.len() - 1), &Sim3::identity());
        n.extras = serde_json::json!({"id": s.id, "kind": "structure"});
        g.nodes.push(n);
    }
    for o in &scene.objects {
        let stem = object_stem(o.id, o.label());
        g.meshes.push((stem.clone(), o.mesh.clone()));
        let mut n = GltfNode::with_pose(stem, Some(g.meshes.len() - 1), &o.pose);
        n.extras = serde_json::json!({
            "id": o.id,
            "kind": "object",
            "label": o.label(),
            "synonyms": o.category.synonyms(),
        });
        g.nodes.push(n);
    }
    g.nodes[0].children = (1..g.nodes.len()).collect();
    g
}

/// One GLB holding a single mesh in its canonical frame.
pub fn object_gltf(name: &str, mesh: &ras_scene::Mesh, extras: serde_json::Value) -> GltfScene {
    let mut n = GltfNode::with_pose(name, Some(0), &Sim3::identity());
    n.extras = extras;
    GltfScene {
        meshes: vec![(name.to_string(), mesh.clone())],
        nodes: vec![n],
    }
}

fn glb(path: &Path, g: &GltfScene) -> Result<(), SynthError> {
    let bytes = write_glb(g).map_err(|source| SynthError::Gltf {
        path: path.to_path_buf(),
        source,
    })?;
    write_file(path, &bytes)
}

fn find_on_path(exe: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join(exe))
            .find(|c| c.is_file())
    })
}

/// Encodes `frames/*.png` into `video.mp4` with bit-exact, single-threaded flags.
fn encode_video(dir: &Path, fps: u32) -> Result<bool, SynthError> {
    let Some(ffmpeg) = find_on_path("ffmpeg") else {
        tracing::info!("ffmpeg not on PATH: skipping video.mp4 (frames/*.png are the video)");
        return Ok(false);
    };
    let status = std::process::Command::new(ffmpeg)
        .current_dir(dir)
        .args(["-nostdin", "-loglevel", "error", "-y", "-framerate"])
        .arg(fps.to_string())
        .args([
            "-i",
            "frames/%06d.png",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-crf",
            "18",
            "-threads",
            "1",
            "-map_metadata",
            "-1",
            "-flags:v",
            "+bitexact",
            "-fflags",
            "+bitexact",
            "video.mp4",
        ])
        .status()
        .map_err(SynthError::io(dir.join("video.mp4")))?;
    if !status.success() {
        tracing::warn!("ffmpeg failed ({status}); scene written without video.mp4");
        let _ = std::fs::remove_file(dir.join("video.mp4"));
        return Ok(false);
    }
    Ok(true)
}

/// Renders and writes `scene` to the folder `out` (replacing an existing one atomically).
pub fn write_scene(
    scene: &SynthScene,
    renderer: &Renderer,
    out: &Path,
) -> Result<SynthSummary, SynthError> {
    write_scene_with_progress(scene, renderer, out, &mut |_, _| {})
}

/// [`write_scene`] calling `progress(done, total)` after each batch of rendered frames: the
/// library reports, the binary draws (a bar, a log line), so no terminal code lives here.
pub fn write_scene_with_progress(
    scene: &SynthScene,
    renderer: &Renderer,
    out: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<SynthSummary, SynthError> {
    let start = Instant::now();
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    let tmp = out.with_file_name(format!("{name}.tmp-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(SynthError::io(&tmp))?;
    }
    for sub in ["frames", "depth", "instances", "gt/objects"] {
        let d = tmp.join(sub);
        std::fs::create_dir_all(&d).map_err(SynthError::io(&d))?;
    }
    let result = write_into(scene, renderer, &tmp, progress);
    let video = match result {
        Ok(v) => v,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    // Swap into place: move any old scene aside first (rename cannot replace a non-empty dir).
    if out.exists() {
        let old = out.with_file_name(format!("{name}.old-{}", std::process::id()));
        std::fs::rename(out, &old).map_err(SynthError::io(out))?;
        std::fs::rename(&tmp, out).map_err(SynthError::io(out))?;
        std::fs::remove_dir_all(&old).map_err(SynthError::io(&old))?;
    } else {
        std::fs::rename(&tmp, out).map_err(SynthError::io(out))?;
    }
    Ok(SynthSummary {
        out: out.to_path_buf(),
        frames: scene.cameras.len(),
        objects: scene.objects.len(),
        video,
        seconds: start.elapsed().as_secs_f64(),
    })
}

fn write_frame(dir: &Path, i: usize, out: &ras_render::RenderOutput) -> Result<(), SynthError> {
    let (w, h) = (out.width(), out.height());
    let rgb: &Image = &out.rgb;
    png(
        &dir.join(frame_path("frames", i)),
        &rgb.data,
        rgb.width,
        rgb.height,
        image::ExtendedColorType::Rgb8,
    )?;
    let depth: Vec<u16> = out
        .depth
        .data
        .iter()
        .map(|&z| (z as f64 * 1000.0).round().clamp(0.0, 65535.0) as u16)
        .collect();
    png16(&dir.join(frame_path("depth", i)), &depth, w, h)?;
    let ids: Vec<u16> = out.ids.iter().map(|&v| v.min(65535) as u16).collect();
    png16(&dir.join(frame_path("instances", i)), &ids, w, h)
}

fn write_into(
    scene: &SynthScene,
    renderer: &Renderer,
    dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<bool, SynthError> {
    let mut handles: Vec<(MeshHandle, Sim3, u32)> = Vec::new();
    for s in &scene.structure {
        handles.push((renderer.upload(&s.mesh)?, Sim3::identity(), s.id));
    }
    for o in &scene.objects {
        handles.push((renderer.upload(&o.mesh)?, o.pose, o.id));
    }
    let opts = RenderOptions::default();
    let total = scene.cameras.len();
    let mut done = 0;
    progress(done, total);
    for (b, cams) in scene.cameras.chunks(BATCH).enumerate() {
        let outs = renderer.render_handles(&handles, cams, &opts)?;
        // PNG encoding dominates on CPU renderers: spread a batch over the available cores.
        let threads = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(outs.len());
        let per = outs.len().div_ceil(threads.max(1));
        std::thread::scope(|s| {
            let jobs: Vec<_> = outs
                .chunks(per.max(1))
                .enumerate()
                .map(|(c, chunk)| {
                    s.spawn(move || {
                        for (k, o) in chunk.iter().enumerate() {
                            write_frame(dir, b * BATCH + c * per + k, o)?;
                        }
                        Ok::<(), SynthError>(())
                    })
                })
                .collect();
            jobs.into_iter()
                .try_for_each(|j| j.join().expect("PNG writer thread panicked"))
        })?;
        done += cams.len();
        progress(done, total);
    }
    write_json(
        &dir.join("cameras.json"),
        &cameras_file(&scene.cameras, scene.options.fps),
    )?;
    write_json(&dir.join("gt/scene.json"), &scene_file(scene))?;
    glb(&dir.join("gt/scene.glb"), &scene_gltf(scene))?;
    for o in &scene.objects {
        let stem = object_stem(o.id, o.label());
        let extras =
            serde_json::json!({"id": o.id, "label": o.label(), "frame": ras_scene::CANONICAL_AXES});
        glb(
            &dir.join(format!("gt/objects/{stem}.glb")),
            &object_gltf(&stem, &o.mesh, extras),
        )?;
    }
    if scene.options.video {
        encode_video(dir, scene.options.fps)
    } else {
        Ok(false)
    }
}
