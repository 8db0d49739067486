//! `export.previews`: images a person can read at a glance, under `previews/`.
//!
//! - `previews/overview.png`: a 2 × 2 grid of the predicted scene: top left a bird's-eye view
//!   of the whole room (looking down the room frame's −z over every object), then three views
//!   from the video's own cameras, one from each third of the sequence: the one that sees the
//!   most object centres (top right, bottom left, bottom right).
//! - `previews/objects.png`: a contact sheet, one row per object of the scene in scene order:
//!   the chosen view's crop of its frame, the mask of that crop (white on black), and the
//!   generated asset rendered alone from the front-right (its canonical frame: y up, +z front).
//!
//! Tiles are `tile` pixels high; the overview's are as wide as the video's aspect asks.
//! A comparison against a reference scene is not this node's business (`ras eval` writes
//! `eval/overview.png`, the same layout for both scenes).

use ras_engine::{
    Node, NodeContext, NodeError, NodeInputs, NodeManifest, NodeOutputs, ParamKind, PortType,
};
use ras_render::preview::{asset_camera, birds_eye, posed_bounds};
use ras_render::{RenderObject, RenderOptions};
use ras_scene::{Camera, Image, Mesh, Sim3};

use crate::data::{input, input_list, FileSet, Frames, Scene, View};

/// Background of every rendered tile (linear RGB).
const BACKGROUND: [f32; 3] = [0.15, 0.15, 0.18];

/// The `export.previews` node type: `previews/overview.png` and `previews/objects.png` (module docs).
pub struct ExportPreviews(NodeManifest);

impl ExportPreviews {
    /// The node type with its manifest (ports, params), for the registry.
    pub fn new() -> Self {
        ExportPreviews(
            NodeManifest::new("export.previews", "1", "Writes previews/overview.png (bird's-eye view of the room and three views from the video's cameras) and previews/objects.png (per object: chosen view crop, its mask, the generated asset).")
                .input("scene", PortType::Scene, "the scene")
                .optional_input("views", PortType::list_of(PortType::View), "each object's chosen view (for the contact sheet's crop and mask)")
                .optional_input("frames", PortType::Frames, "the decoded video (for the chosen views' crops)")
                .output("files", PortType::Files, "previews/overview.png, previews/objects.png")
                .param("tile", ParamKind::Int { min: Some(32), max: Some(1024) }, Some(serde_json::json!(240)), "tile height in pixels"),
        )
    }
}

impl Default for ExportPreviews {
    fn default() -> Self {
        Self::new()
    }
}

impl Node for ExportPreviews {
    fn manifest(&self) -> &NodeManifest {
        &self.0
    }

    fn run(&self, ctx: &NodeContext<'_>, inputs: &NodeInputs) -> Result<NodeOutputs, NodeError> {
        let scene: Scene = input(inputs, "scene")?;
        let views: Vec<View> = match inputs.get_opt("views") {
            Some(_) => input_list(inputs, "views")?,
            None => Vec::new(),
        };
        let frames: Option<Frames> = match inputs.get_opt("frames") {
            Some(_) => Some(input(inputs, "frames")?),
            None => None,
        };
        let tile = ctx.params.usize("tile")? as u32;
        let mut files = FileSet::new();
        if scene.objects.is_empty() {
            return Ok(NodeOutputs::new().with("files", files.into_value()));
        }
        let r = crate::render::renderer()?;
        let render = |objs: &[RenderObject], cams: &[Camera], w: u32, h: u32| {
            let opts = RenderOptions {
                width: w,
                height: h,
                background: BACKGROUND,
                ..RenderOptions::default()
            };
            r.render(objs, cams, &opts)
                .map(|v| v.into_iter().map(|o| o.rgb).collect::<Vec<Image>>())
                .map_err(|e| NodeError::failed(format!("render: {e}")))
        };

        // Overview: bird's-eye + three of the video's cameras.
        let objs: Vec<RenderObject> = scene
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| RenderObject {
                mesh: &o.mesh,
                pose: o.pose,
                id: i as u32 + 1,
            })
            .collect();
        let aspect = scene
            .cameras
            .first()
            .map(|c| c.intrinsics.width as f64 / c.intrinsics.height.max(1) as f64)
            .unwrap_or(4.0 / 3.0);
        let tw = ((tile as f64 * aspect).round() as u32).max(1);
        let posed: Vec<(&Mesh, Sim3)> = scene.objects.iter().map(|o| (&o.mesh, o.pose)).collect();
        let mut cams = Vec::new();
        if let Some((lo, hi)) = posed_bounds(&posed) {
            cams.push(birds_eye(lo, hi, tw, tile));
        }
        for i in best_views(&scene.cameras, &posed, 3) {
            cams.push(scene.cameras[i]);
        }
        let tiles = render(&objs, &cams, tw, tile)?;
        files.add("previews/overview.png", png(&grid(&tiles, 2, tw, tile))?);

