#!/usr/bin/env python3
"""Independent reference implementation of the C3DR scene metrics, for cross-checking `ras eval`.

Written from the metric definitions (shared/DESIGN.md "Evaluation (C3DR protocol)" and the
paper's Sec. 4 "Metrics": MonoSDF geometry, ExtraNeRF-style PSNR/SSIM, instance F1 and category
recall), with trimesh, scipy and scikit-image, sharing no code with the Rust crate:

* meshes: trimesh reads every GLB (prediction `scene.json` + `objects/*.glb`, ground truth
  `gt/scene.json` + `gt/objects/*.glb`) and the poses (scale, quaternion xyzw, translation) are
  applied here;
* alignment: one global similarity prediction -> ground truth. The room frame is defined only up
  to a multiple of 90 degrees of yaw, so each of the four yaws is tried: a coarse similarity
  (yaw, centroid and RMS radius of the surface samples) and, from it, label-consistent Hungarian
  matching of object centres (scipy linear_sum_assignment) with a reflection-free Umeyama fit
  with scale; point-to-point similarity ICP (scipy cKDTree) from each of these starts (and the
  identity); the lowest symmetric Chamfer distance wins and is run to convergence;
* textual: category recall (a GT category is found when a predicted label equals its label or a
  synonym, case/separator-insensitive); instance F1 from an optimal one-to-one matching (most
  pairs, then least total distance) of label-compatible pairs whose aligned bbox centres are
  closer than max(0.5 m, half the GT bbox diagonal);
* geometric: N area-weighted surface samples per scene (trimesh.sample), accuracy (pred -> GT
  mean nearest distance), completeness (GT -> pred), Chamfer = their mean, precision / recall at
  5 cm, F = 2PR/(P+R), normal consistency = mean |n_pred . n_gt(nearest)| over both directions;
* visual: PSNR and SSIM (skimage, Gaussian sigma 1.5, 11x11, population covariance, data range
  255, per channel) of the renders `ras eval` saved under eval/, mean over views, PSNR capped at
  100 dB per view.

usage: c3dr_reference.py --pred DIR --gt DIR [--renders DIR] [--samples N] [--seed S] [--transform REPORT]
Prints one JSON object. Exit code 3 (and a JSON "error") when a Python package is missing.
"""
import argparse
import glob
import json
import os
import sys

try:
    import numpy as np
    import trimesh
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial import cKDTree
    from skimage.io import imread
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity
except ImportError as e:  # the Rust test turns this into a clear skip (or a CI failure)
    print(json.dumps({"error": f"missing Python package ({e}); run: pip install trimesh scipy scikit-image"}))
    sys.exit(3)

THRESHOLD = 0.05
MATCH_MIN = 0.5
ICP_MAX_DISTANCE = 0.3


def quat_matrix(xyzw):
    x, y, z, w = xyzw
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def posed_mesh(path, pose):
    mesh = trimesh.load(path, force="mesh")
    m = np.eye(4)
    m[:3, :3] = pose["scale"] * quat_matrix(pose["rotation_xyzw"])
    m[:3, 3] = pose["translation"]
    mesh.apply_transform(m)
    return mesh


def normalise(label):
    return " ".join(label.lower().replace("_", " ").replace("-", " ").split())


def load_prediction(d):
    scene = json.load(open(os.path.join(d, "scene.json")))
    return [(o["id"], o["label"], posed_mesh(os.path.join(d, o["file"]), o["pose"])) for o in scene["objects"]]


def load_gt(d):
    scene = json.load(open(os.path.join(d, "gt", "scene.json")))
    return [(o["id"], o["label"], o.get("synonyms", []), posed_mesh(os.path.join(d, o["mesh"]), o["pose"]))
            for o in scene["objects"]]


def sample_scene(meshes, n, rng):
    scene = trimesh.util.concatenate(meshes)
    pts, faces = trimesh.sample.sample_surface(scene, n, seed=rng)
    return np.asarray(pts), np.asarray(scene.face_normals[faces])


def similarity_apply(t, p):
    s, r, tr = t
    return s * p @ r.T + tr


