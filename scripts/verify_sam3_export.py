#!/usr/bin/env python3
"""Records ONNX Runtime's own outputs (from Python) for a SAM3 export, so that ras's Rust
backend can be checked against them on the same files:

    python3 scripts/verify_sam3_export.py --dir models/sam3-onnx --bpe models/sam3-onnx/bpe_simple_vocab_16e6.txt.gz
    RAS_SAM3_EXPORT_DIR=models/sam3-onnx RAS_CLIP_BPE=models/sam3-onnx/bpe_simple_vocab_16e6.txt.gz \\
        cargo test --release -p ras-backends --test real_exports -- --ignored

    # the `transformers` layout (vision-encoder / text-encoder / geo-encoder-mask-decoder + tokenizer.json)
    python3 scripts/verify_sam3_export.py --dir models/sam3-hf --layout transformers
    RAS_SAM3_HF_EXPORT_DIR=models/sam3-hf cargo test --release -p ras-backends --test real_exports -- --ignored

Writes DIR/test.png (a deterministic 640x480 image) and DIR/reference.json: the prompt's tokens
(from the `sam3` package's own tokenizer), and every returned query's score and mask coverage,
with the prompt "chair" and no box (box_coords 0, box_labels 1, box_masks true), as the
exporter's Python inference feeds the decoder. Needs numpy, pillow, onnxruntime, sam3.
"""
import argparse
import json
import os
import time

import numpy as np
from PIL import Image


def test_image():
    w, h = 640, 480
    x = np.arange(w, dtype=np.float32)[None, :] / (w - 1)
    y = np.arange(h, dtype=np.float32)[:, None] / (h - 1)
    img = np.zeros((h, w, 3), dtype=np.float32)
    img[..., 0] = 255 * x
    img[..., 1] = 255 * y
    img[..., 2] = 128 * x * y
    img = img.round().clip(0, 255).astype(np.uint8)
    for (x0, y0, x1, y1), col in [((60, 80, 220, 300), (220, 30, 30)), ((300, 200, 560, 420), (30, 200, 60)),
                                  ((400, 40, 600, 150), (40, 60, 230)), ((120, 340, 260, 460), (240, 220, 40))]:
        img[y0:y1, x0:x1] = col
    return Image.fromarray(img, "RGB")


def main():
    import onnxruntime as ort  # here, so that test_image() imports without it

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", required=True)
    ap.add_argument("--bpe", help="CLIP's merges file (sam3_* layout)")
    ap.add_argument("--layout", choices=["sam3", "transformers"], default="sam3")
    ap.add_argument("--prompt", default="chair")
    a = ap.parse_args()
    if a.layout == "transformers":
        return transformers_reference(a)
    from sam3.model.tokenizer_ve import SimpleTokenizer

    img = test_image()
    img.save(os.path.join(a.dir, "test.png"))
    chw = np.ascontiguousarray(np.asarray(img.resize((1008, 1008), Image.BILINEAR)).transpose(2, 0, 1))
    tokens = SimpleTokenizer(bpe_path=a.bpe)([a.prompt], context_length=32).numpy().astype(np.int64)
    sess = {n: ort.InferenceSession(os.path.join(a.dir, f"sam3_{n}.onnx"), providers=["CPUExecutionProvider"])
            for n in ("image_encoder", "language_encoder", "decoder")}
    t0 = time.time()
    enc = dict(zip([o.name for o in sess["image_encoder"].get_outputs()], sess["image_encoder"].run(None, {"image": chw})))
    t1 = time.time()
    lang = dict(zip([o.name for o in sess["language_encoder"].get_outputs()], sess["language_encoder"].run(None, {"tokens": tokens})))
    feeds_all = dict(enc)
    feeds_all.update({
        "original_height": np.array(img.height, dtype=np.int64), "original_width": np.array(img.width, dtype=np.int64),
        "language_mask": lang["text_attention_mask"], "language_features": lang["text_memory"],
        "language_embeds": lang["text_embeds"], "box_coords": np.zeros((1, 1, 4), np.float32),
        "box_labels": np.ones((1, 1), np.int64), "box_masks": np.ones((1, 1), np.bool_),
    })
    feeds = {i.name: feeds_all[i.name] for i in sess["decoder"].get_inputs()}
    t2 = time.time()
    boxes, scores, masks = sess["decoder"].run(None, feeds)
    t3 = time.time()
    ref = {
        "prompt": a.prompt,
        "tokens_chair": tokens[0].tolist(),
        "scores": scores.tolist(),
        "mask_fraction": masks.reshape(masks.shape[0], -1).mean(1).astype(float).tolist(),
        "masks_shape": list(masks.shape),
        "seconds": {"image_encoder": round(t1 - t0, 2), "decoder": round(t3 - t2, 2)},
        "onnxruntime": ort.__version__,
    }
    with open(os.path.join(a.dir, "reference.json"), "w") as f:
        json.dump(ref, f)
    print(f"{len(ref['scores'])} detections; image encoder {ref['seconds']['image_encoder']} s; wrote reference.json")


