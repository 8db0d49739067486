//! Readback layout of a batch and borrowed views of its frames.
//!
//! A batch is read back into one buffer: one section per output (RGB, depth, ids, normals),
//! each holding every layer of the batch with rows padded to wgpu's 256-byte copy pitch.
//! [`FrameView`] reads a frame straight out of that mapped memory, so a caller that only
//! inspects pixels (counting, reducing, encoding) needs no per-frame allocation or copy;
//! [`FrameView::write_into`] fills an owned [`RenderOutput`], reusing its allocations.

use ras_scene::{FloatMap, Image};

use crate::RenderOutput;

/// Row pitch of a readback copy: wgpu requires multiples of 256 bytes.
pub(crate) fn padded_row(width: u32, bytes_per_pixel: u32) -> u32 {
    let unpadded = width * bytes_per_pixel;
    unpadded.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

fn align_up(v: u64, a: u64) -> u64 {
    v.div_ceil(a) * a
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Section {
    Rgb,
    Depth,
    Ids,
    Normals,
}

impl Section {
    pub(crate) fn bytes_per_pixel(self) -> u32 {
        match self {
            Section::Rgb | Section::Depth | Section::Ids => 4,
            Section::Normals => 16,
        }
    }
}

/// Where each output of each layer lies in a batch's readback buffer.
#[derive(Clone, Debug)]
pub(crate) struct BatchLayout {
    pub width: u32,
    pub height: u32,
    pub layers: u32,
    /// (section, byte offset of its first layer); sections start 256-byte aligned.
    pub sections: Vec<(Section, u64)>,
    pub total: u64,
}

impl BatchLayout {
    pub(crate) fn new(width: u32, height: u32, layers: u32, rgb: bool, normals: bool) -> Self {
        let mut sections = Vec::with_capacity(4);
        let mut total = 0u64;
        let kinds = [
            (Section::Rgb, rgb),
            (Section::Depth, true),
            (Section::Ids, true),
            (Section::Normals, normals),
        ];
        for (s, on) in kinds {
            if on {
                sections.push((s, total));
                let bytes =
                    padded_row(width, s.bytes_per_pixel()) as u64 * height as u64 * layers as u64;
                total = align_up(total + bytes, 256);
            }
        }
        BatchLayout {
            width,
            height,
            layers,
            sections,
            total,
        }
    }

    /// Readback bytes per view, which bounds how many views fit a batch's budget.
    pub(crate) fn bytes_per_view(width: u32, height: u32, rgb: bool, normals: bool) -> u64 {
        BatchLayout::new(width, height, 1, rgb, normals).total
    }

    fn plane<'a>(&self, data: &'a [u8], section: Section, layer: u32) -> Option<Plane<'a>> {
        let &(_, offset) = self.sections.iter().find(|(s, _)| *s == section)?;
        let bpp = section.bytes_per_pixel() as usize;
        let pitch = padded_row(self.width, bpp as u32) as usize;
        let start = offset as usize + layer as usize * pitch * self.height as usize;
        let len = pitch * (self.height as usize - 1) + self.width as usize * bpp;
        Some(Plane {
            data: &data[start..start + len],
            pitch,
            row_bytes: self.width as usize * bpp,
        })
    }
}

/// A mapped batch: `layers` consecutive views starting at camera index `first`.
pub(crate) struct MappedBatch<'a> {
    pub layout: &'a BatchLayout,
    pub first: usize,
    /// The mapped buffer; 4-byte aligned (checked by the caller) so rows cast to u32/f32.
    pub data: &'a [u8],
}

impl<'a> MappedBatch<'a> {
    pub(crate) fn frame(&self, layer: u32) -> FrameView<'a> {
        let l = self.layout;
        let plane = |s| l.plane(self.data, s, layer);
        FrameView {
            width: l.width,
            height: l.height,
            rgb: plane(Section::Rgb),
            depth: plane(Section::Depth).expect("depth section"),
            ids: plane(Section::Ids).expect("ids section"),
            normals: plane(Section::Normals),
        }
    }
}

