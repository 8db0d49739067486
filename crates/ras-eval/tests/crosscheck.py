#!/usr/bin/env python3
"""Independent cross-check of ras-eval's geometric metrics (MonoSDF protocol).

usage: crosscheck.py DIR THRESHOLD N

DIR holds pred_points.txt / gt_points.txt (rows "x y z nx ny nz", sampled by Rust) and
pred.obj / gt.obj (the same meshes). Prints JSON with two metric sets:
  "same_points": metrics on the Rust samples (must match Rust to rounding),
  "resampled":   metrics on N fresh area-weighted samples per mesh drawn here with numpy.
Needs numpy and scipy (pip install numpy scipy).
"""
import json
import sys

try:
    import numpy as np
    from scipy.spatial import cKDTree
except ImportError as e:  # the Rust test turns this into a clear failure
    print(json.dumps({"error": f"missing Python package ({e}); run: pip install numpy scipy"}))
    sys.exit(3)


def metrics(p, pn, g, gn, thr):
    def one_way(src, sn, dst, dn):
        d, i = cKDTree(dst).query(src)
        a = sn / np.maximum(np.linalg.norm(sn, axis=1, keepdims=True), 1e-30)
        b = dn[i] / np.maximum(np.linalg.norm(dn[i], axis=1, keepdims=True), 1e-30)
        return d.mean(), (d < thr).mean(), np.abs((a * b).sum(axis=1)).mean()

    acc, prec, nc1 = one_way(p, pn, g, gn)
    comp, rec, nc2 = one_way(g, gn, p, pn)
    f = 2 * prec * rec / (prec + rec) if prec + rec > 0 else 0.0
    return {"accuracy": acc, "completeness": comp, "chamfer": 0.5 * (acc + comp),
            "precision": prec, "recall": rec, "fscore": f, "normal_consistency": 0.5 * (nc1 + nc2)}


def read_obj(path):
    v, f = [], []
    with open(path) as fh:
        for line in fh:
            t = line.split()
            if not t:
                continue
            if t[0] == "v":
                v.append([float(x) for x in t[1:4]])
            elif t[0] == "f":
                f.append([int(x.split("/")[0]) - 1 for x in t[1:4]])
    return np.array(v, dtype=np.float64), np.array(f, dtype=np.int64)


def sample(v, f, n, rng):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    tri = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    pts = (1 - r1)[:, None] * a[tri] + (r1 * (1 - r2))[:, None] * b[tri] + (r1 * r2)[:, None] * c[tri]
    nrm = cr[tri] / np.linalg.norm(cr[tri], axis=1, keepdims=True)
    return pts, nrm


def main():
    d, thr, n = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
    p = np.loadtxt(f"{d}/pred_points.txt")
    g = np.loadtxt(f"{d}/gt_points.txt")
    same = metrics(p[:, :3], p[:, 3:], g[:, :3], g[:, 3:], thr)
    rng = np.random.default_rng(12345)
    pv, pf = read_obj(f"{d}/pred.obj")
    gv, gf = read_obj(f"{d}/gt.obj")
    ps, psn = sample(pv, pf, n, rng)
    gs, gsn = sample(gv, gf, n, rng)
    resampled = metrics(ps, psn, gs, gsn, thr)
    print(json.dumps({"same_points": same, "resampled": resampled}))


if __name__ == "__main__":
    main()
