//! Port data of the Stage 4 subgraph (`AlignViews`, `Renders`, `PointPairs`, `Sim3`): what the
//! render → match → lift → solve → score nodes hand each other inside the iteration scope.
//!
//! `AlignViews` carries each view's real image, depth and camera, so the nodes inside the loop
//! read a few views rather than decoding the whole video and geometry every iteration.

use ras_plugin_api::{PortError, PortType, Value};
use ras_scene::{Camera, FloatMap, Image, Mask, Sim3};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::PortData;

/// Bulk arrays travel as raw blobs (as `Frames` and `Geometry` do), not through bincode: the
/// nodes inside the iteration scope read the views and renders every iteration, and decoding
/// must cost a memcpy, not an element-by-element walk. Blob 0 is the bincode of the value with
/// its bulk arrays taken out; the arrays follow in a fixed order.
fn encode_split<T: Serialize>(
    ty: PortType,
    meta: serde_json::Value,
    skeleton: &T,
    bulk: Vec<Vec<u8>>,
) -> Value {
    let mut v = Value::json(ty, meta);
    v.push_blob(bincode::serialize(skeleton).expect("port data serialises"));
    for b in bulk {
        v.push_blob(b);
    }
    v
}

/// The skeleton and the bulk blobs of a value written by [`encode_split`], `count` of them,
/// copying only the blobs `want` picks by index (the others come back empty): a node that reads
/// the masks of seven views need not copy their images and depth.
fn decode_split<T: DeserializeOwned>(
    v: &Value,
    ty: PortType,
    port: &str,
    count: impl Fn(&T) -> usize,
    want: impl Fn(usize) -> bool,
) -> Result<(T, Vec<Vec<u8>>), PortError> {
    crate::check_type(v, &ty, port)?;
    let bad = |m: String| PortError::new(port, format!("malformed {ty} value: {m}"));
    let first = v.blobs.first().ok_or_else(|| bad("no payload".into()))?;
    let skeleton: T = bincode::deserialize(first).map_err(|e| bad(e.to_string()))?;
    if v.blobs.len() != 1 + count(&skeleton) {
        return Err(bad(format!(
            "{} blobs, expected {}",
            v.blobs.len(),
            1 + count(&skeleton)
        )));
    }
    Ok((
        skeleton,
        v.blobs[1..]
            .iter()
            .enumerate()
            .map(|(i, b)| {
                if want(i) {
                    b.as_ref().to_vec()
                } else {
                    Vec::new()
                }
            })
            .collect(),
    ))
}

/// Which bulk arrays of each view a partial decode copies ([`AlignViews::from_value_parts`],
/// [`Renders::from_value_parts`]); the rest is left empty (`data` of length 0). Cameras, sizes
/// and every scalar always come.
#[derive(Clone, Copy, Debug, Default)]
pub struct Parts {
    /// The real image (`AlignViews`) or the rendered colour (`Renders`).
    pub image: bool,
    /// The depth maps (real or rendered).
    pub depth: bool,
    /// The masks (real or rendered).
    pub mask: bool,
}

impl Parts {
    /// Every part: the full decode.
    pub const ALL: Parts = Parts {
        image: true,
        depth: true,
        mask: true,
    };

    /// Whether bulk blob `i` of a per-view (image, depth, mask) layout after `lead` leading
    /// blobs is wanted (the leading ones always are).
    fn wants(self, lead: usize, i: usize) -> bool {
        i < lead
            || match (i - lead) % 3 {
                0 => self.image,
                1 => self.depth,
                _ => self.mask,
            }
    }
}

fn floats(b: Vec<u8>, port: &str) -> Result<Vec<f32>, PortError> {
    ras_plugin_api::bytes_to_f32s(&b)
        .ok_or_else(|| PortError::new(port, "a depth blob is not a whole number of f32s"))
}

/// Moves one view's (colour, depth, mask) arrays into the bulk list, in the order
/// [`put_view_bulk`] reads them back: [`AlignViews`] and [`Renders`] share one per-view layout.
fn take_view_bulk(bulk: &mut Vec<Vec<u8>>, rgb: &mut Image, depth: &mut FloatMap, mask: &mut Mask) {
    bulk.push(std::mem::take(&mut rgb.data));
    bulk.push(ras_plugin_api::f32s_to_bytes(&std::mem::take(
        &mut depth.data,
    )));
    bulk.push(std::mem::take(&mut mask.data));
}

/// Refills one view's arrays from the bulk list; an array left out by [`Parts`] stays empty.
fn put_view_bulk(
    bulk: &mut impl Iterator<Item = Vec<u8>>,
    port: &str,
    rgb: &mut Image,
    depth: &mut FloatMap,
    mask: &mut Mask,
) -> Result<(), PortError> {
    rgb.data = bulk.next().unwrap_or_default();
    depth.data = floats(bulk.next().unwrap_or_default(), port)?;
    mask.data = bulk.next().unwrap_or_default();
    Ok(())
}

