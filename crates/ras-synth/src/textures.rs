//! Procedural surface patterns, evaluated at metric surface coordinates.
//!
//! Why procedural and per-object random: the pipeline's image matcher (MASt3R-style) and the
//! tracker need texture to hold on to, and distinct objects must not look identical. Patterns
//! are pure functions of `(u, v)` in metres on the surface (plus a seed), so they are
//! deterministic and resolution independent; the mesh builders sample them per vertex.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Linear RGB in [0, 1].
pub type Rgb = [f32; 3];

/// Pattern families.
#[derive(Clone, Debug, PartialEq)]
pub enum Pattern {
    /// Parallel bands of two colours.
    Stripes {
        /// Width of one band pair (metres).
        period: f32,
        /// Direction of the bands in the `(u, v)` plane (radians).
        angle: f32,
        /// First band colour.
        a: Rgb,
        /// Second band colour.
        b: Rgb,
    },
    /// A checkerboard of square cells.
    Checks {
        /// Cell side (metres).
        size: f32,
        /// Colour of the even cells.
        a: Rgb,
        /// Colour of the odd cells.
        b: Rgb,
    },
    /// Rings of a wood grain, stretched along `u`.
    Wood {
        /// Colour between the rings.
        base: Rgb,
        /// Colour of the rings and streaks.
        dark: Rgb,
        /// Ring spacing factor (1 ≈ 10 cm between rings; larger is wider).
        ring: f32,
    },
    /// Floor boards: wood grain in planks of `width` along `u`, each plank a slightly
    /// different shade, with dark seams.
    Planks {
        /// Plank width across `u` (metres).
        width: f32,
        /// Mean plank colour.
        base: Rgb,
        /// Colour of the grain and seams.
        dark: Rgb,
    },
    /// Smooth multi-octave value noise between two colours.
    Noise {
        /// Feature size of the coarsest octave (metres).
        scale: f32,
        /// Colour at noise 0.
        a: Rgb,
        /// Colour at noise 1.
        b: Rgb,
    },
    /// Random rectangles ("blotches") on a background: paintings, maps, book covers.
    Blotches {
        /// Side of the grid cell each rectangle lives in (metres).
        cell: f32,
        /// Background colour.
        bg: Rgb,
        /// Colours the rectangles pick from.
        palette: [Rgb; 3],
    },
}

/// A pattern plus fine-scale grain so that even the "plain" bands carry texture.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// The colour pattern.
    pub pattern: Pattern,
    /// Amplitude of the per-vertex grain noise (fraction of the colour).
    pub grain: f32,
    /// Seed of the pattern's noise and grain (per object, so look-alikes still differ).
    pub seed: u32,
}

/// What a surface is made of; chooses plausible palettes and pattern families.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// Wood grain (furniture bodies).
    Wood,
    /// Stripes, checks or noise (upholstery).
    Fabric,
    /// Low-contrast noise.
    Metal,
    /// Blotches (book pages, boxes).
    Paper,
    /// Fine glazed bands (cups, vases).
    Ceramic,
    /// Green noise (plants).
    Foliage,
    /// Paint: soft stripes or noise.
    Wall,
    /// Tiles (checks) or floor boards (planks).
    Floor,
    /// Near-white, low-contrast noise.
    Ceiling,
    /// Bluish noise (window panes, bottles).
    Glass,
    /// Colourful blotches (paintings, maps, book covers, labels).
    Art,
}

fn srgb_to_linear(c: f32) -> f32 {
    c.powf(2.2)
}

