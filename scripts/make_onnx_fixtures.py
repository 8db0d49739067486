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
sam3/                  image_encoder.onnx  image u8 [3,H,W] -> vision_features f32 [1,3,H,W] = image/255
                       language_encoder.onnx tokens i64 [1,32] -> text_features f32 [1,32] = tokens
                       decoder.onnx  (vision_features, text_features) ->
                           masks  [1,1,H,W] logits = 10 * (red - 0.5)
                           boxes  [1,1,4]   = BOX_NORM (normalised xyxy)
                           scores [1,1]     = sigmoid(count(tokens > 0) - 3.5)
                       tokenizer.json (a tiny CLIP-BPE vocabulary: byte symbols, `</w>` forms, a
                           few merges that build "red</w>" and "chair</w>")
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


def save(graph, path):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="ras-fixtures")
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, path)


def vggt(path, pose_enc):
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, ["S", 3, "H", "W"])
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
        helper.make_tensor_value_info("depth_confidence", TensorProto.FLOAT, ["S", "H", "W"]),
        helper.make_tensor_value_info("point_map", TensorProto.FLOAT, ["S", "H", "W", 3]),
        helper.make_tensor_value_info("point_confidence", TensorProto.FLOAT, ["S", "H", "W"]),
    ]
    if pose_enc:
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


def sam3(dirname):
    os.makedirs(dirname, exist_ok=True)
    # image encoder
    image = helper.make_tensor_value_info("image", TensorProto.UINT8, [3, "H", "W"])
    nodes = [
        helper.make_node("Cast", ["image"], ["f"], to=TensorProto.FLOAT),
        const("inv255", 1.0 / 255.0),
        helper.make_node("Mul", ["f", "inv255"], ["g"]),
        ints("axes0", [0]),
        helper.make_node("Unsqueeze", ["g", "axes0"], ["vision_features"]),
    ]
    out = helper.make_tensor_value_info("vision_features", TensorProto.FLOAT, [1, 3, "H", "W"])
    save(helper.make_graph(nodes, "sam3_image_encoder", [image], [out]), os.path.join(dirname, "image_encoder.onnx"))
    # language encoder
    tokens = helper.make_tensor_value_info("tokens", TensorProto.INT64, [1, 32])
    nodes = [helper.make_node("Cast", ["tokens"], ["text_features"], to=TensorProto.FLOAT)]
    out = helper.make_tensor_value_info("text_features", TensorProto.FLOAT, [1, 32])
    save(helper.make_graph(nodes, "sam3_language_encoder", [tokens], [out]), os.path.join(dirname, "language_encoder.onnx"))
    # decoder
    vf = helper.make_tensor_value_info("vision_features", TensorProto.FLOAT, [1, 3, "H", "W"])
    tf = helper.make_tensor_value_info("text_features", TensorProto.FLOAT, [1, 32])
    nodes = [
        ints("s0", [0]), ints("e1", [1]), ints("ax1", [1]),
        helper.make_node("Slice", ["vision_features", "s0", "e1", "ax1"], ["red"]),  # [1,1,H,W]
        const("half", 0.5), const("ten", 10.0),
        helper.make_node("Sub", ["red", "half"], ["r0"]),
        helper.make_node("Mul", ["r0", "ten"], ["masks"]),
        const("zero", 0.0),
        helper.make_node("Greater", ["text_features", "zero"], ["nz"]),
        helper.make_node("Cast", ["nz"], ["nzf"], to=TensorProto.FLOAT),
        helper.make_node("ReduceSum", ["nzf", "ax1"], ["cnt"], keepdims=1),  # [1,1]
        const("off", 3.5),
        helper.make_node("Sub", ["cnt", "off"], ["logit"]),
        helper.make_node("Sigmoid", ["logit"], ["scores"]),
        const("boxes", [[BOX_NORM]]),
    ]
    outs = [
        helper.make_tensor_value_info("boxes", TensorProto.FLOAT, [1, 1, 4]),
        helper.make_tensor_value_info("scores", TensorProto.FLOAT, [1, 1]),
        helper.make_tensor_value_info("masks", TensorProto.FLOAT, [1, 1, "H", "W"]),
    ]
    save(helper.make_graph(nodes, "sam3_decoder", [vf, tf], outs), os.path.join(dirname, "decoder.onnx"))
    # tokenizer.json: GPT-2 byte symbols (ids 0..255), their `</w>` forms (256..511), merges.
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
    for s in symbols:
        vocab[s] = len(vocab)
    for s in symbols:
        vocab[s + "</w>"] = len(vocab)
    merges = [("r", "e"), ("re", "d</w>"), ("c", "h"), ("a", "i"), ("ch", "ai"), ("chai", "r</w>")]
    for a, b in merges:
        vocab[a + b] = len(vocab)
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    tok = {"model": {"type": "BPE", "vocab": vocab, "merges": [f"{a} {b}" for a, b in merges], "end_of_word_suffix": "</w>"}}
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
    sam3(os.path.join(out, "sam3"))
    mast3r(os.path.join(out, "mast3r.onnx"))
    lpips(os.path.join(out, "lpips.onnx"))
    musiq(os.path.join(out, "musiq.onnx"))
    wrong_names(os.path.join(out, "wrong_names.onnx"))
    wrong_shape(os.path.join(out, "wrong_shape.onnx"))
    future_opset(os.path.join(out, "future_opset.onnx"))
    print(out)


if __name__ == "__main__":
    main()
