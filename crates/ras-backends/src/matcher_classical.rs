//! [`ClassicalMatcher`]: weight-free pixel matching (Shi-Tomasi corners + BRIEF descriptors).
//!
//! WHY: the alignment stage needs *some* matcher when no MASt3R model is configured (the
//! out-of-the-box synthetic benchmark, CI), and it must be deterministic and fast on a CPU.
//! Real-vs-rendered pairs in stage 4 differ mostly by a small pose error, so rotation invariance
//! (ORB's orientation step) is not needed and would cost distinctiveness; BRIEF on a smoothed
//! image with a mutual-nearest-neighbour check and Lowe's ratio test is enough.
//!
//! Pipeline: grey image -> 3x3 box blur -> Sobel gradients -> structure tensor over a 5x5
//! window -> minimum eigenvalue (Shi-Tomasi) -> non-maximum suppression -> strongest
//! `max_features` -> 256-bit BRIEF over a 31x31 patch (fixed pseudo-random pairs) -> Hamming
//! matching with ratio test and mutual check. Keypoints in `b` are restricted to `mask_b`.

use ras_scene::{Image, Mask};
use serde::{Deserialize, Serialize};

use crate::{image_util, BackendError, Matcher, PixelMatch};

/// Config of the `classical` matcher (`backends.match`); the defaults suit 640x480 frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassicalMatcherConfig {
    /// Strongest corners kept per image.
    pub max_features: usize,
    /// Lowe ratio: best distance must be below `ratio` times the second best.
    pub ratio: f32,
    /// Largest Hamming distance (of 256 bits) accepted.
    pub max_hamming: u32,
    /// Absolute floor on the Shi-Tomasi response (grey in [0, 1]); rejects flat regions and
    /// sensor noise, which is why a textureless image yields no matches.
    pub min_response: f32,
    /// Corners must be the maximum within this radius.
    pub nms_radius: usize,
}

impl Default for ClassicalMatcherConfig {
    fn default() -> Self {
        ClassicalMatcherConfig {
            max_features: 1500,
            ratio: 0.8,
            max_hamming: 70,
            min_response: 2e-3,
            nms_radius: 3,
        }
    }
}

/// The weight-free corner + BRIEF matcher (algorithm in the module docs).
#[derive(Clone, Debug, Default)]
pub struct ClassicalMatcher {
    cfg: ClassicalMatcherConfig,
}

/// Half size of the BRIEF patch (31x31); keypoints closer to the border are dropped.
const PATCH: i32 = 15;
const BITS: usize = 256;

struct Features {
    pts: Vec<(usize, usize)>,
    desc: Vec<[u64; 4]>,
}

impl ClassicalMatcher {
    /// A matcher with these settings (nothing to load).
    pub fn new(cfg: ClassicalMatcherConfig) -> Self {
        ClassicalMatcher { cfg }
    }

    fn features(&self, img: &Image, mask: Option<&Mask>) -> Features {
        let (w, h) = (img.width as usize, img.height as usize);
        let grey = box_blur(&image_util::to_grey_f32(img), w, h);
        let resp = shi_tomasi(&grey, w, h);
        let b = PATCH as usize + 1;
        let r = self.cfg.nms_radius;
        let mut cands: Vec<(f32, usize, usize)> = Vec::new();
        for y in b.max(r)..h.saturating_sub(b.max(r)) {
            for x in b.max(r)..w.saturating_sub(b.max(r)) {
                let v = resp[y * w + x];
                if v < self.cfg.min_response {
                    continue;
                }
                if let Some(m) = mask {
                    if m.width as usize == w && m.height as usize == h && !m.get(x as u32, y as u32)
                    {
                        continue;
                    }
                }
                let mut is_max = true;
                'n: for yy in y - r..=y + r {
                    for xx in x - r..=x + r {
                        let o = resp[yy * w + xx];
                        // Ties broken by position so plateaus keep exactly one corner.
                        if o > v || (o == v && (yy, xx) < (y, x)) {
                            is_max = false;
                            break 'n;
                        }
                    }
                }
                if is_max {
                    cands.push((v, x, y));
                }
            }
        }
        cands.sort_by(|a, b| b.0.total_cmp(&a.0));
        cands.truncate(self.cfg.max_features);
        let pairs = brief_pairs();
        let pts: Vec<(usize, usize)> = cands.iter().map(|c| (c.1, c.2)).collect();
        let desc = pts
            .iter()
            .map(|&(x, y)| describe(&grey, w, x, y, &pairs))
            .collect();
        Features { pts, desc }
    }
}

