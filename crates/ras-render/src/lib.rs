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
mod frame;
mod mesh;
pub mod preview;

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
    NoAdapter { backends: String, tried: String },
    /// Every adapter refused to open a device.
    #[error("could not open a device on {adapter}: {message}")]
    RequestDevice { adapter: String, message: String },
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
    pub fn width(&self) -> u32 {
        self.depth.width
    }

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

/// The forward pipeline; `multiview_mask` selects the multiview shader's layer count.
fn create_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    shader: &wgpu::ShaderModule,
    normals: bool,
    multiview_mask: Option<NonZeroU32>,
) -> wgpu::RenderPipeline {
    let target = |format| {
        Some(wgpu::ColorTargetState {
            format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })
    };
    let plain = [
        target(COLOR_FORMAT),
        target(DEPTH_OUT_FORMAT),
        target(ID_FORMAT),
    ];
    let with_normals = [
        target(COLOR_FORMAT),
        target(DEPTH_OUT_FORMAT),
        target(ID_FORMAT),
        target(NORMAL_FORMAT),
    ];
    let (entry, targets): (&str, &[_]) = if normals {
        ("fs_main_normals", &with_normals)
    } else {
        ("fs_main", &plain)
    };
    let vertex_buffers = [Some(wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<Vertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &VERTEX_ATTRIBUTES,
    })];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(entry),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &vertex_buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: ZBUF_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Greater),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            targets,
        }),
        multiview_mask,
        cache: None,
    })
}

/// Mask of the first `views` layers.
fn layer_mask(views: u32) -> Option<NonZeroU32> {
    NonZeroU32::new(u32::MAX >> (32 - views.clamp(1, 32)))
}

fn adapter_score(info: &wgpu::AdapterInfo) -> i32 {
    let ty = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 4,
        wgpu::DeviceType::IntegratedGpu => 3,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 1,
        wgpu::DeviceType::Other => 0,
    };
    // Vulkan first: lavapipe is much faster than GL llvmpipe, and GPUs are best served by it.
    ty * 2 + (info.backend == wgpu::Backend::Vulkan) as i32
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    format!(
        "{} ({:?}, {:?}, driver {} {})",
        info.name, info.backend, info.device_type, info.driver, info.driver_info
    )
}

impl Renderer {
    /// Opens the best adapter with default [`RendererConfig`].
    ///
    /// Preference: discrete GPU, integrated, virtual, then CPU rasterisers (lavapipe before
    /// llvmpipe); Vulkan before GL at equal rank. `WGPU_BACKEND=vulkan|gl|...` restricts the
    /// backends and `RAS_RENDER_ADAPTER=<substring>` picks adapters whose name contains it.
    pub fn new() -> Result<Renderer, RenderError> {
        Self::with_config(RendererConfig::default())
    }

