//! Minimal glTF 2.0 binary (GLB) writer and reader for [`Mesh`]es.
//!
//! Why our own: the project needs byte-identical output for identical input (ground-truth files
//! are compared by hash), and only a small subset of glTF — one primitive per mesh with
//! POSITION / NORMAL / COLOR_0 / TEXCOORD_0, u32 indices, an optional embedded PNG base-colour
//! texture, and nodes with names, matrices and `extras`. The reader takes that subset as other
//! writers lay it out too: any glTF component type an attribute may have (normalised u8/u16
//! vertex colours in RGB or RGBA, as trimesh and so SAM 3D Objects write them; u8/u16/u32
//! indices), interleaved buffer views (`byteStride`), and optional JSON fields left out. It is
//! still not a general glTF loader (one primitive per mesh, embedded PNG textures only).
//!
//! Layout written: one buffer (the GLB BIN chunk); each attribute, the indices and each PNG get
//! their own buffer view, 4-byte aligned. POSITION accessors carry exact `min`/`max` (the
//! validator compares them to the data). Node transforms are written as column-major matrices,
//! which must be decomposable into TRS (they are when built from a [`Sim3`]).

use crate::{Image, Mesh, Sim3};
use nalgebra::Matrix4;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::io::Cursor;

/// Errors from encoding or decoding GLB files.
#[derive(Debug, thiserror::Error)]
pub enum GltfError {
    /// The bytes are not a GLB container we understand, or the scene is inconsistent.
    #[error("invalid GLB: {0}")]
    Format(String),
    /// JSON chunk could not be (de)serialised.
    #[error("GLB JSON chunk: {0}")]
    Json(#[from] serde_json::Error),
    /// Embedded PNG could not be encoded or decoded.
    #[error("GLB texture: {0}")]
    Image(String),
}

/// One node of a [`GltfScene`]. Nodes form a forest through `children` (indices into
/// [`GltfScene::nodes`]); nodes that are nobody's child are the scene roots.
#[derive(Clone, Debug, PartialEq)]
pub struct GltfNode {
    /// glTF node name, shown by viewers (the exporter names objects by their file stem).
    pub name: String,
    /// Index into [`GltfScene::meshes`].
    pub mesh: Option<usize>,
    /// Local transform (parent <- node), column vectors.
    pub matrix: Matrix4<f64>,
    /// Child nodes, transformed by this node's matrix.
    pub children: Vec<usize>,
    /// Free-form JSON attached to the node (glTF `extras`); `Value::Null` = none.
    pub extras: Value,
}

impl GltfNode {
    /// A node showing `mesh` with the similarity transform `pose`.
    pub fn with_pose(name: impl Into<String>, mesh: Option<usize>, pose: &Sim3) -> Self {
        GltfNode {
            name: name.into(),
            mesh,
            matrix: pose.to_matrix(),
            children: Vec::new(),
            extras: Value::Null,
        }
    }
}

/// A set of named meshes and nodes: what one GLB file holds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GltfScene {
    /// `(name, mesh)` pairs.
    pub meshes: Vec<(String, Mesh)>,
    /// Every node; roots are the nodes no other node lists as a child.
    pub nodes: Vec<GltfNode>,
}

impl GltfScene {
    /// World (scene-root) matrix of node `i`, composing parents' transforms.
    pub fn world_matrix(&self, i: usize) -> Matrix4<f64> {
        let mut m = self.nodes[i].matrix;
        let mut cur = i;
        // Parents are found by search; scenes here are small and shallow.
        while let Some(p) = self.nodes.iter().position(|n| n.children.contains(&cur)) {
            m = self.nodes[p].matrix * m;
            cur = p;
        }
        m
    }
}

// ---- JSON schema subset (field order is the serialisation order: keep it stable) ----

