//! `io.load_frames`: a video file, a folder of frames, or a C3DR-Synth scene folder in; frames out.

use std::path::{Path, PathBuf};

use ras_engine::exec::path_of;
use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};
use ras_scene::Image;

use crate::data::{Frames, PortData};

/// The `io.load_frames` node type: video, frame folder or scene folder to frames (module docs).
pub struct LoadFrames(NodeManifest);

impl LoadFrames {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        LoadFrames(
            NodeManifest::new(
                "io.load_frames",
                "1",
                "Decodes the input video: a C3DR-Synth scene folder (frames/ + cameras.json), a folder of PNG/JPEG frames (sorted by name), or a video file (through ffmpeg).",
            )
            .input("source", PortType::Path, "video file or folder")
            .output("frames", PortType::Frames, "decoded RGB frames")
            .param("stride", ParamKind::Int { min: Some(1), max: None }, Some(serde_json::json!(1)), "keep every n-th frame")
            .param("max_frames", ParamKind::Int { min: Some(0), max: None }, Some(serde_json::json!(0)), "keep at most this many frames (0 = all), evenly spaced")
            .param("strict", ParamKind::Bool, Some(serde_json::json!(false)), "a video that decodes to fewer frames than its container declares is an error (default: a warning); `ras run --strict` sets it"),
        )
    }
}

impl Default for LoadFrames {
    fn default() -> Self {
        Self::new()
    }
}

fn image_files(dir: &Path) -> Result<Vec<PathBuf>, NodeError> {
    let rd = std::fs::read_dir(dir)
        .map_err(|e| NodeError::input("source", format!("{}: {e}", dir.display())))?;
    let mut files: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
        })
        .collect();
    files.sort();
    Ok(files)
}

fn read_image(p: &Path) -> Result<Image, NodeError> {
    let img = image::open(p)
        .map_err(|e| NodeError::input("source", format!("{}: {e}", p.display())))?
        .to_rgb8();
    Ok(Image {
        width: img.width(),
        height: img.height(),
        channels: 3,
        data: img.into_raw(),
    })
}

/// Evenly spaced selection of at most `max` of `n` indices, after a stride.
pub fn select(n: usize, stride: usize, max: usize) -> Vec<usize> {
    let strided: Vec<usize> = (0..n).step_by(stride.max(1)).collect();
    if max == 0 || strided.len() <= max {
        return strided;
    }
    (0..max).map(|i| strided[i * strided.len() / max]).collect()
}

impl Node for LoadFrames {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let path = path_of(inputs.get("source")?)
            .ok_or_else(|| NodeError::input("source", "not a path"))?;
        let stride = ctx.params.usize("stride")?;
        let max = ctx.params.usize("max_frames")?;
        let (files, fps) = if path.join("cameras.json").exists() && path.join("frames").is_dir() {
            let cams: serde_json::Value = serde_json::from_slice(
                &std::fs::read(path.join("cameras.json"))
                    .map_err(|e| NodeError::input("source", e.to_string()))?,
            )
            .map_err(|e| {
                NodeError::input(
                    "source",
                    format!("{}: {e}", path.join("cameras.json").display()),
                )
            })?;
            let fps = cams.get("fps").and_then(|f| f.as_f64()).unwrap_or(30.0);
            (image_files(&path.join("frames"))?, fps)
        } else if path.is_dir() {
            (image_files(&path)?, 30.0)
        } else {
            // A video file: decoded through ffmpeg (ras-backends), checked against the frame
            // count its container declares, then selected like frames.
            let video = ras_backends::video::decode_video_checked(&path)
                .map_err(|e| NodeError::input("source", e.to_string()))?;
            if let Some(short) = video.shortfall(&path) {
                if ctx.params.bool("strict")? {
                    return Err(NodeError::input("source", format!("{short} (strict)")));
                }
                tracing::warn!(
                    "{short}; continuing with the decoded frames (`--strict` makes this an error)"
                );
            }
            let images = video.frames;
            if images.is_empty() {
                return Err(NodeError::input(
                    "source",
                    format!("{}: the video has no frames", path.display()),
                ));
            }
            let keep = select(images.len(), stride, max);
            let images: Vec<Image> = keep.iter().map(|&i| images[i].clone()).collect();
            let frames = Frames {
                images,
                source_index: keep,
                fps: 30.0 / stride as f64,
            };
            crate::record::emit(ctx, || crate::record::Artefact::Frames(&frames));
            return Ok(NodeOutputs::new().with("frames", frames.to_value()));
        };
        if files.is_empty() {
            return Err(NodeError::input(
                "source",
                format!("{}: no PNG or JPEG frames found", path.display()),
            ));
        }
        let keep = select(files.len(), stride, max);
        let mut images = Vec::with_capacity(keep.len());
        for (n, &i) in keep.iter().enumerate() {
            ctx.check_cancelled()?;
            ctx.progress(n as u64, keep.len() as u64);
            let img = read_image(&files[i])?;
            if let Some(first) = images.first() {
                let first: &Image = first;
                if (first.width, first.height) != (img.width, img.height) {
                    return Err(NodeError::input(
                        "source",
                        format!(
                            "{}: frame size {}x{} differs from the first frame's {}x{}",
                            files[i].display(),
                            img.width,
                            img.height,
                            first.width,
                            first.height
                        ),
                    ));
                }
            }
            images.push(img);
        }
        let frames = Frames {
            images,
            source_index: keep,
            fps: fps / stride as f64,
        };
        crate::record::emit(ctx, || crate::record::Artefact::Frames(&frames));
        Ok(NodeOutputs::new().with("frames", frames.to_value()))
    }
}
