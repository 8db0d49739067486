//! Evaluation metrics of the C3DR protocol: point-set geometry (MonoSDF style) and image
//! fidelity (PSNR, SSIM).
//!
//! Geometry metrics compare dense surface samples (see [`crate::sampling::sample_surface`]);
//! every nearest-neighbour query goes through a k-d tree and runs in parallel.

use nalgebra::{Point3, Vector3};
use ras_scene::Image;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{GeomError, Result};
use crate::spatial_index::KdTree;

/// Default precision/recall threshold (5 cm in metres), as in MonoSDF.
pub const DEFAULT_FSCORE_THRESHOLD: f64 = 0.05;

/// Geometry metrics between a predicted and a ground-truth surface sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeometryMetrics {
    /// Mean distance pred → nearest GT.
    pub accuracy: f64,
    /// Mean distance GT → nearest pred.
    pub completeness: f64,
    /// `(accuracy + completeness) / 2`.
    pub chamfer: f64,
    /// Fraction of pred points within the threshold of GT.
    pub precision: f64,
    /// Fraction of GT points within the threshold of pred.
    pub recall: f64,
    /// `2PR / (P + R)`, 0 when both are 0.
    pub fscore: f64,
    /// Mean of `|n_pred · n_gt(nearest)|` over both directions, averaged.
    pub normal_consistency: f64,
}

/// Computes [`GeometryMetrics`]. Normals need not be unit length (they are normalised; a zero
/// normal contributes 0). Errors on empty sets, point/normal count mismatch, non-finite values
/// or a non-positive threshold.
pub fn geometry_metrics(
    pred: &[Point3<f32>],
    pred_normals: &[Vector3<f32>],
    gt: &[Point3<f32>],
    gt_normals: &[Vector3<f32>],
    threshold: f64,
) -> Result<GeometryMetrics> {
    if pred.is_empty() || gt.is_empty() {
        return Err(GeomError::TooFew {
            what: "points in each set",
            needed: 1,
            got: 0,
        });
    }
    if pred.len() != pred_normals.len() {
        return Err(GeomError::SizeMismatch {
            what: "prediction points and normals",
            left: pred.len(),
            right: pred_normals.len(),
        });
    }
    if gt.len() != gt_normals.len() {
        return Err(GeomError::SizeMismatch {
            what: "ground-truth points and normals",
            left: gt.len(),
            right: gt_normals.len(),
        });
    }
    if !(threshold.is_finite() && threshold > 0.0) {
        return Err(GeomError::InvalidParameter {
            name: "threshold",
            reason: "must be positive and finite",
        });
    }
    let (gt_tree, pred_tree) = rayon::join(|| KdTree::new(gt), || KdTree::new(pred));
    let (gt_tree, pred_tree) = (gt_tree?, pred_tree?);
    let (acc, prec, nc_p) = one_way(&pred_tree, pred_normals, &gt_tree, gt_normals, threshold);
    let (comp, rec, nc_g) = one_way(&gt_tree, gt_normals, &pred_tree, pred_normals, threshold);
    let fscore = if prec + rec > 0.0 {
        2.0 * prec * rec / (prec + rec)
    } else {
        0.0
    };
    Ok(GeometryMetrics {
        accuracy: acc,
        completeness: comp,
        chamfer: 0.5 * (acc + comp),
        precision: prec,
        recall: rec,
        fscore,
        normal_consistency: 0.5 * (nc_p + nc_g),
    })
}

/// (mean distance, fraction within threshold, mean |normal dot|) from `src` to `dst`.
///
/// The queries walk `src` in its own tree order, so consecutive queries are spatial
/// neighbours and descend the same branches of `dst` (its nodes stay in cache); in input
/// order (samples drawn triangle by triangle, objects one after another) the same queries
/// ran about twice as long. (Starting each query from the previous answer was measured
/// slower, 301 vs 266 ms for 200k queries: the descent to the query's leaf is the cost, not
/// the backtracking.) Each query's distance is the same in any order; only the order of
/// the sums changes. Blocks of queries are summed in a fixed order, so the result does not
/// depend on how rayon split the work.
fn one_way(
    src: &KdTree,
    src_n: &[Vector3<f32>],
    dst: &KdTree,
    dst_n: &[Vector3<f32>],
    threshold: f64,
) -> (f64, f64, f64) {
    const BLOCK: usize = 4096;
    let pts = src.points();
    let blocks: Vec<(f64, usize, f64)> = (0..pts.len().div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            let mut acc = (0.0, 0usize, 0.0);
            for pos in b * BLOCK..((b + 1) * BLOCK).min(pts.len()) {
                let n = &src_n[src.original_index(pos)];
                let nn = dst.nearest(&pts[pos]).map_or((f64::INFINITY, 0), |nn| {
                    (f64::from(nn.distance()), nn.index)
                });
                let m = dst_n[nn.1];
                let denom = f64::from(n.norm()) * f64::from(m.norm());
                let dot = if denom > 0.0 {
                    f64::from(n.dot(&m)).abs() / denom
                } else {
                    0.0
                };
                acc.0 += nn.0;
                acc.1 += (nn.0 < threshold) as usize;
                acc.2 += dot;
            }
            acc
        })
        .collect();
    let (dist, within, dot) = blocks
        .iter()
        .fold((0.0, 0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));
    let n = pts.len() as f64;
    (dist / n, within as f64 / n, dot / n)
}

