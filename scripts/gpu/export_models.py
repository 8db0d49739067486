#!/usr/bin/env python3
"""Exports VGGT and MASt3R, built from their own source code with seeded random weights (or a
local checkpoint), to the ONNX layouts ras's `vggt-onnx` and `mast3r-onnx` backends read, in
fp32 and/or fp16, with static shapes sized for a video's frames:

    python3 scripts/gpu/export_models.py vggt --vggt-src SRC --frames 16 --height 392 --width 518 \\
        --dtype fp32 --out models/vggt-s16-fp32.onnx
    python3 scripts/gpu/export_models.py mast3r --mast3r-src SRC --height 384 --width 512 \\
        --dtype fp16 --out models/mast3r-fp16.onnx

WHY static shapes: VGGT's own code is full of Python-int shape arithmetic (position caches keyed
by (h, w), a DPT head that loops over frame chunks), which a tracing exporter bakes in, so a
"dynamic" export silently computes for the example size only. A static export is what the graph
really supports, and it also lets ONNX Runtime's CUDA provider (and TensorRT) pick kernels once.
ras pads nothing in the frame axis: with a static frame count it moves the last chunk back so that
every chunk holds exactly that many frames (crates/ras-backends/src/vggt_onnx.rs).

VGGT: torch.manual_seed(0); VGGT(); plus the FoV-bias adjustment of scripts/verify_vggt_export.py
(with random weights the camera head's field of view is negative before its ReLU, i.e. infinite
focal lengths); the adjustment runs on the export's own example frames. The exported function is
VGGT.forward's camera / depth / point path, calling the model's own aggregator and heads (the DPT
heads over all frames at once, which VGGT.forward does when frames_chunk_size >= S), outputs
`pose_enc` [S,9], `depth_map` [S,H,W], `depth_confidence` [S,H,W], `point_map` [S,H,W,3],
`point_confidence` [S,H,W].

MASt3R: torch.manual_seed(0) and the released 512 configuration (MODEL_STR of
scripts/verify_mast3r_export.py); the model's own forward on two views whose `true_shape` is the
static size; outputs `desc1`, `desc2` [1,H,W,24] (unit descriptors, MASt3R's head).

fp16: the model is cast with .half() before export (inputs and outputs f16; ras converts both).
Files over 2 GB are saved as NAME.onnx + NAME.onnx.data. Written to a temporary folder next to
--out and renamed when complete. Prints one `EXPORTED name seconds bytes` line at the end.
Needs torch, onnx, numpy, pillow (+ what the models import); runs on CPU or CUDA (--device: where
the PyTorch check forward and the export's trace run; tracing VGGT's 16 frames on a CPU takes many
minutes, and PyTorch's CPU kernels lack several fp16 ops). RAS_EXPORT_THREADS sets torch's thread
count (default: all cores), for running several exports at once.
"""
import argparse
import os
import shutil
import sys
import tempfile
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")
# scripts/verify_*_export.py (imported for their helpers) hide the GPU with a setdefault of
# CUDA_VISIBLE_DEVICES=""; pin it first so that --device cuda sees the card.
os.environ.setdefault("CUDA_VISIBLE_DEVICES", "0")

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # scripts/, for the verify_* helpers

OPSET = 18


def log(msg):
    print(time.strftime("%H:%M:%S"), msg, flush=True)


