//! [`Mast3rOnnx`]: dense-descriptor matching (MASt3R) through ONNX Runtime.
//!
//! Contract: inputs `img1`, `img2` f32 (or f16) `[1,3,H,W]`, RGB normalised to [-1, 1]
//! (`x / 127.5 - 1`, MASt3R's ImgNorm with mean = std = 0.5); outputs `desc1`, `desc2`
//! `[1,H,W,D]`. The community exporter's layout is accepted unchanged too: its descriptor
//! outputs are `desc_1`, `desc_2` (beside `pts3d_*`, `conf_*`, unused here), and its extra
//! inputs `true_shape1`, `true_shape2` (i64 `[1,2]`) get `[H, W]`. Both images are
//! resized to `input_width` x (aspect-preserving height, a multiple of 16, MASt3R's patch size)
//! computed from image `a`; static export sizes override that.
//!
//! Matching is MASt3R's own `fast_reciprocal_NNs` (as its demo and sparse global alignment
//! call it: `subsample_or_initxy1=8`, `dist='dot'`, `pixel_tol=0`), ported exactly: start from
//! a stride-8 grid in image `a` (offset 4), find each point's best dot-product match among ALL
//! pixels of `b`, then that pixel's best match among all pixels of `a`, and repeat from there
//! for up to 10 rounds; a pair counts once neither end moves (a reciprocal pair), pairs still
//! moving after 10 rounds are dropped, and the result is unique and sorted by `a`'s pixel. The
//! descriptors are L2-normalised first: MASt3R's head already outputs unit descriptors, so this
//! is its dot product up to rounding, and exports whose head does not normalise still match by
//! cosine instead of by descriptor length. Then
//! MASt3R's border filter drops matches within `border_px` (3) model pixels of either image's
//! edge. A mask on `b` restricts `b`'s side of the search to the mask. A grid-only search (both
//! sides on the stride grid) was this backend's first version; on the descriptors of MASt3R's
//! real architecture (random weights, 512x512) it kept 7 pairs, none of them among the 78 that
//! MASt3R's own matcher returns, while this port returns exactly those 78 (`tests/real_exports.rs`).
//! The dense search is done as blocked matrix products, ~2·N_grid·H·W·D flops a round.

use std::path::PathBuf;

use ort::value::TensorElementType;
use ras_scene::{Image, Mask};
use serde::{Deserialize, Serialize};

use crate::ort_runtime::{f32_input, i64_input, take, OnnxModel, Provider};
use crate::{image_util, BackendError, Matcher, PixelMatch};

/// Config of `mast3r-onnx` (`backends.match`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mast3rOnnxConfig {
    /// The ONNX export (contract in the module docs); relative paths resolve against the config file.
    pub model: PathBuf,
    /// ONNX Runtime library; see [`crate::ort_runtime`] for the fallbacks.
    pub ort_dylib: Option<PathBuf>,
    /// Model input width (512 for MASt3R; tests use small sizes).
    pub input_width: u32,
    /// Start-grid stride in model pixels (MASt3R's `subsample`, 8).
    pub stride: u32,
    /// Matches closer than this to a border (model pixels, as MASt3R filters) are dropped.
    pub border_px: f32,
    /// Rounds of the reciprocal search (MASt3R's `max_iter`, 10).
    pub max_rounds: usize,
    /// ORT intra-op threads (0 = ORT default).
    pub threads: usize,
    /// Execution providers, tried in order (`cpu`, `cuda`, `cuda:N`, `tensorrt`); unset:
    /// env `RAS_ORT_PROVIDERS`, else `cpu` (see [`crate::ort_runtime`]).
    pub providers: Vec<Provider>,
}

impl Default for Mast3rOnnxConfig {
    fn default() -> Self {
        Mast3rOnnxConfig {
            model: "models/mast3r.onnx".into(),
            ort_dylib: None,
            input_width: 512,
            stride: 8,
            border_px: 3.0,
            max_rounds: 10,
            threads: 0,
            providers: Vec::new(),
        }
    }
}