fn check_pair(a: &Image, b: &Image) -> Result<()> {
    if (a.width, a.height, a.channels) != (b.width, b.height, b.channels) {
        return Err(GeomError::SizeMismatch {
            what: "image width*height*channels",
            left: a.width as usize * a.height as usize * a.channels as usize,
            right: b.width as usize * b.height as usize * b.channels as usize,
        });
    }
    let len = a.width as usize * a.height as usize * a.channels as usize;
    if len == 0 {
        return Err(GeomError::TooFew {
            what: "pixels",
            needed: 1,
            got: 0,
        });
    }
    if a.data.len() != len || b.data.len() != len {
        return Err(GeomError::SizeMismatch {
            what: "image buffer length vs width*height*channels",
            left: a.data.len().min(b.data.len()),
            right: len,
        });
    }
    Ok(())
}

/// Peak signal-to-noise ratio in dB for 8-bit images (peak 255), over all channels.
///
/// Identical images return `f64::INFINITY` explicitly (MSE = 0) rather than dividing by zero.
pub fn psnr(a: &Image, b: &Image) -> Result<f64> {
    check_pair(a, b)?;
    let se: u64 = a
        .data
        .iter()
        .zip(&b.data)
        .map(|(&x, &y)| {
            let d = i64::from(x) - i64::from(y);
            (d * d) as u64
        })
        .sum();
    if se == 0 {
        return Ok(f64::INFINITY);
    }
    let mse = se as f64 / a.data.len() as f64;
    Ok(10.0 * (255.0f64 * 255.0 / mse).log10())
}

