//! Exact distance from a point to a triangle mesh's surface, and on which side of it the point
//! lies, through a bounding-volume hierarchy over the triangles.
//!
//! Why not the nearest surface *sample*: a point 1 cm under a table top whose samples lie 3 cm
//! apart is "3 cm" from the nearest sample, so a sample-based penetration depth reports
//! contact as centimetres of interpenetration (measured on a hard synthetic scene: 4–7 cm
//! reported where the meshes touched within 2 mm). The distance to the triangles themselves has
//! no such floor.
//!
//! The side is that of the nearest triangle's face normal (counter-clockwise winding is
//! outward). Where the nearest point is on an edge or corner shared by several triangles, the
//! one that faces the point most directly decides, which is right on either side of convex
//! edges and inside concave ones; open meshes have no inside, and a point is "inside" where it
//! is behind the nearest face, as a surface sample's normal test would say.

use nalgebra::{Point3, Vector3};

/// The nearest surface point of a mesh to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nearest {
    /// Distance to the surface.
    pub distance: f64,
    /// The closest point on the surface.
    pub point: Point3<f64>,
    /// The triangle it lies on (index into the triangles the tree was built from).
    pub triangle: usize,
    /// Whether the query point is behind the surface there (inside a closed mesh).
    pub inside: bool,
}

#[derive(Clone, Copy, Debug)]
struct Aabb {
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Aabb {
    fn empty() -> Self {
        Aabb {
            lo: [f64::INFINITY; 3],
            hi: [f64::NEG_INFINITY; 3],
        }
    }

    fn grow(&mut self, p: &Point3<f64>) {
        for k in 0..3 {
            self.lo[k] = self.lo[k].min(p[k]);
            self.hi[k] = self.hi[k].max(p[k]);
        }
    }

    fn merge(&mut self, o: &Aabb) {
        for k in 0..3 {
            self.lo[k] = self.lo[k].min(o.lo[k]);
            self.hi[k] = self.hi[k].max(o.hi[k]);
        }
    }

    fn distance_squared(&self, p: &Point3<f64>) -> f64 {
        (0..3)
            .map(|k| {
                let d = (self.lo[k] - p[k]).max(p[k] - self.hi[k]).max(0.0);
                d * d
            })
            .sum()
    }
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    /// Two children (node indices).
    Inner { left: u32, right: u32 },
    /// Triangles `order[start..start + count]`.
    Leaf { start: u32, count: u32 },
}

#[derive(Clone, Copy, Debug)]
struct BvhNode {
    bounds: Aabb,
    kind: Kind,
}

/// Triangles at most this many per leaf.
const LEAF: usize = 4;

/// A bounding-volume hierarchy over a mesh's triangles, for nearest-surface queries.
#[derive(Clone, Debug)]
pub struct SurfaceTree {
    corners: Vec<[Point3<f64>; 3]>,
    normals: Vec<Vector3<f64>>,
    order: Vec<u32>,
    nodes: Vec<BvhNode>,
}

impl SurfaceTree {
    /// Builds the tree over `triangles` (indices into `vertices`). Degenerate triangles are
    /// kept (their distance is still exact) but never decide a side. `None` when there are no
    /// triangles or an index is out of range.
    pub fn new(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> Option<Self> {
        if triangles.is_empty() {
            return None;
        }
        let mut corners = Vec::with_capacity(triangles.len());
        let mut normals = Vec::with_capacity(triangles.len());
        for t in triangles {
            let c = [
                *vertices.get(t[0] as usize)?,
                *vertices.get(t[1] as usize)?,
                *vertices.get(t[2] as usize)?,
            ];
            let n = (c[1] - c[0]).cross(&(c[2] - c[0]));
            let len = n.norm();
            normals.push(if len > 1e-18 {
                n / len
            } else {
                Vector3::zeros()
            });
            corners.push(c);
        }
        let centroids: Vec<Point3<f64>> = corners
            .iter()
            .map(|c| Point3::from((c[0].coords + c[1].coords + c[2].coords) / 3.0))
            .collect();
        let mut tree = SurfaceTree {
            corners,
            normals,
            order: (0..triangles.len() as u32).collect(),
            nodes: Vec::with_capacity(2 * triangles.len() / LEAF + 1),
        };
        tree.build(&centroids, 0, triangles.len());
        Some(tree)
    }

    /// Builds the node for `order[start..end]` and returns its index.
    fn build(&mut self, centroids: &[Point3<f64>], start: usize, end: usize) -> u32 {
        let mut bounds = Aabb::empty();
        let mut spread = Aabb::empty();
        for &t in &self.order[start..end] {
            for p in &self.corners[t as usize] {
                bounds.grow(p);
            }
            spread.grow(&centroids[t as usize]);
        }
        let me = self.nodes.len() as u32;
        self.nodes.push(BvhNode {
            bounds,
            kind: Kind::Leaf {
                start: start as u32,
                count: (end - start) as u32,
            },
        });
        if end - start <= LEAF {
            return me;
        }
        let axis = (0..3)
            .max_by(|&a, &b| {
                (spread.hi[a] - spread.lo[a]).total_cmp(&(spread.hi[b] - spread.lo[b]))
            })
            .unwrap_or(0);
        let mid = (start + end) / 2;
        self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
        });
        let left = self.build(centroids, start, mid);
        let right = self.build(centroids, mid, end);
        let mut merged = self.nodes[left as usize].bounds;
        merged.merge(&self.nodes[right as usize].bounds);
        self.nodes[me as usize] = BvhNode {
            bounds: merged,
            kind: Kind::Inner { left, right },
        };
        me
    }

