#!/usr/bin/env python3
"""Tiny ONNX models with the same tensor contracts as the project's real model exports.

Usage: python3 scripts/make_onnx_fixtures.py OUT_DIR

Needs the `onnx` package (pip install onnx). Every model has dynamic spatial axes (except where
the real export is static), so the Rust tests run them at small sizes (e.g. 56x42) in
milliseconds on a CPU. Outputs are simple closed-form functions of the inputs, so the tests can
check that the backends decode them correctly:

vggt_extrinsics.onnx   images f32 [S,3,H,W]  ->
    extrinsics [S,3,4]   = EXTRINSICS (constant, below) for every frame
    intrinsics [S,3,3]   = K_FIXTURE (constant; meant for a 56x42 model input)
    depth_map  [S,H,W,1] = 2 * mean_c(images) + 1
    depth_confidence [S,H,W] = mean_c(images) + 1
    point_map  [S,H,W,3] = images transposed to channels-last
    point_confidence [S,H,W] = mean_c(images) + 1
vggt_pose_enc.onnx     same, but `pose_enc` [S,9] = POSE_ENC instead of extrinsics/intrinsics,
                        and depth_map as [S,H,W].
sam3/                  the `sam3_*` export's layout (sam3_image_encoder.onnx, sam3_language_encoder.onnx,
                       sam3_decoder.onnx, bpe_simple_vocab_16e6.txt.gz); see sam3() for the outputs.
sam3-newer/            the later revision of that exporter (opset 21, a fixed 16-box prompt slot, no
                       original_height/width, normalised boxes, mask probabilities + mask_logits).
sam3-transformers/     the `transformers` export's layout (vision-encoder.onnx, text-encoder.onnx,
                       geo-encoder-mask-decoder.onnx, tokenizer.json); see sam3_transformers().
vggt_community.onnx    the community VGGT exporter's outputs (pose_encoding, extrinsics, intrinsics,
                       depth_map, depth_confidence, point_map, point_confidence, unprojected_points)
                       at a static 56x42; pose_encoding is deliberately not EXTRINSICS' encoding.
vggt_static_frames.onnx  vggt_pose_enc.onnx with a static frame axis of 4 (GPU exports are static).
mast3r_community.onnx  the community MASt3R exporter's layout: fp16 img1/img2 [1,3,64,64], true_shape1/2,
                       outputs pts3d_*, desc_*, conf_*; see mast3r_community().
mast3r.onnx            img1, img2 f32 [1,3,H,W] -> desc1, desc2 [1,H,W,16]: the same fixed random
                       5x5 convolution applied to each image, channels-last.
lpips.onnx             in0, in1 f32 [N,3,H,W] -> distance [N,1,1,1] = mean over pixels of
                       (in0 - in1)^2 on the red channel only (so channel order and the [-1, 1]
                       scaling are both checked).
musiq.onnx             image f32 [1,3,32,32] (static, so callers must resize) -> score [1] =
                       100 * mean(red) (red in [0, 1]).
wrong_names.onnx       input `pixels` [S,3,H,W] -> output `depth` (names match no contract).
"""
import json
import os
import sys

try:
    import numpy as np
    import onnx
    from onnx import TensorProto, helper, numpy_helper
except ImportError as e:  # pragma: no cover
    sys.stderr.write(f"make_onnx_fixtures.py needs the `onnx` and `numpy` packages: pip install onnx ({e})\n")
    sys.exit(3)

OPSET = 18
EXTRINSICS = [[0.0, -1.0, 0.0, 0.5], [1.0, 0.0, 0.0, -0.25], [0.0, 0.0, 1.0, 2.0]]
K_FIXTURE = [[50.0, 0.0, 28.0], [0.0, 48.0, 21.0], [0.0, 0.0, 1.0]]
# translation, quaternion xyzw (90 degrees about z), fov_h, fov_w (radians)
POSE_ENC = [0.1, 0.2, 0.3, 0.0, 0.0, 0.70710678, 0.70710678, 0.9, 1.1]
BOX_NORM = [0.25, 0.25, 0.75, 0.75]


def const(name, arr, dtype=np.float32):
    return helper.make_node("Constant", [], [name], value=numpy_helper.from_array(np.array(arr, dtype=dtype), name))


def ints(name, vals):
    return const(name, vals, np.int64)


def save(graph, path, opset=OPSET):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)], producer_name="ras-fixtures")
    model.ir_version = 8 if opset <= 18 else 10
    onnx.checker.check_model(model)
    onnx.save(model, path)


