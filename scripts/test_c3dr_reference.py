"""Unit tests of the independent metric reference (scripts/c3dr_reference.py) on known answers."""
import importlib.util
import os
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))

try:
    import numpy as np
    import scipy  # noqa: F401
    import skimage  # noqa: F401
    import trimesh  # noqa: F401

    spec = importlib.util.spec_from_file_location("c3dr_reference", os.path.join(HERE, "c3dr_reference.py"))
    ref = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ref)
    MISSING = None
except ImportError as e:  # CI installs them (scripts/setup); elsewhere say why
    MISSING = str(e)


@unittest.skipIf(MISSING is not None, f"needs numpy, scipy, trimesh, scikit-image: {MISSING}")
class ReferenceTest(unittest.TestCase):
    def test_umeyama_recovers_a_similarity_without_reflection(self):
        rng = np.random.default_rng(0)
        src = rng.normal(size=(20, 3))
        a = np.radians(200.0)
        r = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        dst = 1.7 * src @ r.T + np.array([0.5, -2.0, 0.1])
        s, rr, t = ref.umeyama(src, dst)
        self.assertAlmostEqual(s, 1.7, places=9)
        np.testing.assert_allclose(rr, r, atol=1e-9)
        np.testing.assert_allclose(t, [0.5, -2.0, 0.1], atol=1e-9)
        # A mirrored target still gets a proper rotation.
        _, rm, _ = ref.umeyama(src, src * np.array([1, 1, -1]))
        self.assertGreater(np.linalg.det(rm), 0)

    def test_matching_maximises_pairs_then_minimises_distance(self):
        gt = [{"label": "chair", "names": {"chair"}, "centre": np.array([x, 0.0, 0.0]), "half_diagonal": 0.3}
              for x in (0.0, 0.5)]
        # Greedy would give the first prediction to the second chair and leave one unmatched.
        pairs = ref.match(["chair", "chair"], np.array([[0.45, 0, 0], [0.9, 0, 0]]), gt, 0.5)
        self.assertEqual(sorted((i, j) for i, j, _ in pairs), [(0, 0), (1, 1)])
        # Labels must agree (after normalisation).
        self.assertEqual(ref.match(["Sofa"], np.array([[0.0, 0, 0]]), gt, 0.5), [])
        self.assertEqual(len(ref.match(["CHAIR"], np.array([[0.0, 0, 0]]), gt, 0.5)), 1)

    def test_parallel_planes_give_their_distance(self):
        g = np.stack(np.meshgrid(np.linspace(0, 1, 100), np.linspace(0, 1, 100)), -1).reshape(-1, 2)
        p0 = np.c_[g, np.zeros(len(g))]
        p1 = np.c_[g, np.full(len(g), 0.03)]
        n = np.tile([0.0, 0.0, 1.0], (len(g), 1))
        m = ref.geometry(p0, n, p1, n)
        self.assertAlmostEqual(m["chamfer"], 0.03, places=9)
        self.assertEqual(m["fscore"], 1.0)
        self.assertAlmostEqual(m["normal_consistency"], 1.0, places=12)


if __name__ == "__main__":
    unittest.main()