#[derive(Serialize, Deserialize, Default)]
struct Root {
    asset: Asset,
    #[serde(default)]
    scene: usize,
    #[serde(default)]
    scenes: Vec<SceneJ>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    nodes: Vec<NodeJ>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    meshes: Vec<MeshJ>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    materials: Vec<MaterialJ>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    textures: Vec<TextureJ>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    images: Vec<ImageJ>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    samplers: Vec<SamplerJ>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    accessors: Vec<AccessorJ>,
    #[serde(default, rename = "bufferViews", skip_serializing_if = "Vec::is_empty")]
    buffer_views: Vec<BufferViewJ>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    buffers: Vec<BufferJ>,
}

#[derive(Serialize, Deserialize, Default)]
struct Asset {
    version: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    generator: Option<String>,
}

#[derive(Serialize, Deserialize, Default)]
struct SceneJ {
    #[serde(default)]
    nodes: Vec<usize>,
}

#[derive(Serialize, Deserialize, Default)]
struct NodeJ {
    #[serde(default)]
    name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mesh: Option<usize>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    children: Vec<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    matrix: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    translation: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rotation: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    scale: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Value::is_null")]
    extras: Value,
}

#[derive(Serialize, Deserialize, Default)]
struct MeshJ {
    #[serde(default)]
    name: String,
    primitives: Vec<PrimitiveJ>,
}

#[derive(Serialize, Deserialize, Default)]
struct PrimitiveJ {
    attributes: Attributes,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    indices: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    material: Option<usize>,
    #[serde(default = "triangles")]
    mode: u32,
}

fn triangles() -> u32 {
    4
}

#[derive(Serialize, Deserialize, Default)]
struct Attributes {
    #[serde(rename = "POSITION")]
    position: usize,
    #[serde(rename = "NORMAL", default, skip_serializing_if = "Option::is_none")]
    normal: Option<usize>,
    #[serde(rename = "COLOR_0", default, skip_serializing_if = "Option::is_none")]
    color: Option<usize>,
    #[serde(
        rename = "TEXCOORD_0",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    texcoord: Option<usize>,
}

#[derive(Serialize, Deserialize, Default)]
#[serde(default)]
struct MaterialJ {
    name: String,
    #[serde(rename = "pbrMetallicRoughness")]
    pbr: PbrJ,
    #[serde(rename = "doubleSided")]
    double_sided: bool,
}

#[derive(Serialize, Deserialize, Default)]
#[serde(default)]
struct PbrJ {
    #[serde(
        rename = "baseColorTexture",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    base_color_texture: Option<TexRefJ>,
    #[serde(rename = "metallicFactor")]
    metallic_factor: f64,
    #[serde(rename = "roughnessFactor")]
    roughness_factor: f64,
}

#[derive(Serialize, Deserialize, Default)]
struct TexRefJ {
    index: usize,
}

#[derive(Serialize, Deserialize, Default)]
#[serde(default)]
struct TextureJ {
    sampler: usize,
    source: usize,
}

#[derive(Serialize, Deserialize, Default)]
#[serde(default)]
struct ImageJ {
    #[serde(rename = "bufferView")]
    buffer_view: usize,
    #[serde(rename = "mimeType")]
    mime_type: String,
}

#[derive(Serialize, Deserialize, Default)]
#[serde(default)]
struct SamplerJ {
    #[serde(rename = "magFilter")]
    mag_filter: u32,
    #[serde(rename = "minFilter")]
    min_filter: u32,
    #[serde(rename = "wrapS")]
    wrap_s: u32,
    #[serde(rename = "wrapT")]
    wrap_t: u32,
}

#[derive(Serialize, Deserialize, Default)]
struct AccessorJ {
    #[serde(rename = "bufferView")]
    buffer_view: usize,
    #[serde(rename = "byteOffset", default)]
    byte_offset: usize,
    #[serde(rename = "componentType")]
    component_type: u32,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    normalized: bool,
    count: usize,
    #[serde(rename = "type")]
    kind: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    min: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max: Option<Vec<f64>>,
}

