#!/usr/bin/env python3
"""Records what MASt3R's OWN PyTorch code and matcher output on a 512x512 image pair, so that
ras's Rust backend can be checked against an ONNX export of the same weights (made with the
community exporter) on the same files. It does not export anything:

    python3 scripts/verify_mast3r_export.py --mast3r-src ~/src/mast3r \\
        --weights ~/models/MASt3R_ViTLarge_BaseDecoder_512_catmlpdpt_metric.pth --out models/mast3r-check
    cp my-export/mast3r.onnx* models/mast3r-check/      # mast3r.onnx (+ mast3r.onnx.data)
    RAS_MAST3R_EXPORT_DIR=models/mast3r-check \\
        cargo test --release -p ras-backends --test real_exports -- --ignored mast3r

    # no checkpoint: the released 512 configuration (below) built after torch.manual_seed(0);
    # export the SAME weights, e.g. from --save-weights (a .pth that --weights / load_model read)
    python3 scripts/verify_mast3r_export.py --mast3r-src ~/src/mast3r --random-weights \\
        --save-weights /tmp/mast3r_random.pth --out models/mast3r-check

--mast3r-src is a checkout of MASt3R with its submodules (dust3r, and croco inside dust3r:
`git submodule update --init --recursive`); it is put first on sys.path and its own code is
called: mast3r.model.AsymmetricMASt3R (.from_pretrained(FILE) = mast3r.model.load_model for a
local checkpoint), the model's forward on {img, true_shape, idx, instance} views, and
mast3r.fast_nn.fast_reciprocal_NNs(desc1, desc2, subsample_or_initxy1=8, device='cpu',
dist='dot', block_size=2**13) followed by the demo's 3-pixel border filter. Images are
normalised with dust3r's ImgNorm (ToTensor, then Normalize(0.5, 0.5)): dust3r.utils.image's
own object when it imports (it needs cv2), else the same two operations in torch.

Pair: by default two 512x512 crops of the real photo in the checkout's
assets/NLE_tower/2679C386-...-000041DADB2EA917.jpg, resized (PIL bicubic) to 704x528, a at
(0, 0) and b at (160, 16), so pixel (x, y) of a is pixel (x-160, y-16) of b. --image-a/--image-b
take your own 512x512 images (no resize then happens anywhere).

Writes OUT/pair/a.png, OUT/pair/b.png and OUT/reference.json: image_a, image_b (relative to
OUT), matches [[xa, ya, xb, yb], ...] (integer model pixels, x = column, after the border
filter, in fast_reciprocal_NNs's order) and metadata (model string, seed, matcher call,
counts, timings, matcher_trace = how many seeds were still moving after each iteration).

CPU only, torch.set_num_threads(os.cpu_count()); never downloads anything. Needs torch, numpy,
pillow, scipy (mast3r.fast_nn imports it), and what MASt3R's model code imports.
"""
import argparse
import contextlib
import io
import json
import os
import sys
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # dust3r's model class is a huggingface_hub mixin: no network
os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")

import numpy as np
from PIL import Image

inf = float("inf")  # the model string below is eval'ed, as mast3r.model.load_model does
# The --model string of MASt3R_ViTLarge_BaseDecoder_512_catmlpdpt_metric (MASt3R README, "Our
# Hyperparameters"), with the two edits mast3r.model.load_model applies to every released
# checkpoint: ManyAR_PatchEmbed -> PatchEmbedDust3R, landscape_only=False.
MODEL_STR = ("AsymmetricMASt3R(pos_embed='RoPE100', patch_embed_cls='PatchEmbedDust3R', img_size=(512, 512), "
             "head_type='catmlp+dpt', output_mode='pts3d+desc24', depth_mode=('exp', -inf, inf), "
             "conf_mode=('exp', 1, inf), enc_embed_dim=1024, enc_depth=24, enc_num_heads=16, dec_embed_dim=768, "
             "dec_depth=12, dec_num_heads=12, two_confs=True, desc_conf_mode=('exp', 0, inf), landscape_only=False)")
