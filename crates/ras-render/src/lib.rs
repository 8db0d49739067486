//! Headless wgpu renderer: RGB, metric depth, instance ids, world normals and masks.
//!
//! Three users drive the design:
//! - the synthetic scene generator renders video frames with ground truth (many views, one
//!   scene): views are batched into one command encoder and read back together;
//! - the alignment loop renders one object at a pose in a handful of views, many times: meshes
//!   are uploaded once ([`Renderer::upload`]) and render targets / readback buffers are reused
//!   between calls;
//! - visual metrics render predicted and ground-truth scenes from the same viewpoints under the
//!   same [`Lighting`], so lighting is simple, fixed-function and documented.
//!
//! # Conventions
//! - Cameras follow `ras_scene` (OpenCV): x right, y down, z forward, pixel centres at +0.5.
//!   The projection is written straight into clip space from (fx, fy, cx, cy), so a world point
//!   lands exactly where [`ras_scene::Camera::project`] says.
//! - Resolution: each camera renders at its own intrinsics' size when
//!   [`RenderOptions::width`]/[`RenderOptions::height`] are 0 or equal to it. When they are set
//!   and differ, the camera's intrinsics are rescaled to that size with
//!   [`ras_scene::Intrinsics::scaled`] (principal point and focal lengths scale with the axes),
//!   which is how metrics render at a lower resolution than the video.
//! - Depth: [`RenderOutput::depth`] is camera-space z in world units (metres for metric
//!   scenes; the pose's similarity scale applies), 0.0 where nothing was hit. It is written as
//!   f32 bits to a 32-bit colour target, so no depth-buffer linearisation is involved. Geometry nearer than
//!   [`RendererConfig::near`] or beyond [`RendererConfig::far`] is clipped.
//! - Colours: mesh vertex colours are linear RGB; textures are sRGB; the background colour is
//!   linear RGB. Shading happens in linear space and is encoded to sRGB on output
//!   ([`RenderOutput::rgb`] is RGB8 sRGB, as a camera would record it).
//! - Texture coordinates follow glTF: uv (0, 0) is the top-left corner of the image (its first
//!   row), u to the right, v down; coordinates outside [0, 1] repeat. Textures are sampled
//!   trilinearly from a mip chain built at upload (box filter in linear light). The texture
//!   is multiplied by the vertex colour (white when the mesh has no colours), as glTF's base
//!   colour factor.
//! - Normals: when `mesh.normals` is empty, flat face normals are computed (right-hand rule);
//!   otherwise the given per-vertex normals are interpolated (smooth). Shading is two-sided:
//!   the normal is flipped to the side the camera sees, so inward-facing room walls and
//!   inconsistently wound assets light correctly. [`RenderOutput::normals`] reports that
//!   camera-facing world-space unit normal.
//! - No back-face culling and no anti-aliasing: ids and depth are exact per pixel centre, and
//!   RGB uses the same coverage, so masks, depth and colour agree pixel for pixel.
//!
//! # Readback
//! On a GPU, copying frames out costs more than rendering them unless it is overlapped and
//! allocation-free: [`Renderer::render_stream`] hands out [`FrameView`]s borrowed from the
//! mapped readback buffers (several batches in flight, encoded on a helper thread), and
//! [`Renderer::render_handles_into`] recycles owned outputs. [`Renderer::render_handles`]
//! builds fresh outputs from the same pipeline; every path returns identical pixels.
//!
//! # Sharing across threads
//! [`Renderer`] is `Send + Sync`: share one behind an `Arc` across a worker pool. Uploads may run
//! concurrently; `render*` calls serialise on an internal mutex that guards the reused render
//! targets and readback buffers (the GPU queue serialises them anyway). Creating one renderer
//! per thread also works but costs a device each (hundreds of ms to start on a GPU).

pub mod demo;
mod device;
mod encode;
mod frame;
mod mesh;
pub mod preview;
mod stream;
mod targets;
mod upload;

use std::collections::HashMap;
use std::num::NonZeroU32;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};

use bytemuck::{Pod, Zeroable};
use nalgebra::Point3;
use ras_scene::{Camera, FloatMap, Image, Intrinsics, Mask, Mesh, Sim3};
use wgpu::util::DeviceExt;

pub use frame::FrameView;
use frame::{padded_row, BatchLayout, MappedBatch, Section};
use mesh::{Vertex, VERTEX_ATTRIBUTES};
use rayon::prelude::*;