/// One alignment view: a frame with geometry and a real mask of the object.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AlignViewData {
    /// Index of the frame in the decoded video (`Frames`).
    pub frame: usize,
    /// Index of the frame in the source video (what a model may know of it).
    pub source_frame: usize,
    /// Intrinsics and world-to-camera pose of the frame.
    pub camera: Camera,
    /// The real RGB frame.
    pub image: Image,
    /// Estimated depth of the frame (camera-space z, in the reconstruction's units).
    pub depth: FloatMap,
    /// The real mask of the object in this frame.
    pub mask: Mask,
}

/// The alignment views V = {k*-r .. k*+r} of one object, and what identifies the object to a
/// matcher (the frame and mask the asset generator was shown).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AlignViews {
    /// The object's instance id.
    pub object: usize,
    /// k*, as a decoded-video frame index, and its source-video index.
    pub view_frame: usize,
    /// k* in the source video.
    pub view_source_frame: usize,
    /// The object's real mask in k*, the view the asset was generated from.
    pub object_mask: Mask,
    /// Bounding-box diagonal of the asset's canonical mesh (RANSAC thresholds scale with it).
    pub mesh_diagonal: f64,
    /// The views k*-r .. k*+r that exist, in frame order.
    pub views: Vec<AlignViewData>,
}

impl PortData for AlignViews {
    const TYPE: PortType = PortType::AlignViews;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "id": self.object, "view_frame": self.view_frame,
            "frames": self.views.iter().map(|v| v.frame).collect::<Vec<_>>() })
    }

    fn to_value(&self) -> Value {
        let mut skeleton = self.clone();
        let mut bulk = vec![std::mem::take(&mut skeleton.object_mask.data)];
        for v in &mut skeleton.views {
            take_view_bulk(&mut bulk, &mut v.image, &mut v.depth, &mut v.mask);
        }
        encode_split(Self::TYPE, self.summary(), &skeleton, bulk)
    }

    fn from_value(v: &Value, port: &str) -> Result<Self, PortError> {
        Self::from_value_parts(v, port, Parts::ALL)
    }
}

impl AlignViews {
    /// The views with only `parts` of their bulk arrays (the object mask always comes).
    pub fn from_value_parts(v: &Value, port: &str, parts: Parts) -> Result<Self, PortError> {
        let (mut out, bulk) = decode_split::<AlignViews>(
            v,
            Self::TYPE,
            port,
            |s| 1 + 3 * s.views.len(),
            |i| parts.wants(1, i),
        )?;
        let mut bulk = bulk.into_iter();
        out.object_mask.data = bulk.next().unwrap_or_default();
        for view in &mut out.views {
            put_view_bulk(
                &mut bulk,
                port,
                &mut view.image,
                &mut view.depth,
                &mut view.mask,
            )?;
        }
        Ok(out)
    }
}

/// The object rendered in one view.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RenderedView {
    /// Empty when the renders were made without colour.
    pub rgb: Image,
    /// Rendered depth (camera-space z).
    pub depth: FloatMap,
    /// Rendered silhouette.
    pub mask: Mask,
}

/// The object rendered at one pose in every alignment view, in view order.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Renders {
    /// The pose rendered (object to world).
    pub pose: Sim3,
    /// One render per alignment view, in [`AlignViews::views`] order.
    pub views: Vec<RenderedView>,
}

impl PortData for Renders {
    const TYPE: PortType = PortType::Renders;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "views": self.views.len() })
    }

    fn to_value(&self) -> Value {
        let mut skeleton = self.clone();
        let mut bulk = Vec::new();
        for v in &mut skeleton.views {
            take_view_bulk(&mut bulk, &mut v.rgb, &mut v.depth, &mut v.mask);
        }
        encode_split(Self::TYPE, self.summary(), &skeleton, bulk)
    }

    fn from_value(v: &Value, port: &str) -> Result<Self, PortError> {
        Self::from_value_parts(v, port, Parts::ALL)
    }
}

impl Renders {
    /// The renders with only `parts` of their bulk arrays.
    pub fn from_value_parts(v: &Value, port: &str, parts: Parts) -> Result<Self, PortError> {
        let (mut out, bulk) = decode_split::<Renders>(
            v,
            Self::TYPE,
            port,
            |s| 3 * s.views.len(),
            |i| parts.wants(0, i),
        )?;
        let mut bulk = bulk.into_iter();
        for view in &mut out.views {
            put_view_bulk(
                &mut bulk,
                port,
                &mut view.rgb,
                &mut view.depth,
                &mut view.mask,
            )?;
        }
        Ok(out)
    }
}

/// One correspondence: (pixel in the real image, pixel in the rendering, score).
pub type PixelPair = ([f32; 2], [f32; 2], f32);

/// 2D correspondences, one list per alignment view.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ViewMatches(pub Vec<Vec<PixelPair>>);

impl PortData for ViewMatches {
    const TYPE: PortType = PortType::Matches;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "matches": self.0.iter().map(Vec::len).collect::<Vec<_>>() })
    }
}

/// Corresponding 3D points in world space: `src` on the rendered asset, `dst` in the real
/// scene.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct PointPairs {
    /// Points on the rendered asset, world frame.
    pub src: Vec<[f64; 3]>,
    /// The matching points in the real scene (lifted from depth), same order and length.
    pub dst: Vec<[f64; 3]>,
}

