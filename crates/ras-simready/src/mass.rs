//! Mass properties from convex hulls: centre of mass and inertia tensor of a uniform-density
//! union of closed polyhedra, scaled to a given total mass.
//!
//! Why hulls and not the visual mesh: the hulls are what the simulator collides with, they are
//! closed and consistently oriented by construction, so the tetrahedral integration below is
//! exact for them; the visual mesh may be open. The total mass is *not* the hull volume ×
//! density (decomposition inflates volume): it comes from the watertight estimate of the mesh
//! ([`crate::volume`]), and the hulls only distribute it.

use nalgebra::{Matrix3, SymmetricEigen, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::hull::Hull;

/// Volume integrals of a closed, outward-oriented triangle surface: volume, first moment
/// (`∫ x dV`) and second moment (`∫ x xᵀ dV`), by signed tetrahedra from the origin.
pub fn moments(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> (f64, Vector3<f64>, Matrix3<f64>) {
    // Covariance of the canonical tetrahedron (0, e1, e2, e3), times 6 (its volume is 1/6).
    let canon = Matrix3::new(2.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 2.0) / 120.0;
    let mut vol = 0.0;
    let mut first = Vector3::zeros();
    let mut second = Matrix3::zeros();
    for t in triangles {
        let [a, b, c] = t.map(|i| Vector3::from(vertices[i as usize]));
        let m = Matrix3::from_columns(&[a, b, c]);
        let det = m.determinant();
        vol += det / 6.0;
        first += det / 6.0 * (a + b + c) / 4.0;
        second += det * m * canon * m.transpose();
    }
    (vol, first, second)
}

/// Rigid-body mass properties in the body frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MassProps {
    /// kg.
    pub mass: f64,
    /// Body frame, metres.
    pub center_of_mass: [f64; 3],
    /// Inertia tensor about the centre of mass, body axes, kg·m² (row-major, symmetric).
    pub inertia: [[f64; 3]; 3],
    /// Eigenvalues of `inertia` (principal moments), ascending.
    pub principal_moments: [f64; 3],
    /// Rotation from the principal frame to the body frame, `[x, y, z, w]`.
    pub principal_axes_xyzw: [f64; 4],
}

impl MassProps {
    /// `[ixx, iyy, izz, ixy, ixz, iyz]` (MJCF `fullinertia` order).
    pub fn full_inertia(&self) -> [f64; 6] {
        let i = self.inertia;
        [i[0][0], i[1][1], i[2][2], i[0][1], i[0][2], i[1][2]]
    }
}

/// Mass properties of `mass` spread uniformly over the union of `hulls` (overlaps count twice,
/// which decomposition keeps small). A tensor that numerical noise left slightly outside the
/// physically valid set (triangle inequality of principal moments) is clamped into it, because
/// MuJoCo and PhysX reject such bodies.
pub fn from_hulls(hulls: &[Hull], mass: f64) -> Option<MassProps> {
    let mut vol = 0.0;
    let mut first = Vector3::zeros();
    let mut second = Matrix3::zeros();
    for h in hulls {
        let (v, f, s) = moments(&h.vertices, &h.triangles);
        vol += v;
        first += f;
        second += s;
    }
    if !(vol > 0.0 && mass > 0.0) {
        return None;
    }
    let com = first / vol;
    // Covariance about the centre of mass, per unit volume, times mass.
    let cov = (second / vol - com * com.transpose()) * mass;
    let inertia = Matrix3::identity() * cov.trace() - cov;
    let inertia = (inertia + inertia.transpose()) * 0.5;
    let eig = SymmetricEigen::new(inertia);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let mut axes = Matrix3::from_columns(&order.map(|k| eig.eigenvectors.column(k).into_owned()));
    if axes.determinant() < 0.0 {
        axes.set_column(2, &(-axes.column(2)));
    }
    let mut pm = order.map(|k| eig.eigenvalues[k].max(0.0));
    // Floor tiny moments (flat hulls) and enforce I1 + I2 >= I3.
    let floor = 1e-9_f64.max(pm[2] * 1e-6);
    for m in &mut pm {
        *m = m.max(floor);
    }
    if pm[0] + pm[1] < pm[2] {
        let excess = pm[2] - pm[0] - pm[1];
        pm[0] += excess / 2.0;
        pm[1] += excess / 2.0;
    }
    let rot = UnitQuaternion::from_matrix(&axes);
    // Rebuild the (possibly clamped) tensor from its principal form.
    let full = axes * Matrix3::from_diagonal(&Vector3::from(pm)) * axes.transpose();
    let q = rot.coords;
    Some(MassProps {
        mass,
        center_of_mass: [com.x, com.y, com.z],
        inertia: [
            [full[(0, 0)], full[(0, 1)], full[(0, 2)]],
            [full[(1, 0)], full[(1, 1)], full[(1, 2)]],
            [full[(2, 0)], full[(2, 1)], full[(2, 2)]],
        ],
        principal_moments: pm,
        principal_axes_xyzw: [q.x, q.y, q.z, q.w],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::tests::box_mesh;

    #[test]
    fn box_inertia_matches_the_closed_form() {
        let (p, t) = box_mesh([-0.5, -0.25, 0.0], [0.5, 0.25, 0.2]);
        let h = Hull::new(p.clone(), t);
        let (v, _, _) = moments(&h.vertices, &h.triangles);
        assert!((v - 0.1).abs() < 1e-12);
        let m = from_hulls(&[h], 60.0).unwrap();
        let (a, b, c) = (1.0f64, 0.5f64, 0.2f64);
        let want = [
            60.0 / 12.0 * (b * b + c * c),
            60.0 / 12.0 * (a * a + c * c),
            60.0 / 12.0 * (a * a + b * b),
        ];
        let got = [m.inertia[0][0], m.inertia[1][1], m.inertia[2][2]];
        for k in 0..3 {
            assert!((got[k] - want[k]).abs() < 1e-9, "{got:?} vs {want:?}");
        }
        assert!(m.inertia[0][1].abs() < 1e-9 && m.inertia[1][2].abs() < 1e-9);
        assert!((m.center_of_mass[2] - 0.1).abs() < 1e-12);
        assert!(m.principal_moments[0] <= m.principal_moments[2]);
    }
}