def vggt(path, pose_enc, community=False, frames="S"):
    hw = [42, 56] if community else ["H", "W"]
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [frames, 3] + hw)
    nodes = [
        ints("axes_c", [1]),
        helper.make_node("ReduceMean", ["images", "axes_c"], ["mean_k"], keepdims=1),  # [S,1,H,W]
        helper.make_node("ReduceMean", ["images", "axes_c"], ["mean"], keepdims=0),  # [S,H,W]
        const("two", 2.0),
        const("one", 1.0),
        helper.make_node("Mul", ["mean_k", "two"], ["d2"]),
        helper.make_node("Add", ["d2", "one"], ["d3"]),
        helper.make_node("Transpose", ["d3"], ["depth_nhw1"], perm=[0, 2, 3, 1]),  # [S,H,W,1]
        helper.make_node("Add", ["mean", "one"], ["depth_confidence"]),
        helper.make_node("Add", ["mean", "one"], ["point_confidence"]),
        helper.make_node("Transpose", ["images"], ["point_map"], perm=[0, 2, 3, 1]),
        # A per-frame zero of shape [S,1,1] to broadcast constants over S.
        ints("axes_all", [1, 2, 3]),
        helper.make_node("ReduceMean", ["images", "axes_all"], ["m1"], keepdims=1),
        ints("shape_s11", [-1, 1, 1]),
        helper.make_node("Reshape", ["m1", "shape_s11"], ["m3"]),
        const("zero", 0.0),
        helper.make_node("Mul", ["m3", "zero"], ["z3"]),  # [S,1,1]
    ]
    outputs = [
        helper.make_tensor_value_info("depth_confidence", TensorProto.FLOAT, ["S"] + hw),
        helper.make_tensor_value_info("point_map", TensorProto.FLOAT, ["S"] + hw + [3]),
        helper.make_tensor_value_info("point_confidence", TensorProto.FLOAT, ["S"] + hw),
    ]
    if community:
        # The community exporter's full output list: pose_encoding (here deliberately NOT the
        # encoding of EXTRINSICS, so a test can tell which one a backend used), the explicit
        # matrices, the maps, and unprojected_points.
        nodes += [
            ints("shape_s1", [-1, 1]),
            helper.make_node("Reshape", ["m1", "shape_s1"], ["m2"]),
            helper.make_node("Mul", ["m2", "zero"], ["z2"]),
            const("pe", [POSE_ENC]),
            helper.make_node("Add", ["z2", "pe"], ["pose_encoding"]),
            const("ext", [EXTRINSICS]),
            helper.make_node("Add", ["z3", "ext"], ["extrinsics"]),
            const("k", [K_FIXTURE]),
            helper.make_node("Add", ["z3", "k"], ["intrinsics"]),
            helper.make_node("Identity", ["depth_nhw1"], ["depth_map"]),
            helper.make_node("Identity", ["point_map"], ["unprojected_points"]),
        ]
        outputs = [
            helper.make_tensor_value_info("pose_encoding", TensorProto.FLOAT, ["S", 9]),
            helper.make_tensor_value_info("extrinsics", TensorProto.FLOAT, ["S", 3, 4]),
            helper.make_tensor_value_info("intrinsics", TensorProto.FLOAT, ["S", 3, 3]),
            helper.make_tensor_value_info("depth_map", TensorProto.FLOAT, ["S"] + hw + [1]),
        ] + outputs + [helper.make_tensor_value_info("unprojected_points", TensorProto.FLOAT, ["S"] + hw + [3])]
    elif pose_enc:
        nodes += [
            ints("shape_s1", [-1, 1]),
            helper.make_node("Reshape", ["m1", "shape_s1"], ["m2"]),
            helper.make_node("Mul", ["m2", "zero"], ["z2"]),
            const("pe", [POSE_ENC]),
            helper.make_node("Add", ["z2", "pe"], ["pose_enc"]),
            ints("axes_last", [3]),
            helper.make_node("Squeeze", ["depth_nhw1", "axes_last"], ["depth_map"]),
        ]
        outputs = [
            helper.make_tensor_value_info("pose_enc", TensorProto.FLOAT, ["S", 9]),
            helper.make_tensor_value_info("depth_map", TensorProto.FLOAT, ["S", "H", "W"]),
        ] + outputs
    else:
        nodes += [
            const("ext", [EXTRINSICS]),
            helper.make_node("Add", ["z3", "ext"], ["extrinsics"]),
            const("k", [K_FIXTURE]),
            helper.make_node("Add", ["z3", "k"], ["intrinsics"]),
            helper.make_node("Identity", ["depth_nhw1"], ["depth_map"]),
        ]
        outputs = [
            helper.make_tensor_value_info("extrinsics", TensorProto.FLOAT, ["S", 3, 4]),
            helper.make_tensor_value_info("intrinsics", TensorProto.FLOAT, ["S", 3, 3]),
            helper.make_tensor_value_info("depth_map", TensorProto.FLOAT, ["S", "H", "W", 1]),
        ] + outputs
    save(helper.make_graph(nodes, "vggt_fixture", [images], outputs), path)


