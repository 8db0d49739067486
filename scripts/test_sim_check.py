"""Unit tests of scripts/sim_check.py: its rotation maths, and its MuJoCo settle measurement on
hand-written scenes whose outcome is known (a box resting on the floor stays; a box dropped
from 1 m falls ~1 m; a box standing on an edge tips over)."""

import importlib.util
import math
import os
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location("sim_check", os.path.join(HERE, "sim_check.py"))
sim_check = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sim_check)

try:
    import mujoco  # noqa: F401
    HAVE_MUJOCO = True
except ImportError:
    HAVE_MUJOCO = False
try:
    import pxr  # noqa: F401
    HAVE_USD = True
except ImportError:
    HAVE_USD = False

SCENE = """<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05"/>
    <body name="resting" pos="0 0 0.1"><freejoint/><geom type="box" size="0.1 0.1 0.1" mass="1"/></body>
    <body name="falling" pos="1 0 1.1"><freejoint/><geom type="box" size="0.1 0.1 0.1" mass="1"/></body>
    <body name="tipping" pos="-2 0 0.5" quat="{q}"><freejoint/><geom type="box" size="0.02 0.3 0.5" mass="1"/></body>
  </worldbody>
</mujoco>
"""


class RotationMaths(unittest.TestCase):
    def test_yaw_is_not_tilt_and_a_quarter_roll_is_90_degrees(self):
        h = math.radians(40) / 2
        yaw = (math.cos(h), 0.0, 0.0, math.sin(h))
        self.assertAlmostEqual(sim_check.tilt_degrees((1, 0, 0, 0), yaw), 0.0, places=9)
        q = math.radians(90) / 2
        roll = (math.cos(q), math.sin(q), 0.0, 0.0)
        self.assertAlmostEqual(sim_check.tilt_degrees((1, 0, 0, 0), roll), 90.0, places=9)
        # Relative to a tilted start, coming back upright is a tilt too.
        self.assertAlmostEqual(sim_check.tilt_degrees(roll, (1, 0, 0, 0)), 90.0, places=9)

    def test_summary_flags_objects_over_either_limit(self):
        objs = [{"name": "a", "displacement": 0.001, "tilt_degrees": 0.1},
                {"name": "b", "displacement": 0.05, "tilt_degrees": 0.0},
                {"name": "c", "displacement": 0.0, "tilt_degrees": 9.0}]
        s = sim_check.summary(objs, (0.02, 5.0))
        self.assertEqual(s["over_limits"], ["b", "c"])
        self.assertAlmostEqual(s["max_displacement"], 0.05)
        self.assertAlmostEqual(s["moved_share"], 1 / 3)


@unittest.skipUnless(HAVE_MUJOCO, "mujoco is not installed (scripts/setup installs it)")
class MujocoSettle(unittest.TestCase):
    def test_known_outcomes(self):
        a = math.radians(15) / 2  # a thin slab standing 15 degrees off vertical falls over
        with tempfile.TemporaryDirectory() as d:
            with open(os.path.join(d, "scene.xml"), "w") as f:
                f.write(SCENE.format(q=f"{math.cos(a)} 0 {math.sin(a)} 0"))
            r = sim_check.check_mujoco(d, 2.0, (0.02, 5.0))
        by = {o["name"]: o for o in r["objects"]}
        self.assertEqual(r["dynamic_bodies"], 3)
        self.assertLess(by["resting"]["displacement"], 0.002)
        self.assertLess(by["resting"]["tilt_degrees"], 0.5)
        self.assertAlmostEqual(by["falling"]["displacement"], 1.0, delta=0.01)
        self.assertGreater(by["tipping"]["tilt_degrees"], 45.0)
        self.assertEqual(sorted(r["over_limits"]), ["falling", "tipping"])
        self.assertEqual(r["warnings"], [])
        self.assertTrue(r["ok"])


@unittest.skipUnless(HAVE_USD, "usd-core is not installed (scripts/setup installs it)")
class UsdChecker(unittest.TestCase):
    LAYER = """#usda 1.0
(
    defaultPrim = "World"
    metersPerUnit = 1
    upAxis = "Z"
)
def Xform "World"
{
    def Cube "box" (prepend apiSchemas = ["PhysicsRigidBodyAPI", "PhysicsCollisionAPI"])
    {
    }
}
"""

    def errors(self, text):
        with tempfile.TemporaryDirectory() as d:
            p = os.path.join(d, "s.usda")
            with open(p, "w") as f:
                f.write(text)
            return sim_check.usd_validate(p)[1]

    def test_a_clean_layer_passes_and_a_broken_one_does_not(self):
        self.assertEqual(self.errors(self.LAYER), [])
        # No stage metadata (metersPerUnit, upAxis) is an error of the stage checker.
        broken = self.LAYER.replace("    metersPerUnit = 1\n    upAxis = \"Z\"\n", "")
        self.assertNotEqual(self.errors(broken), [])


if __name__ == "__main__":
    unittest.main()
