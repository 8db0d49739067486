//! Contact geometry of the rule refiner on the posed meshes themselves (not their boxes):
//! the support surface under an object's footprint (vertical rays from its bottom onto the
//! supporter's triangles) and the interpenetration of two objects with the translation that
//! separates them.
//!
//! Penetration is judged as `ras eval` judges it: a surface sample `p` of `a` inside `b`'s box
//! is inside `b` when `(p − q) · n_q < 0` for the nearest surface sample `q` of `b` with outward
//! normal `n_q` (counter-clockwise winding), its depth `|p − q|`. That test is not fooled by
//! concave shapes (a book between a shelf's boards is inside the shelf's box, not its boards).

use nalgebra::{Point3, Vector3};
use ras_geometry::spatial_index::KdTree;
use ras_scene::{Mesh, Sim3};

/// A mesh in world coordinates with its box.
#[derive(Clone, Debug)]
pub struct Posed {
    /// Vertices in the frame of the pose (room frame in refinement).
    pub vertices: Vec<Point3<f64>>,
    /// Triangles, indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
    /// Lower corner of the axis-aligned box.
    pub lo: [f64; 3],
    /// Upper corner of the axis-aligned box.
    pub hi: [f64; 3],
}

impl Posed {
    /// `mesh` placed by `pose`, with its box.
    pub fn new(mesh: &Mesh, pose: &Sim3) -> Self {
        let vertices: Vec<Point3<f64>> = mesh
            .positions
            .iter()
            .map(|p| pose.apply(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
            .collect();
        let mut lo = [f64::MAX; 3];
        let mut hi = [f64::MIN; 3];
        for q in &vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
        Posed {
            vertices,
            triangles: mesh.indices.clone(),
            lo,
            hi,
        }
    }

    /// Vertical extent of the box (z).
    pub fn height(&self) -> f64 {
        (self.hi[2] - self.lo[2]).max(0.0)
    }

    /// Smallest and largest `d · v` over the vertices: the object's slab along direction `d`
    /// (a wall's normal, for snapping, separating and wall-mount tests).
    pub fn extent_along(&self, d: &Vector3<f64>) -> (f64, f64) {
        self.vertices
            .iter()
            .map(|v| d.dot(&v.coords))
            .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)))
    }

    /// The highest point where a downward vertical ray from `(x, y, from)` meets a triangle, at
    /// or below `from`.
    pub fn ray_down(&self, x: f64, y: f64, from: f64) -> Option<f64> {
        if x < self.lo[0] || x > self.hi[0] || y < self.lo[1] || y > self.hi[1] || self.lo[2] > from
        {
            return None;
        }
        let mut best: Option<f64> = None;
        for (z, _) in self.vertical_hits(x, y) {
            if z <= from + 1e-9 && best.is_none_or(|bz| z > bz) {
                best = Some(z);
            }
        }
        best
    }

    /// The lowest triangle an upward vertical ray from `(x, y, from)` meets above `from`: its
    /// height and whether it faces up (outward normal with a positive z, counter-clockwise
    /// winding). A ray that leaves through an upward face started inside the solid.
    pub fn ray_up(&self, x: f64, y: f64, from: f64) -> Option<(f64, bool)> {
        if x < self.lo[0] || x > self.hi[0] || y < self.lo[1] || y > self.hi[1] || self.hi[2] < from
        {
            return None;
        }
        let mut best: Option<(f64, bool)> = None;
        for (z, nz) in self.vertical_hits(x, y) {
            if z > from && best.is_none_or(|(bz, _)| z < bz) {
                best = Some((z, nz > 0.0));
            }
        }
        best
    }

    /// Every triangle the vertical line through `(x, y)` crosses: the height where it does and
    /// the z of the triangle's unnormalised normal `(b - a) x (c - a)`, in triangle order.
    fn vertical_hits(&self, x: f64, y: f64) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.triangles.iter().filter_map(move |t| {
            let [a, b, c] = t.map(|i| self.vertices[i as usize]);
            if x < a.x.min(b.x).min(c.x)
                || x > a.x.max(b.x).max(c.x)
                || y < a.y.min(b.y).min(c.y)
                || y > a.y.max(b.y).max(c.y)
            {
                return None;
            }
            // Barycentric coordinates of (x, y) in the triangle's xy projection.
            let d = (b.y - c.y) * (a.x - c.x) + (c.x - b.x) * (a.y - c.y);
            if d.abs() < 1e-14 {
                return None;
            }
            let l1 = ((b.y - c.y) * (x - c.x) + (c.x - b.x) * (y - c.y)) / d;
            let l2 = ((c.y - a.y) * (x - c.x) + (a.x - c.x) * (y - c.y)) / d;
            let l3 = 1.0 - l1 - l2;
            let eps = -1e-9;
            if l1 < eps || l2 < eps || l3 < eps {
                return None;
            }
            let z = l1 * a.z + l2 * b.z + l3 * c.z;
            let nz = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
            Some((z, nz))
        })
    }

    /// Up to `max` points of the object's bottom (vertices within `band` of its lowest point),
    /// spread over the list, in xy; the box's bottom corners and centre when there are none.
    pub fn footprint(&self, band: f64, max: usize) -> Vec<[f64; 2]> {
        let bottom: Vec<[f64; 2]> = self
            .vertices
            .iter()
            .filter(|v| v.z <= self.lo[2] + band)
            .map(|v| [v.x, v.y])
            .collect();
        if bottom.is_empty() {
            let (lo, hi) = (self.lo, self.hi);
            return vec![
                [lo[0], lo[1]],
                [hi[0], lo[1]],
                [lo[0], hi[1]],
                [hi[0], hi[1]],
                [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])],
            ];
        }
        let step = bottom.len().div_ceil(max.max(1));
        bottom.into_iter().step_by(step.max(1)).collect()
    }
}