#[derive(Clone, Copy)]
struct Plane<'a> {
    data: &'a [u8],
    pitch: usize,
    row_bytes: usize,
}

impl<'a> Plane<'a> {
    fn row(&self, y: u32) -> &'a [u8] {
        &self.data[y as usize * self.pitch..][..self.row_bytes]
    }
}

/// One rendered view, borrowed from the renderer's mapped readback memory: valid only inside
/// the [`crate::Renderer::render_stream`] callback that received it.
///
/// Rows are exposed rather than whole planes because the GPU copy pads every row to 256
/// bytes; handing rows out avoids repacking frames the caller may only scan once.
#[derive(Clone, Copy)]
pub struct FrameView<'a> {
    width: u32,
    height: u32,
    rgb: Option<Plane<'a>>,
    depth: Plane<'a>,
    ids: Plane<'a>,
    normals: Option<Plane<'a>>,
}

impl std::fmt::Debug for FrameView<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameView")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("rgb", &self.rgb.is_some())
            .field("normals", &self.normals.is_some())
            .finish()
    }
}

impl<'a> FrameView<'a> {
    /// Frame width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Frame height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Whether RGB was rendered (`RenderOptions::want_rgb`).
    pub fn has_rgb(&self) -> bool {
        self.rgb.is_some()
    }

    /// Whether normals were rendered (`RenderOptions::want_normals`).
    pub fn has_normals(&self) -> bool {
        self.normals.is_some()
    }

    /// Row `y` as RGBA8 sRGB (alpha 255), 4 bytes per pixel: the GPU's own layout, so no
    /// conversion happens unless the caller wants packed RGB ([`FrameView::rgb_into`]).
    /// `None` when RGB was not rendered. Panics if `y >= height`.
    pub fn rgba_row(&self, y: u32) -> Option<&'a [u8]> {
        assert!(y < self.height, "row {y} out of range");
        self.rgb.map(|p| p.row(y))
    }

    /// Row `y` of camera-space depth (0.0 = background). Panics if `y >= height`.
    pub fn depth_row(&self, y: u32) -> &'a [f32] {
        assert!(y < self.height, "row {y} out of range");
        bytemuck::cast_slice(self.depth.row(y))
    }

    /// Row `y` of instance ids (0 = background). Panics if `y >= height`.
    pub fn ids_row(&self, y: u32) -> &'a [u32] {
        assert!(y < self.height, "row {y} out of range");
        bytemuck::cast_slice(self.ids.row(y))
    }

    /// Row `y` of world normals as (x, y, z, 0); `None` when normals were not rendered.
    pub fn normals_row(&self, y: u32) -> Option<&'a [[f32; 4]]> {
        assert!(y < self.height, "row {y} out of range");
        self.normals.map(|p| bytemuck::cast_slice(p.row(y)))
    }

    /// Packs RGB8 into `img`, reusing its allocation; an empty `Image::default()` when RGB was
    /// not rendered (as [`RenderOutput::rgb`]).
    pub fn rgb_into(&self, img: &mut Image) {
        let mut data = std::mem::take(&mut img.data);
        data.clear();
        let Some(plane) = self.rgb else {
            *img = Image {
                data,
                ..Image::default()
            };
            return;
        };
        let (w, h) = (self.width as usize, self.height as usize);
        data.resize(w * h * 3, 0);
        for (y, dst) in data.chunks_exact_mut(w * 3).enumerate() {
            rgba_to_rgb(dst, plane.row(y as u32));
        }
        *img = Image {
            width: self.width,
            height: self.height,
            channels: 3,
            data,
        };
    }

    /// Copies depth into `map`, reusing its allocation.
    pub fn depth_into(&self, map: &mut FloatMap) {
        map.width = self.width;
        map.height = self.height;
        map.data.clear();
        map.data.reserve(self.width as usize * self.height as usize);
        for y in 0..self.height {
            map.data.extend_from_slice(self.depth_row(y));
        }
    }

    /// Copies instance ids into `ids`, reusing its allocation.
    pub fn ids_into(&self, ids: &mut Vec<u32>) {
        ids.clear();
        ids.reserve(self.width as usize * self.height as usize);
        for y in 0..self.height {
            ids.extend_from_slice(self.ids_row(y));
        }
    }

    /// Fills `out` with this frame, reusing its buffers, so a caller that keeps its outputs
    /// between calls allocates nothing in steady state. The result equals
    /// [`FrameView::to_output`].
    pub fn write_into(&self, out: &mut RenderOutput) {
        self.rgb_into(&mut out.rgb);
        self.depth_into(&mut out.depth);
        self.ids_into(&mut out.ids);
        out.normals = match self.normals {
            None => None,
            Some(_) => {
                let mut n = out.normals.take().unwrap_or_default();
                n.clear();
                n.reserve(self.width as usize * self.height as usize);
                for y in 0..self.height {
                    if let Some(row) = self.normals_row(y) {
                        n.extend(row.iter().map(|v| [v[0], v[1], v[2]]));
                    }
                }
                Some(n)
            }
        };
    }

    /// An owned copy of this frame.
    pub fn to_output(&self) -> RenderOutput {
        let mut out = RenderOutput::default();
        self.write_into(&mut out);
        out
    }
}