FIXTURE_MERGES = [("r", "e"), ("re", "d</w>"), ("c", "h"), ("a", "i"), ("ch", "ai"), ("chai", "r</w>")]


def clip_vocab():
    """A tiny vocabulary built the way CLIP builds its own: the 256 GPT-2 byte symbols (ids
    0..255), their `</w>` forms (256..511), one id per merge, then <|startoftext|>,
    <|endoftext|>. So `red</w>` = 513, `chair</w>` = 517, SOT = 518, EOT = 519."""
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), ord("ÿ") + 1))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    symbols = [chr(c) for c in cs]
    vocab = {}
    for sym in symbols:
        vocab[sym] = len(vocab)
    for sym in symbols:
        vocab[sym + "</w>"] = len(vocab)
    for a, b in FIXTURE_MERGES:
        vocab[a + b] = len(vocab)
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    return vocab


FIXTURE_EOT = 519


def sam3(dirname):
    """The `sam3_*` export's layout (three files exported from the `sam3` package's image model):
    the same file names, tensor names, dtypes and ranks, with small sizes. Encoder outputs are
    the normalised image itself; the decoder is closed-form:
        masks  [1,1,oh,ow] bool = resize(sigmoid(10 * (red - 0.5)), original size) > 0.5
        boxes  [1,4]     = [37, 11, 300, 200] + box_coords (pixels of a baked-in size, as the
                           real export's boxes are: they do not follow original_height/width)
        scores [1]       = sigmoid(count(not language_mask) - 3.5) * box_masks * (box_labels == 1)
                           * (original_height : original_width == 3 : 4, the test frames' aspect)
    so the prompt inputs, the alias wiring (language_mask <- text_attention_mask) and the zero
    padding of `tokens` all show in the outputs. The tokenizer is CLIP's merges-file format."""
    import gzip

    os.makedirs(dirname, exist_ok=True)
    # image encoder: uint8 CHW in, normalised to [-1, 1] inside (as the real wrapper does).
    image = helper.make_tensor_value_info("image", TensorProto.UINT8, [3, "H", "W"])
    nodes = [
        helper.make_node("Cast", ["image"], ["f"], to=TensorProto.FLOAT),
        const("inv127", 1.0 / 127.5),
        const("one", 1.0),
        helper.make_node("Mul", ["f", "inv127"], ["g"]),
        helper.make_node("Sub", ["g", "one"], ["n"]),
        ints("axes0", [0]),
        helper.make_node("Unsqueeze", ["n", "axes0"], ["x"]),
    ]
    names = ["vision_pos_enc_0", "vision_pos_enc_1", "vision_pos_enc_2", "backbone_fpn_0", "backbone_fpn_1", "backbone_fpn_2"]
    nodes += [helper.make_node("Identity", ["x"], [n]) for n in names]
    outs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 3, "H", "W"]) for n in names]
    save(helper.make_graph(nodes, "sam3_image_encoder", [image], outs), os.path.join(dirname, "sam3_image_encoder.onnx"))
    # language encoder: tokens -> (padding mask, features [L,1,C], embeddings [L,1,C]).
    tokens = helper.make_tensor_value_info("tokens", TensorProto.INT64, [1, 32])
    nodes = [
        ints("zero_i", 0),
        helper.make_node("Equal", ["tokens", "zero_i"], ["text_attention_mask"]),
        helper.make_node("Cast", ["tokens"], ["tf"], to=TensorProto.FLOAT),
        helper.make_node("Transpose", ["tf"], ["tt"], perm=[1, 0]),
        ints("axes2", [2]),
        helper.make_node("Unsqueeze", ["tt", "axes2"], ["text_memory"]),
        helper.make_node("Identity", ["text_memory"], ["text_embeds"]),
    ]
    outs = [
        helper.make_tensor_value_info("text_attention_mask", TensorProto.BOOL, [1, 32]),
        helper.make_tensor_value_info("text_memory", TensorProto.FLOAT, [32, 1, 1]),
        helper.make_tensor_value_info("text_embeds", TensorProto.FLOAT, [32, 1, 1]),
    ]
    save(helper.make_graph(nodes, "sam3_language_encoder", [tokens], outs), os.path.join(dirname, "sam3_language_encoder.onnx"))
    # decoder: the inputs that survive in the real export's graph.
    ins = [helper.make_tensor_value_info(n, TensorProto.INT64, []) for n in ("original_height", "original_width")]
    ins += [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 3, "H", "W"]) for n in ("vision_pos_enc_2", "backbone_fpn_0", "backbone_fpn_1", "backbone_fpn_2")]
    ins += [
        helper.make_tensor_value_info("language_mask", TensorProto.BOOL, [1, 32]),
        helper.make_tensor_value_info("language_features", TensorProto.FLOAT, [32, 1, 1]),
        helper.make_tensor_value_info("box_coords", TensorProto.FLOAT, [1, 1, 4]),
        helper.make_tensor_value_info("box_labels", TensorProto.INT64, [1, 1]),
        helper.make_tensor_value_info("box_masks", TensorProto.BOOL, [1, 1]),
    ]
    nodes = [
        ints("s0", [0]), ints("e1", [1]), ints("ax1", [1]),
        helper.make_node("Slice", ["backbone_fpn_2", "s0", "e1", "ax1"], ["red_n"]),  # [1,1,H,W] in [-1,1]
        const("one", 1.0), const("half", 0.5), const("ten", 10.0),
        helper.make_node("Add", ["red_n", "one"], ["r1"]),
        helper.make_node("Mul", ["r1", "half"], ["red"]),
        helper.make_node("Sub", ["red", "half"], ["r0"]),
        helper.make_node("Mul", ["r0", "ten"], ["ml"]),
        helper.make_node("Sigmoid", ["ml"], ["mp"]),
        # Upsampled to (original_height, original_width), then thresholded to bool, as the
        # real export does.
        ints("ones2", [1, 1]),
        ints("shape1s", [1]),
        helper.make_node("Reshape", ["original_height", "shape1s"], ["oh"]),
        helper.make_node("Reshape", ["original_width", "shape1s"], ["ow"]),
        helper.make_node("Concat", ["ones2", "oh", "ow"], ["sizes"], axis=0),
        helper.make_node("Resize", ["mp", "", "", "sizes"], ["mpo"], mode="nearest"),
        helper.make_node("Greater", ["mpo", "half"], ["masks"]),
        helper.make_node("Not", ["language_mask"], ["real"]),
        helper.make_node("Cast", ["real"], ["realf"], to=TensorProto.FLOAT),
        helper.make_node("ReduceSum", ["realf"], ["cnt"], keepdims=0),
        const("off", 3.5),
        helper.make_node("Sub", ["cnt", "off"], ["logit"]),
        helper.make_node("Sigmoid", ["logit"], ["p"]),
        helper.make_node("Cast", ["box_masks"], ["bm"], to=TensorProto.FLOAT),
        ints("one_i", 1),
        helper.make_node("Equal", ["box_labels", "one_i"], ["bl"]),
        helper.make_node("Cast", ["bl"], ["blf"], to=TensorProto.FLOAT),
        helper.make_node("Mul", ["bm", "blf"], ["gate0"]),  # [1,1]
        # Gated on original_height : original_width being 3 : 4 (the test frames' aspect), so a
        # backend that passes the square encoder size instead of the frame's gets no detection.
        ints("three", [3]), ints("four", [4]),
        ints("shape1t", [1]),
        helper.make_node("Reshape", ["original_height", "shape1t"], ["oh1"]),
        helper.make_node("Reshape", ["original_width", "shape1t"], ["ow1"]),
        helper.make_node("Mul", ["oh1", "four"], ["oh4"]),
        helper.make_node("Mul", ["ow1", "three"], ["ow3"]),
        helper.make_node("Equal", ["oh4", "ow3"], ["asp"]),
        helper.make_node("Cast", ["asp"], ["aspf"], to=TensorProto.FLOAT),
        helper.make_node("Mul", ["gate0", "aspf"], ["gate"]),
        helper.make_node("Mul", ["gate", "p"], ["sc"]),
        ints("shape1", [1]),
        helper.make_node("Reshape", ["sc", "shape1"], ["scores"]),
        # Pixel boxes scaled by a constant baked in at export time (the real export's trap).
        const("bn", [[37.0, 11.0, 300.0, 200.0]]),
        ints("shape14", [1, 4]),
        helper.make_node("Reshape", ["box_coords", "shape14"], ["bc"]),
        helper.make_node("Add", ["bn", "bc"], ["boxes"]),
    ]
    outs = [
        helper.make_tensor_value_info("boxes", TensorProto.FLOAT, [1, 4]),
        helper.make_tensor_value_info("scores", TensorProto.FLOAT, [1]),
        helper.make_tensor_value_info("masks", TensorProto.BOOL, [1, 1, "H", "W"]),
    ]
    save(helper.make_graph(nodes, "sam3_decoder", ins, outs), os.path.join(dirname, "sam3_decoder.onnx"))
    with gzip.open(os.path.join(dirname, "bpe_simple_vocab_16e6.txt.gz"), "wt", encoding="utf-8") as f:
        f.write('"bpe_simple_vocab_16e6.txt#version: 0.2\n')
        for a, b in FIXTURE_MERGES:
            f.write(f"{a} {b}\n")