const SHADER_COMMON: &str = include_str!("shader.wgsl");
const SHADER_PLAIN: &str = include_str!("shader_plain.wgsl");
const SHADER_MULTIVIEW: &str = include_str!("shader_multiview.wgsl");
/// Length of the view array in shader_multiview.wgsl, and wgpu's own cap on multiview.
const MULTIVIEW_MAX_VIEWS: u32 = 32;
/// Readback size from which `render_handles` copies a batch's frames out in parallel.
const PARALLEL_COPY_BYTES: u64 = 8 << 20;
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Camera z as f32 bits (see shader.wgsl for why integer targets).
const DEPTH_OUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
const ID_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
/// World normal xyz (+ unused w) as f32 bits.
const NORMAL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Uint;
const ZBUF_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Errors from adapter selection, uploads and rendering.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No usable adapter: neither a GPU nor a CPU rasteriser (lavapipe / llvmpipe).
    #[error(
        "no graphics adapter found (backends {backends}; tried: {tried}). Install a CPU \
         Vulkan driver with `apt-get install mesa-vulkan-drivers libvulkan1`, or select a \
         backend with WGPU_BACKEND=vulkan|gl"
    )]
    NoAdapter {
        /// The backends searched (`WGPU_BACKEND` or all).
        backends: String,
        /// The adapters found and why each was passed over.
        tried: String,
    },
    /// Every adapter refused to open a device.
    #[error("could not open a device on {adapter}: {message}")]
    RequestDevice {
        /// The last adapter tried.
        adapter: String,
        /// wgpu's message.
        message: String,
    },
    /// The mesh's attributes are inconsistent.
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    /// The request cannot be rendered (bad id, size, foreign handle, ...).
    #[error("invalid render request: {0}")]
    InvalidRequest(String),
    /// wgpu reported a validation or out-of-memory error.
    #[error("GPU error: {0}")]
    Gpu(String),
    /// Mapping the readback buffer failed.
    #[error("readback failed: {0}")]
    Readback(String),
}

/// An object to draw: a mesh, its object-to-world similarity pose and its instance id.
#[derive(Clone, Copy, Debug)]
pub struct RenderObject<'a> {
    /// The mesh, in its own (object) frame.
    pub mesh: &'a Mesh,
    /// Object -> world.
    pub pose: Sim3,
    /// Instance id written to [`RenderOutput::ids`]; must be > 0 (0 is the background).
    pub id: u32,
}

/// Simple, deterministic lighting shared by every renderer user.
///
/// For a surface of albedo `a` (vertex colour times texture, linear), unit normal `n` (flipped
/// to face the camera) and unit vector `v` from the surface to the camera:
///
/// `colour = clamp(a * (ambient + sun_intensity * max(0, n·l) + headlight * max(0, n·v)), 0, 1)`
///
/// where `l` is `sun_direction` normalised. There are no shadows, no specular term and no
/// fall-off, so two renders of the same geometry from the same view match exactly whichever
/// other objects are in the scene (except where they occlude). Use [`Lighting::unlit`] to get
/// plain albedo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    /// Constant term.
    pub ambient: f32,
    /// Direction from the surface towards the sun, world frame (z up), need not be unit.
    pub sun_direction: [f32; 3],
    /// Strength of the directional light.
    pub sun_intensity: f32,
    /// Strength of a light at the camera centre (lights whatever the camera faces).
    pub headlight: f32,
}

impl Default for Lighting {
    /// Ambient 0.3, a sun from above and slightly to the side at 0.5, headlight 0.25: surfaces
    /// facing up and towards the camera reach about 1.0, walls seen at grazing angles stay
    /// above 0.3 so nothing is black.
    fn default() -> Self {
        Lighting {
            ambient: 0.3,
            sun_direction: [0.3, 0.2, 1.0],
            sun_intensity: 0.5,
            headlight: 0.25,
        }
    }
}

impl Lighting {
    /// Albedo only (ambient 1, no directional terms).
    pub fn unlit() -> Self {
        Lighting {
            ambient: 1.0,
            sun_direction: [0.0, 0.0, 1.0],
            sun_intensity: 0.0,
            headlight: 0.0,
        }
    }
}

/// Per-call options.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Output width; 0 = each camera's intrinsics width (see the crate docs for rescaling).
    pub width: u32,
    /// Output height; 0 = each camera's intrinsics height.
    pub height: u32,
    /// Background colour, linear RGB in [0, 1].
    pub background: [f32; 3],
    /// Shading of the RGB output (depth and ids do not depend on it).
    pub light: Lighting,
    /// Read back RGB (skipping it saves a third of the readback when only depth/ids matter).
    pub want_rgb: bool,
    /// Render and read back world-space normals.
    pub want_normals: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 0,
            height: 0,
            background: [0.0, 0.0, 0.0],
            light: Lighting::default(),
            want_rgb: true,
            want_normals: false,
        }
    }
}

