//! Collision hulls: approximate convex decomposition per object.
//!
//! Methods ([`Method`]):
//! - `coacd`: CoACD (collision-aware, the sim-ready peers' choice) through its Python package,
//!   run as a subprocess on a temporary copy of the mesh. Slow (seconds per object) and only
//!   where `coacd` is installed.
//! - `vhacd`: V-HACD from parry3d, in process. Hulls are built from the *original* triangles
//!   that touch each voxel part (parry's "exact" hulls), so they contain the mesh surface, not
//!   a voxel approximation of it.
//! - `single`: one convex hull of all vertices.
//! - `auto`: CoACD when installed, else V-HACD.
//!
//! Whatever the method, objects whose bbox diagonal is below `single_below`, or whose single
//! hull already fits the mesh within `convex_ratio`, get one hull: decomposing a book buys
//! nothing and costs contacts. Decomposition inflates volume (every hull covers some empty
//! space), so the ratio Σ hull volume / mesh volume is reported; while it exceeds
//! `max_volume_ratio`, V-HACD is retried finer (double resolution, half concavity, at most
//! `refinements` times) and the report says whether the bound was met. A mesh made of separate
//! convex parts (the synthetic furniture, many CAD assets) gets one exact hull per part first,
//! whatever the method.

use std::path::Path;

use parry3d::math::Point;
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::volume::P3;

/// A closed convex polyhedron, triangles wound counter-clockwise seen from outside.
#[derive(Clone, Debug, PartialEq)]
pub struct Hull {
    /// Corner points (body frame, metres).
    pub vertices: Vec<P3>,
    /// Faces, indices into `vertices`, outward-wound.
    pub triangles: Vec<[u32; 3]>,
}

impl Hull {
    /// A hull from its vertices and outward-wound faces (not checked for convexity).
    pub fn new(vertices: Vec<P3>, triangles: Vec<[u32; 3]>) -> Self {
        Hull {
            vertices,
            triangles,
        }
    }

    /// The convex hull of `points`, at least [`MIN_THICKNESS`] thick in every direction;
    /// `None` when they span no area.
    ///
    /// Why thicken: decomposition of thin parts (window panes, picture frames) yields nearly
    /// flat hulls, which MuJoCo's qhull rejects as coplanar and which give PhysX degenerate
    /// inertia; pushing the points apart along the thinnest direction costs at most a few
    /// millimetres of contact offset.
    pub fn of_points(points: &[P3]) -> Option<Hull> {
        let h = Hull::raw(points);
        let (n, width) = match &h {
            Some(h) => h.thinnest(),
            None => flat_normal(points)?,
        };
        if width >= MIN_THICKNESS {
            return h;
        }
        let d = 0.5 * (MIN_THICKNESS - width) + 1e-6;
        let mut pts = Vec::with_capacity(points.len() * 2);
        for p in points {
            pts.push([p[0] + d * n[0], p[1] + d * n[1], p[2] + d * n[2]]);
            pts.push([p[0] - d * n[0], p[1] - d * n[1], p[2] - d * n[2]]);
        }
        Hull::raw(&pts)
    }

    /// The thinnest face direction and the hull's width along it.
    fn thinnest(&self) -> ([f64; 3], f64) {
        let mut best = ([0.0, 0.0, 1.0], f64::INFINITY);
        for (n, d) in self.planes() {
            let lo = self
                .vertices
                .iter()
                .map(|p| n[0] * p[0] + n[1] * p[1] + n[2] * p[2])
                .fold(f64::INFINITY, f64::min);
            if d - lo < best.1 {
                best = (n, d - lo);
            }
        }
        best
    }

    fn raw(points: &[P3]) -> Option<Hull> {
        if points.len() < 4 {
            return None;
        }
        let pts: Vec<Point<f32>> = points
            .iter()
            .map(|p| Point::new(p[0] as f32, p[1] as f32, p[2] as f32))
            .collect();
        let (v, t) = parry3d::transformation::try_convex_hull(&pts).ok()?;
        if v.len() < 4 || t.len() < 4 {
            return None;
        }
        let h = Hull {
            vertices: v
                .iter()
                .map(|p| [f64::from(p.x), f64::from(p.y), f64::from(p.z)])
                .collect(),
            triangles: t,
        };
        (h.volume() > 0.0).then_some(h)
    }

