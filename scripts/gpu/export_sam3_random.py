#!/usr/bin/env python3
"""Exports SAM3 with seeded random weights for GPU timing, with a decoder score threshold that
keeps a realistic number of detections:

    python3 scripts/gpu/export_sam3_random.py --bpe bpe_simple_vocab_16e6.txt.gz --out models/sam3 \\
        --keep 0.02

WHY: scripts/export_sam3_onnx.py bakes the processor's confidence threshold into the decoder
(default 0.5). A trained SAM3 keeps a handful of its 200 queries per prompt; an untrained one
scores them all near one value, so a fixed 0.5 keeps either about half of them (100 full-size
masks per prompt and frame, an artificial load on the decoder, the copy to the host and the
tracker) or none (no objects, so nothing downstream runs). This script runs the untrained
decoder once on the exporter's own example inputs, takes the (1 - keep) quantile of the 200
query scores as the threshold, and then runs scripts/export_sam3_onnx.py --random-weights with
it. The threshold is printed and written to OUT/threshold.txt. With a checkpoint use
scripts/export_sam3_onnx.py directly.
"""
import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import torch  # noqa: E402

import export_sam3_onnx as ex  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bpe", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--keep", type=float, default=0.02, help="fraction of the 200 queries kept (default 0.02)")
    a = ap.parse_args()
    model = ex.build(a.bpe, None)
    _, _, enc, lang = ex.example_inputs(model)
    args = (torch.tensor(480, dtype=torch.int64), torch.tensor(640, dtype=torch.int64), *enc, *lang,
            torch.zeros(1, 1, 4), torch.ones(1, 1, dtype=torch.int64), torch.ones(1, 1, dtype=torch.bool))
    with torch.no_grad():
        _, scores, _ = ex.DecoderWrapper(model, ex.make_processor(model, 0.0))(*args)
    s = scores.flatten().float()
    thr = float(torch.quantile(s, 1.0 - a.keep))
    ex.log(f"untrained decoder: {s.numel()} query scores in [{float(s.min()):.4f}, {float(s.max()):.4f}], "
           f"median {float(s.median()):.4f}; threshold keeping {a.keep:.0%}: {thr:.6f}")
    del model
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "threshold.txt"), "w") as f:
        f.write(f"{thr:.6f}\n")
    sys.argv = [ex.__file__, "--random-weights", "--bpe", a.bpe, "--out", a.out, "--score-threshold", f"{thr:.6f}"]
    ex.main()


if __name__ == "__main__":
    main()