/// The support surface under an object: the height its bottom should rest at, and how many of
/// its footprint points found a surface there.
#[derive(Clone, Debug, PartialEq)]
pub struct Support {
    /// Which of the candidate surfaces it rests on (index into the list given).
    pub candidate: usize,
    /// Height of the highest surface point under the footprint.
    pub z: f64,
    /// Footprint points that hit a surface of that candidate / all footprint points.
    pub hits: usize,
    /// Footprint points cast.
    pub points: usize,
    /// The footprint points (xy) that touch it: their surface is within [`TOUCH`] of `z`.
    pub touching: Vec<[f64; 2]>,
}

/// A footprint point whose surface is this close under the resting height touches it (metres).
pub const TOUCH: f64 = 0.01;

/// The surface `object` rests on among `candidates`: rays go down from `reach` above the
/// object's bottom (surfaces higher than that are above the object, not under it, such as a
/// shelf's upper board over a book on its middle one), and no deeper than `depth` below its
/// bottom. The object rests on the highest point hit; among candidates the one holding that
/// point wins.
pub fn support_under(
    object: &Posed,
    candidates: &[&Posed],
    reach: f64,
    depth: f64,
) -> Option<Support> {
    let band = (0.05 * object.height()).clamp(0.005, 0.03);
    let feet = object.footprint(band, 64);
    let from = object.lo[2] + reach;
    let floor = object.lo[2] - depth;
    let mut best: Option<Support> = None;
    for (k, c) in candidates.iter().enumerate() {
        let hit: Vec<([f64; 2], f64)> = feet
            .iter()
            .filter_map(|f| {
                c.ray_down(f[0], f[1], from)
                    .filter(|z| *z >= floor)
                    .map(|z| (*f, z))
            })
            .collect();
        let Some(top) = hit.iter().map(|h| h.1).reduce(f64::max) else {
            continue;
        };
        if best.as_ref().is_none_or(|b| top > b.z) {
            best = Some(Support {
                candidate: k,
                z: top,
                hits: hit.len(),
                points: feet.len(),
                touching: hit
                    .iter()
                    .filter(|h| h.1 >= top - TOUCH)
                    .map(|h| h.0)
                    .collect(),
            });
        }
    }
    best
}

/// How many points of a 5 x 5 grid over `object`'s xy box find a surface of `support` under
/// them (rays down from `from`). Why: the footprint is taken from the pose alignment gave, and
/// a tilted object's lowest vertices can hang over its supporter's edge while most of it is
/// over the supporter (measured on a hard synthetic scene: a bottle the VLM put on a table,
/// leaning, its lowest rim 2 cm past the table's edge, was dropped 76 cm to the floor); the
/// rules set it upright first, so its box, not its lowest vertices, says what it will stand on.
pub fn box_over(object: &Posed, support: &Posed, from: f64) -> usize {
    let g =
        |k: usize, t: usize| object.lo[k] + (object.hi[k] - object.lo[k]) * (t as f64 + 0.5) / 5.0;
    (0..25)
        .filter(|i| support.ray_down(g(0, i % 5), g(1, i / 5), from).is_some())
        .count()
}