def sam3_newer(dirname, encoders_from):
    """The later revision of the `sam3_*` exporter: the same encoders, opset 21, and a decoder
    with a fixed 16-box prompt slot (box_coords [1,16,4], box_labels / box_masks [1,16]), no
    original_height / original_width, normalised xyxy boxes, and low-resolution mask
    probabilities beside `mask_logits`. Closed-form outputs:
        boxes  [1,4]     = BOX_NORM + sum(box_coords)
        scores [1]       = sigmoid(count(not language_mask) - 3.5) * all(box_masks) * all(box_labels == 1)
        masks  [1,1,H,W] = sigmoid(10 * (red - 0.5)) (probabilities), mask_logits the logits."""
    import shutil

    os.makedirs(dirname, exist_ok=True)
    for f in ("sam3_image_encoder.onnx", "sam3_language_encoder.onnx", "bpe_simple_vocab_16e6.txt.gz"):
        shutil.copy(os.path.join(encoders_from, f), os.path.join(dirname, f))
    ins = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 3, "H", "W"]) for n in ("vision_pos_enc_2", "backbone_fpn_0", "backbone_fpn_1", "backbone_fpn_2")]
    ins += [
        helper.make_tensor_value_info("language_mask", TensorProto.BOOL, [1, 32]),
        helper.make_tensor_value_info("language_features", TensorProto.FLOAT, [32, 1, 1]),
        helper.make_tensor_value_info("box_coords", TensorProto.FLOAT, [1, 16, 4]),
        helper.make_tensor_value_info("box_labels", TensorProto.INT64, [1, 16]),
        helper.make_tensor_value_info("box_masks", TensorProto.BOOL, [1, 16]),
    ]
    nodes = [
        ints("s0", [0]), ints("e1", [1]), ints("ax1", [1]),
        helper.make_node("Slice", ["backbone_fpn_2", "s0", "e1", "ax1"], ["red_n"]),
        const("one", 1.0), const("half", 0.5), const("ten", 10.0),
        helper.make_node("Add", ["red_n", "one"], ["r1"]),
        helper.make_node("Mul", ["r1", "half"], ["red"]),
        helper.make_node("Sub", ["red", "half"], ["r0"]),
        helper.make_node("Mul", ["r0", "ten"], ["mask_logits"]),
        helper.make_node("Sigmoid", ["mask_logits"], ["masks"]),
        helper.make_node("Not", ["language_mask"], ["real"]),
        helper.make_node("Cast", ["real"], ["realf"], to=TensorProto.FLOAT),
        helper.make_node("ReduceSum", ["realf"], ["cnt"], keepdims=0),
        const("off", 3.5),
        helper.make_node("Sub", ["cnt", "off"], ["logit"]),
        helper.make_node("Sigmoid", ["logit"], ["p"]),
        helper.make_node("Cast", ["box_masks"], ["bm"], to=TensorProto.FLOAT),
        helper.make_node("ReduceMin", ["bm"], ["bmin"], keepdims=0),
        ints("one_i", 1),
        helper.make_node("Equal", ["box_labels", "one_i"], ["bl"]),
        helper.make_node("Cast", ["bl"], ["blf"], to=TensorProto.FLOAT),
        helper.make_node("ReduceMin", ["blf"], ["blmin"], keepdims=0),
        helper.make_node("Mul", ["bmin", "blmin"], ["gate"]),
        helper.make_node("Mul", ["gate", "p"], ["sc"]),
        ints("shape1", [1]),
        helper.make_node("Reshape", ["sc", "shape1"], ["scores"]),
        helper.make_node("ReduceSum", ["box_coords"], ["bcs"], keepdims=0),
        const("bn", [BOX_NORM]),
        helper.make_node("Add", ["bn", "bcs"], ["boxes"]),
    ]
    outs = [
        helper.make_tensor_value_info("boxes", TensorProto.FLOAT, [1, 4]),
        helper.make_tensor_value_info("scores", TensorProto.FLOAT, [1]),
        helper.make_tensor_value_info("masks", TensorProto.FLOAT, [1, 1, "H", "W"]),
        helper.make_tensor_value_info("mask_logits", TensorProto.FLOAT, [1, 1, "H", "W"]),
    ]
    save(helper.make_graph(nodes, "sam3_decoder_v2", ins, outs), os.path.join(dirname, "sam3_decoder.onnx"), opset=21)