impl PortData for PointPairs {
    const TYPE: PortType = PortType::PointPairs;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "pairs": self.src.len() })
    }
}

/// A pose (object -> world).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Pose(pub Sim3);

impl PortData for Pose {
    const TYPE: PortType = PortType::Sim3;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "scale": self.0.scale })
    }
}

impl Pose {
    /// The pose as a value that names the solver that found it (`visual`, `icp`), so that the
    /// object assembled from the kept iterate reports its alignment without a graph switch
    /// saying which solver the scope holds.
    pub fn solved_by(self, solver: &str) -> Value {
        let mut v = self.to_value();
        v.meta["solver"] = serde_json::Value::from(solver);
        v
    }

    /// The solver a pose value names, if a solver wrote it.
    pub fn solver_of(v: &Value) -> Option<&str> {
        v.meta.get("solver").and_then(|s| s.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, seed: u8) -> Image {
        Image {
            width: w,
            height: h,
            channels: 3,
            data: (0..w * h * 3)
                .map(|i| (i as u8).wrapping_mul(seed))
                .collect(),
        }
    }

    fn depth(w: u32, h: u32, seed: f32) -> FloatMap {
        FloatMap {
            width: w,
            height: h,
            data: (0..w * h).map(|i| i as f32 * seed).collect(),
        }
    }

    fn mask(w: u32, h: u32, seed: usize) -> Mask {
        Mask {
            width: w,
            height: h,
            data: (0..(w * h) as usize)
                .map(|i| (i + seed).is_multiple_of(3) as u8)
                .collect(),
        }
    }

    #[test]
    fn views_and_renders_round_trip_through_raw_blobs() {
        let views = AlignViews {
            object: 4,
            view_frame: 10,
            view_source_frame: 20,
            object_mask: mask(5, 4, 1),
            mesh_diagonal: 1.25,
            views: (0..3)
                .map(|k| AlignViewData {
                    frame: 8 + k,
                    source_frame: 16 + 2 * k,
                    camera: Camera {
                        intrinsics: ras_scene::Intrinsics {
                            width: 5,
                            height: 4,
                            fx: 4.0,
                            fy: 4.0,
                            cx: 2.5,
                            cy: 2.0,
                        },
                        world_to_camera: nalgebra::Isometry3::identity(),
                    },
                    image: image(5, 4, k as u8 + 1),
                    depth: depth(5, 4, 0.5 + k as f32),
                    mask: mask(5, 4, k),
                })
                .collect(),
        };
        let v = views.to_value();
        assert_eq!(v.blobs.len(), 1 + 1 + 3 * 3);
        let back = AlignViews::from_value(&v, "views").unwrap();
        assert_eq!(back.object_mask, views.object_mask);
        for (a, b) in back.views.iter().zip(&views.views) {
            assert_eq!((a.frame, a.source_frame), (b.frame, b.source_frame));
            assert_eq!((&a.image, &a.depth, &a.mask), (&b.image, &b.depth, &b.mask));
        }
        // Decoding then encoding is the identity on the wire (cache hashes are stable).
        assert_eq!(back.to_value().encode(), v.encode());
        let renders = Renders {
            pose: Sim3::default(),
            views: (0..2)
                .map(|k| RenderedView {
                    rgb: if k == 0 {
                        Image::default()
                    } else {
                        image(5, 4, 3)
                    },
                    depth: depth(5, 4, 2.0),
                    mask: mask(5, 4, k),
                })
                .collect(),
        };
        let v = renders.to_value();
        let back = Renders::from_value(&v, "renders").unwrap();
        for (a, b) in back.views.iter().zip(&renders.views) {
            assert_eq!((&a.rgb, &a.depth, &a.mask), (&b.rgb, &b.depth, &b.mask));
        }
        // A value with a blob missing is an error, not a short read.
        let mut short = v.clone();
        short.blobs.pop();
        assert!(Renders::from_value(&short, "renders").is_err());
        // A partial decode copies exactly the parts asked for.
        let masks = Parts {
            mask: true,
            ..Parts::default()
        };
        let part = Renders::from_value_parts(&v, "renders", masks).unwrap();
        for (a, b) in part.views.iter().zip(&renders.views) {
            assert_eq!(a.mask, b.mask);
            assert!(a.rgb.data.is_empty() && a.depth.data.is_empty());
            assert_eq!((a.depth.width, a.depth.height), (5, 4));
        }
        let v = views.to_value();
        let depth_only = Parts {
            depth: true,
            ..Parts::default()
        };
        let part = AlignViews::from_value_parts(&v, "views", depth_only).unwrap();
        assert_eq!(part.object_mask, views.object_mask);
        assert_eq!(part.mesh_diagonal, views.mesh_diagonal);
        for (a, b) in part.views.iter().zip(&views.views) {
            assert_eq!(a.depth, b.depth);
            assert_eq!(a.camera.intrinsics, b.camera.intrinsics);
            assert!(a.image.data.is_empty() && a.mask.data.is_empty());
        }
    }
}
