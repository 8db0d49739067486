#!/usr/bin/env python3
"""Export SAM3's image path (the `sam3` package's image model) to the three-file ONNX layout that
ras's `sam3-onnx` backend reads:

  sam3_image_encoder.onnx     image uint8 [3,1008,1008] -> vision_pos_enc_0..2, backbone_fpn_0..2
  sam3_language_encoder.onnx  tokens int64 [1,32]       -> text_attention_mask, text_memory, text_embeds
  sam3_decoder.onnx           original_height/width, vision_pos_enc_2, backbone_fpn_0..2, language_mask,
                              language_features, box_coords, box_labels, box_masks -> boxes, scores, masks

Usage (weights stay local; nothing is downloaded):

    pip install torch torchvision onnx sam3==0.1.4 psutil
    python3 scripts/export_sam3_onnx.py --checkpoint /path/to/sam3.pt \
        --bpe /path/to/bpe_simple_vocab_16e6.txt.gz --out models/sam3-onnx
    cp /path/to/bpe_simple_vocab_16e6.txt.gz models/sam3-onnx/

`--random-weights` instead of `--checkpoint` exports the same architecture untrained; that is how
the project checks the backend against the real graph (scripts/verify_sam3_export.py, then the
ignored tests in crates/ras-backends/tests/real_exports.rs). The sam3 0.1.4 wheel does not ship CLIP's
merges file; the `open_clip_torch` wheel has a byte-identical copy.

Patches applied here (monkeypatching only; the installed package is untouched):
  * sam3 0.1.4 hard-codes device="cuda" in a few constructors: rewritten to the CPU while building.
  * Tensor.pin_memory is made a no-op (no CUDA needed to export).
  * The ViT's 2-D RoPE uses complex tensors, which ONNX cannot represent: replaced by an equivalent
    real cos/sin version (checked against the original at export time).
  * nn.MultiheadAttention's fused fast path (not exportable) is disabled.
  * concat_padded_sequences' slice assignment on an empty tensor crashes torch's ONNX shape
    inference: replaced by an equivalent torch.cat version (checked at export time).
  * The processor's confidence threshold is baked into the decoder: --score-threshold (default 0.5;
    ras applies its own `score_threshold` on top).
Known property of the result: the decoder's boxes are pixels of the export-time size (640x480),
because the tracer freezes the box scaling; masks follow original_height/width. ras therefore
takes pixel boxes from the masks' extent.
"""
import argparse
import faulthandler
import os
import resource
import sys
import time

import torch
import torch.nn as nn
from torch.overrides import TorchFunctionMode

OPSET = 18


def log(*a):
    print(f"[{time.strftime('%H:%M:%S')}]", *a, flush=True)


def peak_rss_gib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


# ----------------------------------------------------------------------------- patches
class _CudaToCpu(TorchFunctionMode):
    """Redirect any device='cuda' keyword to the CPU while the model is constructed."""

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = dict(kwargs or {})
        dev = kwargs.get("device")
        if dev is not None and str(dev).startswith("cuda"):
            kwargs["device"] = "cpu"
        return func(*args, **kwargs)


def _rope_real(self, q, k):
    """Real-valued equivalent of sam3.model.vitdet.apply_rotary_enc.

    The original views the last dim as (C/2) complex pairs (x[2i], x[2i+1]) and multiplies by
    freqs_cis = cos + i*sin; here: (a*cos - b*sin, a*sin + b*cos), re-interleaved.
    """
    if not self.use_rope:
        return q, k
    cos, sin = self.rope_cos, self.rope_sin  # [L, C/2]

    def rot(x):
        xf = x.float().reshape(*x.shape[:-1], -1, 2)
        a, b = xf[..., 0], xf[..., 1]
        out = torch.stack((a * cos - b * sin, a * sin + b * cos), dim=-1).flatten(3)
        return out.type_as(x)

    qo = rot(q)
    ko = rot(k) if k.shape[-2] != 0 else k
    return qo, ko