def sam3_transformers(dirname):
    """The `transformers` (Sam3Model) export's layout: vision-encoder.onnx (`images` f32
    [B,3,H,W] in [-1,1] -> fpn_feat_0..2, fpn_pos_2), text-encoder.onnx (`input_ids`,
    `attention_mask` -> text_features, text_mask), geo-encoder-mask-decoder.onnx (those plus
    input_boxes, input_boxes_labels -> pred_masks, pred_boxes, pred_logits, presence_logits).
    Two queries; closed-form decoder:
        query 0: mask logits 10 * (red - 0.5), box BOX_NORM,
                 logit = sum(text_mask) - 3.5 - 20 * (last input id != EOT)
        query 1: mask logits -10, box [0,0,1,1], logit -8
        presence_logits = 20 * (input_boxes_labels == -10) - 10
    so the [-1,1] image scaling, the EOT padding, the attention mask and the "no box" label all
    show in the outputs. The tokenizer is a `tokenizer.json`."""
    os.makedirs(dirname, exist_ok=True)
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, ["B", 3, "H", "W"])
    names = ["fpn_feat_0", "fpn_feat_1", "fpn_feat_2", "fpn_pos_2"]
    nodes = [helper.make_node("Identity", ["images"], [n]) for n in names]
    outs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["B", 3, "H", "W"]) for n in names]
    save(helper.make_graph(nodes, "sam3_vision_encoder", [images], outs), os.path.join(dirname, "vision-encoder.onnx"))
    ids = helper.make_tensor_value_info("input_ids", TensorProto.INT64, ["B", 32])
    am = helper.make_tensor_value_info("attention_mask", TensorProto.INT64, ["B", 32])
    nodes = [
        helper.make_node("Cast", ["input_ids"], ["idf"], to=TensorProto.FLOAT),
        ints("axes2", [2]),
        helper.make_node("Unsqueeze", ["idf", "axes2"], ["text_features"]),
        helper.make_node("Cast", ["attention_mask"], ["text_mask"], to=TensorProto.BOOL),
    ]
    outs = [
        helper.make_tensor_value_info("text_features", TensorProto.FLOAT, ["B", 32, 1]),
        helper.make_tensor_value_info("text_mask", TensorProto.BOOL, ["B", 32]),
    ]
    save(helper.make_graph(nodes, "sam3_text_encoder", [ids, am], outs), os.path.join(dirname, "text-encoder.onnx"))
    ins = [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["B", 3, "H", "W"]) for n in names]
    ins += [
        helper.make_tensor_value_info("text_features", TensorProto.FLOAT, ["B", 32, 1]),
        helper.make_tensor_value_info("text_mask", TensorProto.BOOL, ["B", 32]),
        helper.make_tensor_value_info("input_boxes", TensorProto.FLOAT, ["B", "N", 4]),
        helper.make_tensor_value_info("input_boxes_labels", TensorProto.INT64, ["B", "N"]),
    ]
    nodes = [
        ints("s0", [0]), ints("e1", [1]), ints("ax1", [1]),
        helper.make_node("Slice", ["fpn_feat_2", "s0", "e1", "ax1"], ["red_n"]),
        const("one", 1.0), const("half", 0.5), const("ten", 10.0),
        helper.make_node("Add", ["red_n", "one"], ["r1"]),
        helper.make_node("Mul", ["r1", "half"], ["red"]),
        helper.make_node("Sub", ["red", "half"], ["r0"]),
        helper.make_node("Mul", ["r0", "ten"], ["m0"]),  # [1,1,H,W]
        helper.make_node("Mul", ["red", "ten"], ["red10"]),
        helper.make_node("Sub", ["red10", "red10"], ["zeros"]),
        const("minus10", -10.0),
        helper.make_node("Add", ["zeros", "minus10"], ["m1"]),
        helper.make_node("Concat", ["m0", "m1"], ["pred_masks"], axis=1),  # [1,2,H,W]
        helper.make_node("Cast", ["text_mask"], ["tm"], to=TensorProto.FLOAT),
        helper.make_node("ReduceSum", ["tm"], ["cnt"], keepdims=0),
        const("off", 3.5),
        helper.make_node("Sub", ["cnt", "off"], ["l0a"]),
        ints("last_s", [31]), ints("last_e", [32]), ints("ax1b", [1]),
        helper.make_node("Slice", ["text_features", "last_s", "last_e", "ax1b"], ["last"]),
        helper.make_node("ReduceMax", ["last"], ["lastv"], keepdims=0),
        const("eot", float(FIXTURE_EOT)),
        helper.make_node("Equal", ["lastv", "eot"], ["is_eot"]),
        helper.make_node("Cast", ["is_eot"], ["is_eotf"], to=TensorProto.FLOAT),
        helper.make_node("Sub", ["one", "is_eotf"], ["not_eot"]),
        const("twenty", 20.0),
        helper.make_node("Mul", ["not_eot", "twenty"], ["pen"]),
        helper.make_node("Sub", ["l0a", "pen"], ["l0"]),
        ints("shape11", [1, 1]),
        helper.make_node("Reshape", ["l0", "shape11"], ["l0r"]),
        const("l1", [[-8.0]]),
        helper.make_node("Concat", ["l0r", "l1"], ["pred_logits"], axis=1),  # [1,2]
        const("pred_boxes", [[BOX_NORM, [0.0, 0.0, 1.0, 1.0]]]),
        ints("pad_label", -10),
        helper.make_node("Equal", ["input_boxes_labels", "pad_label"], ["isnb"]),
        helper.make_node("Cast", ["isnb"], ["isnbf"], to=TensorProto.FLOAT),
        helper.make_node("ReduceMin", ["isnbf"], ["nb"], keepdims=0),
        helper.make_node("Mul", ["nb", "twenty"], ["p20"]),
        helper.make_node("Sub", ["p20", "ten"], ["p"]),
        helper.make_node("Reshape", ["p", "shape11"], ["presence_logits"]),
    ]
    outs = [
        helper.make_tensor_value_info("pred_masks", TensorProto.FLOAT, [1, 2, "H", "W"]),
        helper.make_tensor_value_info("pred_boxes", TensorProto.FLOAT, [1, 2, 4]),
        helper.make_tensor_value_info("pred_logits", TensorProto.FLOAT, [1, 2]),
        helper.make_tensor_value_info("presence_logits", TensorProto.FLOAT, [1, 1]),
    ]
    save(helper.make_graph(nodes, "sam3_geo_encoder_mask_decoder", ins, outs), os.path.join(dirname, "geo-encoder-mask-decoder.onnx"))
    vocab = clip_vocab()
    tok = {"model": {"type": "BPE", "vocab": vocab, "merges": [f"{a} {b}" for a, b in FIXTURE_MERGES], "end_of_word_suffix": "</w>"}}
    with open(os.path.join(dirname, "tokenizer.json"), "w") as f:
        json.dump(tok, f)


