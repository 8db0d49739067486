# yaml-language-server: $schema=../../docs/graph.schema.json
# Ablation `single-frame-merge` (paper Stage 1): each keyframe queried independently and the
# answers unioned, by the node type `discovery.single_frame` in place of progressive discovery.
version: 1
extends: ../replicate.yaml
description: "Stage 1 ablation: query each keyframe independently and union the answers"
replace:
  categories: { type: discovery.single_frame, inputs: { frames: frames.frames, keyframes: closeups.indices } }
