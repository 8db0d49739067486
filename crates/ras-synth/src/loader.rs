//! Reads a scene folder back: cameras, ground truth, canonical meshes and per-frame maps.
//!
//! Simulated model backends (the no-weights default) read ground truth through this module
//! and perturb it; metrics read it to score predictions.

use crate::error::SynthError;
use crate::formats::{
    frame_path, CamerasFile, SceneFile, CAMERAS_SCHEMA, SCENE_SCHEMA, SCHEMA_VERSION,
};
use crate::room::Structure;
use ras_scene::gltf::read_glb;
use ras_scene::{Camera, FloatMap, Image, Intrinsics, Mesh, Sim3};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// A scene folder in memory (frames stay on disk; read them with [`read_frame`] & co).
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// The scene folder.
    pub dir: PathBuf,
    /// One camera per frame, world → camera (OpenCV axes).
    pub cameras: Vec<Camera>,
    /// Frame rate of the video.
    pub fps: u32,
    /// `gt/scene.json` as written.
    pub gt: SceneFile,
    /// Canonical mesh of each object, in the order of `gt.objects`.
    pub meshes: Vec<Mesh>,
}

impl LoadedScene {
    /// Number of video frames (one camera each).
    pub fn frame_count(&self) -> usize {
        self.cameras.len()
    }

    /// Canonical -> world pose of each object, in the order of `gt.objects`.
    pub fn poses(&self) -> Vec<Sim3> {
        self.gt.objects.iter().map(|o| o.pose.to_sim3()).collect()
    }
}

/// Room structure (floor, ceiling, walls; world-space meshes with their instance ids) from
/// `gt/scene.glb`, for re-rendering ground truth with the room around it.
pub fn load_structure(dir: &Path) -> Result<Vec<Structure>, SynthError> {
    let p = dir.join("gt/scene.glb");
    let bytes = std::fs::read(&p).map_err(SynthError::io(&p))?;
    let g = read_glb(&bytes).map_err(|source| SynthError::Gltf {
        path: p.clone(),
        source,
    })?;
    let mut out = Vec::new();
    for (i, n) in g.nodes.iter().enumerate() {
        if n.extras["kind"] != "structure" {
            continue;
        }
        let (Some(m), Some(id)) = (n.mesh, n.extras["id"].as_u64()) else {
            return Err(SynthError::Format {
                path: p.clone(),
                message: format!("structure node '{}' lacks a mesh or id", n.name),
            });
        };
        let mut mesh = g.meshes[m].1.clone();
        // Structure nodes sit under the z-up -> y-up root; undo only their own transform.
        let local = n.matrix;
        if local != nalgebra::Matrix4::identity() {
            return Err(SynthError::Format {
                path: p.clone(),
                message: format!("structure node {i} has a non-identity transform"),
            });
        }
        mesh.texture = None;
        out.push(Structure {
            id: id as u32,
            name: n.name.clone(),
            mesh,
        });
    }
    Ok(out)
}

fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, SynthError> {
    let bytes = std::fs::read(path).map_err(SynthError::io(path))?;
    serde_json::from_slice(&bytes).map_err(|source| SynthError::Json {
        path: path.to_path_buf(),
        source,
    })
}

fn check_schema(path: &Path, schema: &str, version: u32, want: &str) -> Result<(), SynthError> {
    if schema != want || version != SCHEMA_VERSION {
        return Err(SynthError::Format {
            path: path.to_path_buf(),
            message: format!("expected schema {want} v{SCHEMA_VERSION}, found {schema} v{version}"),
        });
    }
    Ok(())
}

/// Loads `cameras.json`, `gt/scene.json` and every `gt/objects/*.glb` of a scene folder.
pub fn load_scene(dir: &Path) -> Result<LoadedScene, SynthError> {
    let cpath = dir.join("cameras.json");
    let cams: CamerasFile = read_json(&cpath)?;
    check_schema(&cpath, &cams.schema, cams.version, CAMERAS_SCHEMA)?;
    let spath = dir.join("gt/scene.json");
    let gt: SceneFile = read_json(&spath)?;
    check_schema(&spath, &gt.schema, gt.version, SCENE_SCHEMA)?;
    let cameras = cams
        .frames
        .iter()
        .map(|f| {
            let k = &f.intrinsics;
            Camera::from_extrinsics_3x4(
                Intrinsics {
                    width: k.width,
                    height: k.height,
                    fx: k.fx,
                    fy: k.fy,
                    cx: k.cx,
                    cy: k.cy,
                },
                &f.world_to_camera,
            )
        })
        .collect();
    let mut meshes = Vec::with_capacity(gt.objects.len());
    for o in &gt.objects {
        let p = dir.join(&o.mesh);
        let bytes = std::fs::read(&p).map_err(SynthError::io(&p))?;
        let g = read_glb(&bytes).map_err(|source| SynthError::Gltf {
            path: p.clone(),
            source,
        })?;
        let mesh =
            g.meshes
                .into_iter()
                .next()
                .map(|(_, m)| m)
                .ok_or_else(|| SynthError::Format {
                    path: p.clone(),
                    message: "GLB has no mesh".into(),
                })?;
        meshes.push(mesh);
    }
    Ok(LoadedScene {
        dir: dir.to_path_buf(),
        cameras,
        fps: cams.fps,
        gt,
        meshes,
    })
}

fn decode(path: &Path) -> Result<image::DynamicImage, SynthError> {
    image::ImageReader::open(path)
        .map_err(SynthError::io(path))?
        .decode()
        .map_err(|e| SynthError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

fn decode16(path: &Path) -> Result<(u32, u32, Vec<u16>), SynthError> {
    match decode(path)? {
        image::DynamicImage::ImageLuma16(b) => Ok((b.width(), b.height(), b.into_raw())),
        _ => Err(SynthError::Image {
            path: path.to_path_buf(),
            message: "expected a 16-bit grey PNG".into(),
        }),
    }
}

/// RGB frame `i` (RGB8).
pub fn read_frame(dir: &Path, i: usize) -> Result<Image, SynthError> {
    let b = decode(&dir.join(frame_path("frames", i)))?.to_rgb8();
    Ok(Image {
        width: b.width(),
        height: b.height(),
        channels: 3,
        data: b.into_raw(),
    })
}

/// Depth of frame `i` in metres (camera z; 0 = no surface).
pub fn read_depth(dir: &Path, i: usize) -> Result<FloatMap, SynthError> {
    let (width, height, v) = decode16(&dir.join(frame_path("depth", i)))?;
    Ok(FloatMap {
        width,
        height,
        data: v.into_iter().map(|mm| mm as f32 / 1000.0).collect(),
    })
}

/// Instance ids of frame `i`, row-major (objects 1..N, structure >= 1000, 0 = none).
pub fn read_instances(dir: &Path, i: usize) -> Result<Vec<u32>, SynthError> {
    Ok(decode16(&dir.join(frame_path("instances", i)))?
        .2
        .into_iter()
        .map(u32::from)
        .collect())
}