def mast3r(path):
    rng = np.random.default_rng(1234)
    w = rng.standard_normal((16, 3, 5, 5)).astype(np.float32)
    ins = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 3, "H", "W"]) for n in ("img1", "img2")]
    nodes = [const("w", w)]
    outs = []
    for i in ("1", "2"):
        nodes.append(helper.make_node("Conv", ["img" + i, "w"], ["c" + i], pads=[2, 2, 2, 2]))
        nodes.append(helper.make_node("Transpose", ["c" + i], ["desc" + i], perm=[0, 2, 3, 1]))
        outs.append(helper.make_tensor_value_info("desc" + i, TensorProto.FLOAT, [1, "H", "W", 16]))
    save(helper.make_graph(nodes, "mast3r_fixture", ins, outs), path)


def mast3r_community(path):
    """The community exporter's layout: fp16 img1/img2 at a static square size, true_shape
    inputs, outputs pts3d_*, desc_*, conf_*. The descriptors are mast3r()'s, computed in f32 and
    cast to f16, times (true_shape == [H, W]) so a backend that passes a wrong shape gets zeros."""
    rng = np.random.default_rng(1234)
    w = rng.standard_normal((16, 3, 5, 5)).astype(np.float32)
    side = 64
    ins = [helper.make_tensor_value_info(n, TensorProto.FLOAT16, [1, 3, side, side]) for n in ("img1", "img2")]
    ins += [helper.make_tensor_value_info(n, TensorProto.INT64, [1, 2]) for n in ("true_shape1", "true_shape2")]
    nodes = [const("w", w), ints("hw", [[side, side]])]
    outs = []
    for i in ("1", "2"):
        nodes += [
            helper.make_node("Cast", ["img" + i], ["f" + i], to=TensorProto.FLOAT),
            helper.make_node("Conv", ["f" + i, "w"], ["c" + i], pads=[2, 2, 2, 2]),
            helper.make_node("Equal", ["true_shape" + i, "hw"], ["eq" + i]),
            helper.make_node("Cast", ["eq" + i], ["eqf" + i], to=TensorProto.FLOAT),
            helper.make_node("ReduceMin", ["eqf" + i], ["ok" + i], keepdims=0),
            helper.make_node("Mul", ["c" + i, "ok" + i], ["g" + i]),
            helper.make_node("Transpose", ["g" + i], ["t" + i], perm=[0, 2, 3, 1]),
            helper.make_node("Cast", ["t" + i], ["desc_" + i], to=TensorProto.FLOAT16),
            helper.make_node("Transpose", ["img" + i], ["pts3d_" + i], perm=[0, 2, 3, 1]),
            ints("ax" + i, [3]),
            helper.make_node("ReduceMean", ["pts3d_" + i, "ax" + i], ["conf_" + i], keepdims=0),
        ]
        outs += [
            helper.make_tensor_value_info("pts3d_" + i, TensorProto.FLOAT16, [1, side, side, 3]),
            helper.make_tensor_value_info("desc_" + i, TensorProto.FLOAT16, [1, side, side, 16]),
            helper.make_tensor_value_info("conf_" + i, TensorProto.FLOAT16, [1, side, side]),
        ]
    # The exporter's output order.
    order = ["pts3d_1", "pts3d_2", "desc_1", "desc_2", "conf_1", "conf_2"]
    outs.sort(key=lambda o: order.index(o.name))
    save(helper.make_graph(nodes, "mast3r_community_fixture", ins, outs), path)