/// RGBA8 -> RGB8 for one row, four pixels per step through u32 shifts: several times faster
/// than a per-pixel byte loop, which matters because this runs on every owned RGB frame.
fn rgba_to_rgb(dst: &mut [u8], src: &[u8]) {
    let quads = dst.len() / 12;
    let (d4, d_rest) = dst.split_at_mut(quads * 12);
    let (s4, s_rest) = src.split_at(quads * 16);
    for (d, s) in d4.chunks_exact_mut(12).zip(s4.chunks_exact(16)) {
        let p = |i: usize| u32::from_le_bytes([s[i], s[i + 1], s[i + 2], s[i + 3]]);
        let (p0, p1, p2, p3) = (p(0), p(4), p(8), p(12));
        let w0 = (p0 & 0x00ff_ffff) | (p1 << 24);
        let w1 = ((p1 >> 8) & 0xffff) | (p2 << 16);
        let w2 = ((p2 >> 16) & 0xff) | (p3 << 8);
        d[0..4].copy_from_slice(&w0.to_le_bytes());
        d[4..8].copy_from_slice(&w1.to_le_bytes());
        d[8..12].copy_from_slice(&w2.to_le_bytes());
    }
    for (d, s) in d_rest.chunks_exact_mut(3).zip(s_rest.chunks_exact(4)) {
        d.copy_from_slice(&s[..3]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_padding_is_256_aligned() {
        assert_eq!(padded_row(518, 4), 2304);
        assert_eq!(padded_row(640, 4), 2560);
        assert_eq!(padded_row(1, 16), 256);
    }

    #[test]
    fn rgba_to_rgb_matches_per_pixel_copy() {
        for w in [1usize, 3, 4, 5, 8, 518] {
            let src: Vec<u8> = (0..w * 4).map(|i| (i * 7 + 3) as u8).collect();
            let mut fast = vec![0u8; w * 3];
            rgba_to_rgb(&mut fast, &src);
            let slow: Vec<u8> = src
                .chunks_exact(4)
                .flat_map(|p| [p[0], p[1], p[2]])
                .collect();
            assert_eq!(fast, slow, "width {w}");
        }
    }

    #[test]
    fn layout_sections_are_aligned_and_disjoint() {
        let l = BatchLayout::new(518, 518, 3, true, true);
        let mut end = 0;
        for &(s, off) in &l.sections {
            assert_eq!(off % 256, 0);
            assert!(off >= end);
            end = off + padded_row(518, s.bytes_per_pixel()) as u64 * 518 * 3;
        }
        assert!(l.total >= end);
    }
}
