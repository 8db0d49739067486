//! The pipeline's port data: one Rust type per port type, with its conversion to and from the
//! engine's [`Value`].
//!
//! Each value stores its payload as one bincode blob (fast, compact, deterministic for equal
//! data, so cache keys are stable) and a small JSON `meta` summary that humans and `ras run`
//! outputs can read. Element types of per-object fan-outs (`Instance`, `Asset`, `Object`) put
//! `id` and `label` in `meta`, which is how run reports name objects.

use ras_engine::{NodeError, PortType, Value};
use ras_scene::{Camera, FloatMap, Image, Mask, Mesh, Sim3};
use ras_types::PortError;
use serde::{Deserialize, Serialize};

/// The trait of typed port data is `ras-types`' (shared with external plugins).
pub use ras_types::PortData;

/// A node error met while decoding port data, as the port error the codec reports.
fn port_error(port: &str, e: NodeError) -> PortError {
    match e {
        NodeError::Input { port, message } => PortError { port, message },
        other => PortError::new(port, other.to_string()),
    }
}

/// Reads input `port` as `T`.
pub fn input<T: PortData>(inputs: &ras_engine::NodeInputs, port: &str) -> Result<T, NodeError> {
    Ok(T::from_value(inputs.get(port)?, port)?)
}

/// Reads input `port` as a list of `T`.
pub fn input_list<T: PortData>(
    inputs: &ras_engine::NodeInputs,
    port: &str,
) -> Result<Vec<T>, NodeError> {
    let v = inputs.get(port)?;
    v.items
        .iter()
        .map(|item| T::from_value(item, port).map_err(NodeError::from))
        .collect()
}

/// A list value of `items`, each encoded by its [`PortData`] codec (the inverse of [`input_list`]).
pub fn list_value<T: PortData>(items: &[T]) -> Value {
    Value::list(T::TYPE, items.iter().map(PortData::to_value).collect())
}

/// The decoded video.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Frames {
    /// The frames kept, in order (RGB8).
    pub images: Vec<Image>,
    /// Index of each frame in the source video (after subsampling).
    pub source_index: Vec<usize>,
    /// Frame rate of the kept frames (frames per second).
    pub fps: f64,
}

/// Bulk arrays go into raw blobs (one per frame) rather than through bincode: every
/// per-object node reads the video and the geometry, and decoding them must cost a memcpy, not
/// an element-by-element walk over hundreds of megabytes.
impl PortData for Frames {
    const TYPE: PortType = PortType::Frames;
    fn summary(&self) -> serde_json::Value {
        let (w, h) = self
            .images
            .first()
            .map(|i| (i.width, i.height))
            .unwrap_or((0, 0));
        serde_json::json!({ "frames": self.images.len(), "width": w, "height": h })
    }

    fn to_value(&self) -> Value {
        let mut meta = self.summary();
        meta["source_index"] = serde_json::json!(self.source_index);
        meta["fps"] = serde_json::json!(self.fps);
        meta["sizes"] = serde_json::json!(self
            .images
            .iter()
            .map(|i| [i.width, i.height, i.channels as u32])
            .collect::<Vec<_>>());
        let mut v = Value::json(PortType::Frames, meta);
        for img in &self.images {
            v.push_blob(img.data.clone());
        }
        v
    }

    fn from_value(v: &Value, port: &str) -> Result<Self, PortError> {
        Frames::from_value_frames(v, port, |_| true).map_err(|e| port_error(port, e))
    }
}

impl Frames {
    /// Decodes only the images of the frames `keep` accepts; every other image is an empty
    /// placeholder (0x0, no pixels), so reading one by mistake fails loudly instead of seeing
    /// stale pixels. Per-object nodes read a handful of frames of a video of hundreds: copying
    /// all of them (330 MB for 360 VGA frames) for each object was most of their time.
    pub fn from_value_frames(
        v: &Value,
        port: &str,
        keep: impl Fn(usize) -> bool,
    ) -> Result<Self, NodeError> {
        if v.ty != Self::TYPE {
            return Err(NodeError::input(
                port,
                format!("expected {}, got {}", Self::TYPE, v.ty),
            ));
        }
        let bad = |m: &str| NodeError::input(port, format!("malformed Frames value: {m}"));
        let sizes: Vec<[u32; 3]> =
            serde_json::from_value(v.meta["sizes"].clone()).map_err(|e| bad(&e.to_string()))?;
        if sizes.len() != v.blobs.len() {
            return Err(bad("frame count differs from blob count"));
        }
        let images = sizes
            .iter()
            .zip(&v.blobs)
            .enumerate()
            .map(|(i, (s, b))| {
                if keep(i) {
                    Image {
                        width: s[0],
                        height: s[1],
                        channels: s[2] as u8,
                        data: b.as_ref().clone(),
                    }
                } else {
                    Image {
                        channels: s[2] as u8,
                        ..Image::default()
                    }
                }
            })
            .collect();
        Ok(Frames {
            images,
            source_index: serde_json::from_value(v.meta["source_index"].clone())
                .map_err(|e| bad(&e.to_string()))?,
            fps: v.meta["fps"].as_f64().unwrap_or(30.0),
        })
    }
}

