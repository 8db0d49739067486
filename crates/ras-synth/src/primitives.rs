//! Finely subdivided, per-vertex-coloured primitives (boxes, frusta, blobs).
//!
//! Why subdivided with per-vertex colour instead of UV textures: composite furniture is built by
//! appending parts ([`Mesh::append`] drops UVs and textures), every renderer and glTF viewer
//! supports vertex colours, and a vertex spacing of a few centimetres already gives the image
//! matcher several pixels per pattern feature at room distances.

use crate::textures::Texture;
use ras_scene::Mesh;

/// Accumulates primitives into one mesh; colours come from the texture passed per part.
pub struct MeshBuilder {
    /// The mesh built so far (canonical frame of the object being built).
    pub mesh: Mesh,
    /// Target vertex spacing in metres.
    pub spacing: f32,
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn normalize(a: [f32; 3]) -> [f32; 3] {
    let l = dot(a, a).sqrt().max(1e-12);
    [a[0] / l, a[1] / l, a[2] / l]
}

fn steps(len: f32, spacing: f32) -> usize {
    ((len / spacing).ceil() as usize).clamp(1, 256)
}

impl MeshBuilder {
    /// An empty builder subdividing to about `spacing` metres.
    pub fn new(spacing: f32) -> Self {
        MeshBuilder {
            mesh: Mesh::default(),
            spacing,
        }
    }

    fn vertex(&mut self, p: [f32; 3], n: [f32; 3], uv: (f32, f32), tex: &Texture) -> u32 {
        self.mesh.positions.push(p);
        self.mesh.normals.push(n);
        self.mesh.colors.push(tex.color(uv.0, uv.1));
        (self.mesh.positions.len() - 1) as u32
    }

    /// Adds a triangle wound counter-clockwise around `outward` (flips when needed), so that
    /// back-face culling keeps the visible side regardless of how the caller ordered vertices.
    fn tri(&mut self, a: u32, b: u32, c: u32, outward: [f32; 3]) {
        let p = &self.mesh.positions;
        let n = cross(
            sub(p[b as usize], p[a as usize]),
            sub(p[c as usize], p[a as usize]),
        );
        if dot(n, outward) >= 0.0 {
            self.mesh.indices.push([a, b, c]);
        } else {
            self.mesh.indices.push([a, c, b]);
        }
    }

    /// A gridded parallelogram `origin + s*a + t*b`, s, t in 0..=1, facing `normal`.
    /// `uv0` offsets the texture coordinates (metres along a and b).
    pub fn quad(
        &mut self,
        origin: [f32; 3],
        a: [f32; 3],
        b: [f32; 3],
        normal: [f32; 3],
        uv0: (f32, f32),
        tex: &Texture,
    ) {
        let (la, lb) = (dot(a, a).sqrt(), dot(b, b).sqrt());
        let (na, nb) = (steps(la, self.spacing), steps(lb, self.spacing));
        let base = self.mesh.positions.len() as u32;
        for j in 0..=nb {
            for i in 0..=na {
                let (s, t) = (i as f32 / na as f32, j as f32 / nb as f32);
                let p = [
                    origin[0] + s * a[0] + t * b[0],
                    origin[1] + s * a[1] + t * b[1],
                    origin[2] + s * a[2] + t * b[2],
                ];
                self.vertex(p, normal, (uv0.0 + s * la, uv0.1 + t * lb), tex);
            }
        }
        let row = na as u32 + 1;
        for j in 0..nb as u32 {
            for i in 0..na as u32 {
                let v00 = base + j * row + i;
                let (v10, v01, v11) = (v00 + 1, v00 + row, v00 + row + 1);
                self.tri(v00, v10, v11, normal);
                self.tri(v00, v11, v01, normal);
            }
        }
    }