fn box_blur(g: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut out = vec![0.0; g.len()];
    for y in 0..h {
        for x in 0..w {
            let (mut s, mut n) = (0.0, 0.0);
            for yy in y.saturating_sub(1)..(y + 2).min(h) {
                for xx in x.saturating_sub(1)..(x + 2).min(w) {
                    s += g[yy * w + xx];
                    n += 1.0;
                }
            }
            out[y * w + x] = s / n;
        }
    }
    out
}

/// Minimum eigenvalue of the 5x5-summed structure tensor of Sobel gradients.
fn shi_tomasi(g: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut ixx = vec![0.0f32; g.len()];
    let mut iyy = vec![0.0f32; g.len()];
    let mut ixy = vec![0.0f32; g.len()];
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let p = |dx: isize, dy: isize| {
                g[(y as isize + dy) as usize * w + (x as isize + dx) as usize]
            };
            let gx =
                (p(1, -1) + 2.0 * p(1, 0) + p(1, 1) - p(-1, -1) - 2.0 * p(-1, 0) - p(-1, 1)) / 8.0;
            let gy =
                (p(-1, 1) + 2.0 * p(0, 1) + p(1, 1) - p(-1, -1) - 2.0 * p(0, -1) - p(1, -1)) / 8.0;
            let i = y * w + x;
            ixx[i] = gx * gx;
            iyy[i] = gy * gy;
            ixy[i] = gx * gy;
        }
    }
    let mut out = vec![0.0f32; g.len()];
    for y in 2..h.saturating_sub(2) {
        for x in 2..w.saturating_sub(2) {
            let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
            for yy in y - 2..=y + 2 {
                for xx in x - 2..=x + 2 {
                    let i = yy * w + xx;
                    a += ixx[i];
                    b += ixy[i];
                    c += iyy[i];
                }
            }
            let tr = a + c;
            let det = a * c - b * b;
            let disc = ((tr * tr / 4.0) - det).max(0.0).sqrt();
            out[y * w + x] = tr / 2.0 - disc;
        }
    }
    out
}

/// 256 fixed test pairs inside the patch, drawn from an isotropic Gaussian (sigma = patch/5,
/// BRIEF's G II layout) with a fixed-seed generator so descriptors are reproducible.
fn brief_pairs() -> Vec<[i32; 4]> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut gauss = move || {
        let (u1, u2) = (next().max(1e-12), next());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    };
    let sigma = (2 * PATCH + 1) as f64 / 5.0;
    let mut clampi = move || ((gauss() * sigma).round() as i32).clamp(-PATCH, PATCH);
    (0..BITS)
        .map(|_| [clampi(), clampi(), clampi(), clampi()])
        .collect()
}

fn describe(g: &[f32], w: usize, x: usize, y: usize, pairs: &[[i32; 4]]) -> [u64; 4] {
    let mut d = [0u64; 4];
    let at = |dx: i32, dy: i32| g[(y as i32 + dy) as usize * w + (x as i32 + dx) as usize];
    for (k, p) in pairs.iter().enumerate() {
        if at(p[0], p[1]) < at(p[2], p[3]) {
            d[k / 64] |= 1 << (k % 64);
        }
    }
    d
}

fn hamming(a: &[u64; 4], b: &[u64; 4]) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum()
}

/// Best and second-best distance and the best index of `q` among `set`.
fn nearest(q: &[u64; 4], set: &[[u64; 4]]) -> Option<(usize, u32, u32)> {
    let (mut bi, mut bd, mut sd) = (usize::MAX, u32::MAX, u32::MAX);
    for (i, d) in set.iter().enumerate() {
        let h = hamming(q, d);
        if h < bd {
            sd = bd;
            bd = h;
            bi = i;
        } else if h < sd {
            sd = h;
        }
    }
    (bi != usize::MAX).then_some((bi, bd, sd))
}

impl Matcher for ClassicalMatcher {
    fn name(&self) -> &str {
        "classical (shi-tomasi + brief)"
    }