def lpips(path):
    ins = [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["N", 3, "H", "W"]) for n in ("in0", "in1")]
    out = helper.make_tensor_value_info("distance", TensorProto.FLOAT, ["N", 1, 1, 1])
    nodes = [
        const("w", np.array([3.0, 0.0, 0.0], np.float32).reshape(1, 3, 1, 1)),
        helper.make_node("Sub", ["in0", "in1"], ["d"]),
        helper.make_node("Mul", ["d", "d"], ["d2"]),
        helper.make_node("Mul", ["d2", "w"], ["wd2"]),
        helper.make_node("ReduceMean", ["wd2"], ["distance"], keepdims=1),
    ]
    save(helper.make_graph(nodes, "lpips_fixture", ins, [out]), path)


def musiq(path):
    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 32, 32])
    y = helper.make_tensor_value_info("score", TensorProto.FLOAT, [1])
    nodes = [
        const("w", np.array([300.0, 0.0, 0.0], np.float32).reshape(1, 3, 1, 1)),
        helper.make_node("Mul", ["image", "w"], ["wx"]),
        helper.make_node("ReduceMean", ["wx"], ["m"], keepdims=0),
        ints("shape", [1]),
        helper.make_node("Reshape", ["m", "shape"], ["score"]),
    ]
    save(helper.make_graph(nodes, "musiq_fixture", [x], [y]), path)


