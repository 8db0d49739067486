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
//! # Sharing across threads
//! [`Renderer`] is `Send + Sync`: share one behind an `Arc` across a worker pool. Uploads may run
//! concurrently; `render*` calls serialise on an internal mutex that guards the reused render
//! targets and readback buffers (the GPU queue serialises them anyway). Creating one renderer
//! per thread also works but costs a device each (hundreds of ms to start on a GPU).

pub mod demo;
mod mesh;

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};

use bytemuck::{Pod, Zeroable};
use nalgebra::Point3;
use ras_scene::{Camera, FloatMap, Image, Intrinsics, Mask, Mesh, Sim3};
use wgpu::util::DeviceExt;

use mesh::{Vertex, VERTEX_ATTRIBUTES};

const SHADER: &str = include_str!("shader.wgsl");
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
#[derive(Clone, Debug, PartialEq)]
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
    pub readback_budget_bytes: u64,
}

impl Default for RendererConfig {
    fn default() -> Self {
        RendererConfig {
            near: 0.01,
            far: 1000.0,
            readback_budget_bytes: 64 << 20,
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
    /// Two readback buffers: batch k is converted on the CPU while batch k + 1 renders.
    readback: [Option<(wgpu::Buffer, u64)>; 2],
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
    view_layout: wgpu::BindGroupLayout,
    object_layout: wgpu::BindGroupLayout,
    texture_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    white: wgpu::BindGroup,
    uniform_align: u64,
    state: Mutex<State>,
}

/// Row pitch of a readback copy: wgpu requires multiples of 256 bytes.
fn padded_row(width: u32, bytes_per_pixel: u32) -> u32 {
    let unpadded = width * bytes_per_pixel;
    unpadded.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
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
            let device_desc = wgpu::DeviceDescriptor {
                label: Some("ras-render"),
                required_features: wgpu::Features::empty(),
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
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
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
        let target = |format| {
            Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })
        };
        let targets_plain = [
            target(COLOR_FORMAT),
            target(DEPTH_OUT_FORMAT),
            target(ID_FORMAT),
        ];
        let targets_normals = [
            target(COLOR_FORMAT),
            target(DEPTH_OUT_FORMAT),
            target(ID_FORMAT),
            target(NORMAL_FORMAT),
        ];
        let vertex_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &VERTEX_ATTRIBUTES,
        })];
        let make_pipeline = |entry: &str, targets: &[Option<wgpu::ColorTargetState>]| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(entry),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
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
                    module: &shader,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let pipeline = make_pipeline("fs_main", &targets_plain);
        let pipeline_normals = make_pipeline("fs_main_normals", &targets_normals);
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
        let result = self.render_locked(&mut state, objects, cameras, &intrinsics, opts);
        let oom_err = pollster::block_on(oom.pop());
        let val_err = pollster::block_on(scope.pop());
        if let Some(e) = oom_err.or(val_err) {
            // Targets may be half-built; start afresh next time.
            *state = State::default();
            return Err(RenderError::Gpu(e.to_string()));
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
    ) -> Result<Vec<RenderOutput>, RenderError> {
        // Object uniforms are shared by every batch of this call.
        let object_data: Vec<ObjectUniform> = objects
            .iter()
            .map(|(_, pose, id)| ObjectUniform {
                model: mat4_f32(&pose.to_matrix()),
                normal_mat: mat4_f32(&pose.rotation.to_homogeneous()),
                params: [*id, 0, 0, 0],
            })
            .collect();
        self.write_dyn(
            &mut state.objects,
            &self.object_layout,
            "objects",
            &object_data,
        );

        let bytes_per_view = |w: u32, h: u32| -> u64 {
            let mut b = (padded_row(w, 4) as u64) * 2 * h as u64; // depth + ids
            if opts.want_rgb {
                b += padded_row(w, 4) as u64 * h as u64;
            }
            if opts.want_normals {
                b += padded_row(w, 16) as u64 * h as u64;
            }
            b
        };
        let max_layers = self.device.limits().max_texture_array_layers.clamp(1, 256) as usize;
        let mut ranges = Vec::new();
        let mut start = 0;
        while start < cameras.len() {
            let (w, h) = (intrinsics[start].width, intrinsics[start].height);
            let per_view = bytes_per_view(w, h);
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
        // Software pipelining: submit batch k + 1 before converting batch k, so the GPU (or
        // lavapipe's rasteriser threads) renders while this thread copies pixels out.
        let mut outputs = Vec::with_capacity(cameras.len());
        let mut pending: Option<PendingBatch> = None;
        for (k, r) in ranges.iter().enumerate() {
            let next = self.submit_batch(
                state,
                k % 2,
                objects,
                &cameras[r.clone()],
                &intrinsics[r.clone()],
                opts,
            );
            let next = match next {
                Ok(p) => p,
                Err(e) => {
                    if let Some(p) = pending.take() {
                        p.buffer.unmap();
                    }
                    return Err(e);
                }
            };
            if let Some(p) = pending.take() {
                self.finish_batch(p, &mut outputs)?;
            }
            pending = Some(next);
        }
        if let Some(p) = pending {
            self.finish_batch(p, &mut outputs)?;
        }
        Ok(outputs)
    }

    /// Writes `data` into a dynamic-offset uniform buffer, growing it (and its bind group)
    /// geometrically so steady-state calls allocate nothing.
    fn write_dyn<T: Pod>(
        &self,
        slot: &mut Option<DynUniform>,
        layout: &wgpu::BindGroupLayout,
        label: &str,
        data: &[T],
    ) {
        let stride = self.uniform_align as usize;
        let needed = data.len().max(1);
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
                        size: wgpu::BufferSize::new(std::mem::size_of::<T>() as u64),
                    }),
                }],
            });
            *slot = Some(DynUniform {
                buffer,
                bind_group,
                capacity,
            });
        }
        if data.is_empty() {
            return;
        }
        if let Some(d) = slot {
            let mut bytes = vec![0u8; data.len() * stride];
            for (i, item) in data.iter().enumerate() {
                let b = bytemuck::bytes_of(item);
                bytes[i * stride..i * stride + b.len()].copy_from_slice(b);
            }
            self.queue.write_buffer(&d.buffer, 0, &bytes);
        }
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

    /// Encodes one batch (one render pass per view into the layers of the array targets,
    /// then one copy per target into readback buffer `slot`), submits it and requests the map.
    fn submit_batch(
        &self,
        state: &mut State,
        slot: usize,
        objects: &[(MeshHandle, Sim3, u32)],
        cameras: &[Camera],
        intrinsics: &[Intrinsics],
        opts: &RenderOptions,
    ) -> Result<PendingBatch, RenderError> {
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
        self.write_dyn(&mut state.views, &self.view_layout, "views", &view_data);

        let rows = |bpp: u32| padded_row(w, bpp) as u64 * h as u64 * n as u64;
        let mut sections: Vec<(Section, u64, u32)> = Vec::new(); // (what, offset, bpp)
        let mut total = 0u64;
        let mut push = |s: Section, bpp: u32| {
            sections.push((s, total, bpp));
            total = align_up(total + rows(bpp), 256);
        };
        if opts.want_rgb {
            push(Section::Rgb, 4);
        }
        push(Section::Depth, 4);
        push(Section::Ids, 4);
        if opts.want_normals {
            push(Section::Normals, 16);
        }
        if state.readback[slot]
            .as_ref()
            .is_none_or(|(_, cap)| *cap < total)
        {
            let cap = total.next_power_of_two();
            let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: cap,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            state.readback[slot] = Some((buf, cap));
        }
        let targets = self.ensure_targets(&mut state.targets, w, h, n, opts.want_normals);
        let (Some(views_u), Some(objects_u), Some((readback, _))) =
            (&state.views, &state.objects, &state.readback[slot])
        else {
            return Err(RenderError::Gpu("uniform buffers missing".into()));
        };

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
        for layer in 0..n {
            let lv = &targets.views[layer as usize];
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
                let Some(nv) = lv.normals.as_ref() else {
                    return Err(RenderError::Gpu("normal target missing".into()));
                };
                attachments.push(attach(nv, zero));
            }
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("view"),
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
                multiview_mask: None,
            });
            pass.set_pipeline(if opts.want_normals {
                &self.pipeline_normals
            } else {
                &self.pipeline
            });
            let view_offset = (layer as u64 * self.uniform_align) as u32;
            pass.set_bind_group(0, &views_u.bind_group, &[view_offset]);
            for (i, (handle, _, _)) in objects.iter().enumerate() {
                let m = &handle.0;
                if m.index_count == 0 {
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
        for &(section, offset, bpp) in &sections {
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
                    buffer: readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset,
                        bytes_per_row: Some(padded_row(w, bpp)),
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
            .slice(..total)
            .map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        Ok(PendingBatch {
            buffer: readback.clone(),
            submission,
            rx,
            total,
            sections,
            width: w,
            height: h,
            layers: n,
        })
    }

    /// Waits for a submitted batch, converts its readback into outputs and unmaps it.
    fn finish_batch(
        &self,
        p: PendingBatch,
        outputs: &mut Vec<RenderOutput>,
    ) -> Result<(), RenderError> {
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
            p.buffer.unmap();
            return Err(e);
        }
        let (w, h, n, sections, readback) = (p.width, p.height, p.layers, &p.sections, &p.buffer);
        let slice = readback.slice(..p.total);
        let result = (|| {
            let data = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            let px = (w * h) as usize;
            for layer in 0..n as u64 {
                let mut out = RenderOutput {
                    rgb: Image::default(),
                    depth: FloatMap::new(w, h),
                    ids: vec![0; px],
                    normals: None,
                };
                for &(section, offset, bpp) in sections {
                    let pitch = padded_row(w, bpp) as usize;
                    let base = (offset + layer * pitch as u64 * h as u64) as usize;
                    let row = |y: usize| {
                        let s = base + y * pitch;
                        &data[s..s + (w * bpp) as usize]
                    };
                    match section {
                        Section::Rgb => {
                            let mut img = Image::new(w, h, 3);
                            for y in 0..h as usize {
                                let dst = &mut img.data[y * w as usize * 3..][..w as usize * 3];
                                for (d, s) in dst.chunks_exact_mut(3).zip(row(y).chunks_exact(4)) {
                                    d.copy_from_slice(&s[..3]);
                                }
                            }
                            out.rgb = img;
                        }
                        Section::Depth => {
                            for y in 0..h as usize {
                                let dst = &mut out.depth.data[y * w as usize..][..w as usize];
                                decode_row(dst, row(y));
                            }
                        }
                        Section::Ids => {
                            for y in 0..h as usize {
                                let dst = &mut out.ids[y * w as usize..][..w as usize];
                                decode_row(dst, row(y));
                            }
                        }
                        Section::Normals => {
                            let mut normals = vec![[0.0f32; 3]; px];
                            for y in 0..h as usize {
                                let dst = &mut normals[y * w as usize..][..w as usize];
                                for (d, s) in dst.iter_mut().zip(row(y).chunks_exact(16)) {
                                    for (k, v) in d.iter_mut().enumerate() {
                                        let b = &s[k * 4..k * 4 + 4];
                                        *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                                    }
                                }
                            }
                            out.normals = Some(normals);
                        }
                    }
                }
                outputs.push(out);
            }
            Ok(())
        })();
        readback.unmap();
        result
    }
}