def fix_mixed_einsum(m):
    """Casts the non-double operands of Einsum nodes that mix double with float/half to double.

    VGGT's DPT head builds its sin/cos position embedding as einsum(float32 positions, float64
    frequencies), which PyTorch promotes to float64; exporters write the Einsum without the
    promotion, and ONNX Runtime then refuses the file ("Einsum bound to different types"). This
    adds the Cast that PyTorch's promotion implies; the result is computed as PyTorch does."""
    import onnx
    from onnx import TensorProto, helper

    inf = onnx.shape_inference.infer_shapes(m)
    types = {v.name: v.type.tensor_type.elem_type
             for v in list(inf.graph.value_info) + list(inf.graph.input) + list(inf.graph.output)}
    types.update({t.name: t.data_type for t in m.graph.initializer})
    for n in m.graph.node:
        if n.op_type == "Constant" and n.attribute and n.attribute[0].name == "value":
            types[n.output[0]] = n.attribute[0].t.data_type
    nodes, fixed = [], 0
    for n in m.graph.node:
        if n.op_type == "Einsum":
            ts = [types.get(i) for i in n.input]
            if TensorProto.DOUBLE in ts and any(t in (TensorProto.FLOAT, TensorProto.FLOAT16) for t in ts):
                for k, i in enumerate(list(n.input)):
                    if types.get(i) in (TensorProto.FLOAT, TensorProto.FLOAT16):
                        c = f"{i}__as_double_{fixed}"
                        nodes.append(helper.make_node("Cast", [i], [c], to=TensorProto.DOUBLE))
                        n.input[k] = c
                        fixed += 1
        nodes.append(n)
    if fixed:
        m.graph.ClearField("node")
        m.graph.node.extend(nodes)
    return fixed


def save_consolidated(tmp_path, final_path):
    """Re-saves a (possibly multi-file) export as NAME.onnx (+ NAME.onnx.data when large)."""
    import onnx

    m = onnx.load(tmp_path, load_external_data=False)
    n_fixed = fix_mixed_einsum(m)
    if n_fixed:
        log(f"cast {n_fixed} Einsum operand(s) to double (PyTorch's float64 promotion)")
    onnx.load_external_data_for_model(m, os.path.dirname(tmp_path))
    size = sum(t.ByteSize() for t in m.graph.initializer)
    out_dir = os.path.dirname(os.path.abspath(final_path))
    stage = tempfile.mkdtemp(dir=out_dir, prefix=".stage_")
    staged = os.path.join(stage, os.path.basename(final_path))
    if size > 1_800_000_000:
        data_name = os.path.basename(final_path) + ".data"
        onnx.save_model(m, staged, save_as_external_data=True, all_tensors_to_one_file=True,
                        location=data_name, size_threshold=1024)
    else:
        onnx.save_model(m, staged)
    del m
    onnx.checker.check_model(staged)
    for f in os.listdir(stage):
        os.replace(os.path.join(stage, f), os.path.join(out_dir, f))
    shutil.rmtree(stage)


def exportable_ops():
    """Ops without an ONNX (opset 18) form in the TorchScript exporter, replaced while
    exporting by equal computations:
      * torch.cartesian_prod (VGGT's and CroCo's patch position grids): the same pairs from
        meshgrid(indexing="ij") + stack;
      * torch.expm1 (VGGT's inverse-log point activation): exp(x) - 1 (equal up to float rounding
        near 0, where the point map's scale is ~1e-7 of a unit either way);
      * antialiased F.interpolate (DINOv2's position-embedding resize in VGGT): with static
        shapes its input is a parameter, so the result is a constant; it is computed by PyTorch
        itself and enters the graph as that constant (bit-equal to PyTorch's)."""
    import torch
    import torch.nn.functional as F

    def cartesian_prod(*ts):
        if len(ts) == 1:
            return ts[0]
        g = torch.meshgrid(*ts, indexing="ij")
        return torch.stack([x.reshape(-1) for x in g], dim=-1)

    orig = F.interpolate

    def interpolate(x, *a, **k):
        if k.get("antialias"):
            with torch.no_grad():
                r = orig(x, *a, **k)
            return torch.from_numpy(r.detach().cpu().float().numpy().copy()).to(r.device, r.dtype)
        return orig(x, *a, **k)

    exp = torch.exp

    def expm1(x, *a, **k):
        return exp(x, *a, **k) - 1

    torch.cartesian_prod = cartesian_prod
    torch.expm1 = expm1
    F.interpolate = interpolate


SHAPE_CACHES = ("position_cache", "frequency_cache", "cache_positions")


def clear_shape_caches(module):
    """Empties the models' per-size position caches (VGGT's PositionGetter and RoPE, CroCo's
    PositionGetter). They hold tensors made by the first forward: a tracer would bake them in as
    constants of that forward's device and bypass the op replacements of exportable_ops()."""
    n = 0
    for mod in module.modules():
        for attr in SHAPE_CACHES:
            c = getattr(mod, attr, None)
            if isinstance(c, dict):
                n += len(c)
                c.clear()
    return n