def patch_rope(model, check=True):
    from sam3.model import vitdet

    mods = [m for m in model.modules() if isinstance(m, vitdet.Attention) and m.use_rope]
    if check and mods:
        # numerical check of the replacement against the original complex implementation
        m = mods[0]
        L = m.freqs_cis.shape[0]
        g = torch.Generator().manual_seed(123)
        q = torch.randn(1, m.num_heads, L, m.head_dim, generator=g)
        k = torch.randn(1, m.num_heads, L, m.head_dim, generator=g)
        ref_q, ref_k = vitdet.apply_rotary_enc(q, k, freqs_cis=m.freqs_cis)
    for m in mods:
        fc = m._buffers.pop("freqs_cis")
        m.register_buffer("rope_cos", fc.real.float().contiguous(), persistent=False)
        m.register_buffer("rope_sin", fc.imag.float().contiguous(), persistent=False)
        m.freqs_cis = None
    vitdet.Attention._apply_rope = _rope_real
    if check and mods:
        new_q, new_k = mods[0]._apply_rope(q, k)
        err = max((new_q - ref_q).abs().max().item(), (new_k - ref_k).abs().max().item())
        log(f"RoPE patch: {len(mods)} attention modules; max |real - complex| = {err:.3e}")
        assert err < 1e-5
    return len(mods)


def _concat_padded_sequences_cat(seq1, mask1, seq2, mask2, return_index: bool = False):
    """Same result as sam3.model.geometry_encoders.concat_padded_sequences, but builds the
    zero-padded buffer with torch.cat instead of `buf[:seq1_length] = seq1`. With an empty seq1
    (the dummy prompt has 0 points) that slice assignment becomes an ONNX index_put on a
    0-element tensor, which crashes torch's ONNX shape inference with SIGFPE (integer division by
    zero in ComputeShapeFromReshape)."""
    seq1_length, batch_size, hidden_size = seq1.shape
    seq2_length = seq2.shape[0]
    actual_seq1_lengths = (~mask1).sum(dim=-1)
    actual_seq2_lengths = (~mask2).sum(dim=-1)
    final_lengths = actual_seq1_lengths + actual_seq2_lengths
    max_length = seq1_length + seq2_length
    concatenated_mask = (
        torch.arange(max_length, device=seq2.device)[None].repeat(batch_size, 1)
        >= final_lengths[:, None]
    )
    pad = torch.zeros((seq2_length, batch_size, hidden_size), device=seq2.device, dtype=seq2.dtype)
    concatenated_sequence = torch.cat([seq1.to(seq2.dtype), pad], dim=0)
    index = torch.arange(seq2_length, device=seq2.device)[:, None].repeat(1, batch_size)
    index = index + actual_seq1_lengths[None]
    concatenated_sequence = concatenated_sequence.scatter(
        0, index[:, :, None].expand(-1, -1, hidden_size), seq2
    )
    if return_index:
        return concatenated_sequence, concatenated_mask, index
    return concatenated_sequence, concatenated_mask


def patch_concat():
    from sam3.model import geometry_encoders as ge

    # equivalence check against the original on a small right-padded example
    g = torch.Generator().manual_seed(7)
    for l1, l2 in ((0, 1), (2, 1), (3, 2)):
        s1, s2 = torch.randn(l1, 2, 5, generator=g), torch.randn(l2, 2, 5, generator=g)
        m1 = torch.arange(l1)[None].repeat(2, 1) >= torch.tensor([[l1], [max(l1 - 1, 0)]])
        m2 = torch.zeros(2, l2, dtype=torch.bool)
        a = ge.concat_padded_sequences(s1, m1, s2, m2, return_index=True)
        b = _concat_padded_sequences_cat(s1, m1, s2, m2, return_index=True)
        assert all(torch.equal(x, y) for x, y in zip(a, b)), (l1, l2)
    ge.concat_padded_sequences = _concat_padded_sequences_cat
    log("concat_padded_sequences patched (torch.cat variant; equal to original on test cases)")


def init_uninitialized(model):
    """sam3 0.1.4 creates TextTransformer.positional_embedding and .text_projection with
    torch.empty and never initialises them (a checkpoint always overwrites them). With random
    weights that is uninitialised memory (NaN/garbage), so give them CLIP-style deterministic inits."""
    enc = model.backbone.language_backbone.encoder
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        enc.positional_embedding.copy_(torch.randn(enc.positional_embedding.shape, generator=g) * 0.01)
        if getattr(enc, "text_projection", None) is not None and isinstance(enc.text_projection, nn.Parameter):
            tp = enc.text_projection
            tp.copy_(torch.randn(tp.shape, generator=g) * enc.width**-0.5)
    bad = [n for n, t in model.named_parameters()
           if t.is_floating_point() and not torch.isfinite(t).all()]
    assert not bad, f"non-finite params/buffers: {bad}"