fn floats_to_blob(m: &FloatMap) -> Vec<u8> {
    ras_engine::f32s_to_bytes(&m.data)
}

fn blob_to_floats(b: &[u8], w: u32, h: u32) -> Option<FloatMap> {
    if b.len() != (w * h * 4) as usize {
        return None;
    }
    Some(FloatMap {
        width: w,
        height: h,
        data: ras_engine::bytes_to_f32s(b)?,
    })
}

/// Cameras and depth for (a subset of) the frames, in one world frame of arbitrary scale.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Geometry {
    /// Frame index (into [`Frames::images`]) of each entry.
    pub frames: Vec<usize>,
    /// Camera of each entry (world → camera, OpenCV axes).
    pub cameras: Vec<Camera>,
    /// Camera-space z per pixel of each entry (0 = invalid), in the world's arbitrary scale.
    pub depth: Vec<FloatMap>,
    /// The geometry model's per-pixel confidence of `depth`.
    pub confidence: Vec<FloatMap>,
    /// Which model produced it (provenance).
    pub backend: String,
}

impl Geometry {
    /// Position of frame `f` in this geometry, if it has it.
    pub fn slot(&self, f: usize) -> Option<usize> {
        self.frames.iter().position(|&x| x == f)
    }

    /// World point of pixel centre (x, y) in slot `s`, if its depth is valid.
    pub fn lift(&self, s: usize, x: u32, y: u32) -> Option<nalgebra::Point3<f64>> {
        let d = self.depth[s].get(x, y);
        if d > 0.0 && d.is_finite() {
            Some(self.cameras[s].unproject(x as f64 + 0.5, y as f64 + 0.5, d as f64))
        } else {
            None
        }
    }
}

impl PortData for Geometry {
    const TYPE: PortType = PortType::Geometry;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "frames": self.frames.len(), "backend": self.backend })
    }

    fn to_value(&self) -> Value {
        let mut meta = self.summary();
        meta["frame_indices"] = serde_json::json!(self.frames);
        meta["cameras"] = serde_json::to_value(&self.cameras).expect("cameras serialise");
        let mut v = Value::json(PortType::Geometry, meta);
        for (d, c) in self.depth.iter().zip(&self.confidence) {
            v.push_blob(floats_to_blob(d));
            v.push_blob(floats_to_blob(c));
        }
        v
    }

    fn from_value(v: &Value, port: &str) -> Result<Self, PortError> {
        Geometry::from_value_frames(v, port, |_| true).map_err(|e| port_error(port, e))
    }
}

impl Geometry {
    /// The geometry of only the frames `keep` accepts (by frame index, as [`Geometry::slot`]
    /// takes them): a smaller but complete `Geometry`, so a frame left out is simply one without
    /// geometry. A per-object node reads a few of hundreds of depth maps; decoding all of them
    /// (885 MB of depth and confidence for 360 VGA frames) for each object was most of the time
    /// of view selection, asset generation and alignment on hard scenes.
    pub fn from_value_frames(
        v: &Value,
        port: &str,
        keep: impl Fn(usize) -> bool,
    ) -> Result<Self, NodeError> {
        if v.ty != Self::TYPE {
            return Err(NodeError::input(
                port,
                format!("expected {}, got {}", Self::TYPE, v.ty),
            ));
        }
        let bad = |m: &str| NodeError::input(port, format!("malformed Geometry value: {m}"));
        let frames: Vec<usize> = serde_json::from_value(v.meta["frame_indices"].clone())
            .map_err(|e| bad(&e.to_string()))?;
        let cameras: Vec<Camera> =
            serde_json::from_value(v.meta["cameras"].clone()).map_err(|e| bad(&e.to_string()))?;
        if cameras.len() != frames.len() || v.blobs.len() != 2 * frames.len() {
            return Err(bad("inconsistent counts"));
        }
        let mut depth = Vec::new();
        let mut confidence = Vec::new();
        let mut kept_frames = Vec::new();
        let mut kept_cameras = Vec::new();
        for (i, (c, &f)) in cameras.iter().zip(&frames).enumerate() {
            if !keep(f) {
                continue;
            }
            let (w, h) = (c.intrinsics.width, c.intrinsics.height);
            depth.push(blob_to_floats(&v.blobs[2 * i], w, h).ok_or_else(|| bad("depth size"))?);
            confidence.push(
                blob_to_floats(&v.blobs[2 * i + 1], w, h).ok_or_else(|| bad("confidence size"))?,
            );
            kept_frames.push(f);
            kept_cameras.push(*c);
        }
        Ok(Geometry {
            frames: kept_frames,
            cameras: kept_cameras,
            depth,
            confidence,
            backend: v.meta["backend"].as_str().unwrap_or_default().to_string(),
        })
    }
}

