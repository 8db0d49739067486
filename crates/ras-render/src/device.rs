//! Opening the device: adapter choice, pipelines, layouts and the shared sampler.

use super::*;

/// The forward pipeline; `multiview_mask` selects the multiview shader's layer count.
pub(crate) fn create_pipeline(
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
pub(crate) fn layer_mask(views: u32) -> Option<NonZeroU32> {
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

    /// [`Renderer::new`] with explicit settings (readback buffers, ...); a config that cannot
    /// work (0 readback buffers) is an [`RenderError::InvalidRequest`].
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

    /// Builds the renderer on an opened device: layouts, the plain and normal pipelines, the
    /// multiview resources where the device has the feature, the albedo sampler and the white
    /// texture untextured meshes bind.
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
        let view_layout = dyn_uniform_layout(&device, "view", std::mem::size_of::<ViewUniform>());
        let object_layout =
            dyn_uniform_layout(&device, "object", std::mem::size_of::<ObjectUniform>());
        let texture_layout = texture_layout(&device);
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
            .then(|| multiview_resources(&device, &object_layout, &texture_layout));
        let (sampler, white_tex) = albedo_defaults(&device, &queue);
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

    pub(crate) fn texture_bind_group(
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

    /// The settings this renderer was opened with.
    pub fn config(&self) -> &RendererConfig {
        &self.config
    }

    /// Views drawn per render pass: up to 31 when multiview is in use, else 1.
    pub fn views_per_pass(&self) -> u32 {
        self.multiview.as_ref().map_or(1, |m| m.max_views)
    }
}

/// A one-binding uniform layout addressed with dynamic offsets (views, objects).
fn dyn_uniform_layout(device: &wgpu::Device, label: &str, size: usize) -> wgpu::BindGroupLayout {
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
}

/// The albedo texture + sampler layout every mesh binds.
fn texture_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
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
    })
}

/// The multiview path's shader, pipeline layout and per-pass view block layout.
fn multiview_resources(
    device: &wgpu::Device,
    object_layout: &wgpu::BindGroupLayout,
    texture_layout: &wgpu::BindGroupLayout,
) -> Multiview {
    let view_layout = dyn_uniform_layout(
        device,
        "views (multiview)",
        std::mem::size_of::<ViewUniform>() * MULTIVIEW_MAX_VIEWS as usize,
    );
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("ras-render multiview"),
        bind_group_layouts: &[
            Some(&view_layout),
            Some(object_layout),
            Some(texture_layout),
        ],
        immediate_size: 0,
    });
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("ras-render multiview shader"),
        source: wgpu::ShaderSource::Wgsl(format!("{SHADER_COMMON}\n{SHADER_MULTIVIEW}").into()),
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
}

/// The trilinear, repeating albedo sampler and the 1x1 white texture of untextured meshes.
fn albedo_defaults(device: &wgpu::Device, queue: &wgpu::Queue) -> (wgpu::Sampler, wgpu::Texture) {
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
    let white = device.create_texture_with_data(
        queue,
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
    (sampler, white)
}
