#!/usr/bin/env python3
"""Records what VGGT's OWN PyTorch code outputs on test frames, so that ras's Rust backend can be
checked against an ONNX export of the same weights (made with the community exporter) on the
same files. It does not export anything:

    python3 scripts/verify_vggt_export.py --vggt-src ~/src/vggt --weights ~/models/vggt/model.pt \\
        --out models/vggt-check
    cp my-export/vggt.onnx* models/vggt-check/      # vggt.onnx (+ vggt.onnx.data)
    RAS_VGGT_EXPORT_DIR=models/vggt-check \\
        cargo test --release -p ras-backends --test real_exports -- --ignored vggt

    # no checkpoint: VGGT() with torch.manual_seed(0) (the real 1.26B architecture), plus the
    # FoV-bias adjustment below; export the SAME weights, e.g. from --save-weights
    python3 scripts/verify_vggt_export.py --vggt-src ~/src/vggt --random-weights \\
        --save-weights /tmp/vggt_random.pt --out models/vggt-check

--vggt-src is a checkout of VGGT (the directory that holds the `vggt` package); it is put first
on sys.path and its own functions are called: vggt.models.vggt.VGGT,
vggt.utils.load_fn.load_and_preprocess_images(mode="pad") and
vggt.utils.pose_enc.pose_encoding_to_extri_intri.

Frames: by default two 518x392 crops, at (0, 0) and (82, 58), of the deterministic 640x480 image
of scripts/verify_sam3_export.py. --frames takes your own (all the same size, RGB): one side 518,
the other a multiple of 14 not above 518, so that mode="pad" only pads (the script asserts that
the padded tensor holds the PNG's pixels unchanged and the padding is white).

Writes OUT/frames/frame_NNN.png and OUT/reference.json: frames, frame_size, model_input_size,
pad_top, pad_left, content_box, pose_enc, extrinsic [S][3][4], intrinsic [S][3][3] (518x518
padded-input pixels), samples_per_frame (60 pixels per frame: depth, depth_conf, world_point,
world_points_conf at model-input x, y) and meta.

--random-weights FoV adjustment: with seed 0 the camera head's field-of-view output is negative
before its ReLU, i.e. infinite focal lengths. Only camera_head.pose_branch.fc2.bias[7:9] (fov_h,
fov_w) is changed: with the aggregator output of these frames, the camera head is evaluated with
a linear FoV activation and (1 - mean over frames of fov) / 4 is added to those two entries
(the bias is added once in each of the 4 refinement iterations) until |error| < 0.02. The old
and new values are recorded in meta.

CPU only, torch.set_num_threads(os.cpu_count()); never downloads anything. Needs torch,
torchvision, numpy, pillow, huggingface_hub (imported by VGGT's model file, not used).
"""
import argparse
import json
import os
import sys
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # VGGT's model file imports huggingface_hub: no network
os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")

import numpy as np
from PIL import Image

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from verify_sam3_export import test_image  # noqa: E402  (the same deterministic 640x480 image)

SIZE = 518
CROP_W, CROP_H = 518, 392


def check_src(src):
    src = os.path.abspath(os.path.expanduser(src))
    need = ["vggt/models/vggt.py", "vggt/utils/load_fn.py", "vggt/utils/pose_enc.py", "vggt/heads/camera_head.py"]
    missing = [n for n in need if not os.path.isfile(os.path.join(src, n))]
    if missing:
        hint = ""
        if os.path.isfile(os.path.join(src, "models/vggt.py")):
            hint = f"\n  (this looks like the package itself: pass its parent, {os.path.dirname(src)})"
        sys.exit(f"--vggt-src {src} is not a VGGT checkout: missing {', '.join(missing)}{hint}")
    sys.path.insert(0, src)
    return src


def log(msg):
    print(time.strftime("%H:%M:%S"), msg, flush=True)


def write_frames(a, out_frames):
    """Returns (paths written, meta about where they came from)."""
    paths = []
    if not a.frames:
        src = test_image()
        crops = [(0, 0), (src.size[0] - CROP_W - 40, src.size[1] - CROP_H - 30)]  # (left, top) = (0,0), (82,58)
        imgs = [src.crop((l, t, l + CROP_W, t + CROP_H)) for l, t in crops]
        meta = {"crops_in_test_png": [list(c) for c in crops],
                "test_png": "scripts/verify_sam3_export.py test_image() (640x480)"}
    else:
        imgs = []
        for p in a.frames:
            im = Image.open(p)
            if im.mode not in ("RGB", "L"):
                sys.exit(f"{p}: mode {im.mode}; give 8-bit RGB frames (VGGT composites RGBA onto white)")
            imgs.append(im.convert("RGB"))
        meta = {"frames_from": [os.path.abspath(p) for p in a.frames]}
    sizes = {im.size for im in imgs}
    if len(sizes) != 1:
        sys.exit(f"all frames must have the same size, got {sorted(sizes)}")
    w, h = imgs[0].size
    ok = (max(w, h) == SIZE and min(w, h) % 14 == 0 and min(w, h) > 0)
    if not ok:
        sys.exit(f"frames are {w}x{h}: need one side {SIZE} and the other a multiple of 14 (<= {SIZE}), "
                 f"e.g. 518x392, so that load_and_preprocess_images(mode='pad') does not resize them")
    os.makedirs(out_frames, exist_ok=True)
    for i, im in enumerate(imgs):
        p = os.path.join(out_frames, f"frame_{i:03d}.png")
        im.save(p)
        paths.append(p)
    return paths, meta, (w, h)


