//! Encoding one batch: view uniforms, render passes (with per-pass culling), copies into the
//! readback buffer, and the wait that maps it.

use super::*;
use crate::device::layer_mask;
use crate::stream::{PendingBatch, Request};

/// What every pass of a batch binds: the uniform buffers, the multiview pipelines built for
/// the batch, and the batch's render targets.
struct PassBindings<'a> {
    views: &'a DynUniform,
    objects: &'a DynUniform,
    mv_pipelines: &'a HashMap<(u32, bool), wgpu::RenderPipeline>,
    targets: &'a TargetSet,
}

impl Renderer {
    /// Encodes one batch (render passes into the layers of the array targets, then one copy
    /// per target into the slot's readback buffer), submits it and requests the map.
    pub(crate) fn encode_batch(
        &self,
        state: &mut State,
        slot: Option<Readback>,
        first: usize,
        req: &Request,
    ) -> Result<PendingBatch, RenderError> {
        let (cameras, intrinsics, opts) = (req.cameras, req.intrinsics, req.opts);
        let n = cameras.len() as u32;
        let (w, h) = (intrinsics[0].width, intrinsics[0].height);
        let view_data = self.view_uniforms(req);

        // Passes: (first layer, layers). Without multiview every pass draws one view.
        let per_pass = self.multiview.as_ref().map_or(1, |m| m.max_views);
        let passes: Vec<(u32, u32)> = (0..n)
            .step_by(per_pass as usize)
            .map(|b| (b, per_pass.min(n - b)))
            .collect();
        let view_stride = self.write_views(state, &view_data, &passes, opts.want_normals);

        let layout = BatchLayout::new(w, h, n, opts.want_rgb, opts.want_normals);
        let readback = self.readback_for(slot, layout.total);
        let targets = self.ensure_targets(&mut state.targets, w, h, n, opts.want_normals);
        let (Some(views_u), Some(objects_u)) = (&state.views, &state.objects) else {
            return Err(RenderError::Gpu("uniform buffers missing".into()));
        };
        if opts.want_normals && targets.normals.is_none() {
            return Err(RenderError::Gpu("normal target missing".into()));
        }

        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("ras-render batch"),
            });
        let bound = PassBindings {
            views: views_u,
            objects: objects_u,
            mv_pipelines: &state.mv_pipelines,
            targets,
        };
        for (p, &(base, count)) in passes.iter().enumerate() {
            self.encode_pass(
                &mut encoder,
                &bound,
                req,
                (p * view_stride) as u32,
                base,
                count,
            )?;
        }
        Self::encode_copies(&mut encoder, targets, &layout, &readback, (w, h, n))?;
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

    /// One view uniform per camera: the OpenCV projection written straight into clip space,
    /// reversed-Z depth, and the request's lighting.
    fn view_uniforms(&self, req: &Request) -> Vec<ViewUniform> {
        let opts = req.opts;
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
        req.cameras
            .iter()
            .zip(req.intrinsics)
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
            .collect()
    }

    /// Writes the view uniforms (one block per pass under multiview, one view per dynamic
    /// offset without), building the multiview pipelines the passes need; returns the stride
    /// between passes' offsets.
    fn write_views(
        &self,
        state: &mut State,
        view_data: &[ViewUniform],
        passes: &[(u32, u32)],
        want_normals: bool,
    ) -> usize {
        let per_pass = self.multiview.as_ref().map_or(1, |m| m.max_views);
        let vsize = std::mem::size_of::<ViewUniform>();
        match &self.multiview {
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
                for &(_, count) in passes {
                    self.mv_pipeline(&mut state.mv_pipelines, mv, count, want_normals);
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
                    &pack_strided(view_data, stride),
                );
                stride
            }
        }
    }

    /// The slot's readback buffer if it holds `total` bytes, else a new one (power-of-two
    /// capacity, so a slowly growing workload reallocates rarely).
    fn readback_for(&self, slot: Option<Readback>, total: u64) -> Readback {
        match slot {
            Some(r) if r.capacity >= total => r,
            _ => {
                let capacity = total.next_power_of_two();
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
        }
    }

    /// Records the render pass of layers `base..base + count`: clears, the pipeline for that
    /// layer count, and one draw per object that some view of the pass can see.
    fn encode_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bound: &PassBindings,
        req: &Request,
        view_offset: u32,
        base: u32,
        count: u32,
    ) -> Result<(), RenderError> {
        let opts = req.opts;
        let targets = bound.targets;
        let bg = opts.background;
        let clear_color = wgpu::Color {
            r: bg[0] as f64,
            g: bg[1] as f64,
            b: bg[2] as f64,
            a: 1.0,
        };
        let zero = wgpu::Color::TRANSPARENT;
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
                bound.mv_pipelines.get(&(count, opts.want_normals)),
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
        pass.set_bind_group(0, &bound.views.bind_group, &[view_offset]);
        self.draw_objects(&mut pass, bound, req, base..base + count);
        Ok(())
    }

    /// Draws every object some view of the pass can see. Objects no view of the pass can see
    /// are skipped: on a GPU whose geometry throughput bounds many-object scenes this is the
    /// largest single saving, and a conservative sphere test cannot change a pixel.
    fn draw_objects(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        bound: &PassBindings,
        req: &Request,
        layers: std::ops::Range<u32>,
    ) {
        let (near, far) = (self.config.near as f64, self.config.far as f64);
        let (cameras, intrinsics) = (req.cameras, req.intrinsics);
        let pass_views = layers.start as usize..layers.end as usize;
        for (i, (handle, pose, _)) in req.objects.iter().enumerate() {
            let m = &handle.0;
            if m.index_count == 0
                || !pass_views
                    .clone()
                    .any(|v| sphere_in_view(m.bounds, pose, &cameras[v], &intrinsics[v], near, far))
            {
                continue;
            }
            let obj_offset = (i as u64 * self.uniform_align) as u32;
            pass.set_bind_group(1, &bound.objects.bind_group, &[obj_offset]);
            pass.set_bind_group(2, &m.bind_group, &[]);
            pass.set_vertex_buffer(0, m.vertices.slice(..));
            pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..m.index_count, 0, 0..1);
        }
    }

    /// One copy per section of the batch layout, every layer at once, into the readback buffer.
    fn encode_copies(
        encoder: &mut wgpu::CommandEncoder,
        targets: &TargetSet,
        layout: &BatchLayout,
        readback: &Readback,
        (w, h, n): (u32, u32, u32),
    ) -> Result<(), RenderError> {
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
        Ok(())
    }

    /// Waits for a submitted batch, hands its mapped readback to `consume` and unmaps it.
    /// Returns the readback buffer for reuse (none after a failure).
    pub(crate) fn finish_batch(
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

/// False only when the sphere (object frame, placed by `pose`) lies entirely outside one of
/// the view's clip planes (image borders through the camera centre, near, far), so culling on
/// it never removes a visible pixel. The radius gets a relative margin for the f32 transforms
/// the GPU applies. Non-finite values compare false and keep the object.
pub(crate) fn sphere_in_view(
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
pub(crate) fn pack_strided<T: Pod>(items: &[T], stride: usize) -> Vec<u8> {
    let mut bytes = vec![0u8; items.len() * stride];
    for (i, item) in items.iter().enumerate() {
        let b = bytemuck::bytes_of(item);
        bytes[i * stride..i * stride + b.len()].copy_from_slice(b);
    }
    bytes
}