/// What one camera saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderOutput {
    /// RGB8 sRGB; an empty `Image::default()` when `want_rgb` was false.
    pub rgb: Image,
    /// Camera-space z, 0.0 = background.
    pub depth: FloatMap,
    /// Instance id per pixel, row-major, 0 = background.
    pub ids: Vec<u32>,
    /// World-space unit normals per pixel (zero on background) when `want_normals` was set.
    pub normals: Option<Vec<[f32; 3]>>,
}

impl RenderOutput {
    /// Output width, pixels.
    pub fn width(&self) -> u32 {
        self.depth.width
    }

    /// Output height, pixels.
    pub fn height(&self) -> u32 {
        self.depth.height
    }

    /// Binary mask of the pixels whose visible surface belongs to instance `id` (occlusion
    /// included, as a segmenter would see it).
    pub fn mask(&self, id: u32) -> Mask {
        Mask {
            width: self.depth.width,
            height: self.depth.height,
            data: self.ids.iter().map(|&v| (v == id) as u8).collect(),
        }
    }

    /// Mask of every non-background pixel.
    pub fn foreground(&self) -> Mask {
        Mask {
            width: self.depth.width,
            height: self.depth.height,
            data: self.ids.iter().map(|&v| (v != 0) as u8).collect(),
        }
    }
}

/// Renderer-wide settings (fixed for the renderer's lifetime because pipelines and targets
/// are built from them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RendererConfig {
    /// Near clipping distance (camera z, world units). Reversed-Z on a 32-bit float depth
    /// buffer keeps precision even with a small near plane, so the default 0.01 suits both
    /// metric rooms and VGGT's normalised scale.
    pub near: f32,
    /// Far clipping distance.
    pub far: f32,
    /// Upper bound on the readback buffer per batch; views beyond it go to further batches.
    /// Smaller batches overlap rendering and readback more finely: on an H100, 2-4 views of
    /// 518x518 per batch ran ~13% faster than 8-17 (README figures), one view slower again.
    pub readback_budget_bytes: u64,
    /// Readback buffers cycling between the GPU and the CPU (at least 1). With more than one,
    /// batch k is mapped and consumed while later batches render and copy; the renderer keeps
    /// up to this many buffers of `readback_budget_bytes` alive between calls.
    pub readback_buffers: usize,
    /// Draw up to 31 views per render pass with multiview on GPUs that support it, so CPU
    /// encoding costs one set of draws per pass rather than per view. Off by default: on an
    /// H100 the 50-object demo is bound by GPU geometry, not encoding, and multiview was 7%
    /// slower at 518x518 (5% faster at 64x64); it pays off for scenes of many cheap objects.
    /// Results are bit-identical to single-view passes there. Never used on CPU rasterisers:
    /// lavapipe (Mesa 22.3) drops pixels in some layers of multiview passes.
    pub multiview: bool,
}

impl Default for RendererConfig {
    fn default() -> Self {
        RendererConfig {
            near: 0.01,
            far: 1000.0,
            // Measured on an H100 at 518x518 (4 views per batch): batches of 8-16 MiB ran
            // ~13% faster than 32-64 MiB ones, and 3-8 buffers in flight all kept up.
            readback_budget_bytes: 16 << 20,
            readback_buffers: 4,
            multiview: false,
        }
    }
}

/// A mesh resident on the GPU. Cheap to clone; valid only with the renderer that made it.
#[derive(Clone)]
pub struct MeshHandle(Arc<GpuMesh>);

impl std::fmt::Debug for MeshHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshHandle")
            .field("triangles", &(self.0.index_count / 3))
            .field("textured", &self.0.textured)
            .finish()
    }
}

impl MeshHandle {
    /// Triangles uploaded for this mesh.
    pub fn triangle_count(&self) -> u32 {
        self.0.index_count / 3
    }
}