/// Frame indices (into [`Frames::images`]), e.g. the keyframes of `frames.space_aware_sample`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Indices(pub Vec<usize>);

impl PortData for Indices {
    const TYPE: PortType = PortType::Indices;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!(self.0)
    }
}

/// One registry entry: a canonical label and the synonyms that name the same concept.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Category {
    /// The canonical label nodes prompt and report with.
    pub label: String,
    /// Other names the registry folded into this concept.
    pub synonyms: Vec<String>,
    /// Keyframe where it was first reported.
    pub first_frame: usize,
}

/// The category list of discovery (`Categories` port): the dynamic registry's final entries.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Categories {
    /// The categories, in discovery order.
    pub list: Vec<Category>,
    /// VLM queries made and raw answers (for SRR/DGR in the discovery ablation).
    pub queries: usize,
    /// Names the VLM answered over all queries, repeats included.
    pub raw_answers: usize,
}

impl PortData for Categories {
    const TYPE: PortType = PortType::Categories;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "labels": self.list.iter().map(|c| &c.label).collect::<Vec<_>>(), "queries": self.queries })
    }
}

/// A binary mask cropped to its bounding box (full-frame masks of every track would be most of
/// a run's memory).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MaskCrop {
    /// Width of the full frame (pixels).
    pub frame_width: u32,
    /// Height of the full frame (pixels).
    pub frame_height: u32,
    /// Left edge of the crop in the frame.
    pub x0: u32,
    /// Top edge of the crop in the frame.
    pub y0: u32,
    /// Crop width (pixels).
    pub width: u32,
    /// Crop height (pixels).
    pub height: u32,
    /// Crop pixels, row-major, 1 = inside.
    pub data: Vec<u8>,
}

impl MaskCrop {
    /// Crops a full-frame mask; `None` when it is empty.
    pub fn from_mask(m: &Mask) -> Option<MaskCrop> {
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        for y in 0..m.height {
            for x in 0..m.width {
                if m.get(x, y) {
                    x0 = x0.min(x);
                    y0 = y0.min(y);
                    x1 = x1.max(x);
                    y1 = y1.max(y);
                }
            }
        }
        if x0 == u32::MAX {
            return None;
        }
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let mut data = Vec::with_capacity((w * h) as usize);
        for y in y0..=y1 {
            for x in x0..=x1 {
                data.push(m.get(x, y) as u8);
            }
        }
        Some(MaskCrop {
            frame_width: m.width,
            frame_height: m.height,
            x0,
            y0,
            width: w,
            height: h,
            data,
        })
    }

    /// The full-frame mask.
    pub fn to_mask(&self) -> Mask {
        let mut m = Mask::new(self.frame_width, self.frame_height);
        for y in 0..self.height {
            for x in 0..self.width {
                if self.data[(y * self.width + x) as usize] != 0 {
                    m.data[((self.y0 + y) * self.frame_width + self.x0 + x) as usize] = 1;
                }
            }
        }
        m
    }

    /// Pixels inside the mask.
    pub fn area(&self) -> usize {
        self.data.iter().filter(|&&v| v != 0).count()
    }