/// Where `object`, its bottom at height `z`, is inside the closed solid of `support` (the
/// upward ray from more than half of its footprint points leaves `support` through an upward
/// face), the height of the lowest way out over all those points: the surface it must rest on
/// to be out of the solid, with the footprint points that touch it. `None` when it is not
/// inside. Why: a ray cast down from inside a closed mesh meets the solid's own bottom (or an
/// inner face), so the support rule set such objects down inside their supporter (measured on
/// hard synthetic scenes: a book 60 mm deep in a cabinet resting on the cabinet's bottom face,
/// a cardboard box 19 cm deep in a desk; both belong on the top, and the simulator pushed the
/// supporter away, throwing what stood on it up to 1.2 m).
pub fn inside_exit(object: &Posed, support: &Posed, z: f64) -> Option<(f64, Vec<[f64; 2]>)> {
    let band = (0.05 * object.height()).clamp(0.005, 0.03);
    let feet = object.footprint(band, 64);
    let from = z + 1e-3;
    let exits: Vec<([f64; 2], f64)> = feet
        .iter()
        .filter_map(|f| match support.ray_up(f[0], f[1], from) {
            Some((h, true)) => Some((*f, h)),
            _ => None,
        })
        .collect();
    if 2 * exits.len() <= feet.len() {
        return None;
    }
    let top = exits.iter().map(|e| e.1).fold(f64::MIN, f64::max);
    let touching = exits
        .iter()
        .filter(|e| e.1 >= top - TOUCH)
        .map(|e| e.0)
        .collect();
    Some((top, touching))
}

/// The small rotation that sets an upright object down on its base: the face of the convex
/// hull of `vertices` (world coordinates) within `max_tilt` radians of straight down, with the
/// largest area among those (coplanar hull triangles together) that hold the centre `c` over
/// them, turned to face straight down. A generated asset's canonical axes are a few degrees
/// off its true up, so an object made upright by its canonical axes stands on one edge of its
/// base and rocks onto that base once released; this finds the base it would settle on.
/// `None` when there is no such face or it is already level (under 0.1°).
pub fn level_base(
    vertices: &[Point3<f64>],
    c: &Point3<f64>,
    max_tilt: f64,
) -> Option<nalgebra::UnitQuaternion<f64>> {
    let pts: Vec<[f64; 3]> = vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
    let hull = ras_simready::Hull::of_points(&pts)?;
    let down = -Vector3::z();
    let faces: Vec<(Vector3<f64>, f64, f64, [u32; 3])> = hull
        .triangles
        .iter()
        .filter_map(|t| {
            let [a, b, cc] = t.map(|i| Vector3::from(hull.vertices[i as usize]));
            let n = (b - a).cross(&(cc - a));
            let area = 0.5 * n.norm();
            let n = n.try_normalize(1e-15)?;
            (n.dot(&down) >= max_tilt.cos()).then_some((n, n.dot(&a), area, *t))
        })
        .collect();
    let mut best: Option<(f64, Vector3<f64>)> = None;
    for (n0, d0, _, _) in &faces {
        let group: Vec<&(Vector3<f64>, f64, f64, [u32; 3])> = faces
            .iter()
            .filter(|(n, d, _, _)| n.dot(n0) >= 2f64.to_radians().cos() && (d - d0).abs() <= 0.005)
            .collect();
        let area: f64 = group.iter().map(|g| g.2).sum();
        if best.as_ref().is_some_and(|b| b.0 >= area) {
            continue;
        }
        let n: Vector3<f64> = group.iter().map(|g| g.0 * g.2).sum::<Vector3<f64>>();
        let Some(n) = n.try_normalize(1e-15) else {
            continue;
        };
        // The centre over the base: in the base plane's coordinates.
        let u = n
            .cross(&Vector3::x())
            .try_normalize(1e-6)
            .unwrap_or_else(|| n.cross(&Vector3::y()).normalize());
        let w = n.cross(&u);
        let poly: Vec<[f64; 2]> = group
            .iter()
            .flat_map(|g| g.3.iter())
            .map(|&i| {
                let p = Vector3::from(hull.vertices[i as usize]);
                [p.dot(&u), p.dot(&w)]
            })
            .collect();
        let h = convex_hull_2d(&poly);
        let cc = [c.coords.dot(&u), c.coords.dot(&w)];
        if h.len() >= 3 && shift_over(cc, &h, 0.0) == [0.0, 0.0] {
            best = Some((area, n));
        }
    }
    let (_, n) = best?;
    let angle = n.angle(&down);
    (angle >= 0.1f64.to_radians())
        .then(|| nalgebra::UnitQuaternion::rotation_between(&n, &down))
        .flatten()
}