PHOTO = "assets/NLE_tower/2679C386-1DC0-4443-81B5-93D7EDE4AB37-83120-000041DADB2EA917.jpg"
SIZE = 512
RESIZED = (704, 528)
CROP_A, CROP_B = (0, 0), (160, 16)
BORDER = 3


def log(msg):
    print(time.strftime("%H:%M:%S"), msg, flush=True)


def check_src(src):
    src = os.path.abspath(os.path.expanduser(src))
    if not os.path.isfile(os.path.join(src, "mast3r/model.py")):
        hint = ""
        if os.path.isfile(os.path.join(src, "model.py")) and os.path.isfile(os.path.join(src, "fast_nn.py")):
            hint = f"\n  (this looks like the package itself: pass its parent, {os.path.dirname(src)})"
        sys.exit(f"--mast3r-src {src} is not a MASt3R checkout: no mast3r/model.py{hint}")
    for rel, what in [("mast3r/fast_nn.py", "MASt3R's matcher"),
                      ("dust3r/dust3r/model.py", "the dust3r submodule"),
                      ("dust3r/croco/models/croco.py", "the croco submodule (inside dust3r)")]:
        if not os.path.isfile(os.path.join(src, rel)):
            sys.exit(f"--mast3r-src {src}: missing {rel} ({what}); "
                     f"run `git submodule update --init --recursive` in the checkout")
    sys.path.insert(0, src)
    return src


def write_pair(a, src, pair_dir):
    os.makedirs(pair_dir, exist_ok=True)
    if a.image_a is None and a.image_b is None:
        photo = os.path.join(src, PHOTO)
        if not os.path.isfile(photo):
            sys.exit(f"{photo} not found in --mast3r-src; pass --image-a and --image-b (512x512)")
        im = Image.open(photo).convert("RGB").resize(RESIZED, Image.BICUBIC)
        ims = [im.crop((x, y, x + SIZE, y + SIZE)) for x, y in (CROP_A, CROP_B)]
        meta = dict(source=PHOTO, resized_to=list(RESIZED), resample="PIL BICUBIC", crop_a_xy=list(CROP_A),
                    crop_b_xy=list(CROP_B), size=[SIZE, SIZE],
                    gt_shift_note=f"pixel (x, y) in a.png shows the same scene point as "
                                  f"(x-{CROP_B[0] - CROP_A[0]}, y-{CROP_B[1] - CROP_A[1]}) in b.png")
        with open(os.path.join(pair_dir, "pair_meta.json"), "w") as f:
            json.dump(meta, f, indent=1)
        shift = (CROP_B[0] - CROP_A[0], CROP_B[1] - CROP_A[1])
    elif a.image_a is None or a.image_b is None:
        sys.exit("give both --image-a and --image-b, or neither")
    else:
        ims = []
        for p in (a.image_a, a.image_b):
            im = Image.open(p)
            if im.mode not in ("RGB", "L"):
                sys.exit(f"{p}: mode {im.mode}; give 8-bit RGB images")
            ims.append(im.convert("RGB"))
        shift = None
    for im, name in zip(ims, ("a", "b")):
        if im.size != (SIZE, SIZE):
            sys.exit(f"image {name} is {im.size[0]}x{im.size[1]}: need {SIZE}x{SIZE} (the model's size, so that "
                     f"nothing is resized)")
        im.save(os.path.join(pair_dir, f"{name}.png"))
    return shift


