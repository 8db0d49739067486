# yaml-language-server: $schema=../../docs/graph.schema.json
# Ablation `max-pixel-view` (paper Stage 3): the view with the largest mask, by the node type
# `view.max_pixels` in place of the lifted-surface-area criterion.
version: 1
extends: ../replicate.yaml
description: "Stage 3 ablation: the view with the largest mask instead of the largest lifted surface"
replace:
  objects/view: { type: view.max_pixels, inputs: { instance: $instance, geometry: geometry.geometry } }