/// HSV (all components in 0..=1) to linear RGB.
pub fn hsv(h: f32, s: f32, v: f32) -> Rgb {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let c = v * s;
    let x = c * (1.0 - ((h6 % 2.0) - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [
        srgb_to_linear(r + m),
        srgb_to_linear(g + m),
        srgb_to_linear(b + m),
    ]
}

fn hash(x: i32, y: i32, seed: u32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h & 0x00ff_ffff) as f32 / 16_777_216.0
}

fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

/// Bilinear value noise in [0, 1].
pub fn value_noise(u: f32, v: f32, seed: u32) -> f32 {
    let (x0, y0) = (u.floor(), v.floor());
    let (fx, fy) = (smooth(u - x0), smooth(v - y0));
    let (ix, iy) = (x0 as i32, y0 as i32);
    let a = hash(ix, iy, seed);
    let b = hash(ix + 1, iy, seed);
    let c = hash(ix, iy + 1, seed);
    let d = hash(ix + 1, iy + 1, seed);
    let top = a + (b - a) * fx;
    let bot = c + (d - c) * fx;
    top + (bot - top) * fy
}

/// Three-octave fractal noise in [0, 1].
pub fn fbm(u: f32, v: f32, seed: u32) -> f32 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut f = 1.0;
    for o in 0..3 {
        sum += amp * value_noise(u * f, v * f, seed.wrapping_add(o * 7919));
        amp *= 0.5;
        f *= 2.0;
    }
    sum / 0.875
}

fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// Wood grain: warped rings across `v` plus fine streaks along `u`.
fn wood(u: f32, v: f32, ring: f32, base: Rgb, dark: Rgb, seed: u32) -> Rgb {
    let warp = fbm(u * 1.5, v * 6.0, seed) * 4.0;
    let rings = ((v * 60.0 / ring + warp).sin() * 0.5 + 0.5).powi(3);
    let streak = fbm(u * 2.0, v * 80.0, seed ^ 1);
    mix(base, dark, (0.6 * rings + 0.4 * streak).min(1.0))
}

impl Texture {
    /// Colour at surface coordinates `(u, v)` (metres).
    pub fn color(&self, u: f32, v: f32) -> Rgb {
        let base = match &self.pattern {
            Pattern::Stripes {
                period,
                angle,
                a,
                b,
            } => {
                let (s, c) = angle.sin_cos();
                let t = (u * c + v * s) / period;
                if t.rem_euclid(1.0) < 0.5 {
                    *a
                } else {
                    *b
                }
            }
            Pattern::Checks { size, a, b } => {
                let (i, j) = ((u / size).floor() as i64, (v / size).floor() as i64);
                if (i + j).rem_euclid(2) == 0 {
                    *a
                } else {
                    *b
                }
            }
            Pattern::Wood { base, dark, ring } => wood(u, v, *ring, *base, *dark, self.seed),
            Pattern::Planks { width, base, dark } => {
                let j = (v / width).floor();
                let off = hash(j as i32, 17, self.seed) * 3.0;
                let i = ((u + off) / 1.2).floor();
                let shade = 0.75 + 0.5 * hash(i as i32, j as i32, self.seed ^ 0x9e37);
                let seam =
                    (v / width).rem_euclid(1.0) < 0.06 || ((u + off) / 1.2).rem_euclid(1.0) < 0.015;
                let c = wood(u + off, v, 1.0, *base, *dark, self.seed ^ (j as u32));
                if seam {
                    dark.map(|x| x * 0.5)
                } else {
                    c.map(|x| x * shade)
                }
            }
            Pattern::Noise { scale, a, b } => mix(*a, *b, fbm(u / scale, v / scale, self.seed)),
            Pattern::Blotches { cell, bg, palette } => {
                let (i, j) = ((u / cell).floor() as i32, (v / cell).floor() as i32);
                let h = hash(i, j, self.seed);
                if h < 0.55 {
                    let k = (hash(j, i, self.seed ^ 0x55) * 3.0) as usize;
                    mix(
                        palette[k.min(2)],
                        *bg,
                        fbm(u / cell, v / cell, self.seed) * 0.4,
                    )
                } else {
                    *bg
                }
            }
        };
        let g = (fbm(u * 40.0, v * 40.0, self.seed ^ 0xabcd) - 0.5) * 2.0 * self.grain;
        base.map(|c| (c * (1.0 + g)).clamp(0.0, 1.0))
    }

