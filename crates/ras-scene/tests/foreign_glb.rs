//! GLBs as other writers lay them out. The two files in `data/` were written by trimesh 5.2
//! (`trimesh.creation.box(extents=(1, 2, 3))` with u8 RGBA vertex colours; a textured quad with
//! a 2x2 PNG), the library SAM 3D Objects exports its meshes with.

use ras_scene::gltf::read_glb;

fn data(name: &str) -> Vec<u8> {
    std::fs::read(format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

#[test]
fn trimesh_vertex_colours_are_normalised_u8_rgba() {
    let g = read_glb(&data("trimesh_vertex_colors.glb")).unwrap();
    let (_, m) = &g.meshes[0];
    assert_eq!(m.positions.len(), 8);
    assert_eq!(m.positions[0], [-0.5, -1.0, -1.5]);
    assert_eq!(m.indices.len(), 12);
    assert_eq!(m.indices[0], [1, 3, 0]);
    assert_eq!(m.colors.len(), 8);
    assert_eq!(m.colors[0], [1.0, 0.0, 0.0]);
    assert_eq!(m.colors[2], [0.0, 0.0, 1.0]);
    // RGBA (255, 255, 255, 128): the alpha is dropped, not mistaken for the next colour.
    assert_eq!(m.colors[3], [1.0, 1.0, 1.0]);
    assert_eq!(m.colors[4], [1.0, 0.0, 0.0]);
}

#[test]
fn trimesh_texture_without_optional_fields() {
    // Its material has no name or metallicFactor and its texture no sampler.
    let g = read_glb(&data("trimesh_textured.glb")).unwrap();
    let (_, m) = &g.meshes[0];
    assert_eq!(m.uvs.len(), 4);
    let t = m.texture.as_ref().expect("texture");
    assert_eq!((t.width, t.height), (2, 2));
    assert_eq!(&t.data[..3], &[255, 0, 0]);
}

/// A GLB with interleaved POSITION + NORMAL (byteStride 24), u16 indices and u16-normalised
/// RGB colours, assembled by hand.
fn interleaved() -> Vec<u8> {
    let pos = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let mut bin = Vec::new();
    for p in pos {
        for v in p.iter().chain(&[0.0f32, 0.0, 1.0]) {
            bin.extend_from_slice(&v.to_le_bytes());
        }
    }
    for i in [0u16, 1, 2, 0] {
        // The 4th u16 pads the view to 8 bytes.
        bin.extend_from_slice(&i.to_le_bytes());
    }
    for c in [[65535u16, 0, 0], [0, 65535, 0], [0, 0, 32768]] {
        for v in c {
            bin.extend_from_slice(&v.to_le_bytes());
        }
    }
    bin.extend_from_slice(&[0, 0]);
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "translation": [1.0, 2.0, 3.0]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "COLOR_0": 3}, "indices": 2}]}],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 72, "byteStride": 24},
            {"buffer": 0, "byteOffset": 72, "byteLength": 8},
            {"buffer": 0, "byteOffset": 80, "byteLength": 20}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 0, "byteOffset": 12, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5123, "normalized": true, "count": 3, "type": "VEC3"}
        ]
    });
    let mut js = serde_json::to_vec(&json).unwrap();
    while !js.len().is_multiple_of(4) {
        js.push(b' ');
    }
    let total = 12 + 8 + js.len() + 8 + bin.len();
    let mut out = Vec::new();
    for v in [
        0x4654_6C67u32,
        2,
        total as u32,
        js.len() as u32,
        0x4E4F_534A,
    ] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&js);
    for v in [bin.len() as u32, 0x004E_4942] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&bin);
    out
}

#[test]
fn interleaved_views_u16_indices_and_u16_colours() {
    let g = read_glb(&interleaved()).unwrap();
    let (_, m) = &g.meshes[0];
    assert_eq!(
        m.positions,
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    );
    assert_eq!(m.normals, vec![[0.0, 0.0, 1.0]; 3]);
    assert_eq!(m.indices, vec![[0, 1, 2]]);
    assert_eq!(m.colors[0], [1.0, 0.0, 0.0]);
    assert!((m.colors[2][2] - 32768.0 / 65535.0).abs() < 1e-7);
    assert_eq!(g.nodes[0].matrix[(0, 3)], 1.0);
}

#[test]
fn a_stride_smaller_than_an_element_is_an_error_not_garbage() {
    let mut b = interleaved();
    let key = b"\"byteStride\":24";
    let at = b.windows(key.len()).position(|w| w == key).unwrap();
    b[at + 13..at + 15].copy_from_slice(b" 8");
    let e = read_glb(&b).err().unwrap().to_string();
    assert!(e.contains("byteStride 8"), "{e}");
}