#[derive(Serialize, Deserialize, Default)]
struct BufferViewJ {
    buffer: usize,
    #[serde(rename = "byteOffset", default)]
    byte_offset: usize,
    #[serde(rename = "byteLength")]
    byte_length: usize,
    #[serde(
        rename = "byteStride",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    byte_stride: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    target: Option<u32>,
}

#[derive(Serialize, Deserialize, Default)]
struct BufferJ {
    #[serde(rename = "byteLength")]
    byte_length: usize,
}

const BYTE: u32 = 5120;
const UNSIGNED_BYTE: u32 = 5121;
const SHORT: u32 = 5122;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;
const FLOAT: u32 = 5126;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const GLB_MAGIC: u32 = 0x4654_6C67;
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

struct BinBuilder {
    bin: Vec<u8>,
    views: Vec<BufferViewJ>,
    accessors: Vec<AccessorJ>,
}

impl BinBuilder {
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while self.bin.len() & 3 != 0 {
            self.bin.push(0);
        }
        self.views.push(BufferViewJ {
            buffer: 0,
            byte_offset: self.bin.len(),
            byte_length: bytes.len(),
            byte_stride: None,
            target,
        });
        self.bin.extend_from_slice(bytes);
        self.views.len() - 1
    }

    fn floats<const N: usize>(&mut self, data: &[[f32; N]], with_bounds: bool) -> usize {
        let mut bytes = Vec::with_capacity(data.len() * N * 4);
        for v in data {
            for c in v {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        let (min, max) = if with_bounds {
            let mut lo = [f32::INFINITY; N];
            let mut hi = [f32::NEG_INFINITY; N];
            for v in data {
                for k in 0..N {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
            (
                Some(lo.iter().map(|&x| x as f64).collect()),
                Some(hi.iter().map(|&x| x as f64).collect()),
            )
        } else {
            (None, None)
        };
        self.accessors.push(AccessorJ {
            buffer_view: view,
            byte_offset: 0,
            component_type: FLOAT,
            normalized: false,
            count: data.len(),
            kind: format!("VEC{N}"),
            min,
            max,
        });
        self.accessors.len() - 1
    }
}

/// Normal vectors must be unit length for the validator; zero vectors get +y.
fn unit_normals(n: &[[f32; 3]]) -> Vec<[f32; 3]> {
    n.iter()
        .map(|v| {
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if l > 1e-12 {
                [v[0] / l, v[1] / l, v[2] / l]
            } else {
                [0.0, 1.0, 0.0]
            }
        })
        .collect()
}

fn encode_png(img: &Image) -> Result<Vec<u8>, GltfError> {
    use image::ImageEncoder;
    let color = match img.channels {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        4 => image::ExtendedColorType::Rgba8,
        c => return Err(GltfError::Image(format!("unsupported channel count {c}"))),
    };
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&img.data, img.width, img.height, color)
        .map_err(|e| GltfError::Image(e.to_string()))?;
    Ok(out)
}

fn decode_png(bytes: &[u8]) -> Result<Image, GltfError> {
    let dynimg = image::ImageReader::with_format(Cursor::new(bytes), image::ImageFormat::Png)
        .decode()
        .map_err(|e| GltfError::Image(e.to_string()))?;
    let (channels, data, w, h) = match dynimg {
        image::DynamicImage::ImageLuma8(b) => (1, b.as_raw().clone(), b.width(), b.height()),
        image::DynamicImage::ImageRgba8(b) => (4, b.as_raw().clone(), b.width(), b.height()),
        other => {
            let b = other.to_rgb8();
            (3, b.as_raw().clone(), b.width(), b.height())
        }
    };
    Ok(Image {
        width: w,
        height: h,
        channels,
        data,
    })
}

/// Encodes `scene` as a GLB. Deterministic: identical input gives identical bytes.
///
/// Meshes with a texture and UVs get TEXCOORD_0 and a textured material; otherwise per-vertex
/// colours (linear RGB) become COLOR_0. Empty normals are omitted (viewers then compute flat
/// normals). All meshes are double-sided because room structure is seen from inside.
pub fn write_glb(scene: &GltfScene) -> Result<Vec<u8>, GltfError> {
    let mut b = BinBuilder {
        bin: Vec::new(),
        views: Vec::new(),
        accessors: Vec::new(),
    };
    let mut root = Root {
        asset: Asset {
            version: "2.0".into(),
            generator: Some("ras-scene gltf".into()),
        },
        ..Default::default()
    };
    for (name, mesh) in &scene.meshes {
        let n = mesh.positions.len();
        if n == 0 || mesh.indices.is_empty() {
            return Err(GltfError::Format(format!("mesh '{name}' is empty")));
        }
        if let Some(t) = mesh.indices.iter().flatten().find(|&&i| i as usize >= n) {
            return Err(GltfError::Format(format!(
                "mesh '{name}' index {t} out of range ({n} vertices)"
            )));
        }
        let position = b.floats(&mesh.positions, true);
        let normal =
            (mesh.normals.len() == n).then(|| b.floats(&unit_normals(&mesh.normals), false));
        let textured = mesh.texture.is_some() && mesh.uvs.len() == n;
        let color = (!textured && mesh.colors.len() == n).then(|| {
            let c: Vec<[f32; 3]> = mesh
                .colors
                .iter()
                .map(|c| c.map(|x| x.clamp(0.0, 1.0)))
                .collect();
            b.floats(&c, false)
        });
        let texcoord = textured.then(|| b.floats(&mesh.uvs, false));
        let mut idx = Vec::with_capacity(mesh.indices.len() * 12);
        for i in mesh.indices.iter().flatten() {
            idx.extend_from_slice(&i.to_le_bytes());
        }
        let iview = b.view(&idx, Some(ELEMENT_ARRAY_BUFFER));
        b.accessors.push(AccessorJ {
            buffer_view: iview,
            byte_offset: 0,
            component_type: UNSIGNED_INT,
            normalized: false,
            count: mesh.indices.len() * 3,
            kind: "SCALAR".into(),
            min: None,
            max: None,
        });
        let indices = b.accessors.len() - 1;
        let base_color_texture = match (&mesh.texture, textured) {
            (Some(img), true) => {
                let png = encode_png(img)?;
                let view = b.view(&png, None);
                root.images.push(ImageJ {
                    buffer_view: view,
                    mime_type: "image/png".into(),
                });
                if root.samplers.is_empty() {
                    root.samplers.push(SamplerJ {
                        mag_filter: 9729,
                        min_filter: 9729,
                        wrap_s: 10497,
                        wrap_t: 10497,
                    });
                }
                root.textures.push(TextureJ {
                    sampler: 0,
                    source: root.images.len() - 1,
                });
                Some(TexRefJ {
                    index: root.textures.len() - 1,
                })
            }
            _ => None,
        };
        root.materials.push(MaterialJ {
            name: name.clone(),
            pbr: PbrJ {
                base_color_texture,
                metallic_factor: 0.0,
                roughness_factor: 0.9,
            },
            double_sided: true,
        });
        root.meshes.push(MeshJ {
            name: name.clone(),
            primitives: vec![PrimitiveJ {
                attributes: Attributes {
                    position,
                    normal,
                    color,
                    texcoord,
                },
                indices: Some(indices),
                material: Some(root.materials.len() - 1),
                mode: 4,
            }],
        });
    }
    let mut is_child = vec![false; scene.nodes.len()];
    for node in &scene.nodes {
        for &c in &node.children {
            if c >= scene.nodes.len() {
                return Err(GltfError::Format(format!("child index {c} out of range")));
            }
            is_child[c] = true;
        }
        if node.mesh.is_some_and(|m| m >= scene.meshes.len()) {
            return Err(GltfError::Format(format!(
                "node '{}' refers to a missing mesh",
                node.name
            )));
        }
        let identity = node.matrix == Matrix4::identity();
        root.nodes.push(NodeJ {
            name: node.name.clone(),
            mesh: node.mesh,
            children: node.children.clone(),
            matrix: (!identity).then(|| node.matrix.as_slice().to_vec()),
            extras: node.extras.clone(),
            ..Default::default()
        });
    }
    root.scenes.push(SceneJ {
        nodes: (0..scene.nodes.len()).filter(|&i| !is_child[i]).collect(),
    });
    while b.bin.len() & 3 != 0 {
        b.bin.push(0);
    }
    root.buffers.push(BufferJ {
        byte_length: b.bin.len(),
    });
    root.accessors = b.accessors;
    root.buffer_views = b.views;

    let mut json = serde_json::to_vec(&root)?;
    while json.len() & 3 != 0 {
        json.push(b' ');
    }
    let total = 12 + 8 + json.len() + 8 + b.bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(&GLB_MAGIC.to_le_bytes());
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&(b.bin.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
    out.extend_from_slice(&b.bin);
    Ok(out)
}

fn u32_at(b: &[u8], at: usize) -> Result<u32, GltfError> {
    b.get(at..at + 4)
        .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
        .ok_or_else(|| GltfError::Format("truncated".into()))
}

fn view_bytes<'a>(root: &Root, bin: &'a [u8], view: usize) -> Result<&'a [u8], GltfError> {
    let v = root
        .buffer_views
        .get(view)
        .ok_or_else(|| GltfError::Format(format!("bufferView {view} missing")))?;
    bin.get(v.byte_offset..v.byte_offset + v.byte_length)
        .ok_or_else(|| GltfError::Format(format!("bufferView {view} out of range")))
}

/// The elements of accessor `acc` as f32 components (`N` of them; a wider element, e.g. RGBA
/// for an RGB attribute, is cut to `N` when `allow_wider`). Normalised integers map to
/// [0, 1] / [-1, 1] as glTF defines; `byteStride` is honoured.
fn read_elements<const N: usize>(
    root: &Root,
    bin: &[u8],
    acc: usize,
    allow_wider: bool,
) -> Result<Vec<[f32; N]>, GltfError> {
    let (width, vals) = read_accessor(root, bin, acc)?;
    if width != N && !(allow_wider && width > N) {
        return Err(GltfError::Format(format!(
            "accessor {acc}: {width} components per element, expected {N}"
        )));
    }
    Ok(vals
        .chunks_exact(width)
        .map(|c| std::array::from_fn(|k| c[k]))
        .collect())
}

/// (components per element, all components) of accessor `acc`.
fn read_accessor(root: &Root, bin: &[u8], acc: usize) -> Result<(usize, Vec<f32>), GltfError> {
    let a = root
        .accessors
        .get(acc)
        .ok_or_else(|| GltfError::Format(format!("accessor {acc} missing")))?;
    let width = match a.kind.as_str() {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" => 4,
        k => {
            return Err(GltfError::Format(format!(
                "accessor {acc}: unsupported type {k}"
            )))
        }
    };
    let size = match a.component_type {
        BYTE | UNSIGNED_BYTE => 1,
        SHORT | UNSIGNED_SHORT => 2,
        UNSIGNED_INT | FLOAT => 4,
        c => {
            return Err(GltfError::Format(format!(
                "accessor {acc}: unknown componentType {c}"
            )))
        }
    };
    let view = root
        .buffer_views
        .get(a.buffer_view)
        .ok_or_else(|| GltfError::Format(format!("bufferView {} missing", a.buffer_view)))?;
    let bytes = view_bytes(root, bin, a.buffer_view)?;
    let elem = width * size;
    let stride = view.byte_stride.unwrap_or(elem);
    if stride < elem {
        return Err(GltfError::Format(format!(
            "accessor {acc}: byteStride {stride} is smaller than an element ({elem} bytes)"
        )));
    }
    let (ty, norm) = (a.component_type, a.normalized);
    let comp = |c: &[u8]| -> f32 {
        match (ty, norm) {
            (FLOAT, _) => f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
            (UNSIGNED_BYTE, true) => c[0] as f32 / 255.0,
            (UNSIGNED_SHORT, true) => u16::from_le_bytes([c[0], c[1]]) as f32 / 65535.0,
            (BYTE, true) => (c[0] as i8 as f32 / 127.0).max(-1.0),
            (SHORT, true) => (i16::from_le_bytes([c[0], c[1]]) as f32 / 32767.0).max(-1.0),
            (UNSIGNED_BYTE, false) => c[0] as f32,
            (UNSIGNED_SHORT, false) => u16::from_le_bytes([c[0], c[1]]) as f32,
            (BYTE, false) => c[0] as i8 as f32,
            (SHORT, false) => i16::from_le_bytes([c[0], c[1]]) as f32,
            _ => u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32,
        }
    };
    let mut out = Vec::with_capacity(a.count * width);
    for i in 0..a.count {
        let at = a.byte_offset + i * stride;
        let e = bytes
            .get(at..at + elem)
            .ok_or_else(|| GltfError::Format(format!("accessor {acc} out of range")))?;
        out.extend(e.chunks_exact(size).map(comp));
    }
    Ok((width, out))
}

/// Triangle indices: u8, u16 or u32 scalars (exact, not through f32).
fn read_indices(root: &Root, bin: &[u8], acc: usize) -> Result<Vec<u32>, GltfError> {
    let a = root
        .accessors
        .get(acc)
        .ok_or_else(|| GltfError::Format(format!("accessor {acc} missing")))?;
    let size = match a.component_type {
        UNSIGNED_BYTE => 1,
        UNSIGNED_SHORT => 2,
        UNSIGNED_INT => 4,
        c => {
            return Err(GltfError::Format(format!(
                "index accessor {acc}: componentType {c} is not u8, u16 or u32"
            )))
        }
    };
    let bytes = view_bytes(root, bin, a.buffer_view)?;
    let bytes = bytes
        .get(a.byte_offset..a.byte_offset + a.count * size)
        .ok_or_else(|| GltfError::Format("index accessor out of range".into()))?;
    Ok(bytes
        .chunks_exact(size)
        .map(|c| match size {
            1 => c[0] as u32,
            2 => u16::from_le_bytes([c[0], c[1]]) as u32,
            _ => u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
        })
        .collect())
}

fn node_matrix(n: &NodeJ) -> Matrix4<f64> {
    if let Some(m) = n.matrix.as_ref().filter(|m| m.len() == 16) {
        return Matrix4::from_column_slice(m);
    }
    let t = n.translation.clone().unwrap_or_else(|| vec![0.0; 3]);
    let r = n
        .rotation
        .clone()
        .unwrap_or_else(|| vec![0.0, 0.0, 0.0, 1.0]);
    let s = n.scale.clone().unwrap_or_else(|| vec![1.0; 3]);
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        r[3], r[0], r[1], r[2],
    ));
    let mut m = q.to_homogeneous();
    for c in 0..3 {
        for row in 0..3 {
            m[(row, c)] *= s[c];
        }
    }
    m[(0, 3)] = t[0];
    m[(1, 3)] = t[1];
    m[(2, 3)] = t[2];
    m
}