    /// Enclosed volume (m³; positive for outward winding).
    pub fn volume(&self) -> f64 {
        crate::mass::moments(&self.vertices, &self.triangles).0
    }

    /// Outward face planes `(n, d)` with `n·x <= d` inside.
    pub fn planes(&self) -> Vec<([f64; 3], f64)> {
        self.triangles
            .iter()
            .filter_map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize]);
                let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                let n = [
                    u[1] * v[2] - u[2] * v[1],
                    u[2] * v[0] - u[0] * v[2],
                    u[0] * v[1] - u[1] * v[0],
                ];
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                (l > 1e-15).then(|| {
                    let n = [n[0] / l, n[1] / l, n[2] / l];
                    (n, n[0] * a[0] + n[1] * a[1] + n[2] * a[2])
                })
            })
            .collect()
    }

    /// Axis-aligned bounds `(min, max)`.
    pub fn bounds(&self) -> (P3, P3) {
        let mut lo = [f64::MAX; 3];
        let mut hi = [f64::MIN; 3];
        for p in &self.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (lo, hi)
    }
}

/// Minimum hull thickness in metres (see [`Hull::of_points`]).
pub const MIN_THICKNESS: f64 = 0.004;

/// The normal of a (nearly) planar point set, width 0; `None` when the points are collinear.
fn flat_normal(points: &[P3]) -> Option<([f64; 3], f64)> {
    let a = *points.first()?;
    let far = |from: P3| {
        points
            .iter()
            .copied()
            .max_by(|p, q| {
                let d = |x: &P3| {
                    (x[0] - from[0]).powi(2) + (x[1] - from[1]).powi(2) + (x[2] - from[2]).powi(2)
                };
                d(p).total_cmp(&d(q))
            })
            .unwrap()
    };
    let b = far(a);
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let mut best = ([0.0; 3], 0.0);
    for p in points {
        let v = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if l > best.1 {
            best = ([n[0] / l, n[1] / l, n[2] / l], l);
        }
    }
    (best.1 > 1e-12).then_some((best.0, 0.0))
}

/// Fraction of `points` inside at least one hull (within `eps` of its faces).
pub fn containment(hulls: &[Hull], points: &[P3], eps: f64) -> f64 {
    if points.is_empty() {
        return 1.0;
    }
    let planes: Vec<_> = hulls.iter().map(Hull::planes).collect();
    let inside = points
        .iter()
        .filter(|p| {
            planes.iter().any(|pl| {
                pl.iter()
                    .all(|(n, d)| n[0] * p[0] + n[1] * p[1] + n[2] * p[2] <= d + eps)
            })
        })
        .count();
    inside as f64 / points.len() as f64
}

/// Decomposition method (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// CoACD when its Python package is importable, else V-HACD.
    Auto,
    /// CoACD through its Python package (fails where it is not installed).
    Coacd,
    /// V-HACD from parry3d, in process.
    Vhacd,
    /// One convex hull of all vertices.
    Single,
}

impl Method {
    /// The method named `s` (`auto`, `coacd`, `vhacd`, `single`); `None` otherwise.
    pub fn parse(s: &str) -> Option<Method> {
        match s {
            "auto" => Some(Method::Auto),
            "coacd" => Some(Method::Coacd),
            "vhacd" => Some(Method::Vhacd),
            "single" => Some(Method::Single),
            _ => None,
        }
    }
}