    /// An axis-aligned box. Texture coordinates are the two in-plane coordinates of each face,
    /// so the pattern runs continuously around edges like a solid material.
    pub fn cuboid(&mut self, min: [f32; 3], max: [f32; 3], tex: &Texture) {
        let [x0, y0, z0] = min;
        let [x1, y1, z1] = max;
        let (dx, dy, dz) = (x1 - x0, y1 - y0, z1 - z0);
        // +x / -x faces: (z, y)
        self.quad(
            [x1, y0, z0],
            [0.0, 0.0, dz],
            [0.0, dy, 0.0],
            [1.0, 0.0, 0.0],
            (z0, y0),
            tex,
        );
        self.quad(
            [x0, y0, z0],
            [0.0, 0.0, dz],
            [0.0, dy, 0.0],
            [-1.0, 0.0, 0.0],
            (z0, y0),
            tex,
        );
        // +y / -y faces: (x, z)
        self.quad(
            [x0, y1, z0],
            [dx, 0.0, 0.0],
            [0.0, 0.0, dz],
            [0.0, 1.0, 0.0],
            (x0, z0),
            tex,
        );
        self.quad(
            [x0, y0, z0],
            [dx, 0.0, 0.0],
            [0.0, 0.0, dz],
            [0.0, -1.0, 0.0],
            (x0, z0),
            tex,
        );
        // +z / -z faces: (x, y)
        self.quad(
            [x0, y0, z1],
            [dx, 0.0, 0.0],
            [0.0, dy, 0.0],
            [0.0, 0.0, 1.0],
            (x0, y0),
            tex,
        );
        self.quad(
            [x0, y0, z0],
            [dx, 0.0, 0.0],
            [0.0, dy, 0.0],
            [0.0, 0.0, -1.0],
            (x0, y0),
            tex,
        );
    }

    /// A box given by centre-x, bottom-y, centre-z and full sizes: the canonical-frame idiom.
    /// (Flat scalar arguments on purpose: furniture code reads like a dimension table.)
    #[allow(clippy::too_many_arguments)]
    pub fn block(&mut self, cx: f32, y0: f32, cz: f32, sx: f32, sy: f32, sz: f32, tex: &Texture) {
        self.cuboid(
            [cx - sx / 2.0, y0, cz - sz / 2.0],
            [cx + sx / 2.0, y0 + sy, cz + sz / 2.0],
            tex,
        );
    }

    /// A vertical (y-axis) frustum from radius `r0` at `y0` to `r1` at `y1`, with caps.
    pub fn frustum(
        &mut self,
        center: (f32, f32),
        y0: f32,
        y1: f32,
        r0: f32,
        r1: f32,
        tex: &Texture,
    ) {
        let (cx, cz) = center;
        let h = y1 - y0;
        let seg = steps(std::f32::consts::TAU * r0.max(r1), self.spacing).clamp(12, 96);
        let rows = steps(h, self.spacing);
        let slope = (r0 - r1) / h.max(1e-6);
        let base = self.mesh.positions.len() as u32;
        for j in 0..=rows {
            let t = j as f32 / rows as f32;
            let (y, r) = (y0 + t * h, r0 + t * (r1 - r0));
            for i in 0..=seg {
                let a = i as f32 / seg as f32 * std::f32::consts::TAU;
                let (s, c) = a.sin_cos();
                let n = normalize([c, slope, s]);
                self.vertex([cx + r * c, y, cz + r * s], n, (a * r0.max(r1), y), tex);
            }
        }
        let row = seg as u32 + 1;
        for j in 0..rows as u32 {
            for i in 0..seg as u32 {
                let v00 = base + j * row + i;
                let out = {
                    let p = self.mesh.positions[v00 as usize];
                    [p[0] - cx, 0.0, p[2] - cz]
                };
                self.tri(v00, v00 + 1, v00 + row + 1, out);
                self.tri(v00, v00 + row + 1, v00 + row, out);
            }
        }
        self.disc((cx, cz), y1, r1, [0.0, 1.0, 0.0], tex);
        self.disc((cx, cz), y0, r0, [0.0, -1.0, 0.0], tex);
    }