    /// The nearest point of the surface to `p`, and whether `p` is behind it.
    pub fn nearest(&self, p: &Point3<f64>) -> Nearest {
        let mut best_d2 = f64::INFINITY;
        // Triangles within a hair of the best distance: ties at shared edges and corners.
        let mut best: Vec<(usize, Point3<f64>)> = Vec::new();
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if node.bounds.distance_squared(p) > best_d2 * (1.0 + 1e-9) + 1e-24 {
                continue;
            }
            match node.kind {
                Kind::Inner { left, right } => {
                    let dl = self.nodes[left as usize].bounds.distance_squared(p);
                    let dr = self.nodes[right as usize].bounds.distance_squared(p);
                    // Nearer child last, so it is searched first.
                    if dl < dr {
                        stack.push(right);
                        stack.push(left);
                    } else {
                        stack.push(left);
                        stack.push(right);
                    }
                }
                Kind::Leaf { start, count } => {
                    for &t in &self.order[start as usize..(start + count) as usize] {
                        let q = closest_on_triangle(p, &self.corners[t as usize]);
                        let d2 = (p - q).norm_squared();
                        let tie = if best_d2.is_finite() {
                            best_d2 * 1e-9 + 1e-24
                        } else {
                            0.0
                        };
                        if d2 < best_d2 - tie {
                            best_d2 = d2;
                            best.retain(|(_, bq)| (p - bq).norm_squared() <= d2 + tie);
                            best.push((t as usize, q));
                        } else if d2 <= best_d2 + tie {
                            best.push((t as usize, q));
                        }
                    }
                }
            }
        }
        let distance = best_d2.sqrt();
        // The triangle facing `p` most directly decides the side.
        let (triangle, point, side) = best
            .iter()
            .map(|&(t, q)| {
                let v = p - q;
                let len = v.norm();
                let s = if len > 0.0 {
                    v.dot(&self.normals[t]) / len
                } else {
                    0.0
                };
                (t, q, s)
            })
            .max_by(|a, b| a.2.abs().total_cmp(&b.2.abs()))
            .unwrap_or((0, *p, 0.0));
        Nearest {
            distance,
            point,
            triangle,
            inside: side < 0.0,
        }
    }
}

