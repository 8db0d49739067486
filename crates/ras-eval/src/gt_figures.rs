//! Figures that depend only on the ground truth, kept between evaluations.
//!
//! Three parts of an evaluation never look at the prediction: the ground truth's MuJoCo
//! settle (exporting it means a convex decomposition of every object: about 35 s of a hard
//! scene's 50 s on 2 cores), its renders from the held-out cameras (half of the visual
//! stage), and its sampling floor (the ground truth against an independent sampling of
//! itself). A bench scores several graphs on each scene and a user re-evaluates after every
//! change, so recomputing them each time is most of the cost of those evaluations.
//!
//! A [`FigureStore`] keeps them under keys of the ground truth's *content*
//! ([`ground_truth_digest`]: its scene file, cameras and every mesh buffer), the settings
//! that shape them and a per-figure version constant, never a path: a regenerated scene
//! with the same bytes hits, an edited one misses. The figures are bit-identical to what a
//! fresh computation gives (the same code made them), and a report says which came from the
//! store. Bump the figure's version constant whenever its code changes what it computes for
//! the same inputs.

use ras_scene::{Image, Mesh};
use ras_synth::loader::LoadedScene;

/// Keeps figures that depend only on the ground truth between evaluations (the binary backs
/// it with the run cache, so `ras cache gc` and `clear` cover it). Keys are content digests;
/// a store that cannot read or write simply misses: an evaluation never fails because of it.
pub trait FigureStore: Sync {
    /// The bytes saved under `key`, if any.
    fn load(&self, key: &[u8; 32]) -> Option<Vec<u8>>;
    /// Saves `bytes` under `key` (best effort); `seconds` is what computing them took.
    fn save(&self, key: &[u8; 32], bytes: &[u8], seconds: f64);
}

/// A [`FigureStore`] in memory: for callers that evaluate many predictions against the same
/// ground truths within one process (benches, tests), with no cache folder.
#[derive(Default)]
pub struct MemoryFigureStore(std::sync::Mutex<std::collections::HashMap<[u8; 32], Vec<u8>>>);