/// Structural similarity (Wang et al. 2004), matching scikit-image's
/// `structural_similarity(a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
/// data_range=255, channel_axis=-1)`:
/// 11-tap Gaussian window (sigma 1.5, truncate 3.5), `K1 = 0.01`, `K2 = 0.03`, population
/// covariances, mean of the SSIM map after cropping the 5-pixel border (where skimage's
/// reflect padding would matter), computed **per channel and averaged over channels**
/// (all channels, including alpha if present).
///
/// Errors when the images differ in size or are smaller than 11×11.
///
/// How it is fast (it dominated `ras eval`: 72 VGA pairs per hard scene): the window is
/// separable, and both passes run over whole interleaved rows, so every inner loop is a
/// contiguous multiply-add the compiler vectorises. For each output row the vertical pass
/// folds the 11 input rows into five row sums (x, y, x², y², xy) of `w·c` values, forming the
/// products on the fly from the 8-bit inputs; the horizontal pass then reads neighbours `c`
/// values apart, which in an interleaved row is the same pixel's channel. Row blocks run in
/// parallel, each with its own 5-row scratch (no allocation per pixel or per row). Sums stay
/// in f64: `E[x²] − E[x]²` cancels badly in f32 next to `C2 ≈ 58.5`.
pub fn ssim(a: &Image, b: &Image) -> Result<f64> {
    check_pair(a, b)?;
    let (w, h, c) = (a.width as usize, a.height as usize, a.channels as usize);
    const WIN: usize = 11;
    if w < WIN || h < WIN {
        return Err(GeomError::TooFew {
            what: "pixels per side for the 11x11 SSIM window",
            needed: WIN,
            got: w.min(h),
        });
    }
    let sigma = 1.5f64;
    let mut kernel = [0.0f64; WIN];
    for (i, k) in kernel.iter_mut().enumerate() {
        let x = i as f64 - 5.0;
        *k = (-0.5 * x * x / (sigma * sigma)).exp();
    }
    let ksum: f64 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= ksum);
    let c1 = (0.01 * 255.0f64).powi(2);
    let c2 = (0.03 * 255.0f64).powi(2);

    let (ow, oh) = (w - WIN + 1, h - WIN + 1);
    let (row, orow) = (w * c, ow * c);
    // The first and last pixel of each row where the images differ (in any channel). A
    // window with no differing pixel has SSIM exactly 1 (ux = uy and vx = vy = vxy make the
    // numerator and denominator the same product, bit for bit), so only the output columns
    // whose window meets a differing pixel are computed; renders of a few objects on a shared
    // background differ in a small part of each view.
    let spans: Vec<Option<(usize, usize)>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let (ra, rb) = (
                &a.data[y * row..(y + 1) * row],
                &b.data[y * row..(y + 1) * row],
            );
            let first = ra.iter().zip(rb).position(|(p, q)| p != q)?;
            let last = ra.iter().zip(rb).rposition(|(p, q)| p != q)?;
            Some((first / c, last / c))
        })
        .collect();
    // Output rows per parallel task: enough to amortise the scratch, few enough to balance.
    const ROWS_PER_TASK: usize = 16;
    let per_task: Vec<f64> = (0..oh.div_ceil(ROWS_PER_TASK))
        .into_par_iter()
        .map(|task| {
            let mut v = vec![0.0f64; 5 * row];
            let mut hsum = vec![0.0f64; 5 * orow];
            let mut sum = 0.0;
            let rows = task * ROWS_PER_TASK..((task + 1) * ROWS_PER_TASK).min(oh);
            for y in rows {
                // Output columns ox0..=ox1 have a differing pixel in their window.
                let band = spans[y..y + WIN].iter().flatten();
                let lo = band.clone().map(|s| s.0).min();
                let hi = band.map(|s| s.1).max();
                let (Some(lo), Some(hi)) = (lo, hi) else {
                    // Same sums in the same order as computing each 1.0 below.
                    for _ in 0..orow {
                        sum += 1.0;
                    }
                    continue;
                };
                let (ox0, ox1) = (lo.saturating_sub(WIN - 1), hi.min(ow - 1));
                let (in0, in1) = (ox0 * c, (ox1 + WIN) * c);
                let (out0, out1) = (ox0 * c, (ox1 + 1) * c);
                v.iter_mut().for_each(|x| *x = 0.0);
                let (vx, rest) = v.split_at_mut(row);
                let (vy, rest) = rest.split_at_mut(row);
                let (vxx, rest) = rest.split_at_mut(row);
                let (vyy, vxy) = rest.split_at_mut(row);
                for (t, &k) in kernel.iter().enumerate() {
                    let ra = &a.data[(y + t) * row..(y + t + 1) * row];
                    let rb = &b.data[(y + t) * row..(y + t + 1) * row];
                    for i in in0..in1 {
                        let p = f64::from(ra[i]);
                        let q = f64::from(rb[i]);
                        vx[i] += k * p;
                        vy[i] += k * q;
                        vxx[i] += k * (p * p);
                        vyy[i] += k * (q * q);
                        vxy[i] += k * (p * q);
                    }
                }
                hsum.iter_mut().for_each(|x| *x = 0.0);
                for (m, src) in hsum.chunks_exact_mut(orow).zip(v.chunks_exact(row)) {
                    for (t, &k) in kernel.iter().enumerate() {
                        let s = &src[t * c + out0..t * c + out1];
                        for (mi, si) in m[out0..out1].iter_mut().zip(s) {
                            *mi += k * si;
                        }
                    }
                }
                let (ux, rest) = hsum.split_at(orow);
                let (uy, rest) = rest.split_at(orow);
                let (exx, rest) = rest.split_at(orow);
                let (eyy, exy) = rest.split_at(orow);
                for i in 0..orow {
                    if !(out0..out1).contains(&i) {
                        sum += 1.0;
                        continue;
                    }
                    let (ux, uy) = (ux[i], uy[i]);
                    let vx = exx[i] - ux * ux;
                    let vy = eyy[i] - uy * uy;
                    let vxy = exy[i] - ux * uy;
                    sum += ((2.0 * ux * uy + c1) * (2.0 * vxy + c2))
                        / ((ux * ux + uy * uy + c1) * (vx + vy + c2));
                }
            }
            sum
        })
        .collect();
    // Summed in task order, so the result does not depend on how rayon split the work.
    let total: f64 = per_task.iter().sum();
    // Every channel has `ow·oh` values, so the mean over all of them is the mean of the
    // per-channel means.
    Ok(total / (orow * oh) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(z: f32, n: usize) -> (Vec<Point3<f32>>, Vec<Vector3<f32>>) {
        let mut p = Vec::new();
        for i in 0..n {
            for j in 0..n {
                p.push(Point3::new(i as f32 / n as f32, j as f32 / n as f32, z));
            }
        }
        let normals = vec![Vector3::z(); p.len()];
        (p, normals)
    }

    #[test]
    fn identical_sets_are_perfect() {
        let (p, n) = plane(0.0, 100);
        let m = geometry_metrics(&p, &n, &p, &n, 0.05).unwrap();
        assert_eq!(m.chamfer, 0.0);
        assert_eq!(m.fscore, 1.0);
        assert!((m.normal_consistency - 1.0).abs() < 1e-12);
    }

    #[test]
    fn parallel_planes_give_known_chamfer_and_fscore() {
        let (p, n) = plane(0.0, 100);
        let (q, m) = plane(0.03, 100);
        let r = geometry_metrics(&p, &n, &q, &m, 0.05).unwrap();
        // Same xy grid: every nearest point is straight above/below, at exactly 3 cm.
        assert!((r.chamfer - 0.03).abs() < 1e-6, "{r:?}");
        assert_eq!(r.fscore, 1.0);
        let r = geometry_metrics(&p, &n, &q, &m, 0.02).unwrap();
        assert_eq!(r.precision, 0.0);
        assert_eq!(r.fscore, 0.0);
        // Perpendicular normals give zero consistency.
        let side = vec![Vector3::x(); q.len()];
        let r = geometry_metrics(&p, &n, &q, &side, 0.05).unwrap();
        assert!(r.normal_consistency.abs() < 1e-12);
    }

    #[test]
    fn partial_prediction_lowers_recall_only() {
        let (gt, gn) = plane(0.0, 100);
        // Prediction: the left half of the same plane.
        let (pred, pn): (Vec<_>, Vec<_>) = gt
            .iter()
            .zip(&gn)
            .filter(|(p, _)| p.x < 0.5)
            .map(|(p, n)| (*p, *n))
            .unzip();
        let r = geometry_metrics(&pred, &pn, &gt, &gn, 0.05).unwrap();
        assert_eq!(r.precision, 1.0);
        // GT points with x < 0.5 + 0.05 are covered: 55 of 100 columns (x = 0.50..0.54 are
        // within 5 cm of the last predicted column x = 0.49).
        assert!((r.recall - 0.55).abs() < 0.011, "{r:?}");
        assert!(geometry_metrics(&[], &[], &gt, &gn, 0.05).is_err());
        assert!(geometry_metrics(&pred, &pn[1..], &gt, &gn, 0.05).is_err());
    }

    fn gradient(w: u32, h: u32, c: u8) -> Image {
        let mut img = Image::new(w, h, c);
        for (i, v) in img.data.iter_mut().enumerate() {
            *v = ((i * 7) % 256) as u8;
        }
        img
    }

    #[test]
    fn psnr_known_values() {
        let a = gradient(16, 16, 3);
        assert_eq!(psnr(&a, &a).unwrap(), f64::INFINITY);
        // Every value off by 5 (no clipping): MSE = 25 -> 10 log10(255² / 25).
        let mut a = Image::new(16, 16, 3);
        a.data.iter_mut().for_each(|v| *v = 100);
        let mut b = a.clone();
        b.data.iter_mut().for_each(|v| *v = 105);
        let expected = 10.0 * (255.0f64 * 255.0 / 25.0).log10();
        assert!((psnr(&a, &b).unwrap() - expected).abs() < 1e-12);
        assert!(psnr(&a, &Image::new(8, 8, 3)).is_err());
    }

    /// The direct definition: Gaussian-weighted moments of every 11x11 window, per channel,
    /// averaged (no separability, no shared row sums).
    fn ssim_direct(a: &Image, b: &Image) -> f64 {
        let (w, h, c) = (a.width as usize, a.height as usize, a.channels as usize);
        let g: Vec<f64> = (0..11)
            .map(|i| (-0.5 * (i as f64 - 5.0).powi(2) / 2.25).exp())
            .collect();
        let gs: f64 = g.iter().sum();
        let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
        let mut total = 0.0;
        for ch in 0..c {
            let mut sum = 0.0;
            for y in 0..h - 10 {
                for x in 0..w - 10 {
                    let mut m = [0.0f64; 5];
                    for dy in 0..11 {
                        for dx in 0..11 {
                            let k = g[dy] * g[dx] / (gs * gs);
                            let i = ((y + dy) * w + x + dx) * c + ch;
                            let (p, q) = (f64::from(a.data[i]), f64::from(b.data[i]));
                            m[0] += k * p;
                            m[1] += k * q;
                            m[2] += k * p * p;
                            m[3] += k * q * q;
                            m[4] += k * p * q;
                        }
                    }
                    let (vx, vy, vxy) =
                        (m[2] - m[0] * m[0], m[3] - m[1] * m[1], m[4] - m[0] * m[1]);
                    sum += ((2.0 * m[0] * m[1] + c1) * (2.0 * vxy + c2))
                        / ((m[0] * m[0] + m[1] * m[1] + c1) * (vx + vy + c2));
                }
            }
            total += sum / ((w - 10) * (h - 10)) as f64;
        }
        total / c as f64
    }

    #[test]
    fn ssim_equals_the_direct_window_sum() {
        // Pseudo-random images with structure (not constant), several shapes and channel
        // counts, including sizes that are not multiples of the parallel row block.
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 56) as u8
        };
        for &(w, h, c) in &[(11, 11, 1), (37, 29, 3), (64, 50, 4), (23, 70, 3)] {
            let mut a = Image::new(w, h, c);
            let mut b = Image::new(w, h, c);
            for i in 0..a.data.len() {
                let base = ((i / c as usize) % w as usize * 5) as u8;
                a.data[i] = base.wrapping_add(next() / 4);
                b.data[i] = base.wrapping_add(next() / 3);
            }
            let fast = ssim(&a, &b).unwrap();
            let direct = ssim_direct(&a, &b);
            assert!(
                (fast - direct).abs() < 1e-12,
                "{w}x{h}x{c}: {fast} vs {direct}"
            );
        }
    }

    #[test]
    fn ssim_skipping_identical_windows_equals_the_direct_sum() {
        // Renders of a few objects on one background: equal almost everywhere, with patches
        // that differ, at the borders and inside, so skipped and computed columns interleave.
        let (w, h, c) = (90u32, 61u32, 3u32);
        let a = gradient(w, h, c as u8);
        let mut b = a.clone();
        for (x0, y0, x1, y1) in [
            (0, 0, 4, 3),
            (40, 20, 47, 33),
            (85, 55, 90, 61),
            (60, 2, 61, 3),
        ] {
            for y in y0..y1 {
                for x in x0..x1 {
                    for k in 0..c {
                        let i = ((y * w + x) * c + k) as usize;
                        b.data[i] = b.data[i].wrapping_add(37 + (x * 3 + y) as u8);
                    }
                }
            }
        }
        let fast = ssim(&a, &b).unwrap();
        let direct = ssim_direct(&a, &b);
        assert!((fast - direct).abs() < 1e-12, "{fast} vs {direct}");
        assert!(fast < 1.0);
        // Identical images: every window is skipped, and the mean is exactly 1.
        assert_eq!(ssim(&a, &a).unwrap(), 1.0);
    }

    #[test]
    fn ssim_known_values() {
        let a = gradient(32, 24, 3);
        assert!((ssim(&a, &a).unwrap() - 1.0).abs() < 1e-12);
        // Two constant images: mu = 100 and 110, zero variance ->
        // SSIM = (2·100·110 + C1) / (100² + 110² + C1) everywhere.
        let mut x = Image::new(20, 20, 1);
        x.data.iter_mut().for_each(|v| *v = 100);
        let mut y = x.clone();
        y.data.iter_mut().for_each(|v| *v = 110);
        let c1 = (0.01f64 * 255.0).powi(2);
        let expected = (2.0 * 100.0 * 110.0 + c1) / (100.0f64.powi(2) + 110.0f64.powi(2) + c1);
        assert!((ssim(&x, &y).unwrap() - expected).abs() < 1e-12);
        // Inverting contrast drives SSIM negative.
        let mut inv = a.clone();
        inv.data.iter_mut().for_each(|v| *v = 255 - *v);
        assert!(ssim(&a, &inv).unwrap() < 0.0);
        assert!(ssim(&Image::new(8, 8, 1), &Image::new(8, 8, 1)).is_err());
    }
}