    /// A horizontal disc made of concentric rings (so the pattern is sampled inside it too).
    pub fn disc(&mut self, center: (f32, f32), y: f32, r: f32, normal: [f32; 3], tex: &Texture) {
        if r <= 0.0 {
            return;
        }
        let (cx, cz) = center;
        let seg = steps(std::f32::consts::TAU * r, self.spacing).clamp(12, 96);
        let rings = steps(r, self.spacing);
        let c = self.vertex([cx, y, cz], normal, (cx, cz), tex);
        let mut prev: Vec<u32> = Vec::new();
        for k in 1..=rings {
            let rr = r * k as f32 / rings as f32;
            let ring: Vec<u32> = (0..seg)
                .map(|i| {
                    let a = i as f32 / seg as f32 * std::f32::consts::TAU;
                    let p = [cx + rr * a.cos(), y, cz + rr * a.sin()];
                    self.vertex(p, normal, (p[0], p[2]), tex)
                })
                .collect();
            for i in 0..seg {
                let (a, b) = (ring[i], ring[(i + 1) % seg]);
                if k == 1 {
                    self.tri(c, a, b, normal);
                } else {
                    let (pa, pb) = (prev[i], prev[(i + 1) % seg]);
                    self.tri(pa, a, b, normal);
                    self.tri(pa, b, pb, normal);
                }
            }
            prev = ring;
        }
    }

    /// A lumpy ellipsoid (foliage): radii `(rx, ry, rz)` around `center`, radius modulated by
    /// noise so silhouettes are irregular.
    pub fn blob(&mut self, center: [f32; 3], radii: [f32; 3], tex: &Texture) {
        let rmax = radii.iter().cloned().fold(0.0, f32::max);
        let seg = steps(std::f32::consts::TAU * rmax, self.spacing).clamp(12, 64);
        let rings = (seg / 2).max(6);
        let mut idx = vec![0u32; (rings + 1) * seg];
        let lump = |th: f32, ph: f32| {
            1.0 + 0.18 * (crate::textures::fbm(th * 2.0 + 5.0, ph * 2.0 + 5.0, tex.seed) - 0.5)
        };
        // Poles are single vertices; rings 1..rings-1 are regular.
        let pole = |s: &mut Self, sgn: f32| {
            let p = [center[0], center[1] + sgn * radii[1], center[2]];
            s.vertex(p, [0.0, sgn, 0.0], (0.0, sgn), tex)
        };
        let top = pole(self, 1.0);
        let bottom = pole(self, -1.0);
        for k in 1..rings {
            let th = k as f32 / rings as f32 * std::f32::consts::PI;
            for i in 0..seg {
                let ph = i as f32 / seg as f32 * std::f32::consts::TAU;
                let m = if i == 0 { lump(th, 0.0) } else { lump(th, ph) };
                let d = [th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()];
                let p = [
                    center[0] + radii[0] * m * d[0],
                    center[1] + radii[1] * m * d[1],
                    center[2] + radii[2] * m * d[2],
                ];
                idx[k * seg + i] = self.vertex(p, d, (ph * rmax, th * rmax), tex);
            }
        }
        for i in 0..seg {
            let j = (i + 1) % seg;
            let out = |s: &Self, v: u32| sub(s.mesh.positions[v as usize], center);
            let o = out(self, idx[seg + i]);
            self.tri(top, idx[seg + i], idx[seg + j], o);
            let o = out(self, idx[(rings - 1) * seg + i]);
            self.tri(
                bottom,
                idx[(rings - 1) * seg + i],
                idx[(rings - 1) * seg + j],
                o,
            );
            for k in 1..rings - 1 {
                let (a, b) = (idx[k * seg + i], idx[k * seg + j]);
                let (c, d) = (idx[(k + 1) * seg + i], idx[(k + 1) * seg + j]);
                let o = out(self, a);
                self.tri(a, b, d, o);
                self.tri(a, d, c, o);
            }
        }
    }

    /// Finishes: translates so the origin is the bottom-centre of the bounding box (the
    /// canonical-frame convention, see [`ras_scene::CANONICAL_AXES`]).
    pub fn finish_canonical(mut self) -> Mesh {
        if let Some((lo, hi)) = self.mesh.bounds() {
            let off = [(lo[0] + hi[0]) / 2.0, lo[1], (lo[2] + hi[2]) / 2.0];
            for p in &mut self.mesh.positions {
                *p = sub(*p, off);
            }
        }
        self.mesh
    }
}