    pub fn with_config(config: RendererConfig) -> Result<Renderer, RenderError> {
        if config.readback_buffers == 0 {
            return Err(RenderError::InvalidRequest(
                "readback_buffers must be at least 1".into(),
            ));
        }
        if !(config.near > 0.0 && config.far > config.near) {
            return Err(RenderError::InvalidRequest(format!(
                "clip planes need 0 < near < far, got near {} far {}",
                config.near, config.far
            )));
        }
        let backends = wgpu::Backends::from_env().unwrap_or(
            wgpu::Backends::VULKAN
                | wgpu::Backends::GL
                | wgpu::Backends::METAL
                | wgpu::Backends::DX12,
        );
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        desc.flags = wgpu::InstanceFlags::empty().with_env();
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        let tried = adapters
            .iter()
            .map(|a| describe(&a.get_info()))
            .collect::<Vec<_>>()
            .join("; ");
        if let Ok(want) = std::env::var("RAS_RENDER_ADAPTER") {
            let want = want.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&want));
        }
        adapters.sort_by_key(|a| -adapter_score(&a.get_info()));
        let mut last_err = None;
        for adapter in adapters {
            let info = adapter.get_info();
            // Not on CPU rasterisers (see RendererConfig::multiview).
            let multiview = config.multiview
                && info.device_type != wgpu::DeviceType::Cpu
                && adapter.features().contains(wgpu::Features::MULTIVIEW)
                && adapter.limits().max_multiview_view_count >= 2;
            let device_desc = wgpu::DeviceDescriptor {
                label: Some("ras-render"),
                required_features: if multiview {
                    wgpu::Features::MULTIVIEW
                } else {
                    wgpu::Features::empty()
                },
                required_limits: adapter.limits(),
                ..Default::default()
            };
            match pollster::block_on(adapter.request_device(&device_desc)) {
                Ok((device, queue)) => return Self::build(device, queue, info, config),
                Err(e) => {
                    last_err = Some(RenderError::RequestDevice {
                        adapter: describe(&info),
                        message: e.to_string(),
                    })
                }
            }
        }
        Err(last_err.unwrap_or(RenderError::NoAdapter {
            backends: format!("{backends:?}"),
            tried: if tried.is_empty() {
                "none".into()
            } else {
                tried
            },
        }))
    }

    fn build(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: wgpu::AdapterInfo,
        config: RendererConfig,
    ) -> Result<Renderer, RenderError> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("ras-render shader"),
            source: wgpu::ShaderSource::Wgsl(format!("{SHADER_COMMON}\n{SHADER_PLAIN}").into()),
        });
        let dyn_uniform_layout = |label, size: usize| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &[wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: true,
                        min_binding_size: wgpu::BufferSize::new(size as u64),
                    },
                    count: None,
                }],
            })
        };
        let view_layout = dyn_uniform_layout("view", std::mem::size_of::<ViewUniform>());
        let object_layout = dyn_uniform_layout("object", std::mem::size_of::<ObjectUniform>());
        let texture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("albedo"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("ras-render"),
            bind_group_layouts: &[
                Some(&view_layout),
                Some(&object_layout),
                Some(&texture_layout),
            ],
            immediate_size: 0,
        });
        let pipeline = create_pipeline(&device, &layout, &shader, false, None);
        let pipeline_normals = create_pipeline(&device, &layout, &shader, true, None);
        let multiview = device
            .features()
            .contains(wgpu::Features::MULTIVIEW)
            .then(|| {
                let view_layout = dyn_uniform_layout(
                    "views (multiview)",
                    std::mem::size_of::<ViewUniform>() * MULTIVIEW_MAX_VIEWS as usize,
                );
                let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("ras-render multiview"),
                    bind_group_layouts: &[
                        Some(&view_layout),
                        Some(&object_layout),
                        Some(&texture_layout),
                    ],
                    immediate_size: 0,
                });
                let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("ras-render multiview shader"),
                    source: wgpu::ShaderSource::Wgsl(
                        format!("{SHADER_COMMON}\n{SHADER_MULTIVIEW}").into(),
                    ),
                });
                Multiview {
                    // 31, not 32: wgpu 30 validates masks with `mask + 1` and `1 << views` in
                    // u32, which overflow (and reject the pipeline) for a 32-view mask.
                    max_views: device
                        .limits()
                        .max_multiview_view_count
                        .min(MULTIVIEW_MAX_VIEWS - 1),
                    shader,
                    layout,
                    view_layout,
                }
            });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("albedo"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            address_mode_w: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let white_tex = device.create_texture_with_data(
            &queue,
            &wgpu::TextureDescriptor {
                label: Some("white"),
                size: wgpu::Extent3d {
                    width: 1,
                    height: 1,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: COLOR_FORMAT,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &[255, 255, 255, 255],
        );
        let white = Self::texture_bind_group(&device, &texture_layout, &sampler, &white_tex);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(format!("building pipelines: {e}")));
        }
        let uniform_align = device.limits().min_uniform_buffer_offset_alignment.max(256) as u64;
        Ok(Renderer {
            id: NEXT_RENDERER_ID.fetch_add(1, Ordering::Relaxed),
            device,
            queue,
            info,
            config,
            pipeline,
            pipeline_normals,
            multiview,
            view_layout,
            object_layout,
            texture_layout,
            sampler,
            white,
            uniform_align,
            state: Mutex::new(State::default()),
        })
    }

    fn texture_bind_group(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        sampler: &wgpu::Sampler,
        texture: &wgpu::Texture,
    ) -> wgpu::BindGroup {
        let view = texture.create_view(&Default::default());
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("albedo"),
            layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(sampler),
                },
            ],
        })
    }

    /// Human-readable adapter description: name, backend, device type, driver.
    pub fn adapter_info(&self) -> String {
        describe(&self.info)
    }

    /// True when rendering runs on a CPU rasteriser (lavapipe / llvmpipe).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    pub fn config(&self) -> &RendererConfig {
        &self.config
    }

    /// Views drawn per render pass: up to 31 when multiview is in use, else 1.
    pub fn views_per_pass(&self) -> u32 {
        self.multiview.as_ref().map_or(1, |m| m.max_views)
    }

    /// Uploads a mesh (vertices, indices, texture) once; the handle can be drawn any number of
    /// times, from any thread, without re-uploading.
    pub fn upload(&self, mesh: &Mesh) -> Result<MeshHandle, RenderError> {
        let prepared = mesh::prepare(mesh)?;
        let texture_rgba = mesh.texture.as_ref().map(mesh::to_rgba8).transpose()?;
        let max_dim = self.device.limits().max_texture_dimension_2d;
        if let Some(t) = &mesh.texture {
            if t.width > max_dim || t.height > max_dim {
                return Err(RenderError::InvalidMesh(format!(
                    "texture {}x{} exceeds the adapter's limit {max_dim}",
                    t.width, t.height
                )));
            }
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        // Empty meshes still get a (one-element) buffer so handles are uniform; they draw nothing.
        let placeholder = Vertex::zeroed();
        let vertex_bytes: &[u8] = if prepared.vertices.is_empty() {
            bytemuck::bytes_of(&placeholder)
        } else {
            bytemuck::cast_slice(&prepared.vertices)
        };
        let index_bytes: &[u8] = if prepared.indices.is_empty() {
            &[0; 4]
        } else {
            bytemuck::cast_slice(&prepared.indices)
        };
        let vertices = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("mesh vertices"),
                contents: vertex_bytes,
                usage: wgpu::BufferUsages::VERTEX,
            });
        let indices = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("mesh indices"),
                contents: index_bytes,
                usage: wgpu::BufferUsages::INDEX,
            });
        let (texture, bind_group) = match (&mesh.texture, texture_rgba) {
            (Some(img), Some(rgba)) => {
                let levels = mesh::mip_chain(rgba, img.width, img.height);
                let tex = self.device.create_texture(&wgpu::TextureDescriptor {
                    label: Some("mesh texture"),
                    size: wgpu::Extent3d {
                        width: img.width,
                        height: img.height,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: levels.len() as u32,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: COLOR_FORMAT,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                    view_formats: &[],
                });
                for (level, (w, h, data)) in levels.iter().enumerate() {
                    self.queue.write_texture(
                        wgpu::TexelCopyTextureInfo {
                            texture: &tex,
                            mip_level: level as u32,
                            origin: wgpu::Origin3d::ZERO,
                            aspect: wgpu::TextureAspect::All,
                        },
                        data,
                        wgpu::TexelCopyBufferLayout {
                            offset: 0,
                            bytes_per_row: Some(w * 4),
                            rows_per_image: Some(*h),
                        },
                        wgpu::Extent3d {
                            width: *w,
                            height: *h,
                            depth_or_array_layers: 1,
                        },
                    );
                }
                let bg = Self::texture_bind_group(
                    &self.device,
                    &self.texture_layout,
                    &self.sampler,
                    &tex,
                );
                (Some(tex), bg)
            }
            _ => (None, self.white.clone()),
        };
        if let Some(e) = pollster::block_on(oom.pop()) {
            return Err(RenderError::Gpu(format!("uploading mesh: {e}")));
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(format!("uploading mesh: {e}")));
        }
        Ok(MeshHandle(Arc::new(GpuMesh {
            renderer_id: self.id,
            vertices,
            indices,
            index_count: prepared.indices.len() as u32,
            textured: texture.is_some(),
            bounds: bounding_sphere(&mesh.positions),
            bind_group,
            _texture: texture,
        })))
    }

    /// Renders `objects` from every camera. Meshes are uploaded for this call only; use
    /// [`Renderer::upload`] + [`Renderer::render_handles`] when the same meshes are drawn again.
    pub fn render(
        &self,
        objects: &[RenderObject],
        cameras: &[Camera],
        opts: &RenderOptions,
    ) -> Result<Vec<RenderOutput>, RenderError> {
        let handles = objects
            .iter()
            .map(|o| Ok((self.upload(o.mesh)?, o.pose, o.id)))
            .collect::<Result<Vec<_>, RenderError>>()?;
        self.render_handles(&handles, cameras, opts)
    }

    /// Renders uploaded meshes `(handle, object->world pose, id)` from every camera, returning
    /// one output per camera in order. Views are batched: one command encoder, one submission
    /// and one readback per batch of same-sized views (bounded by
    /// [`RendererConfig::readback_budget_bytes`]).
    pub fn render_handles(
        &self,
        objects: &[(MeshHandle, Sim3, u32)],
        cameras: &[Camera],
        opts: &RenderOptions,
    ) -> Result<Vec<RenderOutput>, RenderError> {
        let mut outputs = Vec::new();
        self.render_handles_into(objects, cameras, opts, &mut outputs)?;
        Ok(outputs)
    }

    /// As [`Renderer::render_handles`], but writes into `outputs` (resized to one per camera),
    /// reusing the allocations of the outputs already there: a caller rendering the same
    /// shape of request repeatedly (video chunks, an optimisation loop) then allocates
    /// nothing per frame (on an H100 this ran ~7% faster than fresh outputs). Frames of
    /// sizeable batches are copied out in parallel on the rayon pool, because one core
    /// cannot keep up with the GPU. On error `outputs` holds partial data.
    pub fn render_handles_into(
        &self,
        objects: &[(MeshHandle, Sim3, u32)],
        cameras: &[Camera],
        opts: &RenderOptions,
        outputs: &mut Vec<RenderOutput>,
    ) -> Result<(), RenderError> {
        outputs.truncate(cameras.len());
        outputs.resize_with(cameras.len(), RenderOutput::default);
        self.run(objects, cameras, opts, &mut |batch: &MappedBatch| {
            let n = batch.layout.layers as usize;
            let outs = &mut outputs[batch.first..batch.first + n];
            // Waking the pool costs more than copying a few small frames (the alignment
            // loop's shape), so only sizeable batches go parallel.
            if batch.layout.total >= PARALLEL_COPY_BYTES {
                outs.par_iter_mut()
                    .enumerate()
                    .for_each(|(i, out)| batch.frame(i as u32).write_into(out));
            } else {
                for (i, out) in outs.iter_mut().enumerate() {
                    batch.frame(i as u32).write_into(out);
                }
            }
        })
    }

    /// Renders like [`Renderer::render_handles`] but hands each frame to `f` as a borrowed
    /// [`FrameView`] of the mapped readback memory, in camera order, on the calling thread,
    /// instead of building owned outputs. This is the fastest path: nothing is allocated or
    /// converted per frame, and encoding runs on a helper thread while `f` consumes earlier
    /// batches. `f` must not call back into this renderer (its state is locked meanwhile).
    /// On error, frames already delivered may come from a failed submission.
    pub fn render_stream<F>(
        &self,
        objects: &[(MeshHandle, Sim3, u32)],
        cameras: &[Camera],
        opts: &RenderOptions,
        mut f: F,
    ) -> Result<(), RenderError>
    where
        F: FnMut(usize, &FrameView<'_>),
    {
        self.run(objects, cameras, opts, &mut |batch: &MappedBatch| {
            for i in 0..batch.layout.layers {
                f(batch.first + i as usize, &batch.frame(i));
            }
        })
    }

    /// As [`Renderer::render_stream`], but the frames of each batch are handed to `f` in
    /// parallel on the rayon pool (any order, any thread), for consumers whose per-frame work
    /// (encoding, reductions) would otherwise bound the frame rate on one core.
    pub fn render_stream_par<F>(
        &self,
        objects: &[(MeshHandle, Sim3, u32)],
        cameras: &[Camera],
        opts: &RenderOptions,
        f: F,
    ) -> Result<(), RenderError>
    where
        F: Fn(usize, &FrameView<'_>) + Sync,
    {
        self.run(objects, cameras, opts, &mut |batch: &MappedBatch| {
            (0..batch.layout.layers)
                .into_par_iter()
                .for_each(|i| f(batch.first + i as usize, &batch.frame(i)));
        })
    }

    /// Validates a request, then renders it batch by batch under the state lock, calling
    /// `consume` on the calling thread with each mapped batch.
    fn run(
        &self,
        objects: &[(MeshHandle, Sim3, u32)],
        cameras: &[Camera],
        opts: &RenderOptions,
        consume: &mut dyn FnMut(&MappedBatch),
    ) -> Result<(), RenderError> {
        for (i, (h, pose, id)) in objects.iter().enumerate() {
            if *id == 0 {
                return Err(RenderError::InvalidRequest(format!(
                    "object {i} has id 0, which is reserved for the background"
                )));
            }
            if h.0.renderer_id != self.id {
                return Err(RenderError::InvalidRequest(format!(
                    "object {i}'s mesh handle was uploaded by another Renderer"
                )));
            }
            if !(pose.scale.is_finite() && pose.scale > 0.0) {
                return Err(RenderError::InvalidRequest(format!(
                    "object {i} has non-positive or non-finite scale {}",
                    pose.scale
                )));
            }
        }
        if (opts.width == 0) != (opts.height == 0) {
            return Err(RenderError::InvalidRequest(format!(
                "width and height must both be 0 or both be set, got {}x{}",
                opts.width, opts.height
            )));
        }
        let max_dim = self.device.limits().max_texture_dimension_2d;
        let intrinsics = cameras
            .iter()
            .map(|c| {
                let k = c.intrinsics;
                let k = if opts.width == 0 || (k.width == opts.width && k.height == opts.height) {
                    k
                } else {
                    k.scaled(opts.width, opts.height)
                };
                if k.width == 0 || k.height == 0 || k.width > max_dim || k.height > max_dim {
                    return Err(RenderError::InvalidRequest(format!(
                        "cannot render {}x{} (adapter limit {max_dim})",
                        k.width, k.height
                    )));
                }
                Ok(k)
            })
            .collect::<Result<Vec<_>, _>>()?;

        // A poisoned lock only means another render panicked; the state is plain caches.
        let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let result = self.render_locked(&mut state, objects, cameras, &intrinsics, opts, consume);
        let oom_err = pollster::block_on(oom.pop());
        let val_err = pollster::block_on(scope.pop());
        let result = match oom_err.or(val_err) {
            Some(e) => Err(RenderError::Gpu(e.to_string())),
            None => result,
        };
        if result.is_err() {
            // Targets may be half-built; start afresh next time.
            *state = State::default();
        }
        result
    }

    fn render_locked(
        &self,
        state: &mut State,
        objects: &[(MeshHandle, Sim3, u32)],
        cameras: &[Camera],
        intrinsics: &[Intrinsics],
        opts: &RenderOptions,
        consume: &mut dyn FnMut(&MappedBatch),
    ) -> Result<(), RenderError> {
        // Object uniforms are shared by every batch of this call.
        let object_data: Vec<ObjectUniform> = objects
            .iter()
            .map(|(_, pose, id)| ObjectUniform {
                model: mat4_f32(&pose.to_matrix()),
                normal_mat: mat4_f32(&pose.rotation.to_homogeneous()),
                params: [*id, 0, 0, 0],
            })
            .collect();
        let stride = self.uniform_align as usize;
        self.write_dyn(
            &mut state.objects,
            &self.object_layout,
            "objects",
            stride,
            std::mem::size_of::<ObjectUniform>(),
            &pack_strided(&object_data, stride),
        );

        let max_layers = self.device.limits().max_texture_array_layers.clamp(1, 256) as usize;
        let mut ranges = Vec::new();
        let mut start = 0;
        while start < cameras.len() {
            let (w, h) = (intrinsics[start].width, intrinsics[start].height);
            let per_view = BatchLayout::bytes_per_view(w, h, opts.want_rgb, opts.want_normals);
            let budget = (self.config.readback_budget_bytes / per_view.max(1)).max(1) as usize;
            let limit = budget.min(max_layers);
            let mut end = start + 1;
            while end < cameras.len()
                && end - start < limit
                && intrinsics[end].width == w
                && intrinsics[end].height == h
            {
                end += 1;
            }
            ranges.push(start..end);
            start = end;
        }

        // Readback slots: empty ones (allocated on first use) up to the configured count,
        // then idle buffers from earlier calls, which `pop` hands out first so a workload
        // that needs one buffer keeps one. Whoever holds a slot may fill it.
        let slots = self.config.readback_buffers.max(1);
        let idle = std::mem::take(&mut state.readback);
        let idle = idle.into_iter().take(slots).map(Some);
        let mut free: Vec<Option<Readback>> = Vec::with_capacity(slots);
        free.resize_with(slots - idle.len(), || None);
        free.extend(idle);

        let req = Request {
            objects,
            cameras,
            intrinsics,
            opts,
        };
        if ranges.len() == 1 {
            // One batch (the alignment loop's shape): no helper thread, whose start-up would
            // cost more than the overlap gains.
            let r = ranges[0].clone();
            let slot = free.pop().flatten();
            let p = self.encode_batch(state, slot, r.start, &req.slice(r))?;
            let (readback, result) = self.finish_batch(p, consume);
            state.readback = free.into_iter().flatten().chain(readback).collect();
            return result;
        }

        // Several batches: a helper thread encodes and submits them while this thread waits
        // for each mapping and consumes it, so encoding (CPU), rendering and copying (GPU)
        // and consumption (CPU) overlap; up to `slots` batches are in flight.
        let req = &req;
        let (result, idle) = std::thread::scope(|s| {
            let state = &mut *state;
            let (batch_tx, batch_rx) =
                mpsc::sync_channel::<Result<PendingBatch, RenderError>>(slots);
            let (slot_tx, slot_rx) = mpsc::channel::<Option<Readback>>();
            let encoder = s.spawn(move || {
                // Error scopes are per thread: this one catches what the encoding raises.
                let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
                let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
                let mut free = free;
                for r in ranges {
                    let slot = match free.pop() {
                        Some(slot) => slot,
                        None => match slot_rx.recv() {
                            Ok(slot) => slot,
                            Err(_) => break, // the consumer stopped
                        },
                    };
                    let p = self.encode_batch(state, slot, r.start, &req.slice(r));
                    let failed = p.is_err();
                    if batch_tx.send(p).is_err() || failed {
                        break;
                    }
                }
                drop(batch_tx);
                let oom_err = pollster::block_on(oom.pop());
                let val_err = pollster::block_on(scope.pop());
                let gpu_err = oom_err.or(val_err).map(|e| RenderError::Gpu(e.to_string()));
                (free, slot_rx, gpu_err)
            });
            let mut result = Ok(());
            for msg in batch_rx.iter() {
                let (readback, r) = match msg {
                    Ok(p) => self.finish_batch(p, consume),
                    Err(e) => (None, Err(e)),
                };
                // The encoder may be blocked waiting for a slot; an empty one also unblocks it.
                let _ = slot_tx.send(readback);
                if let Err(e) = r {
                    result = Err(e);
                    break;
                }
            }
            // Dropping the receiver releases an encoder blocked on a full channel.
            drop(batch_rx);
            drop(slot_tx);
            let (free, slot_rx, gpu_err) = match encoder.join() {
                Ok(v) => v,
                Err(panic) => std::panic::resume_unwind(panic),
            };
            // A validation error while encoding is the cause; a failed wait is its symptom.
            if let Some(e) = gpu_err {
                result = Err(e);
            }
            let idle: Vec<Readback> = free
                .into_iter()
                .chain(slot_rx.try_iter())
                .flatten()
                .collect();
            (result, idle)
        });
        state.readback = idle;
        result
    }

    /// Writes `bytes` (items laid out `stride` apart) into a dynamic-offset uniform buffer,
    /// growing it (and its bind group) geometrically so steady-state calls allocate nothing.
    fn write_dyn(
        &self,
        slot: &mut Option<DynUniform>,
        layout: &wgpu::BindGroupLayout,
        label: &str,
        stride: usize,
        binding_size: usize,
        bytes: &[u8],
    ) {
        let needed = (bytes.len() / stride).max(1);
        if slot.as_ref().is_none_or(|d| d.capacity < needed) {
            let capacity = needed.next_power_of_two().max(8);
            let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (capacity * stride) as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &buffer,
                        offset: 0,
                        size: wgpu::BufferSize::new(binding_size as u64),
                    }),
                }],
            });
            *slot = Some(DynUniform {
                buffer,
                bind_group,
                capacity,
            });
        }
        if let (Some(d), false) = (slot, bytes.is_empty()) {
            self.queue.write_buffer(&d.buffer, 0, bytes);
        }
    }

    /// The multiview pipeline for passes of `views` layers, built on first use.
    fn mv_pipeline<'s>(
        &self,
        cache: &'s mut HashMap<(u32, bool), wgpu::RenderPipeline>,
        mv: &Multiview,
        views: u32,
        normals: bool,
    ) -> &'s wgpu::RenderPipeline {
        cache.entry((views, normals)).or_insert_with(|| {
            create_pipeline(
                &self.device,
                &mv.layout,
                &mv.shader,
                normals,
                layer_mask(views),
            )
        })
    }

    fn ensure_targets<'s>(
        &self,
        targets: &'s mut HashMap<(u32, u32), TargetSet>,
        w: u32,
        h: u32,
        layers: u32,
        normals: bool,
    ) -> &'s TargetSet {
        let key = (w, h);
        let fits = targets
            .get(&key)
            .is_some_and(|t| t.layers >= layers && (!normals || t.normals.is_some()));
        if !fits {
            // Keep the cache small: a handful of resolutions is the realistic working set.
            if targets.len() >= 4 {
                targets.clear();
            }
            let layers = layers.max(targets.get(&key).map_or(0, |t| t.layers));
            let normals = normals || targets.get(&key).is_some_and(|t| t.normals.is_some());
            let size = wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: layers,
            };
            let make = |label, format, extra: wgpu::TextureUsages| {
                self.device.create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size,
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT | extra,
                    view_formats: &[],
                })
            };
            let src = wgpu::TextureUsages::COPY_SRC;
            let color = make("rgb", COLOR_FORMAT, src);
            let depth = make("depth", DEPTH_OUT_FORMAT, src);
            let ids = make("ids", ID_FORMAT, src);
            let normal_tex = normals.then(|| make("normals", NORMAL_FORMAT, src));
            let zbuf = make("zbuf", ZBUF_FORMAT, wgpu::TextureUsages::empty());
            let layer_view = |t: &wgpu::Texture, layer: u32| {
                t.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: layer,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            };
            let views = (0..layers)
                .map(|l| LayerViews {
                    color: layer_view(&color, l),
                    depth: layer_view(&depth, l),
                    ids: layer_view(&ids, l),
                    zbuf: layer_view(&zbuf, l),
                    normals: normal_tex.as_ref().map(|t| layer_view(t, l)),
                })
                .collect();
            targets.insert(
                key,
                TargetSet {
                    layers,
                    color,
                    depth,
                    ids,
                    normals: normal_tex,
                    _zbuf: zbuf,
                    views,
                },
            );
        }
        &targets[&key]
    }

    /// Encodes one batch (render passes into the layers of the array targets, then one copy
    /// per target into the slot's readback buffer), submits it and requests the map.
    fn encode_batch(
        &self,
        state: &mut State,
        slot: Option<Readback>,
        first: usize,
        req: &Request,
    ) -> Result<PendingBatch, RenderError> {
        let (objects, cameras, intrinsics, opts) =
            (req.objects, req.cameras, req.intrinsics, req.opts);
        let n = cameras.len() as u32;
        let (w, h) = (intrinsics[0].width, intrinsics[0].height);
        let (near, far) = (self.config.near as f64, self.config.far as f64);
        let sun = {
            let d = opts.light.sun_direction;
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if len > 0.0 {
                [d[0] / len, d[1] / len, d[2] / len, opts.light.sun_intensity]
            } else {
                [0.0, 0.0, 1.0, 0.0]
            }
        };
        let view_data: Vec<ViewUniform> = cameras
            .iter()
            .zip(intrinsics)
            .map(|(cam, k)| {
                let c: Point3<f64> = cam.center();
                let (wf, hf) = (k.width as f64, k.height as f64);
                ViewUniform {
                    world_to_cam: mat4_f32(&cam.world_to_camera.to_homogeneous()),
                    proj: [
                        (2.0 * k.fx / wf) as f32,
                        (2.0 * k.cx / wf - 1.0) as f32,
                        (-2.0 * k.fy / hf) as f32,
                        (1.0 - 2.0 * k.cy / hf) as f32,
                    ],
                    // Reversed Z: ndc = a + b / z maps near -> 1, far -> 0.
                    depth: [
                        (-near / (far - near)) as f32,
                        (near * far / (far - near)) as f32,
                        0.0,
                        0.0,
                    ],
                    cam_center: [c.x as f32, c.y as f32, c.z as f32, 1.0],
                    sun,
                    light: [opts.light.ambient, opts.light.headlight, 0.0, 0.0],
                }
            })
            .collect();

        // Passes: (first layer, layers). Without multiview every pass draws one view.
        let per_pass = self.multiview.as_ref().map_or(1, |m| m.max_views);
        let passes: Vec<(u32, u32)> = (0..n)
            .step_by(per_pass as usize)
            .map(|b| (b, per_pass.min(n - b)))
            .collect();
        let vsize = std::mem::size_of::<ViewUniform>();
        let view_stride = match &self.multiview {
            Some(mv) => {
                // One uniform block of MULTIVIEW_MAX_VIEWS views per pass, at a dynamic offset.
                let stride = align_up(
                    (MULTIVIEW_MAX_VIEWS as usize * vsize) as u64,
                    self.uniform_align,
                ) as usize;
                let mut bytes = vec![0u8; passes.len() * stride];
                for (i, v) in view_data.iter().enumerate() {
                    let (p, j) = (i / per_pass as usize, i % per_pass as usize);
                    bytes[p * stride + j * vsize..][..vsize].copy_from_slice(bytemuck::bytes_of(v));
                }
                self.write_dyn(
                    &mut state.views,
                    &mv.view_layout,
                    "views",
                    stride,
                    MULTIVIEW_MAX_VIEWS as usize * vsize,
                    &bytes,
                );
                for &(_, count) in &passes {
                    self.mv_pipeline(&mut state.mv_pipelines, mv, count, opts.want_normals);
                }
                stride
            }
            None => {
                let stride = self.uniform_align as usize;
                self.write_dyn(
                    &mut state.views,
                    &self.view_layout,
                    "views",
                    stride,
                    vsize,
                    &pack_strided(&view_data, stride),
                );
                stride
            }
        };

        let layout = BatchLayout::new(w, h, n, opts.want_rgb, opts.want_normals);
        let readback = match slot {
            Some(r) if r.capacity >= layout.total => r,
            _ => {
                let capacity = layout.total.next_power_of_two();
                Readback {
                    buffer: self.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("readback"),
                        size: capacity,
                        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    }),
                    capacity,
                }
            }
        };
        let targets = self.ensure_targets(&mut state.targets, w, h, n, opts.want_normals);
        let (Some(views_u), Some(objects_u)) = (&state.views, &state.objects) else {
            return Err(RenderError::Gpu("uniform buffers missing".into()));
        };
        if opts.want_normals && targets.normals.is_none() {
            return Err(RenderError::Gpu("normal target missing".into()));
        }

        let bg = opts.background;
        let clear_color = wgpu::Color {
            r: bg[0] as f64,
            g: bg[1] as f64,
            b: bg[2] as f64,
            a: 1.0,
        };
        let zero = wgpu::Color::TRANSPARENT;
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("ras-render batch"),
            });
        for (p, &(base, count)) in passes.iter().enumerate() {
            // Multi-layer passes render into array views of the pass's layers.
            let array_views = (count > 1).then(|| {
                let view = |t: &wgpu::Texture| {
                    t.create_view(&wgpu::TextureViewDescriptor {
                        dimension: Some(wgpu::TextureViewDimension::D2Array),
                        base_array_layer: base,
                        array_layer_count: Some(count),
                        ..Default::default()
                    })
                };
                LayerViews {
                    color: view(&targets.color),
                    depth: view(&targets.depth),
                    ids: view(&targets.ids),
                    zbuf: view(&targets._zbuf),
                    normals: targets.normals.as_ref().map(view),
                }
            });
            let lv = array_views
                .as_ref()
                .unwrap_or(&targets.views[base as usize]);
            let attach = |view, clear| {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(clear),
                        store: wgpu::StoreOp::Store,
                    },
                })
            };
            let mut attachments = vec![
                attach(&lv.color, clear_color),
                attach(&lv.depth, zero),
                attach(&lv.ids, zero),
            ];
            if opts.want_normals {
                if let Some(nv) = lv.normals.as_ref() {
                    attachments.push(attach(nv, zero));
                }
            }
            let (pipeline, multiview_mask) = match &self.multiview {
                Some(_) => (
                    state.mv_pipelines.get(&(count, opts.want_normals)),
                    layer_mask(count),
                ),
                None if opts.want_normals => (Some(&self.pipeline_normals), None),
                None => (Some(&self.pipeline), None),
            };
            let Some(pipeline) = pipeline else {
                return Err(RenderError::Gpu("multiview pipeline missing".into()));
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("views"),
                color_attachments: &attachments,
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &lv.zbuf,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask,
            });
            pass.set_pipeline(pipeline);
            let view_offset = (p * view_stride) as u32;
            pass.set_bind_group(0, &views_u.bind_group, &[view_offset]);
            let pass_views = base as usize..(base + count) as usize;
            for (i, (handle, pose, _)) in objects.iter().enumerate() {
                let m = &handle.0;
                // Objects no view of the pass can see are skipped: on a GPU whose geometry
                // throughput bounds many-object scenes this is the largest single saving, and
                // a conservative sphere test cannot change a pixel.
                if m.index_count == 0
                    || !pass_views.clone().any(|v| {
                        sphere_in_view(m.bounds, pose, &cameras[v], &intrinsics[v], near, far)
                    })
                {
                    continue;
                }
                let obj_offset = (i as u64 * self.uniform_align) as u32;
                pass.set_bind_group(1, &objects_u.bind_group, &[obj_offset]);
                pass.set_bind_group(2, &m.bind_group, &[]);
                pass.set_vertex_buffer(0, m.vertices.slice(..));
                pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..m.index_count, 0, 0..1);
            }
        }
        for &(section, offset) in &layout.sections {
            let texture = match section {
                Section::Rgb => &targets.color,
                Section::Depth => &targets.depth,
                Section::Ids => &targets.ids,
                Section::Normals => match &targets.normals {
                    Some(t) => t,
                    None => return Err(RenderError::Gpu("normal target missing".into())),
                },
            };
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &readback.buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset,
                        bytes_per_row: Some(padded_row(w, section.bytes_per_pixel())),
                        rows_per_image: Some(h),
                    },
                },
                wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: n,
                },
            );
        }
        let submission = self.queue.submit(Some(encoder.finish()));
        let (tx, rx) = mpsc::channel();
        readback
            .buffer
            .slice(..layout.total)
            .map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        Ok(PendingBatch {
            readback,
            submission,
            rx,
            layout,
            first,
        })
    }

    /// Waits for a submitted batch, hands its mapped readback to `consume` and unmaps it.
    /// Returns the readback buffer for reuse (none after a failure).
    fn finish_batch(
        &self,
        p: PendingBatch,
        consume: &mut dyn FnMut(&MappedBatch),
    ) -> (Option<Readback>, Result<(), RenderError>) {
        let wait = self
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(p.submission.clone()),
                timeout: None,
            })
            .map_err(|e| RenderError::Readback(e.to_string()));
        let mapped = wait.and_then(|_| {
            p.rx.recv()
                .map_err(|_| RenderError::Readback("map callback dropped".into()))?
                .map_err(|e| RenderError::Readback(e.to_string()))
        });
        if let Err(e) = mapped {
            p.readback.buffer.unmap();
            return (None, Err(e));
        }
        let result = match p.readback.buffer.slice(..p.layout.total).get_mapped_range() {
            Ok(view) => {
                let bytes: &[u8] = &view;
                // Frames cast rows to u32/f32; mapped memory is page-aligned in practice, but
                // a misaligned mapping would make that cast panic, so copy it in that case.
                let aligned: Vec<u32>;
                let data = if bytes.as_ptr().cast::<u32>().is_aligned() {
                    bytes
                } else {
                    let mut words = vec![0u32; bytes.len().div_ceil(4)];
                    bytemuck::cast_slice_mut::<u32, u8>(&mut words)[..bytes.len()]
                        .copy_from_slice(bytes);
                    aligned = words;
                    &bytemuck::cast_slice::<u32, u8>(&aligned)[..bytes.len()]
                };
                consume(&MappedBatch {
                    layout: &p.layout,
                    first: p.first,
                    data,
                });
                Ok(())
            }
            Err(e) => Err(RenderError::Readback(e.to_string())),
        };
        p.readback.buffer.unmap();
        let ok = result.is_ok();
        (ok.then_some(p.readback), result)
    }
}

