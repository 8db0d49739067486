#!/usr/bin/env python3
"""`sam3d_service.py` adapter for Meta's SAM 3D Objects (its public `notebook/inference.py` API).

Run the service inside SAM 3D Objects' own environment (its setup installs PyTorch3D, kaolin,
...; the weights are the `checkpoints/hf/` folder its setup has you download):

    SAM3D_OBJECTS_DIR=/path/to/sam-3d-objects \\
    python3 scripts/sam3d_service.py --port 8765 \\
        --adapter sam3d_objects_adapter:generate

Environment:
  SAM3D_OBJECTS_DIR  the sam-3d-objects checkout (required; its `notebook/` holds `Inference`)
  SAM3D_CONFIG       pipeline config (default: $SAM3D_OBJECTS_DIR/checkpoints/hf/pipeline.yaml)
  SAM3D_SEED         generation seed (default 42, as SAM 3D's demo)

What it does per request, following SAM 3D Objects' own code:
  - The point map ras sends (OpenCV camera frame: x right, y down, z forward) goes in as
    SAM 3D's `pointmap` argument in its PyTorch3D camera frame (x left, y up, z forward), i.e.
    times diag(-1, -1, 1); pixels without a valid point become NaN, which SAM 3D ignores.
    Without a point map SAM 3D estimates one itself (MoGe).
  - `Inference(config)(image, mask, seed, pointmap)` returns the mesh as a trimesh (`glb`, y up)
    and the layout `rotation` (quaternion w,x,y,z), `translation`, `scale`.
  - SAM 3D places the mesh as its layout post-optimisation does (`get_mesh` + `compose_transform`
    with PyTorch3D's row-vector convention):
        v_local = M v_glb                   (M = [[1,0,0],[0,0,-1],[0,1,0]]: y-up back to z-up)
        v_p3d   = R(q)^T (s v_local) + t    (PyTorch3D's Rotate(R) maps a row p to p @ R)
    so in the OpenCV camera frame ras's contract uses, with F = diag(-1, -1, 1):
        v_cv = (F R(q)^T M) s v_glb + F t
    `layout_from_sam3d` returns that rotation (as x,y,z,w), F t and s; the GLB is sent as SAM 3D
    wrote it. scripts/test_sam3d_objects_adapter.py checks this against the row-vector chain.

SAM 3D's scale is per axis but uniform in practice (its own scene code asserts that); a
non-uniform one is averaged, with a warning.
"""

import io
import os
import sys

import numpy as np

# y-up (the GLB) -> z-up (SAM 3D's pose frame), as a column-vector matrix: v_local = M v_glb.
M_GLB_TO_LOCAL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
# OpenCV camera <-> PyTorch3D camera (its own inverse).
F_CV_P3D = np.diag([-1.0, -1.0, 1.0])


def quat_wxyz_to_matrix(q):
    """Rotation matrix (column-vector convention) of a quaternion (w, x, y, z), normalised."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat_xyzw(r):
    """Quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    r = np.asarray(r, dtype=np.float64)
    t = np.trace(r)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [s / 4, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 1] + r[1, 0]) / s, s / 4, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4, (r[1, 0] - r[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def uniform_scale(scale):
    s = np.asarray(scale, dtype=np.float64).reshape(-1)[:3]
    if s.size == 1:
        return float(s[0])
    if np.ptp(s) > 1e-4 * np.abs(s).max():
        print(f"sam3d_objects_adapter: non-uniform scale {s.tolist()} averaged", file=sys.stderr)
    return float(s.mean())


def layout_from_sam3d(quat_wxyz, translation, scale):
    """SAM 3D's layout (PyTorch3D camera frame, applied to the z-up local mesh) -> ras's
    (rotation x,y,z,w; translation; scale) taking the y-up GLB into the OpenCV camera frame."""
    r = F_CV_P3D @ quat_wxyz_to_matrix(np.asarray(quat_wxyz).reshape(-1)[:4]).T @ M_GLB_TO_LOCAL
    t = F_CV_P3D @ np.asarray(translation, dtype=np.float64).reshape(-1)[:3]
    return matrix_to_quat_xyzw(r).tolist(), t.tolist(), uniform_scale(scale)


def pointmap_to_sam3d(points):
    """OpenCV-frame HxWx3 points -> PyTorch3D frame, NaN where there is no valid point."""
    p = np.asarray(points, dtype=np.float32).copy()
    bad = ~np.isfinite(p).all(axis=-1) | (p[..., 2] <= 0)
    p *= np.array([-1.0, -1.0, 1.0], dtype=np.float32)
    p[bad] = np.nan
    return p


def _np(x):
    """Tensor or array -> numpy (SAM 3D returns torch tensors, possibly on the GPU)."""
    if hasattr(x, "detach"):
        x = x.detach().float().cpu().numpy()
    return np.asarray(x)


_INFERENCE = None


def _inference():
    global _INFERENCE
    if _INFERENCE is None:
        root = os.environ.get("SAM3D_OBJECTS_DIR")
        if not root:
            raise RuntimeError("set SAM3D_OBJECTS_DIR to the sam-3d-objects checkout")
        config = os.environ.get("SAM3D_CONFIG", os.path.join(root, "checkpoints", "hf", "pipeline.yaml"))
        if not os.path.exists(config):
            raise FileNotFoundError(f"SAM 3D Objects config {config} not found (set SAM3D_CONFIG)")
        sys.path.insert(0, os.path.join(root, "notebook"))
        # notebook/inference.py reads CONDA_PREFIX at import time.
        os.environ.setdefault("CONDA_PREFIX", sys.prefix)
        from inference import Inference  # noqa: E402  (SAM 3D Objects' public API)

        _INFERENCE = Inference(config, compile=False)
    return _INFERENCE


def generate(image, mask, pointmap):
    """The adapter `sam3d_service.py` calls: (uint8 HxWx3, bool HxW, float32 HxWx3 | None)
    -> (glb bytes, rotation_xyzw, translation, scale)."""
    import torch

    pm = None
    if pointmap is not None:
        pm = torch.from_numpy(pointmap_to_sam3d(pointmap))
    seed = int(os.environ.get("SAM3D_SEED", "42"))
    out = _inference()(image, mask, seed=seed, pointmap=pm)
    mesh = out.get("glb")
    if mesh is None:
        raise RuntimeError("SAM 3D Objects returned no mesh (is 'mesh' among its decode formats?)")
    buf = io.BytesIO()
    mesh.export(buf, file_type="glb")
    rot, trans, scale = layout_from_sam3d(_np(out["rotation"]), _np(out["translation"]), _np(out["scale"]))
    return buf.getvalue(), rot, trans, scale