def export(module, args, out, input_names, output_names):
    import torch

    exportable_ops()
    clear_shape_caches(module)

    out_dir = os.path.dirname(os.path.abspath(out))
    os.makedirs(out_dir, exist_ok=True)
    tmpdir = tempfile.mkdtemp(dir=out_dir, prefix=".tmp_export_")
    tmp = os.path.join(tmpdir, "model.onnx")
    t0 = time.time()
    with torch.no_grad():
        try:
            torch.onnx.export(module, args, tmp, input_names=input_names, output_names=output_names,
                              opset_version=OPSET, do_constant_folding=True, dynamo=False)
            how = "torchscript"
        except Exception as e:  # the TorchScript exporter may be gone or refuse: try dynamo
            log(f"TorchScript export failed ({type(e).__name__}: {str(e)[:300]}); trying dynamo")
            shutil.rmtree(tmpdir)
            os.makedirs(tmpdir)
            prog = torch.onnx.export(module, args, input_names=input_names, output_names=output_names,
                                     opset_version=OPSET, dynamo=True, external_data=True)
            prog.save(tmp, external_data=True)
            how = "dynamo"
    log(f"torch.onnx.export ({how}) {time.time() - t0:.1f} s")
    t1 = time.time()
    save_consolidated(tmp, out)
    shutil.rmtree(tmpdir)
    n = os.path.getsize(out) + (os.path.getsize(out + ".data") if os.path.exists(out + ".data") else 0)
    log(f"saved {out} ({n / 1e9:.2f} GB) in {time.time() - t1:.1f} s")
    print(f"EXPORTED {os.path.basename(out)} {time.time() - t0:.1f} {n}", flush=True)


def example_frames(s, h, w):
    """Deterministic frames: crops of scripts/verify_sam3_export.py's 640x480 test image, shifted
    per frame, resized to w x h, in [0, 1]."""
    import numpy as np
    import torch
    from PIL import Image
    from verify_sam3_export import test_image

    src = test_image()
    frames = []
    for i in range(s):
        dx, dy = (i * 7) % 64, (i * 5) % 48
        im = src.crop((dx, dy, dx + 576, dy + 432)).resize((w, h), Image.BICUBIC)
        frames.append(torch.from_numpy(np.asarray(im, dtype=np.float32) / 255.0).permute(2, 0, 1))
    return torch.stack(frames)


def vggt(a):
    import torch

    sys.path.insert(0, os.path.abspath(a.vggt_src))
    from vggt.models.vggt import VGGT
    from verify_vggt_export import adjust_fov_bias

    class Wrapper(torch.nn.Module):
        """VGGT.forward's camera/depth/point path with the batch axis removed."""

        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, images):
            x = images.unsqueeze(0)
            tokens, psi = self.m.aggregator(x)
            s = x.shape[1]
            pose_enc = self.m.camera_head(tokens)[-1]
            depth, depth_conf = self.m.depth_head(tokens, images=x, patch_start_idx=psi, frames_chunk_size=s)
            pts, pts_conf = self.m.point_head(tokens, images=x, patch_start_idx=psi, frames_chunk_size=s)
            return pose_enc[0], depth[0, ..., 0], depth_conf[0], pts[0], pts_conf[0]

    dev = torch.device(a.device)
    t0 = time.time()
    torch.manual_seed(0)
    model = VGGT(enable_track=False)
    if a.weights:
        sd = torch.load(a.weights, map_location="cpu")
        sd = sd.get("model", sd) if isinstance(sd, dict) else sd
        model.load_state_dict(sd, strict=False)
    model = model.eval().float().to(dev)
    log(f"VGGT built in {time.time() - t0:.1f} s, {sum(p.numel() for p in model.parameters()):,} parameters")
    images = example_frames(a.frames, a.height, a.width).to(dev)
    with torch.no_grad():
        if not a.weights:
            rec = adjust_fov_bias(model, images, torch)
            log(f"FoV bias: {rec['fov_bias_orig']} -> {rec['fov_bias_new']}")
    w = Wrapper(model).eval()
    if a.dtype == "fp16":
        w = w.half()
        images = images.half()
    with torch.no_grad():
        t1 = time.time()
        outs = w(images)
        if dev.type == "cuda":
            torch.cuda.synchronize()
        log(f"PyTorch forward ({a.frames} frames, {a.dtype}, {a.device}): {time.time() - t1:.2f} s; "
            f"finite: {[bool(torch.isfinite(o).all()) for o in outs]}")
    export(w, (images,), a.out, ["images"],
           ["pose_enc", "depth_map", "depth_confidence", "point_map", "point_confidence"])