/// A submitted batch whose readback buffer has a map request in flight.
struct PendingBatch {
    buffer: wgpu::Buffer,
    submission: wgpu::SubmissionIndex,
    rx: mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
    total: u64,
    sections: Vec<(Section, u64, u32)>,
    width: u32,
    height: u32,
    layers: u32,
}

/// Copies a row of 4-byte texels (little-endian, as every wgpu backend stores them) into
/// `dst`; a straight memcpy when the mapped row is 4-byte aligned, which wgpu's
/// `MAP_ALIGNMENT` and the 256-byte row pitch guarantee in practice.
fn decode_row<T: Pod>(dst: &mut [T], src: &[u8]) {
    match bytemuck::try_cast_slice::<u8, T>(src) {
        Ok(texels) => dst.copy_from_slice(texels),
        Err(_) => {
            for (d, s) in dst.iter_mut().zip(src.chunks_exact(4)) {
                *d = bytemuck::pod_read_unaligned(s);
            }
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Section {
    Rgb,
    Depth,
    Ids,
    Normals,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renderer_is_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Renderer>();
        assert_send_sync::<MeshHandle>();
    }

    #[test]
    fn row_padding_is_256_aligned() {
        assert_eq!(padded_row(518, 4), 2304);
        assert_eq!(padded_row(640, 4), 2560);
        assert_eq!(padded_row(1, 16), 256);
    }
}
