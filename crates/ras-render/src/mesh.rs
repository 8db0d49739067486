//! CPU-side preparation of meshes for upload: validation, flat normals, interleaving.

use std::collections::HashMap;

use bytemuck::{Pod, Zeroable};
use ras_scene::Mesh;

use crate::RenderError;

/// Grey used for meshes without vertex colours (matches `ras_scene::Mesh::append`'s padding).
pub(crate) const DEFAULT_GREY: [f32; 3] = [0.7, 0.7, 0.7];

/// Interleaved vertex: one buffer, one binding, so a draw needs a single `set_vertex_buffer`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
    pub color: [f32; 3],
    pub uv: [f32; 2],
}

pub(crate) const VERTEX_ATTRIBUTES: [wgpu::VertexAttribute; 4] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3, 3 => Float32x2];

/// Geometry ready for the GPU.
pub(crate) struct PreparedMesh {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

/// Validates `mesh` and builds interleaved vertices.
///
/// When `mesh.normals` is empty the mesh is de-indexed and every triangle gets its face normal
/// (flat shading), because a shared vertex cannot carry several face normals. Otherwise the
/// given normals are used as they are (smooth shading).
pub(crate) fn prepare(mesh: &Mesh) -> Result<PreparedMesh, RenderError> {
    let n = mesh.positions.len();
    let bad = |what: &str, len: usize| {
        RenderError::InvalidMesh(format!(
            "{what} has {len} entries but the mesh has {n} positions (expected 0 or {n})"
        ))
    };
    if !mesh.normals.is_empty() && mesh.normals.len() != n {
        return Err(bad("normals", mesh.normals.len()));
    }
    if !mesh.colors.is_empty() && mesh.colors.len() != n {
        return Err(bad("colors", mesh.colors.len()));
    }
    if !mesh.uvs.is_empty() && mesh.uvs.len() != n {
        return Err(bad("uvs", mesh.uvs.len()));
    }
    if mesh.texture.is_some() && mesh.uvs.is_empty() {
        return Err(RenderError::InvalidMesh(
            "mesh has a texture but no uvs".to_string(),
        ));
    }
    if let Some((t, idx)) = mesh
        .indices
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
    {
        return Err(RenderError::InvalidMesh(format!(
            "triangle {t} has index {:?} out of range for {n} positions",
            idx
        )));
    }
    // Textured meshes without colours are not darkened by the default grey.
    let default_color = if mesh.texture.is_some() {
        [1.0, 1.0, 1.0]
    } else {
        DEFAULT_GREY
    };
    let vertex = |i: usize, normal: [f32; 3]| Vertex {
        pos: mesh.positions[i],
        normal,
        color: mesh.colors.get(i).copied().unwrap_or(default_color),
        uv: mesh.uvs.get(i).copied().unwrap_or([0.0, 0.0]),
    };
    if mesh.normals.is_empty() {
        // Flat normals make each corner its own vertex, but corners of coplanar neighbours
        // usually carry bit-identical attributes: sharing those (exact-bits match, so what
        // the GPU computes is unchanged) cuts vertex shading several-fold on subdivided
        // faces, and geometry is what bounds many-object scenes on the GPU.
        let mut vertices = Vec::with_capacity(mesh.positions.len());
        let mut indices = Vec::with_capacity(mesh.indices.len() * 3);
        let mut seen: HashMap<[u32; 11], u32> = HashMap::with_capacity(mesh.positions.len());
        for t in &mesh.indices {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            let fnormal = face_normal(a, b, c);
            for &i in t {
                let v = vertex(i as usize, fnormal);
                let key: [u32; 11] = bytemuck::cast(v);
                let index = *seen.entry(key).or_insert_with(|| {
                    vertices.push(v);
                    vertices.len() as u32 - 1
                });
                indices.push(index);
            }
        }
        Ok(PreparedMesh { vertices, indices })
    } else {
        let vertices = (0..n).map(|i| vertex(i, mesh.normals[i])).collect();
        let indices = mesh.indices.iter().flatten().copied().collect();
        Ok(PreparedMesh { vertices, indices })
    }
}

/// Unit normal of triangle (a, b, c) by the right-hand rule; zero for degenerate triangles
/// (the shader then falls back to the screen-space geometric normal).
pub(crate) fn face_normal(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> [f32; 3] {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len > 0.0 {
        [n[0] / len, n[1] / len, n[2] / len]
    } else {
        [0.0, 0.0, 0.0]
    }
}

/// Converts a 1/3/4-channel sRGB image to tightly packed RGBA8 for an `Rgba8UnormSrgb` texture.
pub(crate) fn to_rgba8(img: &ras_scene::Image) -> Result<Vec<u8>, RenderError> {
    let px = img.width as usize * img.height as usize;
    let c = img.channels as usize;
    if img.width == 0 || img.height == 0 {
        return Err(RenderError::InvalidMesh("texture has zero size".into()));
    }
    if !matches!(c, 1 | 3 | 4) || img.data.len() != px * c {
        return Err(RenderError::InvalidMesh(format!(
            "texture {}x{} with {} channels has {} bytes",
            img.width,
            img.height,
            c,
            img.data.len()
        )));
    }
    let mut out = Vec::with_capacity(px * 4);
    for p in img.data.chunks_exact(c) {
        match c {
            1 => out.extend_from_slice(&[p[0], p[0], p[0], 255]),
            3 => out.extend_from_slice(&[p[0], p[1], p[2], 255]),
            _ => out.extend_from_slice(p),
        }
    }
    Ok(out)
}

/// sRGB byte -> linear, and back: mip levels are averaged in linear light so that
/// minified textures keep their brightness (averaging sRGB bytes darkens contrasty patterns).
fn srgb_to_linear(v: u8) -> f32 {
    let c = v as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let s = if c <= 0.0031308 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round() as u8
}

/// Full mip chain of an RGBA8 sRGB image (level 0 first), 2x2 box filter in linear light;
/// odd sizes clamp the last row/column. Mipmaps matter because metrics and alignment render
/// assets far smaller than their textures; without them the renders alias and shimmer.
pub(crate) fn mip_chain(rgba: Vec<u8>, width: u32, height: u32) -> Vec<(u32, u32, Vec<u8>)> {
    let lut: Vec<f32> = (0..=255u8).map(srgb_to_linear).collect();
    let mut levels = vec![(width, height, rgba)];
    while let Some((w, h, prev)) = levels.last().map(|l| (l.0, l.1, &l.2)) {
        if w == 1 && h == 1 {
            break;
        }
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let mut next = vec![0u8; (nw * nh * 4) as usize];
        for y in 0..nh {
            for x in 0..nw {
                let mut acc = [0.0f32; 4];
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let sx = (2 * x + dx).min(w - 1);
                    let sy = (2 * y + dy).min(h - 1);
                    let i = ((sy * w + sx) * 4) as usize;
                    for k in 0..3 {
                        acc[k] += lut[prev[i + k] as usize];
                    }
                    acc[3] += prev[i + 3] as f32;
                }
                let o = ((y * nw + x) * 4) as usize;
                for k in 0..3 {
                    next[o + k] = linear_to_srgb(acc[k] / 4.0);
                }
                next[o + 3] = (acc[3] / 4.0).round() as u8;
            }
        }
        levels.push((nw, nh, next));
    }
    levels
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_normals_deindex_and_follow_winding() {
        let mesh = Mesh {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            indices: vec![[0, 1, 2]],
            ..Default::default()
        };
        let p = prepare(&mesh).expect("valid mesh");
        assert_eq!(p.vertices.len(), 3);
        assert_eq!(p.vertices[0].normal, [0.0, 0.0, 1.0]);
        assert_eq!(p.vertices[0].color, DEFAULT_GREY);
    }

    #[test]
    fn flat_normals_share_only_identical_corners() {
        // A subdivided box: corners are shared within a face, never across faces (normals
        // differ), and every triangle still sees exactly the attributes it had unshared.
        let mesh = crate::demo::subdivided_box([0.0; 3], [1.0, 2.0, 3.0], 4, [0.5; 3]);
        let p = prepare(&mesh).expect("valid mesh");
        assert_eq!(p.indices.len(), mesh.indices.len() * 3);
        assert!(
            p.vertices.len() <= 6 * 5 * 5,
            "{} vertices",
            p.vertices.len()
        );
        for (t, tri) in mesh.indices.iter().zip(p.indices.chunks(3)) {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            let n = face_normal(a, b, c);
            for (&i, &j) in t.iter().zip(tri) {
                let v = p.vertices[j as usize];
                assert_eq!((v.pos, v.normal), (mesh.positions[i as usize], n));
            }
        }
    }

    #[test]
    fn mip_chain_averages_in_linear_light() {
        // Black/white checker: the 1x1 level is linear 0.5, i.e. sRGB 188, not 128.
        let rgba = [
            0u8, 0, 0, 255, 255, 255, 255, 255, 255, 255, 255, 255, 0, 0, 0, 255,
        ];
        let chain = mip_chain(rgba.to_vec(), 2, 2);
        assert_eq!(chain.len(), 2);
        assert_eq!(chain[1].2, vec![188, 188, 188, 255]);
        let chain = mip_chain(vec![7; 5 * 3 * 4], 5, 3);
        let sizes: Vec<_> = chain.iter().map(|l| (l.0, l.1)).collect();
        assert_eq!(sizes, vec![(5, 3), (2, 1), (1, 1)]);
        assert!(chain.iter().all(|l| l.2.iter().all(|&v| v == 7)));
    }

    #[test]
    fn rejects_out_of_range_indices_and_bad_attributes() {
        let mut mesh = Mesh {
            positions: vec![[0.0; 3]; 3],
            indices: vec![[0, 1, 3]],
            ..Default::default()
        };
        assert!(matches!(prepare(&mesh), Err(RenderError::InvalidMesh(_))));
        mesh.indices = vec![[0, 1, 2]];
        mesh.colors = vec![[1.0; 3]; 2];
        assert!(matches!(prepare(&mesh), Err(RenderError::InvalidMesh(_))));
    }
}