    /// Pixels `(x, y)` of the mask in frame coordinates.
    pub fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        (0..self.height).flat_map(move |y| {
            (0..self.width).filter_map(move |x| {
                (self.data[(y * self.width + x) as usize] != 0)
                    .then_some((self.x0 + x, self.y0 + y))
            })
        })
    }

    /// `[x0, y0, x1, y1]` in frame pixels (exclusive upper corner).
    pub fn bbox(&self) -> [f32; 4] {
        [
            self.x0 as f32,
            self.y0 as f32,
            (self.x0 + self.width) as f32,
            (self.y0 + self.height) as f32,
        ]
    }
}

/// One observation of a track.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Observation {
    /// Frame index in the video.
    pub frame: usize,
    /// The instance's mask in that frame.
    pub mask: MaskCrop,
    /// The segmenter's detection score.
    pub score: f32,
}

/// A 2D track: one category seen over consecutive frames.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Track {
    /// Track id (unique within a `Tracks` value).
    pub id: usize,
    /// Category label the detections answered.
    pub label: String,
    /// Observations in frame order, at most one per frame.
    pub observations: Vec<Observation>,
}

/// Every track of the video (`Tracks` port).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Tracks(pub Vec<Track>);

impl PortData for Tracks {
    const TYPE: PortType = PortType::Tracks;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "tracks": self.0.len() })
    }
}

/// A deduplicated instance: the tracks that are one physical object, and its lifted points.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Instance {
    /// Instance id (unique within a run's instance list).
    pub id: usize,
    /// Category label (the canonical label after `dedup.canonical_labels`).
    pub label: String,
    /// Ids of the tracks merged into it.
    pub track_ids: Vec<usize>,
    /// Every observation of those tracks, in frame order.
    pub observations: Vec<Observation>,
    /// World points (subsampled) lifted from all observations.
    pub points: Vec<[f32; 3]>,
}

impl PortData for Instance {
    const TYPE: PortType = PortType::Instance;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "id": self.id, "label": self.label, "tracks": self.track_ids, "observations": self.observations.len() })
    }
}

/// The chosen view of an instance.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct View {
    /// Id of the instance it shows.
    pub instance: usize,
    /// The instance's label.
    pub label: String,
    /// Frame index of the chosen view.
    pub frame: usize,
    /// The instance's mask there.
    pub mask: MaskCrop,
    /// The selection score of that view (`view.select`: lifted surface area; `view.max_pixels`: mask pixels).
    pub score: f64,
    /// Frames (of the instance) ranked, with their scores, for diagnostics.
    pub candidates: Vec<(usize, f64)>,
}

impl PortData for View {
    const TYPE: PortType = PortType::View;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "id": self.instance, "label": self.label, "frame": self.frame, "score": self.score })
    }
}

/// A generated asset: canonical mesh and the initial pose T0 (object -> world).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Asset {
    /// Instance id.
    pub id: usize,
    /// Instance label.
    pub label: String,
    /// Canonical mesh (y up, +z front, origin bottom-centre).
    pub mesh: Mesh,
    /// T0: the generator's layout composed with the view's camera (object → world).
    pub initial_pose: Sim3,
    /// Frame index of the conditioning view.
    pub view_frame: usize,
    /// Name of the generator backend (provenance).
    pub backend: String,
}

impl PortData for Asset {
    const TYPE: PortType = PortType::Asset;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "id": self.id, "label": self.label, "vertices": self.mesh.positions.len(), "backend": self.backend })
    }
}

/// A reconstructed object: asset plus its final pose (object -> world).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Object {
    /// Instance id.
    pub id: usize,
    /// Instance label.
    pub label: String,
    /// Canonical mesh (y up, +z front, origin bottom-centre).
    pub mesh: Mesh,
    /// Final pose (object → world; room frame once assembled).
    pub pose: Sim3,
    /// T0, for diagnostics and the no-alignment comparison.
    pub initial_pose: Sim3,
    /// Frame index of the conditioning view.
    pub view_frame: usize,
    /// Mean mask IoU over the alignment views of every iterate (index 0 = T0).
    pub iou_history: Vec<f64>,
    /// Solver of the kept iterate (`umeyama`, `icp`) or the node's label when none was kept.
    pub alignment: String,
}

impl PortData for Object {
    const TYPE: PortType = PortType::Object;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "id": self.id, "label": self.label, "alignment": self.alignment, "iou": self.iou_history })
    }
}

/// One edge of the scene graph (shared with the exporters and `ras eval`).
pub use ras_scene::{Plane, Relation, RelationKind, Room};

/// The scene graph's edges (`Relations` port).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Relations(pub Vec<Relation>);