def umeyama(src, dst):
    """Least-squares dst ~ s R src + t with a proper rotation (det +1)."""
    ms, md = src.mean(0), dst.mean(0)
    xs, xd = src - ms, dst - md
    u, d, vt = np.linalg.svd(xd.T @ xs / len(src))
    e = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        e[2, 2] = -1
    r = u @ e @ vt
    var = (xs ** 2).sum() / len(src)
    s = np.trace(np.diag(d) @ e) / var
    return s, r, md - s * r @ ms


def chamfer(a, b):
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return 0.5 * (da.mean() + db.mean())


def icp(src, dst, t, iterations):
    tree = cKDTree(dst)
    prev = np.inf
    for _ in range(iterations):
        d, idx = tree.query(similarity_apply(t, src), distance_upper_bound=ICP_MAX_DISTANCE)
        ok = np.isfinite(d)
        if ok.sum() < 3:
            break
        rmse = np.sqrt((d[ok] ** 2).mean())
        if rmse < 1e-12 or abs(prev - rmse) <= 1e-6 * prev:
            break
        prev = rmse
        t = umeyama(src[ok], dst[idx[ok]])
    return t


def bbox_centre(vertices):
    return 0.5 * (vertices.min(0) + vertices.max(0))


def match(pred_labels, pred_centres, gt, limit_floor):
    """Optimal one-to-one matching: as many allowed pairs as possible, then least distance."""
    n, m = len(pred_labels), len(gt)
    allowed = np.full((n, m), np.nan)
    for i, (lab, c) in enumerate(zip(pred_labels, pred_centres)):
        for j, g in enumerate(gt):
            if normalise(lab) not in g["names"]:
                continue
            d = np.linalg.norm(c - g["centre"])
            if d < max(limit_floor, g["half_diagonal"]):
                allowed[i, j] = d
    if n == 0 or m == 0 or np.all(np.isnan(allowed)):
        return []
    big = (np.nanmax(allowed) + 1.0) * (n + m) * 10.0
    rows, cols = linear_sum_assignment(np.where(np.isnan(allowed), big, allowed))
    return [(i, j, allowed[i, j]) for i, j in zip(rows, cols) if not np.isnan(allowed[i, j])]