    fn match_pair(
        &self,
        a: &Image,
        b: &Image,
        mask_b: Option<&Mask>,
    ) -> Result<Vec<PixelMatch>, BackendError> {
        if let Some(m) = mask_b {
            if m.width != b.width || m.height != b.height {
                return Err(BackendError::Failed {
                    backend: self.name().into(),
                    message: format!(
                        "mask_b is {}x{} but image b is {}x{}",
                        m.width, m.height, b.width, b.height
                    ),
                });
            }
        }
        let fa = self.features(a, None);
        let fb = self.features(b, mask_b);
        let mut out = Vec::new();
        for (ia, da) in fa.desc.iter().enumerate() {
            let Some((ib, best, second)) = nearest(da, &fb.desc) else {
                break;
            };
            if best > self.cfg.max_hamming
                || (second != u32::MAX && best as f32 >= self.cfg.ratio * second as f32)
            {
                continue;
            }
            // Mutual check: a's descriptor must also be b's nearest.
            if nearest(&fb.desc[ib], &fa.desc).map(|n| n.0) != Some(ia) {
                continue;
            }
            let (pa, pb) = (fa.pts[ia], fb.pts[ib]);
            out.push(PixelMatch {
                a: [pa.0 as f32 + 0.5, pa.1 as f32 + 0.5],
                b: [pb.0 as f32 + 0.5, pb.1 as f32 + 0.5],
                score: 1.0 - best as f32 / BITS as f32,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Smooth random texture: a sum of random blobs, like a rendered cluttered surface.
    fn texture(w: u32, h: u32, seed: u64) -> Image {
        let mut s = seed;
        let mut rnd = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 33) as f32 / (1u64 << 31) as f32
        };
        let blobs: Vec<(f32, f32, f32, f32)> = (0..120)
            .map(|_| {
                (
                    rnd() * w as f32,
                    rnd() * h as f32,
                    2.0 + rnd() * 5.0,
                    rnd() * 2.0 - 1.0,
                )
            })
            .collect();
        let mut img = Image::new(w, h, 3);
        for y in 0..h {
            for x in 0..w {
                let mut v = 0.5f32;
                for &(bx, by, r, a) in &blobs {
                    let d2 = (x as f32 - bx).powi(2) + (y as f32 - by).powi(2);
                    v += 0.35 * a * (-d2 / (r * r)).exp();
                }
                let v = (v.clamp(0.0, 1.0) * 255.0) as u8;
                let i = ((y * w + x) * 3) as usize;
                img.data[i..i + 3].copy_from_slice(&[v, v / 2 + 60, 255 - v]);
            }
        }
        img
    }

    /// `src` shifted by (dx, dy): b(x, y) = src(x - dx, y - dy); uncovered pixels grey.
    fn shifted(src: &Image, dx: i32, dy: i32) -> Image {
        let mut out = Image::new(src.width, src.height, 3);
        out.data.fill(128);
        for y in 0..src.height as i32 {
            for x in 0..src.width as i32 {
                let (sx, sy) = (x - dx, y - dy);
                if sx >= 0 && sy >= 0 && sx < src.width as i32 && sy < src.height as i32 {
                    let d = ((y * src.width as i32 + x) * 3) as usize;
                    out.data[d..d + 3].copy_from_slice(src.pixel(sx as u32, sy as u32));
                }
            }
        }
        out
    }

    #[test]
    fn translated_copy_recovers_the_shift() {
        let a = texture(160, 120, 7);
        let b = shifted(&a, 9, -5);
        let m = ClassicalMatcher::default()
            .match_pair(&a, &b, None)
            .unwrap();
        assert!(m.len() >= 20, "only {} matches", m.len());
        let good = m
            .iter()
            .filter(|p| {
                ((p.b[0] - p.a[0]) - 9.0).abs() <= 1.0 && ((p.b[1] - p.a[1]) + 5.0).abs() <= 1.0
            })
            .count();
        assert!(
            good as f64 > 0.8 * m.len() as f64,
            "{good} of {} matches agree with the shift",
            m.len()
        );
    }

    #[test]
    fn mask_b_restricts_matches() {
        let a = texture(160, 120, 11);
        let b = shifted(&a, 4, 3);
        let mut mask = Mask::new(160, 120);
        for y in 20..100 {
            for x in 80..150 {
                mask.data[y * 160 + x] = 1;
            }
        }
        let m = ClassicalMatcher::default()
            .match_pair(&a, &b, Some(&mask))
            .unwrap();
        assert!(!m.is_empty());
        assert!(m.iter().all(|p| mask.get(p.b[0] as u32, p.b[1] as u32)));
        let wrong = Mask::new(10, 10);
        assert!(ClassicalMatcher::default()
            .match_pair(&a, &b, Some(&wrong))
            .is_err());
    }

    #[test]
    fn textureless_images_give_no_matches() {
        let mut flat = Image::new(120, 90, 3);
        flat.data.fill(140);
        // Faint noise, below any real texture.
        for (i, v) in flat.data.iter_mut().enumerate() {
            *v = v.wrapping_add((i * 31 % 3) as u8);
        }
        let m = ClassicalMatcher::default()
            .match_pair(&flat, &flat.clone(), None)
            .unwrap();
        assert!(m.len() <= 2, "{} matches on a flat image", m.len());
    }
}