impl PortData for Relations {
    const TYPE: PortType = PortType::Relations;
    fn summary(&self) -> serde_json::Value {
        serde_json::to_value(&self.0).unwrap_or_default()
    }
}

/// The assembled scene, in the gravity-aligned room frame (floor z = 0, z up).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Scene {
    /// Objects with their poses in the room frame.
    pub objects: Vec<Object>,
    /// Scene-graph edges, supporters resolved to object ids where one was found.
    pub relations: Vec<Relation>,
    /// Maps the geometry's world frame into the room frame.
    pub world_to_room: Sim3,
    /// Wall planes in the room frame.
    pub walls: Vec<Plane>,
    /// Cameras of the geometry, in the room frame (for previews and evaluation).
    pub cameras: Vec<Camera>,
    /// Frame index of each camera in `cameras`.
    pub camera_frames: Vec<usize>,
    /// Which refiner produced the poses: `none`, `rules` or `scene_graph_only`.
    pub refinement: String,
}

impl PortData for Scene {
    const TYPE: PortType = PortType::Scene;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "objects": self.objects.iter().map(|o| serde_json::json!({"id": o.id, "label": o.label})).collect::<Vec<_>>(), "refinement": self.refinement })
    }
}

/// Files for `ras run` to write into the output folder.
pub struct FileSet {
    files: Vec<(String, Vec<u8>)>,
}

impl FileSet {
    /// An empty set.
    pub fn new() -> Self {
        FileSet { files: Vec::new() }
    }

    /// Adds a file at `path` (relative to the output folder).
    pub fn add(&mut self, path: impl Into<String>, bytes: Vec<u8>) {
        self.files.push((path.into(), bytes));
    }

    /// The set as a `Files` port value (one blob per file, paths in `meta`).
    pub fn into_value(self) -> Value {
        let mut v = Value::json(PortType::Files, serde_json::Value::Null);
        let mut list = Vec::new();
        for (i, (path, bytes)) in self.files.into_iter().enumerate() {
            list.push(serde_json::json!({ "path": path, "blob": i, "bytes": bytes.len() }));
            v.push_blob(bytes);
        }
        v.meta = serde_json::json!({ "files": list });
        v
    }
}

impl Default for FileSet {
    fn default() -> Self {
        Self::new()
    }
}

// The room frame's codec (a `Json` port) is `ras-types`' (`ras_types::scene`): the trait and
// `ras_scene::Room` are both foreign here.

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry(n: usize) -> Geometry {
        let cam = Camera {
            intrinsics: ras_scene::Intrinsics::from_fov(4, 3, 60.0),
            world_to_camera: nalgebra::Isometry3::identity(),
        };
        let map = |v: f32| FloatMap {
            width: 4,
            height: 3,
            data: vec![v; 12],
        };
        Geometry {
            frames: (0..n).map(|i| 10 * i).collect(),
            cameras: vec![cam; n],
            depth: (0..n).map(|i| map(i as f32)).collect(),
            confidence: (0..n).map(|i| map(-(i as f32))).collect(),
            backend: "test".into(),
        }
    }

    #[test]
    fn a_partial_geometry_is_the_geometry_of_its_frames_only() {
        let g = geometry(5);
        let v = g.to_value();
        let all = Geometry::from_value(&v, "geometry").unwrap();
        assert_eq!(all.frames, g.frames);
        let part = Geometry::from_value_frames(&v, "geometry", |f| f == 10 || f == 30).unwrap();
        assert_eq!(part.frames, vec![10, 30]);
        assert_eq!(part.slot(30), Some(1));
        assert_eq!(part.slot(20), None);
        assert_eq!(part.depth[1].data, g.depth[3].data);
        assert_eq!(part.confidence[1].data, g.confidence[3].data);
        assert_eq!(part.cameras.len(), 2);
    }

    #[test]
    fn a_partial_video_keeps_indices_and_empties_the_other_frames() {
        let img = |v: u8| Image {
            width: 2,
            height: 2,
            channels: 3,
            data: vec![v; 12],
        };
        let f = Frames {
            images: (0..4).map(img).collect(),
            source_index: vec![0, 2, 4, 6],
            fps: 15.0,
        };
        let part = Frames::from_value_frames(&f.to_value(), "frames", |i| i == 2).unwrap();
        assert_eq!(part.images.len(), 4);
        assert_eq!(part.images[2], f.images[2]);
        assert!(part.images[1].data.is_empty() && part.images[1].width == 0);
        assert_eq!(part.source_index, f.source_index);
    }
}