/// What one render call draws; shared by the batches it is split into.
struct Request<'a> {
    objects: &'a [(MeshHandle, Sim3, u32)],
    cameras: &'a [Camera],
    intrinsics: &'a [Intrinsics],
    opts: &'a RenderOptions,
}

impl Request<'_> {
    /// The sub-request of cameras `r` (batch boundaries).
    fn slice(&self, r: std::ops::Range<usize>) -> Request<'_> {
        Request {
            objects: self.objects,
            cameras: &self.cameras[r.clone()],
            intrinsics: &self.intrinsics[r],
            opts: self.opts,
        }
    }
}

/// A submitted batch whose readback buffer has a map request in flight.
struct PendingBatch {
    readback: Readback,
    submission: wgpu::SubmissionIndex,
    rx: mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
    layout: BatchLayout,
    /// Camera index of the batch's first layer.
    first: usize,
}

/// Bounding sphere of `positions` (box centre, farthest vertex); a zero sphere when empty.
fn bounding_sphere(positions: &[[f32; 3]]) -> ([f64; 3], f64) {
    let Some(first) = positions.first() else {
        return ([0.0; 3], 0.0);
    };
    let (mut lo, mut hi) = (first.map(f64::from), first.map(f64::from));
    for p in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k] as f64);
            hi[k] = hi[k].max(p[k] as f64);
        }
    }
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let r2 = positions
        .iter()
        .map(|p| (0..3).map(|k| (p[k] as f64 - c[k]).powi(2)).sum::<f64>())
        .fold(0.0, f64::max);
    (c, r2.sqrt())
}

