//! Handheld-looking camera trajectories.
//!
//! The person filming walks a smooth loop through the largest connected walking space (so the
//! camera is never inside or brushing furniture), glances at objects one after another and
//! sometimes back at one seen earlier, and holds the phone with a little low-frequency shake.
//! Looking away and back is deliberate: real casual videos fragment 2D tracks this way, and
//! the pipeline's spatial deduplication exists to repair exactly that.

use crate::freespace::FreeGrid;
use crate::options::{Preset, SynthOptions};
use crate::placement::{floor_footprints, GRID_CELL, WALK_CLEARANCE, WALL_MARGIN};
use crate::room::Room;
use crate::scene::SceneObject;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use ras_scene::{Camera, Intrinsics};
use std::f64::consts::{PI, TAU};

struct PathParams {
    waypoints: usize,
    laps: f64,
    gaze_keys: usize,
    revisit: f64,
}

fn params(preset: Preset) -> PathParams {
    match preset {
        Preset::Small => PathParams {
            waypoints: 5,
            laps: 1.0,
            gaze_keys: 9,
            revisit: 0.35,
        },
        Preset::Medium => PathParams {
            waypoints: 7,
            laps: 1.3,
            gaze_keys: 16,
            revisit: 0.4,
        },
        Preset::Hard => PathParams {
            waypoints: 9,
            laps: 1.6,
            gaze_keys: 28,
            revisit: 0.5,
        },
    }
}

/// Uniform Catmull-Rom through `keys` (values at integer positions), evaluated at `t`.
fn catmull_rom(keys: &[f64], t: f64) -> f64 {
    let n = keys.len();
    if n == 1 {
        return keys[0];
    }
    let t = t.clamp(0.0, (n - 1) as f64);
    let i = (t.floor() as usize).min(n - 2);
    let u = t - i as f64;
    let p = |k: isize| keys[k.clamp(0, n as isize - 1) as usize];
    let (p0, p1, p2, p3) = (
        p(i as isize - 1),
        p(i as isize),
        p(i as isize + 1),
        p(i as isize + 2),
    );
    0.5 * (2.0 * p1
        + (-p0 + p2) * u
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * u * u
        + (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * u * u * u)
}

/// Sum of a few random low-frequency sinusoids: smooth, bounded "hand shake".
struct Shake {
    terms: Vec<(f64, f64, f64)>,
}

impl Shake {
    fn new(rng: &mut ChaCha8Rng, amplitude: f64, fmin: f64, fmax: f64) -> Self {
        let terms = (0..3)
            .map(|_| {
                (
                    amplitude / 3.0 * rng.random_range(0.5..1.5),
                    rng.random_range(fmin..fmax),
                    rng.random_range(0.0..TAU),
                )
            })
            .collect();
        Shake { terms }
    }

    fn at(&self, t: f64) -> f64 {
        self.terms
            .iter()
            .map(|(a, f, p)| a * (TAU * f * t + p).sin())
            .sum()
    }
}

fn resample(poly: &[(f64, f64)], step: f64) -> Vec<(f64, f64)> {
    let mut out = vec![poly[0]];
    let mut carry = 0.0;
    for w in poly.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let mut d = step - carry;
        while d <= len {
            let u = d / len;
            out.push((a.0 + (b.0 - a.0) * u, a.1 + (b.1 - a.1) * u));
            d += step;
        }
        carry = len - (d - step);
    }
    out
}

fn smooth(pts: &[(f64, f64)], radius: usize) -> Vec<(f64, f64)> {
    let n = pts.len() as isize;
    (0..n)
        .map(|i| {
            let (mut sx, mut sy, mut c) = (0.0, 0.0, 0.0);
            for k in -(radius as isize)..=radius as isize {
                let j = (i + k).clamp(0, n - 1) as usize;
                sx += pts[j].0;
                sy += pts[j].1;
                c += 1.0;
            }
            (sx / c, sy / c)
        })
        .collect()
}