def mast3r(a):
    import torch

    src = os.path.abspath(a.mast3r_src)
    sys.path.insert(0, src)
    import verify_mast3r_export as vm
    from mast3r.model import AsymmetricMASt3R  # noqa: F401  (eval'ed in MODEL_STR)

    class Wrapper(torch.nn.Module):
        def __init__(self, m, h, w):
            super().__init__()
            self.m = m
            self.h, self.w = h, w

        def forward(self, img1, img2):
            ts = torch.tensor([[self.h, self.w]], dtype=torch.int64)
            r1, r2 = self.m({"img": img1, "true_shape": ts, "idx": 0, "instance": "0"},
                            {"img": img2, "true_shape": ts, "idx": 1, "instance": "1"})
            return r1["desc"], r2["desc"]

    t0 = time.time()
    torch.manual_seed(0)
    g = dict(vars(vm))
    g["AsymmetricMASt3R"] = AsymmetricMASt3R
    model = eval(vm.MODEL_STR, g)
    if a.weights:
        ck = torch.load(a.weights, map_location="cpu", weights_only=False)
        model.load_state_dict(ck["model"], strict=False)
    model = model.eval().float()
    log(f"MASt3R built in {time.time() - t0:.1f} s, {sum(p.numel() for p in model.parameters()):,} parameters")
    fr = example_frames(2, a.height, a.width) * 2.0 - 1.0  # ImgNorm: (x - 0.5) / 0.5
    img1, img2 = fr[0:1], fr[1:2]
    w = Wrapper(model, a.height, a.width).eval()
    if a.dtype == "fp16":
        w, img1, img2 = w.half(), img1.half(), img2.half()
    w, img1, img2 = w.to(a.device), img1.to(a.device), img2.to(a.device)
    with torch.no_grad():
        t1 = time.time()
        d1, d2 = w(img1, img2)
        if a.device != "cpu":
            torch.cuda.synchronize()
        log(f"PyTorch forward ({a.dtype}, {a.device}): {time.time() - t1:.2f} s, desc {tuple(d1.shape)}, "
            f"finite {bool(torch.isfinite(d1).all() and torch.isfinite(d2).all())}")
    export(w, (img1, img2), a.out, ["img1", "img2"], ["desc1", "desc2"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="model", required=True)
    v = sub.add_parser("vggt")
    v.add_argument("--vggt-src", required=True, help="folder holding the `vggt` package")
    v.add_argument("--frames", type=int, default=16)
    v.add_argument("--height", type=int, default=392)
    v.add_argument("--width", type=int, default=518)
    m = sub.add_parser("mast3r")
    m.add_argument("--mast3r-src", required=True, help="MASt3R checkout with dust3r/ and dust3r/croco/")
    m.add_argument("--height", type=int, default=384)
    m.add_argument("--width", type=int, default=512)
    for p in (v, m):
        p.add_argument("--weights", help="local checkpoint (default: seeded random weights)")
        p.add_argument("--dtype", choices=["fp32", "fp16"], default="fp32")
        p.add_argument("--device", default="cpu", help="where the PyTorch check forward and the trace run (cpu, cuda)")
        p.add_argument("--out", required=True)
    a = ap.parse_args()
    if a.weights and not os.path.isfile(a.weights):
        sys.exit(f"--weights {a.weights}: no such file (nothing is ever downloaded)")
    import torch

    torch.set_num_threads(int(os.environ.get("RAS_EXPORT_THREADS", os.cpu_count())))
    log(f"torch {torch.__version__}, cuda {torch.cuda.is_available()}")
    {"vggt": vggt, "mast3r": mast3r}[a.model](a)


if __name__ == "__main__":
    main()