/// Decodes a GLB written by [`write_glb`] (or any GLB within the same subset: triangle
/// primitives, float attributes, u32 indices, PNG textures in buffer views). Only the first
/// primitive of each mesh is read.
pub fn read_glb(bytes: &[u8]) -> Result<GltfScene, GltfError> {
    if u32_at(bytes, 0)? != GLB_MAGIC || u32_at(bytes, 4)? != 2 {
        return Err(GltfError::Format("not a glTF 2 binary".into()));
    }
    let json_len = u32_at(bytes, 12)? as usize;
    if u32_at(bytes, 16)? != CHUNK_JSON {
        return Err(GltfError::Format("first chunk is not JSON".into()));
    }
    let json = bytes
        .get(20..20 + json_len)
        .ok_or_else(|| GltfError::Format("truncated JSON chunk".into()))?;
    let root: Root = serde_json::from_slice(json)?;
    let bin_at = 20 + json_len;
    let bin: &[u8] = if bytes.len() >= bin_at + 8 && u32_at(bytes, bin_at + 4)? == CHUNK_BIN {
        let len = u32_at(bytes, bin_at)? as usize;
        bytes
            .get(bin_at + 8..bin_at + 8 + len)
            .ok_or_else(|| GltfError::Format("truncated BIN chunk".into()))?
    } else {
        &[]
    };
    let mut scene = GltfScene::default();
    for m in &root.meshes {
        let p = m
            .primitives
            .first()
            .ok_or_else(|| GltfError::Format(format!("mesh '{}' has no primitive", m.name)))?;
        let mut mesh = Mesh {
            positions: read_elements::<3>(&root, bin, p.attributes.position, false)?,
            ..Default::default()
        };
        if let Some(a) = p.attributes.normal {
            mesh.normals = read_elements::<3>(&root, bin, a, false)?;
        }
        if let Some(a) = p.attributes.color {
            // RGBA colours (trimesh writes u8 RGBA) lose their alpha.
            mesh.colors = read_elements::<3>(&root, bin, a, true)?;
        }
        if let Some(a) = p.attributes.texcoord {
            mesh.uvs = read_elements::<2>(&root, bin, a, false)?;
        }
        let flat: Vec<u32> = match p.indices {
            Some(ia) => read_indices(&root, bin, ia)?,
            None => (0..mesh.positions.len() as u32).collect(),
        };
        mesh.indices = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let tex = p
            .material
            .and_then(|mi| root.materials.get(mi))
            .and_then(|mat| mat.pbr.base_color_texture.as_ref())
            .and_then(|t| root.textures.get(t.index))
            .and_then(|t| root.images.get(t.source));
        if let Some(img) = tex {
            mesh.texture = Some(decode_png(view_bytes(&root, bin, img.buffer_view)?)?);
        }
        scene.meshes.push((m.name.clone(), mesh));
    }
    for n in &root.nodes {
        scene.nodes.push(GltfNode {
            name: n.name.clone(),
            mesh: n.mesh,
            matrix: node_matrix(n),
            children: n.children.clone(),
            extras: n.extras.clone(),
        });
    }
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn quad() -> Mesh {
        Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ],
            normals: vec![[0.0, 0.0, 1.0]; 4],
            colors: vec![
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                [1.0, 1.0, 1.0],
            ],
            uvs: vec![],
            indices: vec![[0, 1, 2], [0, 2, 3]],
            texture: None,
        }
    }

    #[test]
    fn round_trip_colours_textures_nodes() {
        let mut textured = quad();
        textured.colors.clear();
        textured.uvs = vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
        textured.texture = Some(Image {
            width: 2,
            height: 2,
            channels: 3,
            data: vec![255, 0, 0, 0, 255, 0, 0, 0, 255, 9, 9, 9],
        });
        let pose = Sim3::new(
            1.5,
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
            Vector3::new(1.0, 2.0, 3.0),
        );
        let mut child = GltfNode::with_pose("b", Some(1), &pose);
        child.extras = serde_json::json!({"id": 7});
        let scene = GltfScene {
            meshes: vec![("a".into(), quad()), ("b".into(), textured.clone())],
            nodes: vec![
                GltfNode {
                    children: vec![1],
                    ..GltfNode::with_pose("root", Some(0), &Sim3::identity())
                },
                child,
            ],
        };
        let bytes = write_glb(&scene).unwrap();
        assert_eq!(bytes.len() % 4, 0);
        assert_eq!(bytes, write_glb(&scene).unwrap(), "deterministic");
        let back = read_glb(&bytes).unwrap();
        assert_eq!(back.meshes[0].1, quad());
        assert_eq!(back.meshes[1].1, textured);
        assert_eq!(back.nodes[1].name, "b");
        assert_eq!(back.nodes[1].extras["id"], 7);
        assert!((back.world_matrix(1) - pose.to_matrix()).norm() < 1e-12);
    }
}