def align(pred_labels, pred_centres, gt, ps, gs, iterations):
    small = ps[:: max(1, len(ps) // 20000)]
    gsmall = gs[:: max(1, len(gs) // 20000)]
    cp, cg = small.mean(0), gsmall.mean(0)
    rp = np.sqrt(((small - cp) ** 2).sum(1).mean())
    rg = np.sqrt(((gsmall - cg) ** 2).sum(1).mean())
    s0 = rg / rp
    best = None
    candidates = [(0, (1.0, np.eye(3), np.zeros(3)))]
    for yaw in (0, 90, 180, 270):
        a = np.radians(yaw)
        r = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        t = (s0, r, cg - s0 * r @ cp)
        candidates.append((yaw, t))
        pairs = match(pred_labels, similarity_apply(t, pred_centres), gt, np.inf)
        if len(pairs) >= 3:
            t = umeyama(pred_centres[[p[0] for p in pairs]], np.array([gt[p[1]]["centre"] for p in pairs]))
            for _ in range(2):
                pairs = match(pred_labels, similarity_apply(t, pred_centres), gt, MATCH_MIN)
                if len(pairs) < 3:
                    break
                t = umeyama(pred_centres[[p[0] for p in pairs]], np.array([gt[p[1]]["centre"] for p in pairs]))
            candidates.append((yaw, t))
    # Point-to-point ICP converges slowly: every start runs to convergence before the
    # Chamfer distances are compared.
    for yaw, t in candidates:
        t = icp(small, gsmall, t, 10 * iterations)
        cd = chamfer(similarity_apply(t, small), gsmall)
        if best is None or cd < best[0]:
            best = (cd, yaw, t)
    return best[1], best[2]


def geometry(p, pn, g, gn):
    dp, ip = cKDTree(g).query(p)
    dg, ig = cKDTree(p).query(g)
    unit = lambda v: v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-30)
    ncp = np.abs((unit(pn) * unit(gn[ip])).sum(1)).mean()
    ncg = np.abs((unit(gn) * unit(pn[ig])).sum(1)).mean()
    prec, rec = (dp < THRESHOLD).mean(), (dg < THRESHOLD).mean()
    return {
        "accuracy": dp.mean(), "completeness": dg.mean(), "chamfer": 0.5 * (dp.mean() + dg.mean()),
        "precision": prec, "recall": rec, "fscore": 2 * prec * rec / (prec + rec) if prec + rec > 0 else 0.0,
        "normal_consistency": 0.5 * (ncp + ncg),
    }


def visual(renders):
    psnr, ssim = [], []
    for pred in sorted(glob.glob(os.path.join(renders, "view*_pred.png"))):
        a = imread(pred)[..., :3]
        b = imread(pred.replace("_pred.png", "_gt.png"))[..., :3]
        psnr.append(min(100.0, peak_signal_noise_ratio(b, a, data_range=255)) if (a != b).any() else 100.0)
        ssim.append(structural_similarity(a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                                          data_range=255, channel_axis=-1))
    if not psnr:
        return {}
    return {"psnr": float(np.mean(psnr)), "ssim": float(np.mean(ssim)), "views": len(psnr)}


def scores(t, pred, gt, pred_labels, ps, psn, gs, gsn):
    """Textual and geometric scores of the prediction under the similarity `t`."""
    s, r, _ = t
    aligned_centres = np.array([bbox_centre(similarity_apply(t, np.asarray(o[2].vertices))) for o in pred])
    pairs = match(pred_labels, aligned_centres, gt, MATCH_MIN)
    precision = len(pairs) / len(pred) if pred else 0.0
    recall = len(pairs) / len(gt) if gt else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    categories = {}
    for g in gt:
        categories.setdefault(normalise(g["label"]), set()).update(g["names"])
    names = {normalise(x) for x in pred_labels}
    found = sum(1 for c in categories.values() if c & names)
    small, gsmall = ps[:: max(1, len(ps) // 20000)], gs[:: max(1, len(gs) // 20000)]
    return {
        "scale": float(s), "alignment_chamfer": float(chamfer(similarity_apply(t, small), gsmall)),
        "category_recall": found / len(categories), "matched": len(pairs),
        "instance_precision": precision, "instance_recall": recall, "f1": f1,
        "scene": {k: float(v) for k, v in geometry(similarity_apply(t, ps), psn @ r.T, gs, gsn).items()},
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pred", required=True)
    ap.add_argument("--gt", required=True)
    ap.add_argument("--renders")
    ap.add_argument("--samples", type=int, default=200000)
    ap.add_argument("--icp-iterations", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1234)
    ap.add_argument("--transform", help="a ras eval report.json: also score at its alignment")
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    pred = load_prediction(a.pred)
    gt_objects = load_gt(a.gt)
    gt = []
    for _, label, synonyms, mesh in gt_objects:
        v = mesh.vertices
        gt.append({"label": label, "names": {normalise(x) for x in [label] + list(synonyms)},
                   "centre": bbox_centre(v), "half_diagonal": 0.5 * np.linalg.norm(v.max(0) - v.min(0))})
    pred_labels = [o[1] for o in pred]
    pred_centres = np.array([bbox_centre(o[2].vertices) for o in pred])
    ps, psn = sample_scene([o[2] for o in pred], a.samples, rng)
    gs, gsn = sample_scene([o[3] for o in gt_objects], a.samples, rng)
    yaw, t = align(pred_labels, pred_centres, gt, ps, gs, a.icp_iterations)
    out = {"yaw_degrees": yaw, **scores(t, pred, gt, pred_labels, ps, psn, gs, gsn)}
    if a.transform:
        # Also score at the alignment ras chose: separates metric differences from alignment
        # differences (two searches may stop in different local optima).
        m = np.array(json.load(open(a.transform))["alignment"]["transform"]["matrix"])
        sc = np.cbrt(np.linalg.det(m[:3, :3]))
        out["at_ras_transform"] = scores((sc, m[:3, :3] / sc, m[:3, 3]), pred, gt, pred_labels, ps, psn, gs, gsn)
    if a.renders:
        out.update(visual(a.renders))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
