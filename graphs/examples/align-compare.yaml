# yaml-language-server: $schema=../../docs/graph.schema.json
# Stage 4 twice in one run, for `ras bench stages`: the full method's iteration scope of node
# types (render.views, match.correspondences, geometry.lift, solve.umeyama, score.mask_iou) and,
# beside it on the same objects, the coarse `align.render_match_optimize` node that runs the same
# loop inside one node. Both read the same inputs and run concurrently, so their node-seconds
# compare under the same load:
#   ras run graphs/examples/align-compare.yaml -i video=SCENE -o OUT --config configs/synthetic.yaml
#   ras bench stages OUT/run.json
version: 1
extends: ../replicate.yaml
description: "Stage 4 as node types and as the coarse node, side by side (a benchmark)"
add:
  objects/coarse: { type: align.render_match_optimize, inputs: { asset: asset.asset, view: view.view, instance: $instance, frames: frames.frames, geometry: geometry.geometry }, params: { iterations: $iterations, radius: $radius } }