def build(bpe_path, checkpoint=None, patch=True):
    """Build the SAM3 image model on CPU from a local checkpoint (or random weights); no hub."""
    import sam3.model_builder as mb

    def _no_download(*a, **k):
        raise RuntimeError("ras never downloads weights: pass --checkpoint with a local file")

    mb.download_ckpt_from_hf = _no_download
    torch.Tensor.pin_memory = lambda self, *a, **k: self
    torch.backends.mha.set_fastpath_enabled(False)
    torch.manual_seed(0)
    t0 = time.time()
    with _CudaToCpu():
        model = mb.build_sam3_image_model(
            bpe_path=bpe_path,
            device="cpu",
            eval_mode=True,
            checkpoint_path=checkpoint,
            load_from_HF=False,
            enable_segmentation=True,
            enable_inst_interactivity=False,
            compile=False,
        )
    model = model.cpu().eval()
    if checkpoint is None:
        init_uninitialized(model)
    n = sum(p.numel() for p in model.parameters())
    log(f"built model in {time.time() - t0:.1f}s, {n / 1e6:.1f}M params, peak RSS {peak_rss_gib():.2f} GiB")
    if patch:
        patch_rope(model)
        patch_concat()
    return model


def make_processor(model, threshold):
    from sam3.model.sam3_image_processor import Sam3Processor

    return Sam3Processor(model, resolution=1008, device="cpu", confidence_threshold=threshold)


