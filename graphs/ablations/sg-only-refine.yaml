# yaml-language-server: $schema=../../docs/graph.schema.json
# Ablation `sg-only-refine` (paper Stage 5, SimRecon-style): scene-graph-only placement, by the
# node type `refine.scene_graph` in place of the rule refiner: relations set contacts, rotations
# stay as aligned.
version: 1
extends: ../replicate.yaml
description: "Stage 5 ablation (SimRecon-style): scene-graph-only placement, relations applied without canonical-axis alignment"
replace:
  scene: { type: refine.scene_graph, inputs: { scene: layout.scene } }