/// False only when the sphere (object frame, placed by `pose`) lies entirely outside one of
/// the view's clip planes (image borders through the camera centre, near, far), so culling on
/// it never removes a visible pixel. The radius gets a relative margin for the f32 transforms
/// the GPU applies. Non-finite values compare false and keep the object.
fn sphere_in_view(
    bounds: ([f64; 3], f64),
    pose: &Sim3,
    cam: &Camera,
    k: &Intrinsics,
    near: f64,
    far: f64,
) -> bool {
    let (c, r) = bounds;
    let world = pose.apply(&Point3::new(c[0], c[1], c[2]));
    let p = cam.world_to_camera * world;
    let r = r * pose.scale * (1.0 + 1e-3) + 1e-6 * (1.0 + p.coords.norm());
    let (w, h) = (k.width as f64, k.height as f64);
    // Inside the image: 0 <= u <= w and 0 <= v <= h with u = (fx x + cx z) / z, etc.
    let planes = [
        [k.fx, 0.0, k.cx],
        [-k.fx, 0.0, w - k.cx],
        [0.0, k.fy, k.cy],
        [0.0, -k.fy, h - k.cy],
    ];
    let outside = |n: [f64; 3]| {
        let d = n[0] * p.x + n[1] * p.y + n[2] * p.z;
        d < -r * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
    };
    !(p.z + r < near || p.z - r > far || planes.into_iter().any(outside))
}

/// Lays `items` out `stride` bytes apart (dynamic uniform offsets must be aligned).
fn pack_strided<T: Pod>(items: &[T], stride: usize) -> Vec<u8> {
    let mut bytes = vec![0u8; items.len() * stride];
    for (i, item) in items.iter().enumerate() {
        let b = bytemuck::bytes_of(item);
        bytes[i * stride..i * stride + b.len()].copy_from_slice(b);
    }
    bytes
}

#[cfg(test)]
mod tests {
    use super::*;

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