struct GpuMesh {
    renderer_id: u64,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    textured: bool,
    /// Bounding sphere (object frame): centre and radius, for frustum culling.
    bounds: ([f64; 3], f64),
    /// Texture + sampler; the shared white texture for untextured meshes.
    bind_group: wgpu::BindGroup,
    _texture: Option<wgpu::Texture>,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    world_to_cam: [[f32; 4]; 4],
    proj: [f32; 4],
    depth: [f32; 4],
    cam_center: [f32; 4],
    sun: [f32; 4],
    light: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ObjectUniform {
    model: [[f32; 4]; 4],
    normal_mat: [[f32; 4]; 4],
    params: [u32; 4],
}

/// A uniform buffer addressed with dynamic offsets, grown on demand.
struct DynUniform {
    buffer: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    capacity: usize,
}

/// Per-layer views into the array render targets.
struct LayerViews {
    color: wgpu::TextureView,
    depth: wgpu::TextureView,
    ids: wgpu::TextureView,
    zbuf: wgpu::TextureView,
    normals: Option<wgpu::TextureView>,
}

/// Render targets for one resolution: 2D array textures, one layer per view in a batch, so a
/// whole batch is read back with one copy per target.
struct TargetSet {
    layers: u32,
    color: wgpu::Texture,
    depth: wgpu::Texture,
    ids: wgpu::Texture,
    normals: Option<wgpu::Texture>,
    _zbuf: wgpu::Texture,
    views: Vec<LayerViews>,
}

#[derive(Default)]
struct State {
    views: Option<DynUniform>,
    objects: Option<DynUniform>,
    targets: HashMap<(u32, u32), TargetSet>,
    /// Idle readback buffers kept between calls (at most `readback_buffers`).
    readback: Vec<Readback>,
    /// Multiview pipelines by (views per pass, normals): a pipeline's view mask must equal
    /// its pass's, so each pass width needs its own; built on first use.
    mv_pipelines: HashMap<(u32, bool), wgpu::RenderPipeline>,
}

/// A MAP_READ buffer and its size.
struct Readback {
    buffer: wgpu::Buffer,
    capacity: u64,
}

/// Resources of the multiview path (present when the device has `Features::MULTIVIEW`).
struct Multiview {
    /// Views per render pass.
    max_views: u32,
    shader: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    view_layout: wgpu::BindGroupLayout,
}

static NEXT_RENDERER_ID: AtomicU64 = AtomicU64::new(1);

/// Headless renderer owning a wgpu device and queue. See the crate docs for conventions.
pub struct Renderer {
    id: u64,
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    config: RendererConfig,
    pipeline: wgpu::RenderPipeline,
    pipeline_normals: wgpu::RenderPipeline,
    multiview: Option<Multiview>,
    view_layout: wgpu::BindGroupLayout,
    object_layout: wgpu::BindGroupLayout,
    texture_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    white: wgpu::BindGroup,
    uniform_align: u64,
    state: Mutex<State>,
}

fn align_up(v: u64, a: u64) -> u64 {
    v.div_ceil(a) * a
}

fn mat4_f32(m: &nalgebra::Matrix4<f64>) -> [[f32; 4]; 4] {
    // nalgebra and WGSL are both column-major.
    let mut out = [[0.0f32; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = m[(r, c)] as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode::sphere_in_view;
    use crate::upload::bounding_sphere;

    #[test]
    fn culling_keeps_every_object_with_a_vertex_in_view() {
        let scene = demo::indoor_scene(30);
        let mut cams = demo::orbit_cameras(48, 64, 48);
        // Some cameras looking out of the room, so objects also fall behind them.
        cams.extend(demo::orbit_cameras(8, 40, 30).into_iter().map(|mut c| {
            c.world_to_camera =
                nalgebra::Isometry3::rotation(nalgebra::Vector3::z() * 3.0) * c.world_to_camera;
            c
        }));
        let (near, far) = (0.01, 1000.0);
        let (mut kept, mut culled) = (0, 0);
        for (mesh, pose, _) in &scene {
            let bounds = bounding_sphere(&mesh.positions);
            for cam in &cams {
                let k = &cam.intrinsics;
                let seen = mesh.positions.iter().any(|q| {
                    let w = pose.apply(&Point3::new(q[0] as f64, q[1] as f64, q[2] as f64));
                    let c = cam.world_to_camera * w;
                    let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
                    c.z > near
                        && (0.0..=k.width as f64).contains(&u)
                        && (0.0..=k.height as f64).contains(&v)
                });
                let keep = sphere_in_view(bounds, pose, cam, k, near, far);
                assert!(keep || !seen, "a visible object was culled");
                if keep {
                    kept += 1;
                } else {
                    culled += 1;
                }
            }
        }
        // The test means something only if culling happens.
        assert!(culled > kept / 10, "culled {culled} of {}", kept + culled);
    }

    #[test]
    fn renderer_is_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Renderer>();
        assert_send_sync::<MeshHandle>();
    }
}