/// Convex hull of points in the plane, counter-clockwise (Andrew's monotone chain).
pub fn convex_hull_2d(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// The horizontal move that puts `c` over the convex region `hull` (counter-clockwise), at
/// least `margin` inside it where the region is wide enough (else onto its centroid); zero
/// when it already is.
pub fn shift_over(c: [f64; 2], hull: &[[f64; 2]], margin: f64) -> [f64; 2] {
    if hull.is_empty() {
        return [0.0, 0.0];
    }
    let n = hull.len();
    let centroid = [
        hull.iter().map(|p| p[0]).sum::<f64>() / n as f64,
        hull.iter().map(|p| p[1]).sum::<f64>() / n as f64,
    ];
    if n < 3 {
        return [centroid[0] - c[0], centroid[1] - c[1]];
    }
    // Signed distance inside each edge; the point is well inside when all are ≥ margin.
    let inside = |q: [f64; 2]| {
        (0..n)
            .map(|i| {
                let (a, b) = (hull[i], hull[(i + 1) % n]);
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let len = (ex * ex + ey * ey).sqrt().max(1e-12);
                (ex * (q[1] - a[1]) - ey * (q[0] - a[0])) / len
            })
            .fold(f64::INFINITY, f64::min)
    };
    if inside(c) >= margin {
        return [0.0, 0.0];
    }
    // Along the line to the centroid, the first point `margin` inside (bisection on the
    // convex inside-distance), or the centroid when the region is narrower than that.
    let target = |t: f64| {
        [
            c[0] + t * (centroid[0] - c[0]),
            c[1] + t * (centroid[1] - c[1]),
        ]
    };
    if inside(centroid) < margin {
        return [centroid[0] - c[0], centroid[1] - c[1]];
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if inside(target(mid)) >= margin {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let q = target(hi);
    [q[0] - c[0], q[1] - c[1]]
}

/// Surface samples with outward normals: the vertices (area-weighted normals of their faces)
/// and the centroids of the faces.
#[derive(Clone, Debug)]
pub struct Samples {
    /// Sample positions.
    pub points: Vec<Point3<f32>>,
    /// Outward unit normals, one per point.
    pub normals: Vec<Vector3<f32>>,
    /// k-d tree over `points` for nearest-sample queries; `None` when there are no samples.
    pub tree: Option<KdTree>,
}

impl Samples {
    /// The samples of `m`.
    pub fn new(m: &Posed) -> Self {
        let mut vn = vec![Vector3::<f64>::zeros(); m.vertices.len()];
        let mut points = Vec::with_capacity(m.vertices.len() + m.triangles.len());
        let mut normals = Vec::with_capacity(points.capacity());
        let mut faces = Vec::with_capacity(m.triangles.len());
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.vertices[i as usize]);
            let n = (b - a).cross(&(c - a)); // length = twice the area
            for &i in t {
                vn[i as usize] += n;
            }
            if let Some(u) = n.try_normalize(1e-18) {
                faces.push((Point3::from((a.coords + b.coords + c.coords) / 3.0), u));
            }
        }
        for (v, n) in m.vertices.iter().zip(&vn) {
            if let Some(u) = n.try_normalize(1e-18) {
                points.push(v.cast::<f32>());
                normals.push(u.cast::<f32>());
            }
        }
        for (p, n) in faces {
            points.push(p.cast::<f32>());
            normals.push(n.cast::<f32>());
        }
        let tree = KdTree::new(&points).ok();
        Samples {
            points,
            normals,
            tree,
        }
    }
}

/// How deep `a` is inside `b`, and the direction to move `a` out along (unit, the mean outward
/// normal of `b` at the samples of `a` inside it). `None` when no sample of `a` is inside `b`.
pub fn penetration(
    a: &Samples,
    b: &Samples,
    b_lo: &[f64; 3],
    b_hi: &[f64; 3],
) -> Option<(f64, Vector3<f64>)> {
    let tree = b.tree.as_ref()?;
    let mut deepest = 0.0f64;
    let mut dir = Vector3::<f64>::zeros();
    for p in &a.points {
        if !(0..3).all(|k| f64::from(p[k]) >= b_lo[k] && f64::from(p[k]) <= b_hi[k]) {
            continue;
        }
        let Some(nn) = tree.nearest(p) else { continue };
        let q = b.points[nn.index];
        let n = b.normals[nn.index];
        if (p - q).dot(&n) < 0.0 {
            let d = f64::from(nn.distance());
            deepest = deepest.max(d);
            dir += n.cast::<f64>() * d;
        }
    }
    (deepest > 0.0).then(|| (deepest, dir.try_normalize(1e-12).unwrap_or_else(Vector3::z)))
}

/// The horizontal translation that takes `a` out of `b` (both as samples of their posed
/// meshes, `b` with its box): along the mean outward normal of `b` where `a` is inside it,
/// projected on the floor plane (falling back to the line between the box centres when that
/// normal is near vertical), as long as the deepest sample needs. `None` when they do not
/// interpenetrate deeper than `tolerance`. The separation is an estimate (sample spacing, the
/// nearest-sample normal); the refiner repeats it for a few rounds.
pub fn horizontal_separation(
    a: &Samples,
    a_box: (&[f64; 3], &[f64; 3]),
    b: &Samples,
    b_box: (&[f64; 3], &[f64; 3]),
    tolerance: f64,
) -> Option<Vector3<f64>> {
    let ab = penetration(a, b, b_box.0, b_box.1);
    let ba = penetration(b, a, a_box.0, a_box.1);
    // Both directions: `a` out of `b` along `b`'s normals, `b` out of `a` (so `a` moves the
    // opposite way of `a`'s normals).
    let (depth, dir) = match (ab, ba) {
        (None, None) => return None,
        (Some((d, n)), None) => (d, n),
        (None, Some((d, n))) => (d, -n),
        (Some((d1, n1)), Some((d2, n2))) => ((d1.max(d2)), (n1 * d1 - n2 * d2)),
    };
    if depth <= tolerance {
        return None;
    }
    let mut h = Vector3::new(dir.x, dir.y, 0.0);
    if h.norm() < 0.3 * dir.norm().max(1e-12) {
        let ca = centre(a_box);
        let cb = centre(b_box);
        h = Vector3::new(ca.x - cb.x, ca.y - cb.y, 0.0);
    }
    let h = h.try_normalize(1e-9).unwrap_or_else(Vector3::x);
    Some(h * depth)
}

fn centre((lo, hi): (&[f64; 3], &[f64; 3])) -> Point3<f64> {
    Point3::new(
        0.5 * (lo[0] + hi[0]),
        0.5 * (lo[1] + hi[1]),
        0.5 * (lo[2] + hi[2]),
    )
}

/// Box meshes for the refiner's tests.
#[cfg(test)]
pub(crate) mod test_meshes {
    use ras_scene::Mesh;

    /// An axis-aligned box mesh, outward (counter-clockwise) winding.
    pub fn cuboid(lo: [f32; 3], hi: [f32; 3]) -> Mesh {
        let mut positions = Vec::new();
        for &x in &[lo[0], hi[0]] {
            for &y in &[lo[1], hi[1]] {
                for &z in &[lo[2], hi[2]] {
                    positions.push([x, y, z]);
                }
            }
        }
        // index = 4 x + 2 y + z
        let quads = [
            [0, 1, 3, 2], // x-
            [4, 6, 7, 5], // x+
            [0, 4, 5, 1], // y-
            [2, 3, 7, 6], // y+
            [0, 2, 6, 4], // z-
            [1, 5, 7, 3], // z+
        ];
        let mut indices = Vec::new();
        for q in quads {
            indices.push([q[0], q[1], q[2]]);
            indices.push([q[0], q[2], q[3]]);
        }
        Mesh {
            positions,
            indices,
            ..Mesh::default()
        }
    }

    pub fn merge(parts: &[Mesh]) -> Mesh {
        let mut m = Mesh::default();
        for p in parts {
            let base = m.positions.len() as u32;
            m.positions.extend(&p.positions);
            m.indices
                .extend(p.indices.iter().map(|t| t.map(|i| i + base)));
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::test_meshes::{cuboid, merge};
    use super::*;
    use nalgebra::UnitQuaternion;

    fn posed(m: &Mesh) -> Posed {
        Posed::new(
            m,
            &Sim3::new(1.0, UnitQuaternion::identity(), Vector3::zeros()),
        )
    }

    #[test]
    fn cuboid_winding_is_outward() {
        let s = Samples::new(&posed(&cuboid([0.0; 3], [1.0; 3])));
        for (p, n) in s.points.iter().zip(&s.normals) {
            let c = Point3::new(0.5f32, 0.5, 0.5);
            assert!((p - c).dot(n) > 0.0, "normal {n} at {p} points inward");
        }
    }

    #[test]
    fn support_is_the_board_under_the_object_not_the_shelf_top() {
        // A shelf: boards at z 0.0-0.02, 0.40-0.42 and 0.80-0.82 (1 m wide, 0.3 m deep).
        let shelf = merge(&[
            cuboid([0.0, 0.0, 0.0], [1.0, 0.3, 0.02]),
            cuboid([0.0, 0.0, 0.40], [1.0, 0.3, 0.42]),
            cuboid([0.0, 0.0, 0.80], [1.0, 0.3, 0.82]),
        ]);
        let shelf = posed(&shelf);
        // A 0.25 m book sunk 1 cm into the middle board: rests on 0.42, not on the top (0.82),
        // which its bbox-top test would have picked.
        let book = posed(&cuboid([0.4, 0.1, 0.41], [0.45, 0.25, 0.66]));
        let s = support_under(&book, &[&shelf], 0.75 * book.height(), 1.0).expect("a support");
        assert!((s.z - 0.42).abs() < 1e-6, "rests at {}", s.z);
        assert_eq!(s.hits, s.points);
        // Floating 5 cm over the middle board: still that board.
        let book = posed(&cuboid([0.4, 0.1, 0.47], [0.45, 0.25, 0.72]));
        let s = support_under(&book, &[&shelf], 0.75 * book.height(), 1.0).expect("a support");
        assert!((s.z - 0.42).abs() < 1e-6, "rests at {}", s.z);
        // Beside the shelf: nothing under it.
        let away = posed(&cuboid([1.5, 0.1, 0.47], [1.55, 0.25, 0.72]));
        assert_eq!(
            support_under(&away, &[&shelf], 0.75 * away.height(), 1.0),
            None
        );
        // Too far above (deeper than `depth`): not a support.
        assert_eq!(
            support_under(&book, &[&shelf], 0.75 * book.height(), 0.01),
            None
        );
    }

    #[test]
    fn the_highest_candidate_under_the_footprint_wins() {
        let table = posed(&cuboid([0.0, 0.0, 0.0], [1.0, 1.0, 0.7]));
        let tray = posed(&cuboid([0.2, 0.2, 0.7], [0.6, 0.6, 0.72]));
        let cup = posed(&cuboid([0.3, 0.3, 0.69], [0.4, 0.4, 0.79]));
        let s = support_under(&cup, &[&table, &tray], 0.075, 1.0).expect("a support");
        assert_eq!(s.candidate, 1);
        assert!((s.z - 0.72).abs() < 1e-6, "rests at {}", s.z);
        // Half over the table's edge: half its feet hit.
        let edge = posed(&cuboid([0.95, 0.3, 0.7], [1.05, 0.4, 0.8]));
        let s = support_under(&edge, &[&table], 0.075, 1.0).expect("a support");
        assert!(s.hits < s.points && s.hits > 0, "{s:?}");
    }

    #[test]
    fn a_box_tilted_by_its_canonical_error_is_set_down_on_its_base() {
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 4f64.to_radians());
        let m = Posed::new(
            &cuboid([-0.3, -0.2, 0.0], [0.3, 0.2, 0.8]),
            &Sim3::new(1.0, tilt, Vector3::zeros()),
        );
        let c = Point3::new(0.0, 0.0, 0.4);
        let q = level_base(&m.vertices, &(tilt * c), 10f64.to_radians()).expect("a correction");
        assert!(
            (q.angle() - 4f64.to_radians()).abs() < 1e-6,
            "{}",
            q.angle().to_degrees()
        );
        let level = q * tilt;
        assert!(
            level.angle() < 1e-6,
            "still {}° off",
            level.angle().to_degrees()
        );
        // Level already: nothing to do; tilted past the limit: not this rule's business.
        let flat = Posed::new(
            &cuboid([-0.3, -0.2, 0.0], [0.3, 0.2, 0.8]),
            &Sim3::identity(),
        );
        assert_eq!(level_base(&flat.vertices, &c, 10f64.to_radians()), None);
        let far = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians());
        let m = Posed::new(
            &cuboid([-0.3, -0.2, 0.0], [0.3, 0.2, 0.8]),
            &Sim3::new(1.0, far, Vector3::zeros()),
        );
        assert_eq!(
            level_base(&m.vertices, &(far * c), 10f64.to_radians()),
            None
        );
    }

    #[test]
    fn hull_and_shift_over_the_supported_region() {
        let sq = [
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [0.5, 0.5],
            [0.2, 0.7],
        ];
        let h = convex_hull_2d(&sq);
        assert_eq!(h.len(), 4, "{h:?}");
        assert_eq!(shift_over([0.5, 0.5], &h, 0.1), [0.0, 0.0]);
        // 0.3 outside the right edge: comes back to 0.1 inside it, along the line to the centre.
        let s = shift_over([1.3, 0.5], &h, 0.1);
        assert!((s[0] + 0.4).abs() < 1e-6 && s[1].abs() < 1e-9, "{s:?}");
        // A region narrower than twice the margin: onto its centroid.
        let thin = convex_hull_2d(&[[0.0, 0.0], [1.0, 0.0], [1.0, 0.05], [0.0, 0.05]]);
        let s = shift_over([0.5, 0.5], &thin, 0.1);
        assert!((s[1] + 0.475).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn separation_takes_interpenetrating_boxes_apart_horizontally() {
        let a = posed(&cuboid([0.0, 0.0, 0.0], [0.2, 0.2, 0.2]));
        // Overlaps a by 5 cm in x, resting on the same plane.
        let b = posed(&cuboid([0.15, 0.02, 0.0], [0.35, 0.18, 0.2]));
        let (sa, sb) = (Samples::new(&a), Samples::new(&b));
        let t = horizontal_separation(&sa, (&a.lo, &a.hi), &sb, (&b.lo, &b.hi), 1e-3)
            .expect("they interpenetrate");
        assert!(t.z == 0.0, "{t}");
        assert!(
            t.x < -0.04 && t.x > -0.1,
            "a must move left by about 5 cm: {t}"
        );
        // Sparse samples (a box's corners and face centres) skew the direction; the move
        // still takes `a` out of `b` along x, the refiner's rounds do the rest.
        assert!(t.x.abs() > t.y.abs(), "mostly along -x: {t}");
        let moved = posed(&cuboid(
            [t.x as f32, t.y as f32, 0.0],
            [0.2 + t.x as f32, 0.2 + t.y as f32, 0.2],
        ));
        assert!(
            moved.hi[0] <= b.lo[0] + 0.005,
            "still overlapping in x: {t}"
        );
        // Apart: nothing to do.
        let c = posed(&cuboid([0.3, 0.0, 0.0], [0.5, 0.2, 0.2]));
        let sc = Samples::new(&c);
        assert_eq!(
            horizontal_separation(&sa, (&a.lo, &a.hi), &sc, (&c.lo, &c.hi), 1e-3),
            None
        );
        // A book between a shelf's boards is inside the shelf's box, not inside its boards.
        let shelf = merge(&[
            cuboid([0.0, 0.0, 0.0], [1.0, 0.3, 0.02]),
            cuboid([0.0, 0.0, 0.40], [1.0, 0.3, 0.42]),
        ]);
        let shelf = posed(&shelf);
        let book = posed(&cuboid([0.4, 0.1, 0.02], [0.45, 0.25, 0.3]));
        let (ss, sk) = (Samples::new(&shelf), Samples::new(&book));
        assert_eq!(
            horizontal_separation(&sk, (&book.lo, &book.hi), &ss, (&shelf.lo, &shelf.hi), 1e-3),
            None
        );
    }
}
