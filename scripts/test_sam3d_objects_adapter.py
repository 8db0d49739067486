"""Checks sam3d_objects_adapter's frame conversions (numpy only; SAM 3D itself cannot run here).

The reference is SAM 3D Objects' own placement chain written out with PyTorch3D's row-vector
convention, step by step as `get_mesh` + `compose_transform(scale, R, t).transform_points` do it,
then OpenCV's axes. The adapter's single rotation/translation/scale must reproduce it.
Run: python3 -m unittest discover -s scripts -p 'test_*.py'
"""

import os
import sys
import unittest

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sam3d_objects_adapter as ad  # noqa: E402


def sam3d_row_chain(v_glb, q_wxyz, t, s):
    """Rows in, rows out: what SAM 3D does to its GLB's vertices, then PyTorch3D -> OpenCV."""
    local = v_glb @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]).T  # get_mesh: y-up -> z-up
    r = ad.quat_wxyz_to_matrix(q_wxyz)
    p3d = (local * s) @ r + t  # Transform3d().scale(s).rotate(R).translate(t)
    return p3d * np.array([-1.0, -1.0, 1.0])


def apply_xyzw(q, v):
    x, y, z, w = q
    return ad.quat_wxyz_to_matrix([w, x, y, z]) @ v


class FrameConversions(unittest.TestCase):
    def test_layout_reproduces_the_sam3d_chain(self):
        rng = np.random.default_rng(7)
        v = rng.normal(size=(50, 3))
        for _ in range(20):
            q = rng.normal(size=4)
            t = rng.normal(size=3) + [0, 0, 3]
            s = float(rng.uniform(0.2, 3.0))
            want = sam3d_row_chain(v, q / np.linalg.norm(q), t, s)
            rot, trans, scale = ad.layout_from_sam3d(q, t, [s, s, s])
            got = np.array([apply_xyzw(rot, s_v) for s_v in v * scale]) + trans
            np.testing.assert_allclose(got, want, atol=1e-9)
            self.assertAlmostEqual(scale, s)
            self.assertGreaterEqual(rot[3], 0.0)

    def test_transpose_matters(self):
        # Guards the R^T: a rotation about x by 90 degrees with the column convention would
        # send local +y to +z; SAM 3D's row convention sends it to -z.
        q = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]
        glb_up = np.array([[0.0, 1.0, 0.0]])  # GLB +y = local +z
        want = sam3d_row_chain(glb_up, q, np.zeros(3), 1.0)[0]
        rot, _, _ = ad.layout_from_sam3d(q, [0, 0, 0], [1, 1, 1])
        np.testing.assert_allclose(apply_xyzw(rot, glb_up[0]), want, atol=1e-12)
        np.testing.assert_allclose(want, [0.0, -1.0, 0.0], atol=1e-12)

    def test_quaternion_round_trip_all_branches(self):
        rng = np.random.default_rng(3)
        qs = [rng.normal(size=4) for _ in range(200)]
        qs += [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1e-9, 1, 1e-9, 0]]
        for q in qs:
            r = ad.quat_wxyz_to_matrix(q)
            x, y, z, w = ad.matrix_to_quat_xyzw(r)
            np.testing.assert_allclose(ad.quat_wxyz_to_matrix([w, x, y, z]), r, atol=1e-9)

    def test_pointmap_flips_x_y_and_blanks_invalid_points(self):
        p = np.array([[[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]], [[np.inf, 0.0, 1.0], [-1.0, -2.0, 0.5]]], np.float32)
        got = ad.pointmap_to_sam3d(p)
        np.testing.assert_array_equal(got[0, 0], [-1.0, -2.0, 3.0])
        np.testing.assert_array_equal(got[1, 1], [1.0, 2.0, 0.5])
        self.assertTrue(np.isnan(got[0, 1]).all() and np.isnan(got[1, 0]).all())

    def test_non_uniform_scale_is_averaged(self):
        self.assertAlmostEqual(ad.uniform_scale([[1.0, 2.0, 3.0]]), 2.0)
        self.assertAlmostEqual(ad.uniform_scale(np.array([[[0.5, 0.5, 0.5]]])), 0.5)

    def test_missing_checkout_is_a_clear_error(self):
        old = os.environ.pop("SAM3D_OBJECTS_DIR", None)
        try:
            ad._INFERENCE = None
            with self.assertRaisesRegex(RuntimeError, "SAM3D_OBJECTS_DIR"):
                ad._inference()
        finally:
            if old is not None:
                os.environ["SAM3D_OBJECTS_DIR"] = old


if __name__ == "__main__":
    unittest.main()
