//! Wavefront OBJ writer (positions, optional per-vertex colours as the common `v x y z r g b`
//! extension, triangles). OBJ because MuJoCo, PyBullet and every URDF loader read it.

use std::fmt::Write;

/// The OBJ text of a mesh; colours are written when there is one per position (else none).
pub fn write(positions: &[[f64; 3]], triangles: &[[u32; 3]], colors: &[[f32; 3]]) -> Vec<u8> {
    let mut s = String::with_capacity(positions.len() * 40 + triangles.len() * 24);
    s.push_str("# ras-simready\n");
    let with_colors = colors.len() == positions.len();
    for (i, p) in positions.iter().enumerate() {
        let _ = write!(s, "v {:.6} {:.6} {:.6}", p[0], p[1], p[2]);
        if with_colors {
            let c = colors[i];
            let _ = write!(s, " {:.4} {:.4} {:.4}", c[0], c[1], c[2]);
        }
        s.push('\n');
    }
    for t in triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s.into_bytes()
}

#[cfg(test)]
mod tests {
    #[test]
    fn indices_are_one_based() {
        let s = String::from_utf8(super::write(
            &[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            &[[0, 1, 2]],
            &[],
        ))
        .unwrap();
        assert!(s.contains("\nf 1 2 3\n"), "{s}");
        assert!(s.contains("v 1.000000 0.000000 0.000000\n"));
    }
}
