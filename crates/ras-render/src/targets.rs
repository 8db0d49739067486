//! GPU resources reused between calls: dynamic uniform buffers, multiview pipelines and
//! the array render targets of each resolution.

use super::*;
use crate::device::{create_pipeline, layer_mask};

impl Renderer {
    /// Writes `bytes` (items laid out `stride` apart) into a dynamic-offset uniform buffer,
    /// growing it (and its bind group) geometrically so steady-state calls allocate nothing.
    pub(crate) fn write_dyn(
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
    pub(crate) fn mv_pipeline<'s>(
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

    pub(crate) fn ensure_targets<'s>(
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
}
