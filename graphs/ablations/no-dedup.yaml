# Ablation `no-dedup` (paper Stage 2): every 2D track is its own instance, by the node type
# `dedup.none` in place of spatial deduplication.
version: 1
extends: ../replicate.yaml
description: "Stage 2 ablation: every 2D track is its own instance"
replace:
  instances: { type: dedup.none, inputs: { tracks: tracks.tracks, geometry: geometry.geometry } }
