//! Mesh upload: vertex/index buffers and the mip-mapped albedo texture, once per mesh.

use super::*;

impl Renderer {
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
                let (tex, bg) = self.upload_texture(img, rgba);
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

    /// Uploads an sRGB texture with its mip chain (box filter in linear light) and binds it
    /// with the albedo sampler.
    fn upload_texture(&self, img: &Image, rgba: Vec<u8>) -> (wgpu::Texture, wgpu::BindGroup) {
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
        let bg = Self::texture_bind_group(&self.device, &self.texture_layout, &self.sampler, &tex);
        (tex, bg)
    }
}

/// Bounding sphere of `positions` (box centre, farthest vertex); a zero sphere when empty.
pub(crate) fn bounding_sphere(positions: &[[f32; 3]]) -> ([f64; 3], f64) {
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
