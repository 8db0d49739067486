//! The render entry points: request validation, batching of views, and the pipelined
//! encode / wait / consume loop that hands each mapped batch to its consumer.

use super::*;
use crate::encode::pack_strided;

impl Renderer {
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
    pub(crate) fn run(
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

    /// Renders a validated request under the state lock: object uniforms once, then the
    /// batches of same-sized views, pipelined when there are several.
    fn render_locked(
        &self,
        state: &mut State,
        objects: &[(MeshHandle, Sim3, u32)],
        cameras: &[Camera],
        intrinsics: &[Intrinsics],
        opts: &RenderOptions,
        consume: &mut dyn FnMut(&MappedBatch),
    ) -> Result<(), RenderError> {
        self.write_objects(state, objects);
        let ranges = self.batch_ranges(intrinsics, opts);
        let slots = self.config.readback_buffers.max(1);
        let mut free = Self::readback_slots(state, slots);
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
        let (result, idle) = self.render_pipelined(state, &req, ranges, free, consume);
        state.readback = idle;
        result
    }

    /// Object uniforms (model matrix, normal matrix, id), shared by every batch of a call.
    fn write_objects(&self, state: &mut State, objects: &[(MeshHandle, Sim3, u32)]) {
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
    }

    /// Splits the cameras into batches of consecutive same-sized views, each within the
    /// readback budget and the adapter's array-layer limit.
    fn batch_ranges(
        &self,
        intrinsics: &[Intrinsics],
        opts: &RenderOptions,
    ) -> Vec<std::ops::Range<usize>> {
        let max_layers = self.device.limits().max_texture_array_layers.clamp(1, 256) as usize;
        let mut ranges = Vec::new();
        let mut start = 0;
        while start < intrinsics.len() {
            let (w, h) = (intrinsics[start].width, intrinsics[start].height);
            let per_view = BatchLayout::bytes_per_view(w, h, opts.want_rgb, opts.want_normals);
            let budget = (self.config.readback_budget_bytes / per_view.max(1)).max(1) as usize;
            let limit = budget.min(max_layers);
            let mut end = start + 1;
            while end < intrinsics.len()
                && end - start < limit
                && intrinsics[end].width == w
                && intrinsics[end].height == h
            {
                end += 1;
            }
            ranges.push(start..end);
            start = end;
        }
        ranges
    }

    /// Readback slots: empty ones (allocated on first use) up to the configured count,
    /// then idle buffers from earlier calls, which `pop` hands out first so a workload
    /// that needs one buffer keeps one. Whoever holds a slot may fill it.
    fn readback_slots(state: &mut State, slots: usize) -> Vec<Option<Readback>> {
        let idle = std::mem::take(&mut state.readback);
        let idle = idle.into_iter().take(slots).map(Some);
        let mut free: Vec<Option<Readback>> = Vec::with_capacity(slots);
        free.resize_with(slots - idle.len(), || None);
        free.extend(idle);
        free
    }

    /// Several batches: a helper thread encodes and submits them while this thread waits
    /// for each mapping and consumes it, so encoding (CPU), rendering and copying (GPU)
    /// and consumption (CPU) overlap; up to `free.len()` batches are in flight. Returns the
    /// result and the readback buffers left idle.
    fn render_pipelined(
        &self,
        state: &mut State,
        req: &Request,
        ranges: Vec<std::ops::Range<usize>>,
        free: Vec<Option<Readback>>,
        consume: &mut dyn FnMut(&MappedBatch),
    ) -> (Result<(), RenderError>, Vec<Readback>) {
        let slots = free.len();
        std::thread::scope(|s| {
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
        })
    }
}

/// What one render call draws; shared by the batches it is split into.
pub(crate) struct Request<'a> {
    pub(crate) objects: &'a [(MeshHandle, Sim3, u32)],
    pub(crate) cameras: &'a [Camera],
    pub(crate) intrinsics: &'a [Intrinsics],
    pub(crate) opts: &'a RenderOptions,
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
pub(crate) struct PendingBatch {
    pub(crate) readback: Readback,
    pub(crate) submission: wgpu::SubmissionIndex,
    pub(crate) rx: mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
    pub(crate) layout: BatchLayout,
    /// Camera index of the batch's first layer.
    pub(crate) first: usize,
}
