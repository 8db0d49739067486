#!/usr/bin/env python3
"""Checks sam3d_objects_adapter.py against SAM 3D Objects' own placement code and PyTorch3D.

scripts/test_sam3d_objects_adapter.py checks the adapter against the placement chain written
out by hand in numpy. This script runs the real thing instead: the functions SAM 3D Objects
places a mesh with, read from its checkout, and PyTorch3D's own `Transform3d`,
`quaternion_to_matrix` and `look_at_view_transform`. It needs no weights and no GPU:

    python3 scripts/verify_sam3d_adapter.py --sam3d-objects /path/to/sam-3d-objects

What is taken from the checkout, unchanged:
  - `compose_transform` (sam3d_objects/data/dataset/tdfy/transforms_3d.py), which both the
    layout post-optimisation and `make_scene` use to place an object;
  - the y-up -> z-up matrix inside `get_mesh` (sam3d_objects/pipeline/
    layout_post_optimization_utils.py), read from its source;
  - `camera_to_pytorch3d_camera` (sam3d_objects/pipeline/inference_pipeline_pointmap.py),
    which SAM 3D applies to its own depth model's OpenCV-frame point maps.
Only those functions are executed (read out of their files with `ast`), so the rest of
SAM 3D's dependencies (kaolin, gsplat, open3d, ...) need not be installed.

PyTorch3D: an installed one (SAM 3D's environment has it), or a source checkout on
PYTHONPATH; without its compiled extension, `pytorch3d.renderer`'s package init cannot run,
so only the pure-Python modules needed here are loaded from it.

Exit status 0 when the adapter matches to 1e-5, 1 otherwise.
"""

import argparse
import ast
import importlib.util
import os
import sys
import types

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sam3d_objects_adapter as ad  # noqa: E402

TOL = 1e-5


def import_pytorch3d():
    """pytorch3d.transforms plus `look_at_view_transform`, with or without the C extension."""
    import pytorch3d.transforms as p3t

    try:
        from pytorch3d.renderer import look_at_view_transform
    except ImportError:
        # A source checkout without `_C`: register `pytorch3d.renderer` as a bare package so
        # that its pure-Python `cameras` module imports without the package's __init__.
        import pytorch3d

        pkg = types.ModuleType("pytorch3d.renderer")
        pkg.__path__ = [os.path.join(os.path.dirname(pytorch3d.__file__), "renderer")]
        sys.modules["pytorch3d.renderer"] = pkg
        from pytorch3d.renderer.cameras import look_at_view_transform
    return p3t, look_at_view_transform


def load_module(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def function_node(path, name):
    tree = ast.parse(open(path).read(), filename=path)
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name == name:
            return node
    raise SystemExit(f"{path}: no function {name} (has SAM 3D Objects changed?)")


def get_mesh_matrix(path):
    """The literal 3x3 matrix that `get_mesh` right-multiplies (transposed) the GLB vertices by."""
    for node in ast.walk(function_node(path, "get_mesh")):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "array"
            and node.args
        ):
            return np.array(ast.literal_eval(node.args[0]), dtype=np.float64)
    raise SystemExit(f"{path}: get_mesh holds no np.array literal (has SAM 3D Objects changed?)")


def camera_to_p3d(path, look_at_view_transform, decomposed):
    """Executes SAM 3D's own `camera_to_pytorch3d_camera` source."""
    import torch

    fn = function_node(path, "camera_to_pytorch3d_camera")
    src = ast.get_source_segment(open(path).read(), fn)
    scope = {
        "np": np,
        "torch": torch,
        "look_at_view_transform": look_at_view_transform,
        "DecomposedTransform": decomposed,
    }
    exec(compile(src, path, "exec"), scope)
    return scope["camera_to_pytorch3d_camera"](device="cpu")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sam3d-objects", required=True, help="the sam-3d-objects checkout")
    ap.add_argument("--poses", type=int, default=200, help="random layouts to check")
    args = ap.parse_args()

    import torch

    root = args.sam3d_objects
    t3d_path = os.path.join(root, "sam3d_objects/data/dataset/tdfy/transforms_3d.py")
    post_path = os.path.join(root, "sam3d_objects/pipeline/layout_post_optimization_utils.py")
    pipe_path = os.path.join(root, "sam3d_objects/pipeline/inference_pipeline_pointmap.py")
    for p in (t3d_path, post_path, pipe_path):
        if not os.path.exists(p):
            raise SystemExit(f"{p} not found: is --sam3d-objects a sam-3d-objects checkout?")

    p3t, look_at = import_pytorch3d()
    t3d = load_module(t3d_path, "sam3d_transforms_3d")
    m_get_mesh = get_mesh_matrix(post_path)
    cam = camera_to_p3d(pipe_path, look_at, t3d.DecomposedTransform)

    np.testing.assert_array_equal(m_get_mesh, ad.M_GLB_TO_LOCAL)
    print(f"get_mesh's matrix equals the adapter's M: {m_get_mesh.tolist()}")

    rng = np.random.default_rng(11)
    dt = torch.float64
    worst_place, worst_pm = 0.0, 0.0
    for _ in range(args.poses):
        v_glb = rng.normal(size=(64, 3))
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        t = rng.normal(size=3) + [0.0, 0.0, 3.0]
        s = float(rng.uniform(0.1, 4.0))

        # SAM 3D: get_mesh's vertex transform, then its compose_transform with PyTorch3D's
        # quaternion_to_matrix, exactly as get_mesh and make_scene call them.
        local = v_glb @ m_get_mesh.T
        tfm = t3d.compose_transform(
            scale=torch.full((1, 3), s, dtype=dt),
            rotation=p3t.quaternion_to_matrix(torch.tensor(q, dtype=dt))[None],
            translation=torch.tensor(t, dtype=dt)[None],
        )
        p3d = tfm.transform_points(torch.tensor(local, dtype=dt)[None])[0]
        # Back to OpenCV with the inverse of SAM 3D's own OpenCV -> PyTorch3D rotation.
        to_cv = p3t.Transform3d(dtype=dt).rotate(cam.rotation.to(dt)).inverse()
        want = to_cv.transform_points(p3d[None])[0].numpy()

        rot, trans, scale = ad.layout_from_sam3d(q, t, [s, s, s])
        x, y, z, w = rot
        r = ad.quat_wxyz_to_matrix([w, x, y, z])
        got = (scale * v_glb) @ r.T + np.asarray(trans)
        worst_place = max(worst_place, float(np.abs(got - want).max()))

        # Point maps: what SAM 3D does to its depth model's OpenCV points vs the adapter.
        pts = rng.normal(size=(4, 5, 3))
        pts[..., 2] = rng.uniform(0.5, 6.0, size=(4, 5))
        p3d_pm = (
            p3t.Transform3d(dtype=dt)
            .rotate(cam.rotation.to(dt))
            .transform_points(torch.tensor(pts.reshape(1, -1, 3), dtype=dt))[0]
            .numpy()
            .reshape(pts.shape)
        )
        worst_pm = max(worst_pm, float(np.abs(ad.pointmap_to_sam3d(pts) - p3d_pm).max()))

    print(f"placement ({args.poses} random layouts x 64 vertices): max |adapter - SAM 3D| = {worst_place:.3g}")
    print(f"point maps: max |adapter - SAM 3D's camera_to_pytorch3d_camera| = {worst_pm:.3g}")
    ok = worst_place <= TOL and worst_pm <= TOL
    print("OK" if ok else f"MISMATCH (tolerance {TOL})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