/// MASt3R matcher on an ONNX export (contract and matching rule in the module docs).
pub struct Mast3rOnnx {
    cfg: Mast3rOnnxConfig,
    model: OnnxModel,
    static_hw: (Option<u32>, Option<u32>),
    /// Descriptor output names: `desc1`/`desc2` or `desc_1`/`desc_2`.
    desc: [&'static str; 2],
    true_shape: bool,
}

const NAME: &str = "mast3r-onnx";

impl Mast3rOnnx {
    /// Loads the export and checks its signature (input/output names, types, ranks).
    pub fn new(cfg: Mast3rOnnxConfig) -> Result<Self, BackendError> {
        let model = OnnxModel::load(
            NAME,
            &cfg.model,
            cfg.ort_dylib.as_deref(),
            cfg.threads,
            &cfg.providers,
        )?;
        let s = model.expect_input("img1", TensorElementType::Float32, 4, &[(0, 1), (1, 3)])?;
        model.expect_input("img2", TensorElementType::Float32, 4, &[(0, 1), (1, 3)])?;
        let desc = if model.has_output("desc_1") && !model.has_output("desc1") {
            ["desc_1", "desc_2"]
        } else {
            ["desc1", "desc2"]
        };
        for n in desc {
            model.expect_output(n, TensorElementType::Float32, &[4])?;
        }
        let true_shape = model.has_input("true_shape1");
        if true_shape {
            for n in ["true_shape1", "true_shape2"] {
                model.expect_input(n, TensorElementType::Int64, 2, &[(0, 1), (1, 2)])?;
            }
        }
        let extra: Vec<&str> = model
            .inputs
            .iter()
            .map(|(n, _)| n.as_str())
            .filter(|n| !["img1", "img2", "true_shape1", "true_shape2"].contains(n))
            .collect();
        if !extra.is_empty() {
            return Err(model.err(format!(
                "unexpected inputs {extra:?}; expected img1, img2 and optionally true_shape1, true_shape2"
            )));
        }
        let dim = |d: i64| (d > 0).then_some(d as u32);
        Ok(Mast3rOnnx {
            static_hw: (dim(s[2]), dim(s[3])),
            cfg,
            model,
            desc,
            true_shape,
        })
    }

    /// What was loaded, for `ras models check`.
    pub fn summary(&self) -> String {
        format!(
            "{}: {}, descriptors {}/{}{}, on {}",
            self.model
                .file
                .file_name()
                .unwrap_or_default()
                .to_string_lossy(),
            self.model.describe_input("img1"),
            self.desc[0],
            self.desc[1],
            if self.true_shape {
                ", true_shape inputs"
            } else {
                ""
            },
            self.model.provider
        )
    }

    /// Model input `(width, height)` for an image of `w` x `h`: the static export size, else `input_width` and the aspect-preserving multiple of 16.
    pub fn input_size(&self, w: u32, h: u32) -> (u32, u32) {
        let iw = self.static_hw.1.unwrap_or(self.cfg.input_width);
        let ih = self.static_hw.0.unwrap_or_else(|| {
            (((h as f64 * iw as f64 / w as f64 / 16.0).round() as u32).max(1)) * 16
        });
        (iw, ih)
    }

    fn tensor(img: &Image, iw: u32, ih: u32) -> Vec<f32> {
        let mut out = vec![0f32; 3 * (iw * ih) as usize];
        image_util::write_chw(img, iw, ih, &mut out, |x| x as f32 / 127.5 - 1.0);
        out
    }
}

/// Row-major `[n, dim]` descriptors, some of whose rows can be searched.
struct DescSet<'a> {
    data: &'a [f32],
    dim: usize,
    /// Searchable rows (all when `None`), gathered contiguously for the matrix products.
    rows: Option<(Vec<usize>, Vec<f32>)>,
}

/// L2-normalised rows.
fn normalised(data: &[f32], dim: usize) -> Vec<f32> {
    let mut out = data.to_vec();
    for v in out.chunks_mut(dim.max(1)) {
        let n = v.iter().map(|a| a * a).sum::<f32>().sqrt().max(1e-12);
        v.iter_mut().for_each(|a| *a /= n);
    }
    out
}

impl<'a> DescSet<'a> {
    fn new(data: &'a [f32], dim: usize, allowed: Option<&[bool]>) -> Self {
        let rows = allowed.map(|ok| {
            let idx: Vec<usize> = (0..ok.len()).filter(|&i| ok[i]).collect();
            let mut g = Vec::with_capacity(idx.len() * dim);
            for &i in &idx {
                g.extend_from_slice(&data[i * dim..(i + 1) * dim]);
            }
            (idx, g)
        });
        DescSet { data, dim, rows }
    }

    fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }

    /// For each query row, the searchable row with the largest dot product (first on ties, as
    /// torch.max), or `None` when nothing is searchable.
    fn nearest(&self, queries: &[&[f32]]) -> Vec<Option<usize>> {
        use ndarray::{linalg::general_mat_mul, Array2, ArrayView2};
        let d = self.dim;
        let (idx, db): (Option<&[usize]>, &[f32]) = match &self.rows {
            Some((i, g)) => (Some(i), g),
            None => (None, self.data),
        };
        let n = db.len() / d.max(1);
        if n == 0 || d == 0 {
            return vec![None; queries.len()];
        }
        const QB: usize = 512;
        const DB: usize = 4096;
        let mut out = Vec::with_capacity(queries.len());
        let mut sims = Array2::<f32>::zeros((QB, DB));
        for qs in queries.chunks(QB) {
            let q = Array2::from_shape_fn((qs.len(), d), |(r, c)| qs[r][c]);
            let mut best = vec![(f32::NEG_INFINITY, 0usize); qs.len()];
            for start in (0..n).step_by(DB) {
                let len = DB.min(n - start);
                let blk = ArrayView2::from_shape((len, d), &db[start * d..(start + len) * d])
                    .expect("block shape");
                let mut s = sims.slice_mut(ndarray::s![..qs.len(), ..len]);
                general_mat_mul(1.0, &q, &blk.t(), 0.0, &mut s);
                for (r, row) in s.rows().into_iter().enumerate() {
                    for (c, &v) in row.iter().enumerate() {
                        if v > best[r].0 {
                            best[r] = (v, start + c);
                        }
                    }
                }
            }
            out.extend(best.into_iter().map(|(_, j)| Some(idx.map_or(j, |i| i[j]))));
        }
        out
    }
}

/// MASt3R's `fast_reciprocal_NNs(d1, d2, subsample_or_initxy1=stride, dist='dot')`: unique
/// `(pixel in 1, pixel in 2)` pairs (flat `y * w + x` indices), sorted by pixel 1 then 2.
fn reciprocal_nns(
    set1: &DescSet,
    (w1, h1): (usize, usize),
    set2: &DescSet,
    stride: usize,
    max_rounds: usize,
) -> Vec<(usize, usize)> {
    const UNSET: usize = usize::MAX;
    let mut xy1: Vec<usize> = (stride / 2..h1)
        .step_by(stride)
        .flat_map(|y| (stride / 2..w1).step_by(stride).map(move |x| y * w1 + x))
        .collect();
    xy1.sort_unstable();
    let n = xy1.len();
    let mut xy2 = vec![UNSET; n];
    let (mut old1, mut old2) = (xy1.clone(), xy2.clone());
    let mut notyet = vec![true; n];
    let mut round = 0;
    while notyet.iter().any(|&b| b) {
        let todo: Vec<usize> = (0..n).filter(|&i| notyet[i]).collect();
        let q: Vec<&[f32]> = todo.iter().map(|&i| set1.row(xy1[i])).collect();
        for (&i, nn) in todo.iter().zip(set2.nearest(&q)) {
            xy2[i] = nn.unwrap_or(UNSET);
            // Nothing searchable in 2: the seed stops here and is dropped below (xy2 unset).
            notyet[i] = nn.is_some() && old2[i] != xy2[i];
        }
        let todo: Vec<usize> = (0..n).filter(|&i| notyet[i]).collect();
        let q: Vec<&[f32]> = todo.iter().map(|&i| set2.row(xy2[i])).collect();
        for (&i, nn) in todo.iter().zip(set1.nearest(&q)) {
            xy1[i] = nn.unwrap_or(UNSET);
            notyet[i] = old1[i] != xy1[i];
        }
        round += 1;
        if round >= max_rounds {
            break;
        }
        old1.clone_from(&xy1);
        old2.clone_from(&xy2);
    }
    let mut pairs: Vec<(usize, usize)> = (0..n)
        .filter(|&i| !notyet[i] && xy2[i] != UNSET && xy1[i] != UNSET)
        .map(|i| (xy1[i], xy2[i]))
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    pairs
}

impl Matcher for Mast3rOnnx {
    fn name(&self) -> &str {
        NAME
    }