/// Hull count and quality (node params `decomposition`, `max_hulls`, ...).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HullSettings {
    /// Decomposition method.
    pub method: Method,
    /// At most this many hulls per object from a decomposition (V-HACD, CoACD).
    pub max_hulls: u32,
    /// At most this many exact part hulls, for a mesh made of separate closed convex parts (a
    /// shelf's boards and the books on them): boxes are cheap contacts, so this may exceed
    /// `max_hulls`.
    pub max_parts: u32,
    /// V-HACD voxel resolution (along the longest axis).
    pub resolution: u32,
    /// V-HACD maximum concavity (fraction of the object's hull volume).
    pub concavity: f64,
    /// CoACD concavity threshold (its `threshold`, in units of the object's size).
    pub coacd_threshold: f64,
    /// Objects with a bbox diagonal below this (metres) get a single hull.
    pub single_below: f64,
    /// A single hull is kept when its volume is within this factor of the mesh's.
    pub convex_ratio: f64,
    /// Target bound on Σ hull volume / mesh volume.
    pub max_volume_ratio: f64,
    /// Finer V-HACD retries while the bound is not met. A static (`fixed`) object gets none:
    /// the bound protects mass and inertia, which a static body does not have, and the retries
    /// were most of the export's time on wall-mounted frames (2.5 s each on a hard scene).
    pub refinements: u32,
    /// Python interpreter for CoACD.
    pub python: String,
}

impl Default for HullSettings {
    fn default() -> Self {
        HullSettings {
            method: Method::Vhacd,
            max_hulls: 16,
            max_parts: 64,
            resolution: 64,
            concavity: 0.01,
            coacd_threshold: 0.05,
            single_below: 0.25,
            convex_ratio: 1.15,
            max_volume_ratio: 1.5,
            refinements: 2,
            python: "python3".into(),
        }
    }
}

impl HullSettings {
    /// Rejects values the decomposition cannot use (zero hull counts, resolution outside 8..=512, concavity outside (0, 1), volume ratios below 1).
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |m: &str| Err(SimError::Settings(m.into()));
        if self.max_hulls == 0 || self.max_parts == 0 {
            return bad("max_hulls and max_parts must be at least 1");
        }
        if !(8..=512).contains(&self.resolution) {
            return bad("resolution must be in 8..=512");
        }
        if !(self.concavity > 0.0 && self.concavity < 1.0) {
            return bad("concavity must be in (0, 1)");
        }
        if self.max_volume_ratio < 1.0 || self.convex_ratio < 1.0 {
            return bad("volume ratios must be >= 1");
        }
        Ok(())
    }
}

/// What the decomposition did for one object.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HullReport {
    /// `single`, `vhacd` or `coacd`: the method that produced the hulls.
    pub method: String,
    /// Hulls produced.
    pub hulls: usize,
    /// Σ hull volume (m³).
    pub hull_volume: f64,
    /// The mesh's own watertight volume (m³; see [`crate::volume`]).
    pub mesh_volume: f64,
    /// Σ hull volume / mesh volume.
    pub volume_ratio: f64,
    /// Whether `volume_ratio <= max_volume_ratio` (always reported, never hidden).
    pub within_bound: bool,
    /// Decompositions tried (1 + refinements used).
    pub attempts: u32,
    /// What happened beyond the numbers (a fallback, a bound not met).
    pub note: Option<String>,
}

