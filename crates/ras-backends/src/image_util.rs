//! Small image conversions shared by the backends (PNG coding, RGB/grey views, resizing, mask
//! overlays). Kept here so each backend file stays about its model's contract.

use image::{ImageBuffer, Luma, Rgb, RgbImage};
use ras_scene::{FloatMap, Image, Mask};

/// The image as 8-bit RGB (grey is replicated, alpha dropped).
pub fn to_rgb(img: &Image) -> RgbImage {
    let (w, h) = (img.width, img.height);
    let c = img.channels.max(1) as usize;
    let mut out = RgbImage::new(w, h);
    for (i, px) in out.pixels_mut().enumerate() {
        let s = &img.data[i * c..i * c + c];
        *px = if c >= 3 {
            Rgb([s[0], s[1], s[2]])
        } else {
            Rgb([s[0], s[0], s[0]])
        };
    }
    out
}

/// Converts back to the shared [`Image`] type (3 channels).
pub fn from_rgb(img: &RgbImage) -> Image {
    Image {
        width: img.width(),
        height: img.height(),
        channels: 3,
        data: img.as_raw().clone(),
    }
}

/// Luminance in `[0, 1]` (Rec. 601 weights), row-major.
pub fn to_grey_f32(img: &Image) -> Vec<f32> {
    let c = img.channels.max(1) as usize;
    img.data
        .chunks_exact(c)
        .map(|s| {
            if c >= 3 {
                (0.299 * s[0] as f32 + 0.587 * s[1] as f32 + 0.114 * s[2] as f32) / 255.0
            } else {
                s[0] as f32 / 255.0
            }
        })
        .collect()
}

/// Writes `img`, resized to `w x h`, into `out` (length `3·w·h`) as channel-planar floats
/// (the CHW layout ONNX image models take), each value `norm(x)` of the 8-bit channel value.
pub fn write_chw(img: &Image, w: u32, h: u32, out: &mut [f32], norm: impl Fn(u8) -> f32) {
    let r = resize_rgb(&to_rgb(img), w, h);
    let n = (w * h) as usize;
    for (i, px) in r.pixels().enumerate() {
        for c in 0..3 {
            out[c * n + i] = norm(px.0[c]);
        }
    }
}

/// Bilinear resize to `w x h` (RGB).
pub fn resize_rgb(img: &RgbImage, w: u32, h: u32) -> RgbImage {
    if img.width() == w && img.height() == h {
        return img.clone();
    }
    image::imageops::resize(img, w, h, image::imageops::FilterType::Triangle)
}

/// PNG bytes of the image (1, 3 or 4 channels kept as they are).
pub fn encode_png(img: &Image) -> Result<Vec<u8>, String> {
    let color = match img.channels {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        4 => image::ExtendedColorType::Rgba8,
        c => return Err(format!("cannot PNG-encode an image with {c} channels")),
    };
    let mut out = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut out),
        &img.data,
        img.width,
        img.height,
        color,
    )
    .map_err(|e| format!("PNG encode: {e}"))?;
    Ok(out)
}

/// Decodes PNG bytes into an RGB [`Image`].
pub fn decode_png(bytes: &[u8]) -> Result<Image, String> {
    let dy = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .map_err(|e| format!("PNG decode: {e}"))?;
    Ok(from_rgb(&dy.to_rgb8()))
}

/// A mask as a one-channel PNG-ready image (0 / 255).
pub fn mask_to_image(mask: &Mask) -> Image {
    Image {
        width: mask.width,
        height: mask.height,
        channels: 1,
        data: mask
            .data
            .iter()
            .map(|&v| if v != 0 { 255 } else { 0 })
            .collect(),
    }
}

/// Nearest-neighbour resize of a mask (keeps it binary).
pub fn resize_mask(mask: &Mask, w: u32, h: u32) -> Mask {
    let src: ImageBuffer<Luma<u8>, Vec<u8>> =
        ImageBuffer::from_raw(mask.width, mask.height, mask.data.clone()).expect("mask size");
    let r = image::imageops::resize(&src, w, h, image::imageops::FilterType::Nearest);
    Mask {
        width: w,
        height: h,
        data: r.into_raw(),
    }
}

