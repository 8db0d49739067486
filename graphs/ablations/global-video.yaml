# yaml-language-server: $schema=../../docs/graph.schema.json
# Ablation `global-video` (paper Stage 1): all keyframes in one VLM query, by the node type
# `discovery.global` in place of progressive discovery.
version: 1
extends: ../replicate.yaml
description: "Stage 1 ablation: all keyframes in one VLM query"
replace:
  categories: { type: discovery.global, inputs: { frames: frames.frames, keyframes: closeups.indices } }