def img_norm():
    """dust3r's ImgNorm; if dust3r.utils.image cannot be imported (it needs cv2), its two ops in torch."""
    import torch
    try:
        from dust3r.utils.image import ImgNorm
        return ImgNorm, "dust3r.utils.image.ImgNorm"
    except ImportError as e:
        def norm(pil):
            t = torch.from_numpy(np.asarray(pil).copy()).permute(2, 0, 1).contiguous().float().div(255)  # ToTensor
            return t.sub(0.5).div(0.5)  # Normalize(mean=0.5, std=0.5)
        return norm, f"ToTensor + Normalize(0.5, 0.5) in torch (dust3r.utils.image not importable: {e})"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mast3r-src", required=True, help="MASt3R checkout with dust3r and croco submodules")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--weights", help="a released MASt3R checkpoint (.pth with 'args' and 'model')")
    g.add_argument("--random-weights", action="store_true",
                   help="torch.manual_seed(0) and the released 512 configuration")
    ap.add_argument("--image-a", help="512x512 image (default: a crop of the repo's NLE_tower photo)")
    ap.add_argument("--image-b", help="512x512 image (default: the overlapping crop)")
    ap.add_argument("--out", required=True, help="output folder (pair/ + reference.json)")
    ap.add_argument("--save-weights", metavar="FILE",
                    help="also save the weights used as a .pth checkpoint (args + model), for the exporter")
    a = ap.parse_args()

    src = check_src(a.mast3r_src)
    if a.weights is not None and not os.path.isfile(a.weights):
        sys.exit(f"--weights {a.weights}: no such file (this script never downloads weights; "
                 f"give the local .pth checkpoint)")
    import torch
    torch.set_num_threads(os.cpu_count())
    try:
        from mast3r.model import AsymmetricMASt3R  # noqa: F401  (also used by eval(MODEL_STR))
        import mast3r.fast_nn as fast_nn
    except ImportError as e:
        sys.exit(f"importing MASt3R from {src} failed: {e}")

    t_all = time.time()
    os.makedirs(a.out, exist_ok=True)
    shift = write_pair(a, src, os.path.join(a.out, "pair"))
    log(f"pair -> {os.path.join(a.out, 'pair')} (a.png, b.png {SIZE}x{SIZE})")

    t0 = time.time()
    if a.random_weights:
        torch.manual_seed(0)
        model_str = MODEL_STR
        model = eval(MODEL_STR)
    else:
        buf = io.StringIO()

        class Tee(io.TextIOBase):
            def write(self, s):
                buf.write(s)
                return sys.__stdout__.write(s)

        with contextlib.redirect_stdout(Tee()):
            model = AsymmetricMASt3R.from_pretrained(a.weights)  # a local file: mast3r.model.load_model(path, 'cpu')
        lines = [ln for ln in buf.getvalue().splitlines() if ln.startswith("instantiating : ")]
        model_str = lines[0][len("instantiating : "):] if lines else type(model).__name__
    model = model.eval().float()
    build_s = time.time() - t0
    n_params = sum(p.numel() for p in model.parameters())
    log(f"model built{' and loaded' if a.weights else ''} in {build_s:.1f} s, {n_params:,} parameters, "
        f"RoPE {type(model.rope).__module__}.{type(model.rope).__qualname__}")
    bad = [n for n, t in list(model.named_parameters()) + list(model.named_buffers())
           if t.is_floating_point() and not torch.isfinite(t).all()]
    if bad:
        sys.exit(f"non-finite parameters/buffers: {bad[:10]}")
    if a.save_weights:
        import argparse as _ap
        t0 = time.time()
        torch.save({"args": _ap.Namespace(model=model_str), "model": model.state_dict()}, a.save_weights)
        log(f"saved the weights to {a.save_weights} ({time.time() - t0:.1f} s)")

    norm, norm_desc = img_norm()
    imgs = [norm(Image.open(os.path.join(a.out, "pair", f"{n}.png")).convert("RGB"))[None] for n in ("a", "b")]
    true_shape = torch.tensor([[SIZE, SIZE]], dtype=torch.int64)
    view1 = {"img": imgs[0], "true_shape": true_shape, "idx": 0, "instance": "0"}
    view2 = {"img": imgs[1], "true_shape": true_shape, "idx": 1, "instance": "1"}
    with torch.no_grad():
        t0 = time.time()
        res1, res2 = model(view1, view2)
        forward_s = time.time() - t0
    log(f"forward: {forward_s:.1f} s")
    desc1, desc2 = res1["desc"][0], res2["desc"][0]
    for name, t in [("desc1", desc1), ("desc2", desc2)]:
        if not bool(torch.isfinite(t).all()):
            sys.exit(f"{name} is not finite")

    # Count the matcher's queries (wrapping its brute-force matcher class, not changing it): the
    # forward queries into image 2 hold the seeds not yet converged at the start of each iteration.
    calls = []
    orig_matcher = fast_nn.cdistMatcher

    class CountingMatcher(orig_matcher):
        made = []

        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            self.order = len(CountingMatcher.made)
            CountingMatcher.made.append(self)

        def query(self, queries, *args, **kw):
            calls.append((self.order, int(len(queries))))
            return super().query(queries, *args, **kw)

    fast_nn.cdistMatcher = CountingMatcher
    try:
        t0 = time.time()
        m0, m1 = fast_nn.fast_reciprocal_NNs(desc1, desc2, subsample_or_initxy1=8, device="cpu", dist="dot",
                                             block_size=2 ** 13)
        matcher_s = time.time() - t0
    finally:
        fast_nn.cdistMatcher = orig_matcher
    forward_queries = [n for order, n in calls if order == 1]  # tree2 (image 2's descriptors) is made second
    max_iter = 10
    final = 0 if len(forward_queries) < max_iter else None  # the loop ended because all had converged
    history = forward_queries + [final]
    trace = dict(seeds=forward_queries[0] if forward_queries else 0, iterations_run=len(forward_queries),
                 not_yet_converged_after_each_iteration=history,
                 converged_seeds=None if final is None else forward_queries[0] - final,
                 unique_pairs_after_dedup=int(len(m0)),
                 source="query sizes of mast3r.fast_nn.cdistMatcher during the official call")

    # The demo's border filter.
    H0, W0 = imgs[0].shape[-2:]
    H1, W1 = imgs[1].shape[-2:]
    v0 = (m0[:, 0] >= BORDER) & (m0[:, 0] < int(W0) - BORDER) & (m0[:, 1] >= BORDER) & (m0[:, 1] < int(H0) - BORDER)
    v1 = (m1[:, 0] >= BORDER) & (m1[:, 0] < int(W1) - BORDER) & (m1[:, 1] >= BORDER) & (m1[:, 1] < int(H1) - BORDER)
    valid = v0 & v1
    f0, f1 = m0[valid], m1[valid]
    log(f"matcher: {matcher_s:.1f} s, {len(m0)} matches, {len(f0)} after the border filter; trace {trace}")
    if len(f0) == 0:
        sys.exit("no matches: nothing to check against")
    within = None
    if shift is not None:
        gt = np.array(shift)
        within = int((np.abs(f0 - (f1 + gt)).max(axis=1) <= 8).sum())
    ref = dict(
        image_a="pair/a.png", image_b="pair/b.png", size=[SIZE, SIZE], width=SIZE, height=SIZE,
        coords="model pixel coordinates, x = column, y = row, origin top-left; a = image 1 (view1), b = image 2 (view2)",
        model=model_str, seed=0 if a.random_weights else None,
        weights=os.path.abspath(a.weights) if a.weights else "random: torch.manual_seed(0); eval(model)",
        matcher="fast_reciprocal_NNs(desc1, desc2, subsample_or_initxy1=8, device='cpu', dist='dot', block_size=2**13)",
        border_filter=f"keep if {BORDER} <= x < W-{BORDER} and {BORDER} <= y < H-{BORDER} in both images",
        input_normalisation=norm_desc,
        num_matches_raw=int(len(m0)), num_matches=int(len(f0)),
        matches=[[int(p[0]), int(p[1]), int(q[0]), int(q[1])] for p, q in zip(f0, f1)],
        order="as returned by fast_reciprocal_NNs: sorted by y_a*W + x_a ascending",
        forward_s=round(forward_s, 2), matcher_s=round(matcher_s, 3), build_s=round(build_s, 2),
        n_params=n_params, torch_version=torch.__version__, mast3r_src=src,
        matches_within_8px_of_true_shift=within,
        true_shift_b_minus_a=None if shift is None else [-shift[0], -shift[1]],
        matcher_trace=trace,
    )
    with open(os.path.join(a.out, "reference.json"), "w") as f:
        json.dump(ref, f, indent=1)
    log(f"wrote {os.path.join(a.out, 'reference.json')} (total {time.time() - t_all:.1f} s); now put mast3r.onnx "
        f"(+ its .data) there and run RAS_MAST3R_EXPORT_DIR={a.out} cargo test --release -p ras-backends "
        f"--test real_exports -- --ignored mast3r")


if __name__ == "__main__":
    main()