impl MemoryFigureStore {
    /// Entries kept so far.
    pub fn len(&self) -> usize {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Whether nothing was kept yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl FigureStore for MemoryFigureStore {
    fn load(&self, key: &[u8; 32]) -> Option<Vec<u8>> {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(key)
            .cloned()
    }

    fn save(&self, key: &[u8; 32], bytes: &[u8], _seconds: f64) {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(*key, bytes.to_vec());
    }
}

/// Digest of everything in a loaded ground truth an evaluation can read: the scene file
/// (objects, poses, labels, mounts, relations, room), the cameras and each canonical mesh's
/// buffers (positions, normals, colours, texture coordinates, triangles, texture).
pub fn ground_truth_digest(gt: &LoadedScene) -> [u8; 32] {
    let mut h = KeyHasher::new("ground truth");
    h.json(&gt.gt);
    h.json(&gt.cameras);
    h.part(&gt.fps.to_le_bytes());
    for m in &gt.meshes {
        mesh(&mut h, m);
    }
    h.finish()
}

fn mesh(h: &mut KeyHasher, m: &Mesh) {
    h.floats(m.positions.iter().flatten().copied());
    h.floats(m.normals.iter().flatten().copied());
    h.floats(m.colors.iter().flatten().copied());
    h.floats(m.uvs.iter().flatten().copied());
    let mut idx = Vec::with_capacity(12 * m.indices.len());
    for i in m.indices.iter().flatten() {
        idx.extend_from_slice(&i.to_le_bytes());
    }
    h.part(&idx);
    match &m.texture {
        Some(t) => {
            h.part(&[1]);
            image(h, t);
        }
        None => {
            h.part(&[0]);
        }
    }
}

fn image(h: &mut KeyHasher, t: &Image) {
    h.part(&t.width.to_le_bytes());
    h.part(&t.height.to_le_bytes());
    h.part(&[t.channels]);
    h.part(&t.data);
}

/// Builds a store key from length-prefixed parts, so that no two different part lists give
/// the same byte stream.
pub struct KeyHasher(blake3::Hasher);

impl KeyHasher {
    /// A key for the figure named `domain` (the name separates figures of one ground truth).
    pub fn new(domain: &str) -> Self {
        let mut h = blake3::Hasher::new();
        h.update(b"ras-eval ground-truth figures\0");
        h.update(env!("CARGO_PKG_VERSION").as_bytes());
        let mut k = KeyHasher(h);
        k.part(domain.as_bytes());
        k
    }

    /// Adds one part.
    pub fn part(&mut self, b: &[u8]) -> &mut Self {
        self.0.update(&(b.len() as u64).to_le_bytes());
        self.0.update(b);
        self
    }

    /// Adds a value's JSON (settings, cameras, options).
    pub fn json<T: serde::Serialize + ?Sized>(&mut self, v: &T) -> &mut Self {
        let bytes = serde_json::to_vec(v).expect("key parts serialise");
        self.part(&bytes)
    }

    fn floats(&mut self, values: impl Iterator<Item = f32>) -> &mut Self {
        let mut b = Vec::new();
        for v in values {
            b.extend_from_slice(&v.to_le_bytes());
        }
        self.part(&b)
    }

    /// The key.
    pub fn finish(&self) -> [u8; 32] {
        *self.0.finalize().as_bytes()
    }
}

/// A JSON figure from the store, if present and readable.
pub fn load_json<T: serde::de::DeserializeOwned>(
    store: Option<&dyn FigureStore>,
    key: &[u8; 32],
) -> Option<T> {
    serde_json::from_slice(&store?.load(key)?).ok()
}

/// Saves a JSON figure (no-op without a store).
pub fn save_json<T: serde::Serialize>(
    store: Option<&dyn FigureStore>,
    key: &[u8; 32],
    v: &T,
    seconds: f64,
) {
    if let Some(s) = store {
        s.save(
            key,
            &serde_json::to_vec(v).expect("figures serialise"),
            seconds,
        );
    }
}

/// Images from the store (lossless PNGs, framed by [`save_images`]), if all are readable.
pub fn load_images(store: Option<&dyn FigureStore>, key: &[u8; 32]) -> Option<Vec<Image>> {
    let bytes = store?.load(key)?;
    let mut rest = bytes.as_slice();
    let mut take = |n: usize| -> Option<&[u8]> {
        (rest.len() >= n).then(|| {
            let (a, b) = rest.split_at(n);
            rest = b;
            a
        })
    };
    let count = u32::from_le_bytes(take(4)?.try_into().ok()?) as usize;
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        let len = u64::from_le_bytes(take(8)?.try_into().ok()?) as usize;
        out.push(ras_backends::image_util::decode_png(take(len)?).ok()?);
    }
    Some(out)
}

/// Saves images as lossless PNGs (a count, then each PNG after its length).
pub fn save_images(
    store: Option<&dyn FigureStore>,
    key: &[u8; 32],
    images: &[Image],
    seconds: f64,
) {
    let Some(s) = store else { return };
    let mut out = (images.len() as u32).to_le_bytes().to_vec();
    for img in images {
        let Ok(png) = ras_backends::image_util::encode_png(img) else {
            return;
        };
        out.extend_from_slice(&(png.len() as u64).to_le_bytes());
        out.extend_from_slice(&png);
    }
    s.save(key, &out, seconds);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_come_back_bit_identical_and_a_truncated_entry_misses() {
        let store = MemoryFigureStore::default();
        let key = KeyHasher::new("test").finish();
        let mut a = Image::new(7, 5, 3);
        for (i, v) in a.data.iter_mut().enumerate() {
            *v = (i * 37 % 251) as u8;
        }
        let b = Image::new(3, 2, 3);
        save_images(Some(&store), &key, &[a.clone(), b.clone()], 0.0);
        assert_eq!(load_images(Some(&store), &key), Some(vec![a, b]));
        let mut bytes = store.load(&key).unwrap();
        bytes.truncate(bytes.len() - 3);
        store.save(&key, &bytes, 0.0);
        assert_eq!(load_images(Some(&store), &key), None);
    }

    #[test]
    fn key_parts_are_length_prefixed() {
        let mut x = KeyHasher::new("d");
        x.part(b"ab").part(b"c");
        let mut y = KeyHasher::new("d");
        y.part(b"a").part(b"bc");
        assert_ne!(x.finish(), y.finish());
        assert_ne!(KeyHasher::new("d").finish(), KeyHasher::new("e").finish());
    }
}