    fn match_pair(
        &self,
        a: &Image,
        b: &Image,
        mask_b: Option<&Mask>,
    ) -> Result<Vec<PixelMatch>, BackendError> {
        let (iw, ih) = self.input_size(a.width, a.height);
        let (iwu, ihu) = (iw as usize, ih as usize);
        let m = &self.model;
        let mut inputs = vec![
            f32_input(m, "img1", vec![1, 3, ihu, iwu], Self::tensor(a, iw, ih))?,
            f32_input(m, "img2", vec![1, 3, ihu, iwu], Self::tensor(b, iw, ih))?,
        ];
        if self.true_shape {
            for n in ["true_shape1", "true_shape2"] {
                inputs.push(i64_input(m, n, vec![1, 2], vec![ih as i64, iw as i64])?);
            }
        }
        let mut outs = m.run(inputs)?;
        let [n1, n2] = self.desc;
        let d1 = take(m, &mut outs, n1)?;
        let d2 = take(m, &mut outs, n2)?;
        for (t, n) in [(&d1, n1), (&d2, n2)] {
            if t.shape.len() != 4 || t.shape[..3] != [1, ihu, iwu] || t.shape[3] != d1.shape[3] {
                return Err(m.err(format!(
                    "output `{n}` has shape {:?}; expected [1,{ihu},{iwu},D]",
                    t.shape
                )));
            }
        }
        let d = d1.shape[3];
        let allowed = mask_b.map(|mk| {
            let mk = image_util::resize_mask(mk, iw, ih);
            (0..ihu * iwu)
                .map(|i| mk.get((i % iwu) as u32, (i / iwu) as u32))
                .collect::<Vec<bool>>()
        });
        let (n1, n2) = (normalised(&d1.data, d), normalised(&d2.data, d));
        let set1 = DescSet::new(&n1, d, None);
        let set2 = DescSet::new(&n2, d, allowed.as_deref());
        let pairs = reciprocal_nns(
            &set1,
            (iwu, ihu),
            &set2,
            self.cfg.stride.max(1) as usize,
            self.cfg.max_rounds.max(1),
        );
        let (sax, say) = (a.width as f32 / iw as f32, a.height as f32 / ih as f32);
        let (sbx, sby) = (b.width as f32 / iw as f32, b.height as f32 / ih as f32);
        let bp = self.cfg.border_px;
        let inside = |i: usize| {
            let (x, y) = ((i % iwu) as f32, (i / iwu) as f32);
            x >= bp && y >= bp && x < iw as f32 - bp && y < ih as f32 - bp
        };
        let centre = |i: usize, sx: f32, sy: f32| {
            [((i % iwu) as f32 + 0.5) * sx, ((i / iwu) as f32 + 0.5) * sy]
        };
        let mut out = Vec::new();
        for (i1, i2) in pairs {
            if !(inside(i1) && inside(i2)) {
                continue;
            }
            let score = set1
                .row(i1)
                .iter()
                .zip(set2.row(i2))
                .map(|(x, y)| x * y)
                .sum();
            out.push(PixelMatch {
                a: centre(i1, sax, say),
                b: centre(i2, sbx, sby),
                score,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Image 1 is 4x3 with the single grid point (2, 2) = pixel 10 (stride 4); image 2 is
    /// one pixel.
    fn sets() -> (Vec<f32>, Vec<f32>) {
        let mut a = [[0.0, 1.0]; 12];
        a[9] = [1.0, 0.0];
        a[10] = [1.0, 0.2];
        (normalised(&a.concat(), 2), normalised(&[1.0, 0.05], 2))
    }

    #[test]
    fn a_grid_point_that_is_not_reciprocal_moves_to_one_that_is() {
        let (a, b) = sets();
        let (s1, s2) = (DescSet::new(&a, 2, None), DescSet::new(&b, 2, None));
        // Round 1: 10 -> b0 -> 9 (pixel 9 is closer to b0 than pixel 10 is), so not yet
        // converged; round 2: 9 -> b0 again, a reciprocal pair.
        assert_eq!(reciprocal_nns(&s1, (4, 3), &s2, 4, 10), vec![(9, 0)]);
        // With a single round, as a grid-to-grid check would be, the point is lost.
        assert!(reciprocal_nns(&s1, (4, 3), &s2, 4, 1).is_empty());
    }

    #[test]
    fn a_mask_that_excludes_everything_gives_no_matches() {
        let (a, b) = sets();
        let (s1, s2) = (
            DescSet::new(&a, 2, None),
            DescSet::new(&b, 2, Some(&[false])),
        );
        assert!(reciprocal_nns(&s1, (4, 3), &s2, 4, 10).is_empty());
    }

    #[test]
    fn blocked_nearest_matches_a_plain_scan() {
        // More rows than one block, with the best row in the second block.
        let n = 5000;
        let mut db: Vec<f32> = (0..n * 3)
            .map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5)
            .collect();
        db[4500 * 3..4500 * 3 + 3].copy_from_slice(&[10.0, 10.0, 10.0]);
        let set = DescSet::new(&db, 3, None);
        let q: &[f32] = &[1.0, 1.0, 1.0];
        assert_eq!(set.nearest(&[q]), vec![Some(4500)]);
        let scan = (0..n)
            .max_by(|&i, &j| {
                let d = |k: usize| db[k * 3] - db[k * 3 + 1] + db[k * 3 + 2];
                d(i).total_cmp(&d(j))
            })
            .unwrap();
        assert_eq!(set.nearest(&[&[1.0, -1.0, 1.0]]), vec![Some(scan)]);
    }
}