/// Whether the `coacd` Python package can be imported by `python`.
pub fn coacd_available(python: &str) -> bool {
    std::process::Command::new(python)
        .args(["-c", "import coacd"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

/// The file of the installed `coacd` package (its digest can enter a cache key), if any.
pub fn coacd_location(python: &str) -> Option<std::path::PathBuf> {
    let out = std::process::Command::new(python)
        .args([
            "-c",
            "import coacd, os; print(os.path.realpath(coacd.__file__))",
        ])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| std::path::PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

const COACD_SCRIPT: &str = r#"
import json, sys
import numpy as np
import coacd
coacd.set_log_level("error")
d = json.load(open(sys.argv[1]))
m = coacd.Mesh(np.asarray(d["v"], dtype=np.float64), np.asarray(d["f"], dtype=np.int32))
parts = coacd.run_coacd(m, threshold=d["threshold"], max_convex_hull=d["max_hulls"], seed=0)
json.dump([np.asarray(p[0]).tolist() for p in parts], open(sys.argv[2], "w"))
"#;

fn coacd(
    points: &[P3],
    triangles: &[[u32; 3]],
    s: &HullSettings,
    scratch: &Path,
) -> Result<Vec<Hull>, SimError> {
    let dir = tempfile::tempdir_in(scratch).map_err(|e| SimError::Coacd(e.to_string()))?;
    let input = dir.path().join("mesh.json");
    let output = dir.path().join("hulls.json");
    let req = serde_json::json!({ "v": points, "f": triangles, "threshold": s.coacd_threshold,
                                  "max_hulls": s.max_hulls as i64 });
    std::fs::write(&input, req.to_string()).map_err(|e| SimError::Coacd(e.to_string()))?;
    let out = std::process::Command::new(&s.python)
        .arg("-c")
        .arg(COACD_SCRIPT)
        .arg(&input)
        .arg(&output)
        .output()
        .map_err(|e| SimError::Coacd(format!("cannot start {}: {e}", s.python)))?;
    if !out.status.success() {
        return Err(SimError::Coacd(format!(
            "{} exited with {}: {}",
            s.python,
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    let text = std::fs::read_to_string(&output).map_err(|e| SimError::Coacd(e.to_string()))?;
    let parts: Vec<Vec<P3>> =
        serde_json::from_str(&text).map_err(|e| SimError::Coacd(format!("bad hull list: {e}")))?;
    // Re-hull each part: CoACD's own triangles carry no orientation guarantee.
    Ok(parts.iter().filter_map(|p| Hull::of_points(p)).collect())
}

/// V-HACD's hulls, or `None` where parry3d panicked: its convex hull of a degenerate clipping
/// part unwraps an internal error ("exiting an unfinished work"; measured on 1 of 10 hard
/// synthetic scenes, where it failed the whole sim export). A panic there leaves no state
/// behind (every input is borrowed, the result is dropped), so the caller tries the next
/// setting or falls back to the single hull.
fn vhacd(
    points: &[P3],
    triangles: &[[u32; 3]],
    resolution: u32,
    concavity: f64,
    max_hulls: u32,
) -> Option<Vec<Hull>> {
    let run = || vhacd_unguarded(points, triangles, resolution, concavity, max_hulls);
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)).ok()
}

fn vhacd_unguarded(
    points: &[P3],
    triangles: &[[u32; 3]],
    resolution: u32,
    concavity: f64,
    max_hulls: u32,
) -> Vec<Hull> {
    use parry3d::transformation::vhacd::{VHACDParameters, VHACD};
    let pts: Vec<Point<f32>> = points
        .iter()
        .map(|p| Point::new(p[0] as f32, p[1] as f32, p[2] as f32))
        .collect();
    let params = VHACDParameters {
        resolution,
        concavity: concavity as f32,
        max_convex_hulls: max_hulls,
        ..VHACDParameters::default()
    };
    let d = VHACD::decompose(&params, &pts, triangles, true);
    d.compute_exact_convex_hulls(&pts, triangles)
        .into_iter()
        .filter_map(|(v, _)| {
            let v: Vec<P3> = v
                .iter()
                .map(|p| [f64::from(p.x), f64::from(p.y), f64::from(p.z)])
                .collect();
            Hull::of_points(&v)
        })
        .collect()
}

/// Adds hulls for the parts of the surface no hull contains (thin parts that V-HACD's voxels
/// lost: lamp poles, legs): triangles with a corner or centroid outside every hull are grouped
/// by shared vertices and each group gets its convex hull. Capped at `max_hulls` in all, the
/// largest groups first.
fn cover_uncovered(
    points: &[P3],
    triangles: &[[u32; 3]],
    hulls: &mut Vec<Hull>,
    max_hulls: usize,
    eps: f64,
) {
    let planes: Vec<_> = hulls.iter().map(Hull::planes).collect();
    let inside = |p: &P3| {
        planes.iter().any(|pl| {
            pl.iter()
                .all(|(n, d)| n[0] * p[0] + n[1] * p[1] + n[2] * p[2] <= d + eps)
        })
    };
    let missing: Vec<usize> = triangles
        .iter()
        .enumerate()
        .filter(|(_, t)| {
            let [a, b, c] = t.map(|i| points[i as usize]);
            let g = [
                (a[0] + b[0] + c[0]) / 3.0,
                (a[1] + b[1] + c[1]) / 3.0,
                (a[2] + b[2] + c[2]) / 3.0,
            ];
            !(inside(&a) && inside(&b) && inside(&c) && inside(&g))
        })
        .map(|(i, _)| i)
        .collect();
    if missing.is_empty() {
        return;
    }
    // Group by shared (welded) vertices.
    let remap: Vec<u32> = {
        // Vertex ids after merging coincident positions (parts of one mesh share none).
        let mut m = std::collections::HashMap::new();
        let mut r = Vec::with_capacity(points.len());
        for p in points {
            let key = [
                (p[0] / 1e-7).round() as i64,
                (p[1] / 1e-7).round() as i64,
                (p[2] / 1e-7).round() as i64,
            ];
            let n = m.len() as u32;
            r.push(*m.entry(key).or_insert(n));
        }
        r
    };
    let mut parent: Vec<usize> = (0..missing.len()).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let mut owner: std::collections::HashMap<u32, usize> = Default::default();
    for (k, &ti) in missing.iter().enumerate() {
        for &v in &triangles[ti] {
            let key = remap[v as usize];
            match owner.get(&key) {
                Some(&o) => {
                    let (a, b) = (find(&mut parent, o), find(&mut parent, k));
                    if a != b {
                        parent[a] = b;
                    }
                }
                None => {
                    owner.insert(key, k);
                }
            }
        }
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<P3>> = Default::default();
    for (k, &ti) in missing.iter().enumerate() {
        let r = find(&mut parent, k);
        let g = groups.entry(r).or_default();
        for &v in &triangles[ti] {
            g.push(points[v as usize]);
        }
    }
    let mut groups: Vec<Vec<P3>> = groups.into_values().collect();
    groups.sort_by_key(|g| std::cmp::Reverse(g.len()));
    for g in groups {
        if hulls.len() >= max_hulls {
            break;
        }
        if let Some(h) = Hull::of_points(&g) {
            hulls.push(h);
        }
    }
}

/// One hull per part, when the mesh is 2..=`max_parts` parts that are each convex within
/// `convex_ratio` (hull volume / the part's own volume); `None` otherwise (one piece, a concave
/// part), for the general methods to handle.
///
/// A part is a closed connected component. A component that is not closed is split into its
/// shells (closed boxes that weld together where they touch along an edge); the closed shells
/// are parts, and the shells left open (the coplanar faces of boxes that share a face) are
/// hulled together as one more part per component. Such a part's own volume is unknown, so only
/// the caller's mesh-wide volume ratio bounds it; the count says how many there are.
fn part_hulls(
    points: &[P3],
    triangles: &[[u32; 3]],
    s: &HullSettings,
    weld_tol: f64,
) -> Option<(Vec<Hull>, usize)> {
    let mut closed = Vec::new();
    let mut open: Vec<Vec<P3>> = Vec::new();
    for c in crate::volume::weld(points, triangles, weld_tol).components() {
        if c.is_closed_oriented() {
            closed.push(c);
            continue;
        }
        let mut rest = Vec::new();
        for sh in c.shells() {
            if sh.is_closed_oriented() {
                closed.push(sh);
            } else {
                rest.extend(sh.positions);
            }
        }
        if !rest.is_empty() {
            open.push(rest);
        }
    }
    if closed.len() + open.len() < 2 || closed.len() + open.len() > s.max_parts as usize {
        return None;
    }
    let mut hulls: Vec<Hull> = closed
        .iter()
        .map(|c| {
            let v = c.signed_volume().abs();
            let h = Hull::of_points(&c.positions)?;
            (v > 0.0 && h.volume() <= s.convex_ratio * v).then_some(h)
        })
        .collect::<Option<_>>()?;
    for pts in &open {
        hulls.push(Hull::of_points(pts)?);
    }
    Some((hulls, open.len()))
}

/// Decomposes one object's mesh (body-frame points, metres) whose watertight volume is
/// `mesh_volume`. `scratch` holds CoACD's temporary files.
pub fn decompose(
    points: &[P3],
    triangles: &[[u32; 3]],
    mesh_volume: f64,
    s: &HullSettings,
    scratch: &Path,
) -> Result<(Vec<Hull>, HullReport), SimError> {
    let single = Hull::of_points(points)
        .ok_or_else(|| SimError::Settings("the mesh spans no volume (flat or empty)".into()))?;
    let sv = single.volume();
    let ratio = |hv: f64| {
        if mesh_volume > 0.0 {
            hv / mesh_volume
        } else {
            f64::INFINITY
        }
    };
    let report = |method: &str, hulls: &[Hull], attempts, note: Option<String>| {
        let hv: f64 = hulls.iter().map(Hull::volume).sum();
        HullReport {
            method: method.into(),
            hulls: hulls.len(),
            hull_volume: hv,
            mesh_volume,
            volume_ratio: ratio(hv),
            within_bound: ratio(hv) <= s.max_volume_ratio,
            attempts,
            note,
        }
    };
    let (lo, hi) = single.bounds();
    let diag = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt();
    if s.method == Method::Single
        || diag < s.single_below
        || ratio(sv) <= s.convex_ratio
        || s.max_hulls == 1
    {
        let note = (s.method != Method::Single).then(|| {
            if diag < s.single_below {
                format!(
                    "small object (diagonal {diag:.3} m < {} m): one hull",
                    s.single_below
                )
            } else if s.max_hulls == 1 {
                "max_hulls = 1".to_string()
            } else {
                format!(
                    "nearly convex (single hull ratio {:.3} <= {}): one hull",
                    ratio(sv),
                    s.convex_ratio
                )
            }
        });
        let h = vec![single];
        let r = report("single", &h, 1, note);
        return Ok((h, r));
    }
    // Meshes built from separate closed convex parts (boards, legs, frame bars: the synthetic
    // furniture, many CAD assets) get one exact hull per part, which no voxel method beats.
    // CoACD does the same split as its first step; doing it here keeps it when CoACD is absent.
    // Closed convex parts are bounded part by part (each hull within `convex_ratio` of its own
    // exact volume), so the mesh-wide ratio is checked only where an open part was hulled: the
    // column-winding volume of a thin upright object (a painting's 3 cm frame) can be off by a
    // factor of 4, and would send exact part hulls to V-HACD for nothing.
    if let Some((h, open)) = part_hulls(points, triangles, s, 1e-6 * diag.max(1e-3)) {
        let hv: f64 = h.iter().map(Hull::volume).sum();
        // The open shells' hull must also hold the surface it stands for (a lamp's open
        // shade beside its pole: measured 74% of the surface inside on the demo scene).
        let holds = || {
            let samples = crate::volume::surface_samples(points, triangles, 2000);
            containment(&h, &samples, 1e-4 * diag.max(1e-3)) >= 0.99
        };
        if open == 0 || (ratio(hv) <= s.max_volume_ratio && holds()) {
            let r = report(
                "parts",
                &h,
                1,
                Some(if open > 0 {
                    format!(
                        "{} parts: one hull each ({} closed convex, {open} of the shells left open)",
                        h.len(),
                        h.len() - open
                    )
                } else {
                    format!("{} closed convex parts: one hull each", h.len())
                }),
            );
            return Ok((h, r));
        }
    }
    let use_coacd = match s.method {
        Method::Coacd => true,
        Method::Auto => coacd_available(&s.python),
        _ => false,
    };
    if use_coacd {
        let mut hulls = coacd(points, triangles, s, scratch)?;
        cover_uncovered(
            points,
            triangles,
            &mut hulls,
            s.max_hulls as usize,
            1e-4 * diag.max(1e-3),
        );
        if hulls.is_empty() {
            return Err(SimError::Coacd("no hull came back".into()));
        }
        let r = report("coacd", &hulls, 1, None);
        return Ok((hulls, r));
    }
    let (mut res, mut conc) = (s.resolution, s.concavity);
    let mut best: Option<(Vec<Hull>, f64)> = None;
    let mut attempts = 0;
    let mut failed: Vec<u32> = Vec::new();
    for _ in 0..=s.refinements {
        attempts += 1;
        // Leave room for the hulls that cover what V-HACD's voxels lost.
        let budget = (s.max_hulls - s.max_hulls / 4).max(1);
        match vhacd(points, triangles, res, conc, budget) {
            None => {
                tracing::warn!(
                    resolution = res,
                    "V-HACD failed inside parry3d (a panic, caught); trying the next setting"
                );
                failed.push(res);
            }
            Some(mut hulls) => {
                // parry's hull limit bounds its recursion, not the result: keep the largest
                // ones and let the covering step below hull whatever they leave out.
                hulls.sort_by(|a, b| b.volume().total_cmp(&a.volume()));
                hulls.truncate(budget as usize);
                cover_uncovered(
                    points,
                    triangles,
                    &mut hulls,
                    s.max_hulls as usize,
                    1e-4 * diag.max(1e-3),
                );
                if !hulls.is_empty() {
                    let r: f64 = ratio(hulls.iter().map(Hull::volume).sum());
                    if best.as_ref().is_none_or(|b| r < b.1) {
                        best = Some((hulls, r));
                    }
                    if r <= s.max_volume_ratio {
                        break;
                    }
                }
            }
        }
        res = (res * 2).min(256);
        conc *= 0.5;
    }
    let failures = (!failed.is_empty())
        .then(|| format!("V-HACD failed inside parry3d at resolution {failed:?}"));
    match best {
        // V-HACD never beats the single hull on a convex-ish object; take the tighter one.
        Some((h, r)) if r < ratio(sv) => {
            let rep = report("vhacd", &h, attempts, failures);
            Ok((h, rep))
        }
        _ => {
            let why = "V-HACD gave no tighter hull set than the single hull";
            let note = match failures {
                Some(f) => format!("{why} ({f})"),
                None => why.into(),
            };
            let h = vec![single];
            let rep = report("single", &h, attempts, Some(note));
            Ok((h, rep))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::{estimate, surface_samples, tests::box_mesh};

    /// A table: a top and four legs, as separate closed boxes (like the synthetic furniture).
    pub fn table() -> (Vec<P3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        let mut t = Vec::new();
        let mut add = |lo: P3, hi: P3| {
            let (bp, bt) = box_mesh(lo, hi);
            let base = p.len() as u32;
            p.extend(bp);
            t.extend(bt.iter().map(|x| x.map(|i| i + base)));
        };
        add([-0.6, -0.4, 0.70], [0.6, 0.4, 0.75]);
        for (x, y) in [(-0.55, -0.35), (0.55, -0.35), (-0.55, 0.35), (0.55, 0.35)] {
            add([x - 0.03, y - 0.03, 0.0], [x + 0.03, y + 0.03, 0.70]);
        }
        (p, t)
    }

    #[test]
    fn a_box_gets_one_hull_with_ratio_one() {
        let (p, t) = box_mesh([0.0, 0.0, 0.0], [1.0, 0.5, 0.2]);
        let v = estimate(&p, &t, 64).volume;
        let (h, r) = decompose(&p, &t, v, &HullSettings::default(), &std::env::temp_dir()).unwrap();
        assert_eq!(h.len(), 1);
        assert!((r.volume_ratio - 1.0).abs() < 1e-6, "{r:?}");
    }

    /// One closed, concave piece: an L-shaped prism (3 x 3 square less a 2 x 2 corner, 0.3 m
    /// high, scaled to 0.9 m), so no part split applies.
    pub fn l_prism() -> (Vec<P3>, Vec<[u32; 3]>) {
        let poly = [
            [0.0, 0.0],
            [3.0, 0.0],
            [3.0, 1.0],
            [1.0, 1.0],
            [1.0, 3.0],
            [0.0, 3.0],
        ];
        let mut p: Vec<P3> = Vec::new();
        for z in [0.0, 0.3] {
            p.extend(poly.iter().map(|q| [0.3 * q[0], 0.3 * q[1], z]));
        }
        // Fan from the reflex corner (index 3), which sees every other vertex.
        let fan = [[3, 4, 5], [3, 5, 0], [3, 0, 1], [3, 1, 2]];
        let mut t: Vec<[u32; 3]> = Vec::new();
        for f in fan {
            t.push([f[0] + 6, f[1] + 6, f[2] + 6]);
            t.push([f[0], f[2], f[1]]);
        }
        for i in 0..6u32 {
            let j = (i + 1) % 6;
            t.push([i, j, j + 6]);
            t.push([i, j + 6, i + 6]);
        }
        (p, t)
    }

    #[test]
    fn boxes_touching_along_edges_still_get_one_exact_hull_each() {
        // A shelf: the bottom board meets both side panels along an edge (so they weld into one
        // component that is not closed), a middle board stands apart.
        let (p, t) = crate::volume::tests::boxes(&[
            ([0.0, 0.0, 0.0], [0.025, 0.3, 1.5]),
            ([0.775, 0.0, 0.0], [0.8, 0.3, 1.5]),
            ([0.025, 0.0, 0.0], [0.775, 0.3, 0.025]),
            ([0.025, 0.0, 0.7], [0.775, 0.3, 0.725]),
        ]);
        let v = estimate(&p, &t, 128).volume;
        let want = 2.0 * 0.025 * 0.3 * 1.5 + 2.0 * 0.75 * 0.3 * 0.025;
        assert!((v - want).abs() / want < 0.03, "{v} vs {want}");
        let (hulls, rep) =
            decompose(&p, &t, v, &HullSettings::default(), &std::env::temp_dir()).unwrap();
        assert_eq!((rep.method.as_str(), hulls.len()), ("parts", 4), "{rep:?}");
        assert!((rep.volume_ratio - 1.0).abs() < 0.03, "{rep:?}");
    }

    #[test]
    fn separate_convex_parts_get_one_exact_hull_each() {
        let (p, t) = table();
        let v = estimate(&p, &t, 128).volume;
        let want = 1.2 * 0.8 * 0.05 + 4.0 * 0.06 * 0.06 * 0.70;
        assert!((v - want).abs() / want < 0.03, "{v} vs {want}");
        let (hulls, rep) =
            decompose(&p, &t, v, &HullSettings::default(), &std::env::temp_dir()).unwrap();
        assert_eq!((rep.method.as_str(), hulls.len()), ("parts", 5), "{rep:?}");
        assert!((rep.volume_ratio - 1.0).abs() < 0.03, "{rep:?}");
        let samples = surface_samples(&p, &t, 4000);
        assert!(containment(&hulls, &samples, 1e-4) >= 0.999);
    }

    #[test]
    fn vhacd_splits_a_concave_piece_and_its_hulls_contain_the_surface() {
        let (p, t) = l_prism();
        let v = estimate(&p, &t, 128).volume;
        let want = 5.0 * 0.09 * 0.3;
        assert!((v - want).abs() / want < 0.01, "{v} vs {want}");
        let s = HullSettings::default();
        let (hulls, rep) = decompose(&p, &t, v, &s, &std::env::temp_dir()).unwrap();
        assert_eq!(rep.method, "vhacd");
        assert!(
            hulls.len() >= 2 && hulls.len() <= s.max_hulls as usize,
            "{rep:?}"
        );
        let single = Hull::of_points(&p).unwrap().volume() / v;
        assert!(rep.volume_ratio < single, "{rep:?} vs single {single}");
        let samples = surface_samples(&p, &t, 4000);
        let c = containment(&hulls, &samples, 1e-4);
        assert!(c >= 0.95, "containment {c}");
    }

    #[test]
    fn containment_detects_points_outside() {
        let (p, t) = box_mesh([0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
        let h = Hull::of_points(&p).unwrap();
        let _ = t;
        assert_eq!(
            containment(std::slice::from_ref(&h), &[[0.5, 0.5, 0.5]], 1e-6),
            1.0
        );
        assert_eq!(
            containment(&[h], &[[1.5, 0.5, 0.5], [0.5, 0.5, 0.5]], 1e-6),
            0.5
        );
    }
}