        // Contact sheet: crop | mask | asset, one row per object.
        let mut rows = Vec::new();
        for o in &scene.objects {
            let view = views.iter().find(|v| v.instance == o.id);
            let crop = match (view, &frames) {
                (Some(v), Some(f)) => f
                    .images
                    .get(v.frame)
                    .and_then(|img| crop(img, v.mask.x0, v.mask.y0, v.mask.width, v.mask.height)),
                _ => None,
            };
            let mask = view.map(|v| {
                let m = &v.mask;
                Image {
                    width: m.width,
                    height: m.height,
                    channels: 3,
                    data: m
                        .data
                        .iter()
                        .flat_map(|&b| [if b != 0 { 255u8 } else { 0 }; 3])
                        .collect(),
                }
            });
            let asset = {
                let one = [RenderObject {
                    mesh: &o.mesh,
                    pose: Sim3::identity(),
                    id: 1,
                }];
                match asset_camera(&o.mesh, tile) {
                    Some(cam) => render(&one, &[cam], tile, tile)?.pop(),
                    None => None,
                }
            };
            for t in [crop, mask, asset] {
                rows.push(fit(t.as_ref(), tile));
            }
        }
        files.add("previews/objects.png", png(&grid(&rows, 3, tile, tile))?);
        Ok(NodeOutputs::new().with("files", files.into_value()))
    }
}

fn png(img: &Image) -> Result<Vec<u8>, NodeError> {
    ras_backends::image_util::encode_png(img).map_err(NodeError::failed)
}

/// `k` cameras spread over the sequence: in each of `k` equal parts of it, the first camera
/// that sees the most object centres (so a view of a bare wall is not picked when the same
/// stretch of video has a better one).
pub fn best_views(cameras: &[Camera], objects: &[(&Mesh, Sim3)], k: usize) -> Vec<usize> {
    let centres: Vec<nalgebra::Point3<f64>> = objects
        .iter()
        .filter_map(|o| posed_bounds(std::slice::from_ref(o)))
        .map(|(lo, hi)| {
            nalgebra::Point3::new(
                (lo[0] + hi[0]) / 2.0,
                (lo[1] + hi[1]) / 2.0,
                (lo[2] + hi[2]) / 2.0,
            )
        })
        .collect();
    let seen = |cam: &Camera| {
        let k = &cam.intrinsics;
        centres
            .iter()
            .filter(|p| {
                let q = cam.world_to_camera * *p;
                let (u, v) = (k.fx * q.x / q.z + k.cx, k.fy * q.y / q.z + k.cy);
                q.z > 0.0 && u >= 0.0 && v >= 0.0 && u < k.width as f64 && v < k.height as f64
            })
            .count()
    };
    let n = cameras.len();
    let parts = spread(n, k);
    let mut out = Vec::new();
    for (j, &start) in parts.iter().enumerate() {
        let end = parts.get(j + 1).copied().unwrap_or(n);
        let best = (start..end).fold(start, |b, i| {
            if seen(&cameras[i]) > seen(&cameras[b]) {
                i
            } else {
                b
            }
        });
        out.push(best);
    }
    out
}

/// `k` indices spread over `0..n` (fewer when `n < k`).
pub fn spread(n: usize, k: usize) -> Vec<usize> {
    let k = k.min(n);
    let mut v: Vec<usize> = (0..k).map(|i| i * n / k).collect();
    v.dedup();
    v
}

