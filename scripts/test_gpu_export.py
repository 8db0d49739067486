"""Tests of scripts/gpu/export_models.py's graph fix-up (no torch needed: onnx + onnxruntime)."""
import os
import sys
import tempfile
import unittest

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "gpu"))


class MixedEinsumTest(unittest.TestCase):
    def model(self):
        from onnx import TensorProto, helper, numpy_helper

        omega = numpy_helper.from_array(np.arange(3, dtype=np.float64) / 3.0, "omega")
        g = helper.make_graph(
            [helper.make_node("Einsum", ["pos", "omega"], ["out"], equation="m,d->md")],
            "g",
            [helper.make_tensor_value_info("pos", TensorProto.FLOAT, [4])],
            [helper.make_tensor_value_info("out", TensorProto.DOUBLE, [4, 3])],
            [omega],
        )
        return helper.make_model(g, opset_imports=[helper.make_opsetid("", 18)])

    def test_the_float_operand_is_cast_to_double_and_the_result_is_pytorchs(self):
        import onnxruntime as ort

        from export_models import fix_mixed_einsum, save_consolidated

        m = self.model()
        with tempfile.TemporaryDirectory() as d:
            bad = os.path.join(d, "bad.onnx")
            import onnx

            onnx.save(m, bad)
            with self.assertRaises(Exception):  # what ONNX Runtime says about the raw export
                ort.InferenceSession(bad, providers=["CPUExecutionProvider"])
            self.assertEqual(fix_mixed_einsum(self.model()), 1)
            good = os.path.join(d, "out", "good.onnx")
            os.makedirs(os.path.dirname(good))
            save_consolidated(bad, good)
            self.assertEqual(sorted(os.listdir(os.path.dirname(good))), ["good.onnx"])
            s = ort.InferenceSession(good, providers=["CPUExecutionProvider"])
            pos = np.array([0.5, 1.0, 2.0, -1.0], dtype=np.float32)
            (out,) = s.run(None, {"pos": pos})
            want = np.einsum("m,d->md", pos.astype(np.float64), np.arange(3) / 3.0)
            self.assertEqual(out.dtype, np.float64)
            np.testing.assert_allclose(out, want, rtol=0, atol=0)

    def test_a_consistent_einsum_is_left_alone(self):
        from onnx import TensorProto, helper

        from export_models import fix_mixed_einsum

        g = helper.make_graph(
            [helper.make_node("Einsum", ["a", "b"], ["c"], equation="m,d->md")],
            "g",
            [helper.make_tensor_value_info(n, TensorProto.FLOAT, [2]) for n in "ab"],
            [helper.make_tensor_value_info("c", TensorProto.FLOAT, [2, 2])],
        )
        m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 18)])
        self.assertEqual(fix_mixed_einsum(m), 0)
        self.assertEqual([n.op_type for n in m.graph.node], ["Einsum"])


if __name__ == "__main__":
    unittest.main()