def adjust_fov_bias(model, images, torch):
    """The FoV-bias adjustment documented in the module docstring. Returns its record."""
    rec = {}
    t0 = time.time()
    agg_list, _ = model.aggregator(images.unsqueeze(0))
    rec["aggregator_s"] = time.time() - t0
    log(f"aggregator alone (for the FoV adjustment): {rec['aggregator_s']:.1f} s")
    ch = model.camera_head
    if not hasattr(ch, "fl_act") or not hasattr(ch.pose_branch, "fc2"):
        sys.exit("this VGGT's CameraHead has no fl_act / pose_branch.fc2: cannot apply the FoV adjustment")

    def pre_act_fov():
        ch.fl_act = "linear"
        pe = ch(agg_list)[-1]
        ch.fl_act = "relu"
        return pe[0, :, 7:9]

    fov0 = pre_act_fov()
    log(f"pre-activation fov (h, w) per frame: {fov0.tolist()}")
    rec["fov_pre_activation_initial"] = fov0.tolist()
    bias = ch.pose_branch.fc2.bias
    orig = bias[7:9].clone()
    adjusted = False
    if not bool(((fov0 > 0.3) & (fov0 < 2.5)).all()):
        adjusted = True
        for it in range(8):
            fov = pre_act_fov()
            err = 1.0 - fov.mean(0)  # per (h, w)
            if float(err.abs().max()) < 0.02:
                break
            bias[7:9] += err / 4.0  # added once per refinement iteration (4 iterations)
            log(f"  iter {it}: fov {fov.tolist()} -> bias[7:9] {bias[7:9].tolist()}")
        fov = pre_act_fov()
        log(f"final pre-activation fov: {fov.tolist()}")
        if not bool(((fov > 0.3) & (fov < 2.5)).all()):
            sys.exit(f"FoV adjustment did not converge: {fov.tolist()}")
    rec["fov_bias_adjusted"] = adjusted
    rec["fov_bias_orig"] = orig.tolist()
    rec["fov_bias_new"] = bias[7:9].tolist()
    return rec


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vggt-src", required=True, help="VGGT checkout (holds the vggt package)")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--weights", help="VGGT state_dict (.pt), e.g. VGGT-1B's model.pt")
    g.add_argument("--random-weights", action="store_true",
                   help="torch.manual_seed(0) VGGT() + the FoV-bias adjustment")
    ap.add_argument("--frames", nargs="+", metavar="FILE", help="default: two crops of a built-in image")
    ap.add_argument("--out", required=True, help="output folder (frames/ + reference.json)")
    ap.add_argument("--save-weights", metavar="FILE",
                    help="also torch.save the state_dict used (after the adjustment), for the exporter")
    a = ap.parse_args()

    src = check_src(a.vggt_src)
    if a.weights and not os.path.isfile(a.weights):
        sys.exit(f"--weights {a.weights}: no such file (this script never downloads weights)")
    import torch
    torch.set_num_threads(os.cpu_count())
    try:
        from vggt.models.vggt import VGGT
        from vggt.utils.load_fn import load_and_preprocess_images
        from vggt.utils.pose_enc import pose_encoding_to_extri_intri
    except ImportError as e:
        sys.exit(f"importing VGGT from {src} failed: {e}\n  (VGGT needs torch, torchvision, numpy, pillow, "
                 f"huggingface_hub, einops...)")
    t_all = time.time()
    os.makedirs(a.out, exist_ok=True)
    frame_paths, frames_meta, (fw, fh) = write_frames(a, os.path.join(a.out, "frames"))
    log(f"{len(frame_paths)} frames {fw}x{fh} -> {os.path.join(a.out, 'frames')}")

    images = load_and_preprocess_images(frame_paths, mode="pad")
    S = len(frame_paths)
    assert tuple(images.shape) == (S, 3, SIZE, SIZE), tuple(images.shape)
    pad_top, pad_left = (SIZE - fh) // 2, (SIZE - fw) // 2
    for i, p in enumerate(frame_paths):
        arr = torch.from_numpy(np.asarray(Image.open(p).convert("RGB"), dtype=np.float32) / 255.0).permute(2, 0, 1)
        content = images[i, :, pad_top:pad_top + fh, pad_left:pad_left + fw]
        d = float((content - arr).abs().max())
        assert d < 1e-6, f"frame {i}: load_and_preprocess_images changed the pixels (max diff {d}): resized?"
        white = torch.ones_like(images[i], dtype=torch.bool)
        white[:, pad_top:pad_top + fh, pad_left:pad_left + fw] = False
        assert bool((images[i][white] == 1.0).all()), f"frame {i}: padding is not white"
    content_box = {"x0": pad_left, "y0": pad_top, "x1": pad_left + fw, "y1": pad_top + fh}
    log(f"mode='pad': no resize, pad_top {pad_top}, pad_left {pad_left}, content box {content_box}")

    t0 = time.time()
    if a.random_weights:
        torch.manual_seed(0)
    model = VGGT()  # img_size=518, patch_size=14, embed_dim=1024
    meta = {"seed": 0 if a.random_weights else None}
    if a.weights:
        sd = torch.load(a.weights, map_location="cpu")
        if isinstance(sd, dict) and "model" in sd and not any(k.startswith("aggregator.") for k in sd):
            sd = sd["model"]
        model.load_state_dict(sd)
        del sd
        meta["weights"] = os.path.abspath(a.weights)
    else:
        meta["weights"] = "random: torch.manual_seed(0); VGGT(); FoV-bias adjustment"
    model = model.eval().float()
    build_s = time.time() - t0
    n_params = sum(p.numel() for p in model.parameters())
    log(f"model built{' and loaded' if a.weights else ''} in {build_s:.1f} s, {n_params:,} parameters")
    bad = [n for n, p in list(model.named_parameters()) + list(model.named_buffers())
           if p.is_floating_point() and not torch.isfinite(p).all()]
    if bad:
        sys.exit(f"non-finite parameters/buffers: {bad[:10]}")

    with torch.no_grad():
        if a.random_weights:
            meta.update(adjust_fov_bias(model, images, torch))
        if a.save_weights:
            t0 = time.time()
            torch.save(model.state_dict(), a.save_weights)
            log(f"saved the state_dict to {a.save_weights} ({time.time() - t0:.1f} s)")
        t0 = time.time()
        pred = model(images)
        forward_s = time.time() - t0
    log(f"forward ({S} frames): {forward_s:.1f} s")
    for k, v in pred.items():
        if torch.is_tensor(v) and not bool(torch.isfinite(v).all()):
            sys.exit(f"VGGT output {k} is not finite")
    extrinsic, intrinsic = pose_encoding_to_extri_intri(pred["pose_enc"], images.shape[-2:])
    pose_enc = pred["pose_enc"][0].numpy()
    depth = pred["depth"][0, ..., 0].numpy()
    depth_conf = pred["depth_conf"][0].numpy()
    world_points = pred["world_points"][0].numpy()
    world_points_conf = pred["world_points_conf"][0].numpy()

    xs = [int(round(x)) for x in np.linspace(pad_left + 4, pad_left + fw - 5, 10)]
    ys = [int(round(y)) for y in np.linspace(pad_top + 4, pad_top + fh - 5, 6)]
    per_frame = []
    for i in range(S):
        samples = [dict(x=x, y=y,
                        depth=float(depth[i, y, x]),
                        depth_conf=float(depth_conf[i, y, x]),
                        world_point=[float(c) for c in world_points[i, y, x]],
                        world_points_conf=float(world_points_conf[i, y, x]))
                   for y in ys for x in xs]
        per_frame.append(dict(file=os.path.basename(frame_paths[i]), samples=samples))
    meta.update(forward_s=forward_s, build_s=build_s, n_params=n_params, torch_version=torch.__version__,
                vggt_src=src, **frames_meta)
    ref = dict(
        frames=[os.path.basename(p) for p in frame_paths],
        frame_size={"width": fw, "height": fh},
        model_input_size={"width": SIZE, "height": SIZE},
        pad_top=pad_top, pad_left=pad_left,
        content_box=content_box,
        pose_enc=pose_enc.tolist(),
        extrinsic=extrinsic[0].numpy().tolist(),
        intrinsic=intrinsic[0].numpy().tolist(),
        samples_per_frame=per_frame,
        meta=meta,
    )
    with open(os.path.join(a.out, "reference.json"), "w") as f:
        json.dump(ref, f, indent=1)
    log(f"pose_enc {ref['pose_enc']}")
    log(f"intrinsic {ref['intrinsic']}")
    log(f"wrote {os.path.join(a.out, 'reference.json')} (total {time.time() - t_all:.1f} s); now put vggt.onnx "
        f"(+ its .data) there and run RAS_VGGT_EXPORT_DIR={a.out} cargo test --release -p ras-backends "
        f"--test real_exports -- --ignored vggt")


if __name__ == "__main__":
    main()