/// The `w` × `h` region at (`x0`, `y0`) of an image, as RGB.
fn crop(img: &Image, x0: u32, y0: u32, w: u32, h: u32) -> Option<Image> {
    if w == 0 || h == 0 || x0 + w > img.width || y0 + h > img.height {
        return None;
    }
    let ch = img.channels as usize;
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            let i = ((y * img.width + x) as usize) * ch;
            let px = img.data.get(i..i + ch)?;
            match ch {
                1 | 2 => data.extend_from_slice(&[px[0]; 3]),
                _ => data.extend_from_slice(&px[..3]),
            }
        }
    }
    Some(Image {
        width: w,
        height: h,
        channels: 3,
        data,
    })
}

/// `img` scaled (nearest neighbour) to fit a `size` × `size` tile, centred on the background;
/// a missing image is a plain background tile.
fn fit(img: Option<&Image>, size: u32) -> Image {
    let bg = BACKGROUND.map(|v| (v * 255.0).round() as u8);
    let mut out = Image {
        width: size,
        height: size,
        channels: 3,
        data: bg.repeat((size * size) as usize),
    };
    let Some(img) = img.filter(|i| i.width > 0 && i.height > 0 && i.channels >= 3) else {
        return out;
    };
    let s = (size as f64 / img.width as f64).min(size as f64 / img.height as f64);
    let (w, h) = (
        ((img.width as f64 * s).round() as u32).clamp(1, size),
        ((img.height as f64 * s).round() as u32).clamp(1, size),
    );
    let (ox, oy) = ((size - w) / 2, (size - h) / 2);
    let ch = img.channels as usize;
    for y in 0..h {
        let sy = ((y as f64 + 0.5) / s).floor().min(img.height as f64 - 1.0) as u32;
        for x in 0..w {
            let sx = ((x as f64 + 0.5) / s).floor().min(img.width as f64 - 1.0) as u32;
            let si = ((sy * img.width + sx) as usize) * ch;
            let di = (((oy + y) * size + ox + x) as usize) * 3;
            out.data[di..di + 3].copy_from_slice(&img.data[si..si + 3]);
        }
    }
    out
}

/// Tiles (each `w` × `h`, RGB) laid out row-major, `cols` per row, with a 2-pixel gap.
fn grid(tiles: &[Image], cols: u32, w: u32, h: u32) -> Image {
    const GAP: u32 = 2;
    let n = tiles.len().max(1) as u32;
    let rows = n.div_ceil(cols);
    let (gw, gh) = (cols * w + (cols + 1) * GAP, rows * h + (rows + 1) * GAP);
    let mut out = Image {
        width: gw,
        height: gh,
        channels: 3,
        data: vec![255u8; (gw * gh * 3) as usize],
    };
    for (i, t) in tiles.iter().enumerate() {
        let (c, r) = (i as u32 % cols, i as u32 / cols);
        let (ox, oy) = (GAP + c * (w + GAP), GAP + r * (h + GAP));
        let tc = t.channels as usize;
        for y in 0..h.min(t.height) {
            for x in 0..w.min(t.width) {
                let si = ((y * t.width + x) as usize) * tc;
                let di = (((oy + y) * gw + ox + x) as usize) * 3;
                if tc >= 3 {
                    out.data[di..di + 3].copy_from_slice(&t.data[si..si + 3]);
                } else {
                    out.data[di..di + 3].copy_from_slice(&[t.data[si]; 3]);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_fit_and_lay_out() {
        let img = Image {
            width: 4,
            height: 2,
            channels: 3,
            data: vec![200u8; 24],
        };
        let t = fit(Some(&img), 8);
        assert_eq!((t.width, t.height), (8, 8));
        // Scaled to 8 × 4, centred: rows 2..6 are the image, the rest background.
        assert_eq!(t.data[(3 * 8 + 4) * 3], 200);
        assert_ne!(t.data[0], 200);
        let g = grid(&[t.clone(), t.clone(), t], 2, 8, 8);
        assert_eq!((g.width, g.height), (2 * 8 + 3 * 2, 2 * 8 + 3 * 2));
        assert_eq!(spread(10, 3), vec![0, 3, 6]);
        assert_eq!(spread(2, 3), vec![0, 1]);
    }
}