def upsample_bilinear(m, w, h):
    """Bilinear resize of a [H,W] map with pixel centres aligned (align_corners = False)."""
    sh, sw = m.shape
    ys = np.clip((np.arange(h) + 0.5) * sh / h - 0.5, 0, sh - 1)
    xs = np.clip((np.arange(w) + 0.5) * sw / w - 0.5, 0, sw - 1)
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, sh - 1), np.minimum(x0 + 1, sw - 1)
    ty, tx = (ys - y0)[:, None], (xs - x0)[None, :]
    top = m[y0][:, x0] * (1 - tx) + m[y0][:, x1] * tx
    bot = m[y1][:, x0] * (1 - tx) + m[y1][:, x1] * tx
    return top * (1 - ty) + bot * ty


def transformers_reference(a):
    import onnxruntime as ort

    from tokenizers import Tokenizer

    img = test_image()
    img.save(os.path.join(a.dir, "test.png"))
    x = np.asarray(img.resize((1008, 1008), Image.BILINEAR)).astype(np.float32) / 127.5 - 1.0
    x = np.ascontiguousarray(x.transpose(2, 0, 1)[None])
    tok = Tokenizer.from_file(os.path.join(a.dir, "tokenizer.json"))
    ids = tok.encode(a.prompt).ids[:32]
    n = len(ids)
    input_ids = np.array([ids + [49407] * (32 - n)], np.int64)
    mask = np.array([[1] * n + [0] * (32 - n)], np.int64)
    run = lambda f, feeds: ort.InferenceSession(os.path.join(a.dir, f), providers=["CPUExecutionProvider"]).run(None, feeds)
    t0 = time.time()
    f0, f1, f2, p2 = run("vision-encoder.onnx", {"images": x})
    t1 = time.time()
    tf, tm = run("text-encoder.onnx", {"input_ids": input_ids, "attention_mask": mask})
    masks, boxes, logits, presence = run("geo-encoder-mask-decoder.onnx", {
        "fpn_feat_0": f0, "fpn_feat_1": f1, "fpn_feat_2": f2, "fpn_pos_2": p2, "text_features": tf, "text_mask": tm,
        "input_boxes": np.zeros((1, 1, 4), np.float32), "input_boxes_labels": np.full((1, 1), -10, np.int64)})
    sig = lambda v: 1 / (1 + np.exp(-v))
    scores = sig(logits[0]) * sig(presence[0, 0])
    frac = [float((upsample_bilinear(m, img.width, img.height) > 0).mean()) for m in masks[0]]
    ref = {"prompt": a.prompt, "input_ids": input_ids[0].tolist(), "attention_mask": mask[0].tolist(),
           "scores": scores.astype(float).tolist(), "mask_fraction": frac, "pred_masks_shape": list(masks.shape),
           "seconds": {"vision_encoder": round(t1 - t0, 2)}, "onnxruntime": ort.__version__}
    with open(os.path.join(a.dir, "reference.json"), "w") as f:
        json.dump(ref, f)
    print(f"{len(frac)} queries; vision encoder {ref['seconds']['vision_encoder']} s; wrote reference.json")


if __name__ == "__main__":
    main()