/// The smooth walking path (footprint points every ~5 cm), inside the free space.
fn walking_path(
    rng: &mut ChaCha8Rng,
    room: &Room,
    objects: &[SceneObject],
    pp: &PathParams,
) -> Vec<(f64, f64)> {
    let obstacles = floor_footprints(objects);
    let mut grid = FreeGrid::new(room, &obstacles, WALK_CLEARANCE, WALL_MARGIN, GRID_CELL);
    let mut comp = grid.largest_component();
    if comp.len() < 4 {
        // Placement keeps walking space, so this only guards against degenerate rooms.
        grid = FreeGrid::new(room, &obstacles, 0.15, 0.25, GRID_CELL);
        comp = grid.largest_component();
    }
    if comp.is_empty() {
        return vec![(0.0, 0.0), (0.01, 0.0)];
    }
    // Farthest-point sampling spreads waypoints over the walkable area.
    let mut wps = vec![comp[rng.random_range(0..comp.len())]];
    while wps.len() < pp.waypoints.min(comp.len()) {
        let d2 = |c: usize| {
            let (x, y) = grid.center(c);
            wps.iter()
                .map(|&w| {
                    let (a, b) = grid.center(w);
                    (x - a).powi(2) + (y - b).powi(2)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let best = comp
            .iter()
            .copied()
            .max_by(|&a, &b| d2(a).total_cmp(&d2(b)).then(b.cmp(&a)))
            .unwrap();
        wps.push(best);
    }
    // Visit them in angular order around their centroid: a loop around the room.
    let (mx, my) = wps.iter().fold((0.0, 0.0), |(sx, sy), &w| {
        let (x, y) = grid.center(w);
        (sx + x / wps.len() as f64, sy + y / wps.len() as f64)
    });
    wps.sort_by(|&a, &b| {
        let ang = |c: usize| {
            let (x, y) = grid.center(c);
            (y - my).atan2(x - mx)
        };
        ang(a).total_cmp(&ang(b))
    });
    if rng.random::<bool>() {
        wps.reverse();
    }
    let start = rng.random_range(0..wps.len());
    wps.rotate_left(start);
    let mut cells: Vec<usize> = Vec::new();
    let k = wps.len();
    for i in 0..k {
        if let Some(seg) = grid.path(wps[i], wps[(i + 1) % k]) {
            cells.extend_from_slice(&seg[if cells.is_empty() { 0 } else { 1 }..]);
        }
    }
    let mut poly: Vec<(f64, f64)> = cells.iter().map(|&c| grid.center(c)).collect();
    if poly.len() < 2 {
        let (x, y) = poly.first().copied().unwrap_or((0.0, 0.0));
        poly = vec![(x - 0.2, y), (x + 0.2, y)];
    }
    let lap = poly.clone();
    let mut laps = pp.laps;
    while laps > 1.0 {
        poly.extend_from_slice(&lap[1..]);
        laps -= 1.0;
    }
    let pts = resample(&poly, 0.05);
    let keep = ((pts.len() as f64) * pp.laps / pp.laps.ceil()).ceil() as usize;
    let pts = &pts[..keep.clamp(2, pts.len())];
    // Smooth as much as the free space allows (looser clearance than planning).
    let loose = FreeGrid::new(
        room,
        &obstacles,
        WALK_CLEARANCE - 0.1,
        WALL_MARGIN - 0.1,
        0.05,
    );
    let mut radius = 16;
    loop {
        let s = smooth(&smooth(pts, radius), radius);
        if radius == 0 || s.iter().all(|&(x, y)| loose.is_free(x, y)) {
            return s;
        }
        radius /= 2;
    }
}

fn arc_point(path: &[(f64, f64)], cum: &[f64], s: f64) -> (f64, f64) {
    let i = cum.partition_point(|&c| c < s).clamp(1, path.len() - 1);
    let (a, b) = (path[i - 1], path[i]);
    let seg = (cum[i] - cum[i - 1]).max(1e-12);
    let u = ((s - cum[i - 1]) / seg).clamp(0.0, 1.0);
    (a.0 + (b.0 - a.0) * u, a.1 + (b.1 - a.1) * u)
}

/// Generates the per-frame cameras of a scene.
pub fn generate_path(
    rng: &mut ChaCha8Rng,
    room: &Room,
    objects: &[SceneObject],
    preset: Preset,
    opts: &SynthOptions,
) -> Vec<Camera> {
    let pp = params(preset);
    let n = opts.frame_count(preset);
    let k = Intrinsics::from_fov(opts.width, opts.height, opts.hfov_deg);
    let path = walking_path(rng, room, objects, &pp);
    let mut cum = vec![0.0];
    for w in path.windows(2) {
        let d = ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt();
        cum.push(cum.last().unwrap() + d);
    }
    let total = *cum.last().unwrap();
    // Walking speed varies (people slow down to look), but the arc length stays monotonic.
    let (sa, sf, sp) = (
        rng.random_range(0.2..0.6),
        rng.random_range(1.0..3.0),
        rng.random_range(0.0..TAU),
    );
    let arc = |f: usize| {
        let u = if n > 1 {
            f as f64 / (n - 1) as f64
        } else {
            0.0
        };
        let w = TAU * sf;
        let v = u + sa / w * ((w * u + sp).sin() - sp.sin());
        let v1 = 1.0 + sa / w * ((w + sp).sin() - sp.sin());
        (v / v1).clamp(0.0, 1.0) * total
    };
    let fps = opts.fps.max(1) as f64;
    let eye_h = rng.random_range(1.45..1.65);
    let shake_x = Shake::new(rng, 0.012, 0.2, 1.2);
    let shake_y = Shake::new(rng, 0.012, 0.2, 1.2);
    let shake_z = Shake::new(rng, 0.015, 0.3, 1.8);
    let shake_yaw = Shake::new(rng, 0.8f64.to_radians(), 0.2, 1.0);
    let shake_pitch = Shake::new(rng, 0.6f64.to_radians(), 0.2, 1.0);
    let shake_roll = Shake::new(rng, 1.5f64.to_radians(), 0.1, 0.6);

    let positions: Vec<(f64, f64)> = (0..n).map(|f| arc_point(&path, &cum, arc(f))).collect();
    let walk_dir = |f: usize| {
        let (a, b) = (
            positions[f.saturating_sub(3)],
            positions[(f + 3).min(n - 1)],
        );
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        if dx.abs() + dy.abs() < 1e-9 {
            0.0
        } else {
            dy.atan2(dx)
        }
    };

    // Gaze keys: which object the person looks at, and when.
    let keys = pp.gaze_keys.clamp(1, n);
    let mut yaws: Vec<f64> = Vec::new();
    let mut pitches: Vec<f64> = Vec::new();
    let mut looked: Vec<usize> = Vec::new();
    let centre = |o: &SceneObject| {
        let b = o.world_bbox();
        [
            (b.min[0] + b.max[0]) / 2.0,
            (b.min[1] + b.max[1]) / 2.0,
            (b.min[2] + b.max[2]) / 2.0,
        ]
    };
    for key in 0..keys {
        let f = if keys > 1 {
            key * (n - 1) / (keys - 1)
        } else {
            0
        };
        let (x, y) = positions[f];
        let wd = walk_dir(f);
        let rel = |o: &SceneObject| {
            let c = centre(o);
            let (dx, dy) = (c[0] - x, c[1] - y);
            let ang = (dy.atan2(dx) - wd + PI).rem_euclid(TAU) - PI;
            ((dx * dx + dy * dy).sqrt(), ang.abs())
        };
        let ok = |i: &usize, max_ang: f64| {
            let (d, a) = rel(&objects[*i]);
            // Not closer than 1.2 m: staring at a painting from arm's length fills the frame
            // with wall and gives the geometry stage nothing to work with.
            (1.2..6.5).contains(&d) && a < max_ang
        };
        let all: Vec<usize> = (0..objects.len()).collect();
        let revisit: Vec<usize> = looked
            .iter()
            .copied()
            .filter(|i| Some(i) != looked.last() && ok(i, 2.1))
            .collect();
        let fresh: Vec<usize> = all
            .iter()
            .copied()
            .filter(|i| !looked.contains(i) && ok(i, 1.75))
            .collect();
        let any: Vec<usize> = all.iter().copied().filter(|i| ok(i, 2.1)).collect();
        let pick = if !revisit.is_empty() && key >= 2 && rng.random::<f64>() < pp.revisit {
            Some(revisit[rng.random_range(0..revisit.len())])
        } else if !fresh.is_empty() {
            Some(fresh[rng.random_range(0..fresh.len())])
        } else if !any.is_empty() {
            Some(any[rng.random_range(0..any.len())])
        } else {
            None
        };
        let (yaw, pitch) = match pick {
            Some(i) => {
                looked.push(i);
                let c = centre(&objects[i]);
                let (dx, dy) = (c[0] - x, c[1] - y);
                let dz = c[2] - eye_h;
                (dy.atan2(dx), dz.atan2((dx * dx + dy * dy).sqrt()))
            }
            // Nothing suitable ahead: look across the room (its centre), slightly down.
            None if x.hypot(y) > 1.0 => ((-y).atan2(-x), -0.3),
            None => (wd, -0.3),
        };
        // Unwrap so interpolation turns the short way.
        let yaw = match yaws.last() {
            Some(&prev) => prev + (yaw - prev + PI).rem_euclid(TAU) - PI,
            None => yaw,
        };
        yaws.push(yaw);
        pitches.push(pitch.clamp(-0.85, 0.15));
    }

    (0..n)
        .map(|f| {
            let t = f as f64 / fps;
            let kt = if n > 1 {
                f as f64 * (keys - 1) as f64 / (n - 1) as f64
            } else {
                0.0
            };
            let yaw = catmull_rom(&yaws, kt) + shake_yaw.at(t);
            let pitch = catmull_rom(&pitches, kt) + shake_pitch.at(t);
            let roll = shake_roll.at(t);
            let (x, y) = positions[f];
            let eye = Point3::new(x + shake_x.at(t), y + shake_y.at(t), eye_h + shake_z.at(t));
            let fwd = Vector3::new(
                pitch.cos() * yaw.cos(),
                pitch.cos() * yaw.sin(),
                pitch.sin(),
            );
            let cam = Camera::look_at(k, eye, eye + fwd, Vector3::z());
            let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll)
                * cam.world_to_camera.rotation;
            Camera {
                intrinsics: k,
                world_to_camera: Isometry3::from_parts((-(r * eye.coords)).into(), r),
            }
        })
        .collect()
}