/// The overlay colour used to highlight an object for the VLM: pure red, which chat VLMs name
/// reliably ("the object highlighted in red").
pub const HIGHLIGHT: [u8; 3] = [255, 0, 0];

/// Draws `mask` onto `img`: the region tinted 45 % towards [`HIGHLIGHT`] and its boundary (mask
/// pixels with a 4-neighbour outside the mask), thickened to 2 px, painted solid. The tint keeps
/// the object recognisable; the outline makes the highlight unambiguous on red objects.
pub fn highlight_mask(img: &Image, mask: &Mask) -> Image {
    let mut rgb = to_rgb(img);
    let m = if mask.width == img.width && mask.height == img.height {
        mask.clone()
    } else {
        resize_mask(mask, img.width, img.height)
    };
    let (w, h) = (img.width as i64, img.height as i64);
    let inside = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && m.get(x as u32, y as u32);
    for y in 0..h {
        for x in 0..w {
            if !inside(x, y) {
                continue;
            }
            let edge = (-2..=2).any(|d: i64| !inside(x + d, y) || !inside(x, y + d));
            let px = rgb.get_pixel_mut(x as u32, y as u32);
            for (v, hl) in px.0.iter_mut().zip(HIGHLIGHT) {
                *v = if edge {
                    hl
                } else {
                    (*v as f32 * 0.55 + hl as f32 * 0.45).round() as u8
                };
            }
        }
    }
    from_rgb(&rgb)
}

/// Bilinear resize of a single-channel map (pixel centres aligned, as image resizing does,
/// i.e. `align_corners = False`).
pub fn resize_f32(src: &[f32], sw: u32, sh: u32, dw: u32, dh: u32) -> FloatMap {
    let mut out = FloatMap::new(dw, dh);
    if (sw, sh) == (dw, dh) {
        out.data.copy_from_slice(src);
        return out;
    }
    for y in 0..dh {
        let fy = ((y as f32 + 0.5) * sh as f32 / dh as f32 - 0.5).clamp(0.0, (sh - 1) as f32);
        let (y0, ty) = (fy.floor() as usize, fy.fract());
        let y1 = (y0 + 1).min(sh as usize - 1);
        for x in 0..dw {
            let fx = ((x as f32 + 0.5) * sw as f32 / dw as f32 - 0.5).clamp(0.0, (sw - 1) as f32);
            let (x0, tx) = (fx.floor() as usize, fx.fract());
            let x1 = (x0 + 1).min(sw as usize - 1);
            let g = |yy: usize, xx: usize| src[yy * sw as usize + xx];
            let top = g(y0, x0) * (1.0 - tx) + g(y0, x1) * tx;
            let bot = g(y1, x0) * (1.0 - tx) + g(y1, x1) * tx;
            out.data[(y * dw + x) as usize] = top * (1.0 - ty) + bot * ty;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_keeps_pixels() {
        let mut img = Image::new(5, 3, 3);
        for (i, v) in img.data.iter_mut().enumerate() {
            *v = (i * 7 % 256) as u8;
        }
        let back = decode_png(&encode_png(&img).unwrap()).unwrap();
        assert_eq!(back, img);
    }

    #[test]
    fn highlight_outlines_and_tints_only_the_mask() {
        let img = Image {
            width: 12,
            height: 12,
            channels: 3,
            data: vec![100; 12 * 12 * 3],
        };
        let mut m = Mask::new(12, 12);
        for y in 2..10 {
            for x in 2..10 {
                m.data[y * 12 + x] = 1;
            }
        }
        let out = highlight_mask(&img, &m);
        assert_eq!(out.pixel(0, 0), &[100, 100, 100]);
        assert_eq!(out.pixel(2, 5), &HIGHLIGHT);
        let c = out.pixel(6, 6);
        assert!(c[0] > 150 && c[1] < 80, "{c:?}");
    }
}