/// The point of triangle `t` nearest to `p` (Ericson, Real-Time Collision Detection, 5.1.5).
pub fn closest_on_triangle(p: &Point3<f64>, t: &[Point3<f64>; 3]) -> Point3<f64> {
    let (a, b, c) = (t[0], t[1], t[2]);
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return a + ab * v;
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return a + ac * w;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + (c - b) * w;
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    a + ab * v + ac * w
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An axis-aligned box as 12 outward (counter-clockwise) triangles.
    fn cuboid(lo: [f64; 3], hi: [f64; 3]) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
        let v: Vec<Point3<f64>> = (0..8)
            .map(|i| {
                Point3::new(
                    if i & 1 == 0 { lo[0] } else { hi[0] },
                    if i & 2 == 0 { lo[1] } else { hi[1] },
                    if i & 4 == 0 { lo[2] } else { hi[2] },
                )
            })
            .collect();
        let quads = [
            [0, 2, 3, 1], // z-
            [4, 5, 7, 6], // z+
            [0, 1, 5, 4], // y-
            [2, 6, 7, 3], // y+
            [0, 4, 6, 2], // x-
            [1, 3, 7, 5], // x+
        ];
        let mut t = Vec::new();
        for q in quads {
            t.push([q[0], q[1], q[2]]);
            t.push([q[0], q[2], q[3]]);
        }
        (v, t)
    }

    #[test]
    fn distance_and_side_of_a_box_are_exact() {
        let (v, t) = cuboid([0.0; 3], [2.0, 1.0, 0.5]);
        let tree = SurfaceTree::new(&v, &t).expect("a mesh");
        // Just under the big top face, far from any vertex: 1 cm deep.
        let n = tree.nearest(&Point3::new(1.0, 0.5, 0.49));
        assert!((n.distance - 0.01).abs() < 1e-12, "{n:?}");
        assert!(n.inside);
        // Above it: outside, 3 cm.
        let n = tree.nearest(&Point3::new(0.7, 0.3, 0.53));
        assert!((n.distance - 0.03).abs() < 1e-12 && !n.inside, "{n:?}");
        // Outside beyond a convex edge and a corner: the distance to the edge / corner.
        let n = tree.nearest(&Point3::new(2.03, 0.5, 0.54));
        assert!((n.distance - 0.05).abs() < 1e-12 && !n.inside, "{n:?}");
        let n = tree.nearest(&Point3::new(-0.01, -0.02, -0.02));
        assert!((n.distance - 0.03).abs() < 1e-12 && !n.inside, "{n:?}");
        // The centre is 0.25 from the nearest (top/bottom) faces.
        let n = tree.nearest(&Point3::new(1.0, 0.5, 0.25));
        assert!((n.distance - 0.25).abs() < 1e-12 && n.inside, "{n:?}");
    }

    #[test]
    fn the_tree_agrees_with_brute_force_on_a_fine_mesh() {
        // A sphere-like closed mesh: a subdivided octahedron pushed onto the unit sphere.
        let mut v = vec![
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(-1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, -1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, -1.0),
        ];
        let mut t: Vec<[u32; 3]> = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        for _ in 0..3 {
            let mut next = Vec::new();
            for tri in &t {
                let m: Vec<u32> = (0..3)
                    .map(|k| {
                        let a = v[tri[k] as usize].coords;
                        let b = v[tri[(k + 1) % 3] as usize].coords;
                        v.push(Point3::from(((a + b) / 2.0).normalize()));
                        (v.len() - 1) as u32
                    })
                    .collect();
                next.push([tri[0], m[0], m[2]]);
                next.push([m[0], tri[1], m[1]]);
                next.push([m[2], m[1], tri[2]]);
                next.push([m[0], m[1], m[2]]);
            }
            t = next;
        }
        let tree = SurfaceTree::new(&v, &t).expect("a mesh");
        let mut state = 12345u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 3.0 - 1.5
        };
        for _ in 0..300 {
            let p = Point3::new(rnd(), rnd(), rnd());
            let brute = t
                .iter()
                .map(|tri| {
                    let c = [v[tri[0] as usize], v[tri[1] as usize], v[tri[2] as usize]];
                    (p - closest_on_triangle(&p, &c)).norm()
                })
                .fold(f64::INFINITY, f64::min);
            let n = tree.nearest(&p);
            assert!(
                (n.distance - brute).abs() < 1e-12,
                "{p:?}: {n:?} vs {brute}"
            );
            // Inside the polyhedron (which lies within the unit sphere) exactly when behind.
            let r = p.coords.norm();
            if !(0.9..=1.05).contains(&r) {
                assert_eq!(n.inside, r < 0.9, "{p:?}: {n:?}");
            }
        }
    }
}