# ----------------------------------------------------------------------------- wrappers
class ImageEncoderWrapper(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.backbone = model.backbone

    def forward(self, image):  # uint8 [3,1008,1008]
        x = image.to(torch.float32) / 255.0  # ToDtype(float32, scale=True)
        x = (x - 0.5) / 0.5  # Normalize(mean=0.5, std=0.5)
        x = x.unsqueeze(0)
        out = self.backbone._forward_image_no_act_ckpt(x)
        del out["vision_features"], out["sam2_backbone_out"]
        return (*out["vision_pos_enc"], *out["backbone_fpn"])


class LanguageEncoderWrapper(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.language_backbone = model.backbone.language_backbone

    def forward(self, tokens):  # int64 [1,32]
        lb = self.language_backbone
        text_attention_mask = (tokens != 0).ne(1)  # True where padding
        inputs_embeds = lb.encoder.token_embedding(tokens)
        _, text_memory = lb.encoder(tokens)
        text_memory = text_memory.transpose(0, 1)
        text_memory_resized = lb.resizer(text_memory)
        return text_attention_mask, text_memory_resized, inputs_embeds.transpose(0, 1)


class DecoderWrapper(nn.Module):
    def __init__(self, model, processor):
        super().__init__()
        self.model = model
        self.processor = processor

    def forward(
        self,
        original_height,
        original_width,
        vision_pos_enc_0,
        vision_pos_enc_1,
        vision_pos_enc_2,
        backbone_fpn_0,
        backbone_fpn_1,
        backbone_fpn_2,
        language_mask,
        language_features,
        language_embeds,
        box_coords,
        box_labels,
        box_masks,
    ):
        prompt = self.model._get_dummy_prompt()
        prompt.box_embeddings = box_coords
        prompt.box_labels = box_labels
        prompt.box_mask = box_masks
        state = {
            "original_height": original_height,
            "original_width": original_width,
            "backbone_out": {
                "vision_pos_enc": [vision_pos_enc_0, vision_pos_enc_1, vision_pos_enc_2],
                "backbone_fpn": [backbone_fpn_0, backbone_fpn_1, backbone_fpn_2],
                "language_mask": language_mask,
                "language_features": language_features,
                "language_embeds": language_embeds,
            },
            "geometric_prompt": prompt,
        }
        state = self.processor._forward_grounding(state)
        return state["boxes"], state["scores"], state["masks"]


# ----------------------------------------------------------------------------- export helpers
def consolidate(tmp_path, final_path):
    """Re-save as <name>.onnx + <name>.onnx.data (one sidecar file)."""
    import onnx

    m = onnx.load(tmp_path, load_external_data=True)
    data_name = os.path.basename(final_path) + ".data"
    for p in (final_path, os.path.join(os.path.dirname(final_path), data_name)):
        if os.path.exists(p):
            os.remove(p)
    onnx.save_model(
        m,
        final_path,
        save_as_external_data=True,
        all_tensors_to_one_file=True,
        location=data_name,
        size_threshold=1024,
    )
    onnx.checker.check_model(final_path)


def do_export(module, args, path, input_names, output_names, dynamic_axes=None):
    import shutil
    import tempfile

    tmpdir = tempfile.mkdtemp(dir=os.path.dirname(path), prefix=".tmp_export_")
    tmp_path = os.path.join(tmpdir, "model.onnx")
    t0 = time.time()
    with torch.no_grad():
        torch.onnx.export(
            module,
            args,
            tmp_path,
            input_names=input_names,
            output_names=output_names,
            dynamic_axes=dynamic_axes,
            opset_version=OPSET,
            do_constant_folding=True,
            dynamo=False,
        )
    t1 = time.time()
    log(f"torch.onnx.export -> {path}: {t1 - t0:.1f}s, peak RSS {peak_rss_gib():.2f} GiB")
    consolidate(tmp_path, path)
    shutil.rmtree(tmpdir)
    log(f"consolidated+checked in {time.time() - t1:.1f}s")


def example_inputs(model):
    """Run the real encoders on a random image / token row to get decoder example inputs."""
    g = torch.Generator().manual_seed(0)
    image = torch.randint(0, 256, (3, 1008, 1008), dtype=torch.uint8, generator=g)
    tokens = model.backbone.language_backbone.tokenizer(["chair"], context_length=32)
    with torch.no_grad():
        enc = ImageEncoderWrapper(model)(image)
        lang = LanguageEncoderWrapper(model)(tokens)
    return image, tokens, enc, lang


def main():
    faulthandler.enable()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    w = ap.add_mutually_exclusive_group(required=True)
    w.add_argument("--checkpoint", help="local SAM3 checkpoint (sam3.pt)")
    w.add_argument("--random-weights", action="store_true", help="untrained weights (graph checks only)")
    ap.add_argument("--bpe", required=True, help="CLIP's bpe_simple_vocab_16e6.txt.gz")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--score-threshold", type=float, default=0.5, help="baked into the decoder")
    ap.add_argument("--part", choices=["encoder", "language", "decoder", "all"], default="all")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    log(f"torch {torch.__version__}, threads {torch.get_num_threads()}")
    model = build(a.bpe, a.checkpoint)
    parts = ["encoder", "language", "decoder"] if a.part == "all" else [a.part]

    if "encoder" in parts:
        image = torch.zeros(3, 1008, 1008, dtype=torch.uint8)
        do_export(
            ImageEncoderWrapper(model).eval(),
            (image,),
            os.path.join(a.out, "sam3_image_encoder.onnx"),
            ["image"],
            [f"vision_pos_enc_{i}" for i in range(3)] + [f"backbone_fpn_{i}" for i in range(3)],
        )
    if "language" in parts:
        tokens = model.backbone.language_backbone.tokenizer(["chair"], context_length=32)
        do_export(
            LanguageEncoderWrapper(model).eval(),
            (tokens,),
            os.path.join(a.out, "sam3_language_encoder.onnx"),
            ["tokens"],
            ["text_attention_mask", "text_memory", "text_embeds"],
        )
    if "decoder" in parts:
        t0 = time.time()
        _, _, enc, lang = example_inputs(model)
        log(f"example decoder inputs computed in {time.time() - t0:.1f}s")
        proc = make_processor(model, a.score_threshold)
        args = (
            torch.tensor(480, dtype=torch.int64),
            torch.tensor(640, dtype=torch.int64),
            *enc,
            *lang,
            torch.zeros(1, 1, 4, dtype=torch.float32),
            torch.ones(1, 1, dtype=torch.int64),
            torch.ones(1, 1, dtype=torch.bool),
        )
        names = (
            ["original_height", "original_width"]
            + [f"vision_pos_enc_{i}" for i in range(3)]
            + [f"backbone_fpn_{i}" for i in range(3)]
            + ["language_mask", "language_features", "language_embeds"]
            + ["box_coords", "box_labels", "box_masks"]
        )
        do_export(
            DecoderWrapper(model, proc).eval(),
            args,
            os.path.join(a.out, "sam3_decoder.onnx"),
            names,
            ["boxes", "scores", "masks"],
        )
    log(f"done; peak RSS {peak_rss_gib():.2f} GiB")


if __name__ == "__main__":
    main()