    /// A random texture of the given style. Each call draws a new palette, so two chairs in a
    /// scene look different (as in real rooms, and as the matcher needs).
    pub fn random(rng: &mut ChaCha8Rng, style: Style) -> Texture {
        let seed: u32 = rng.random();
        let hue: f32 = rng.random();
        let pattern = match style {
            Style::Wood => {
                let h = rng.random_range(0.05..0.11);
                let v = rng.random_range(0.35..0.8);
                Pattern::Wood {
                    base: hsv(h, rng.random_range(0.35..0.65), v),
                    dark: hsv(h, 0.7, v * 0.55),
                    ring: rng.random_range(0.6..1.4),
                }
            }
            Style::Fabric => match rng.random_range(0..3) {
                0 => Pattern::Stripes {
                    period: rng.random_range(0.04..0.15),
                    angle: rng.random_range(0.0..std::f32::consts::PI),
                    a: hsv(hue, rng.random_range(0.3..0.8), rng.random_range(0.4..0.9)),
                    b: hsv(
                        hue + 0.5,
                        rng.random_range(0.2..0.7),
                        rng.random_range(0.3..0.8),
                    ),
                },
                1 => Pattern::Checks {
                    size: rng.random_range(0.04..0.12),
                    a: hsv(hue, rng.random_range(0.3..0.8), rng.random_range(0.4..0.9)),
                    b: hsv(
                        hue + 0.15,
                        rng.random_range(0.2..0.6),
                        rng.random_range(0.2..0.6),
                    ),
                },
                _ => Pattern::Noise {
                    scale: rng.random_range(0.05..0.2),
                    a: hsv(hue, 0.6, 0.3),
                    b: hsv(hue + 0.1, 0.4, 0.9),
                },
            },
            Style::Metal => Pattern::Noise {
                scale: rng.random_range(0.03..0.1),
                a: hsv(hue, 0.1, 0.35),
                b: hsv(hue, 0.05, 0.8),
            },
            Style::Paper | Style::Art => Pattern::Blotches {
                cell: rng.random_range(0.03..0.12),
                bg: hsv(hue, rng.random_range(0.0..0.3), rng.random_range(0.6..0.95)),
                palette: [
                    hsv(hue + 0.3, 0.8, 0.8),
                    hsv(hue + 0.6, 0.7, 0.5),
                    hsv(hue + 0.8, 0.6, 0.9),
                ],
            },
            Style::Ceramic => Pattern::Stripes {
                period: rng.random_range(0.015..0.04),
                angle: std::f32::consts::FRAC_PI_2,
                a: hsv(hue, rng.random_range(0.4..0.9), 0.85),
                b: hsv(hue, 0.1, 0.95),
            },
            Style::Foliage => Pattern::Noise {
                scale: rng.random_range(0.02..0.05),
                a: hsv(rng.random_range(0.22..0.35), 0.8, 0.15),
                b: hsv(rng.random_range(0.22..0.35), 0.7, 0.65),
            },
            Style::Wall => match rng.random_range(0..2) {
                0 => Pattern::Stripes {
                    period: rng.random_range(0.1..0.3),
                    angle: std::f32::consts::FRAC_PI_2,
                    a: hsv(hue, 0.15, 0.85),
                    b: hsv(hue, 0.25, 0.7),
                },
                _ => Pattern::Noise {
                    scale: rng.random_range(0.1..0.3),
                    a: hsv(hue, 0.25, 0.6),
                    b: hsv(hue, 0.1, 0.92),
                },
            },
            Style::Floor => match rng.random_range(0..2) {
                0 => Pattern::Checks {
                    size: rng.random_range(0.3..0.6),
                    a: hsv(hue, 0.1, 0.75),
                    b: hsv(hue, 0.15, 0.45),
                },
                _ => Pattern::Planks {
                    width: rng.random_range(0.1..0.2),
                    base: hsv(
                        rng.random_range(0.06..0.1),
                        0.5,
                        rng.random_range(0.5..0.75),
                    ),
                    dark: hsv(0.07, 0.7, 0.3),
                },
            },
            Style::Ceiling => Pattern::Noise {
                scale: 0.4,
                a: hsv(hue, 0.05, 0.8),
                b: hsv(hue, 0.02, 0.95),
            },
            Style::Glass => Pattern::Noise {
                scale: 0.3,
                a: hsv(0.55, 0.5, 0.5),
                b: hsv(0.58, 0.2, 0.95),
            },
        };
        Texture {
            pattern,
            grain: rng.random_range(0.08..0.2),
            seed,
        }
    }
}