def wrong_names(path):
    x = helper.make_tensor_value_info("pixels", TensorProto.FLOAT, ["S", 3, "H", "W"])
    y = helper.make_tensor_value_info("depth", TensorProto.FLOAT, ["S", 3, "H", "W"])
    save(helper.make_graph([helper.make_node("Identity", ["pixels"], ["depth"])], "wrong", [x], [y]), path)


def wrong_shape(path):
    """Right tensor name, wrong rank and dtype: `images` as int64 [S, 3, H]."""
    x = helper.make_tensor_value_info("images", TensorProto.INT64, ["S", 3, "H"])
    y = helper.make_tensor_value_info("depth_map", TensorProto.INT64, ["S", 3, "H"])
    save(helper.make_graph([helper.make_node("Identity", ["images"], ["depth_map"])], "wrong_shape", [x], [y]), path)


def future_opset(path):
    """A model claiming an operator-set version no ONNX Runtime supports."""
    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, ["S", 3, "H", "W"])
    y = helper.make_tensor_value_info("depth_map", TensorProto.FLOAT, ["S", 3, "H", "W"])
    graph = helper.make_graph([helper.make_node("Identity", ["images"], ["depth_map"])], "future", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 999)], producer_name="ras-fixtures")
    model.ir_version = 8
    onnx.save(model, path)  # unchecked on purpose: the checker rejects it too


def main():
    if len(sys.argv) != 2:
        sys.stderr.write(__doc__)
        sys.exit(2)
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    vggt(os.path.join(out, "vggt_extrinsics.onnx"), pose_enc=False)
    vggt(os.path.join(out, "vggt_pose_enc.onnx"), pose_enc=True)
    vggt(os.path.join(out, "vggt_community.onnx"), pose_enc=False, community=True)
    vggt(os.path.join(out, "vggt_static_frames.onnx"), pose_enc=True, frames=4)
    sam3(os.path.join(out, "sam3"))
    sam3_newer(os.path.join(out, "sam3-newer"), os.path.join(out, "sam3"))
    sam3_transformers(os.path.join(out, "sam3-transformers"))
    mast3r(os.path.join(out, "mast3r.onnx"))
    mast3r_community(os.path.join(out, "mast3r_community.onnx"))
    lpips(os.path.join(out, "lpips.onnx"))
    musiq(os.path.join(out, "musiq.onnx"))
    wrong_names(os.path.join(out, "wrong_names.onnx"))
    wrong_shape(os.path.join(out, "wrong_shape.onnx"))
    future_opset(os.path.join(out, "future_opset.onnx"))
    print(out)


if __name__ == "__main__":
    main()
