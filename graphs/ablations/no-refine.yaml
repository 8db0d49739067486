# yaml-language-server: $schema=../../docs/graph.schema.json
# Ablation `no-refine` (paper Stage 5): no relation rules. The rule refiner is removed and the
# exports read the assembled scene (objects in the room frame, the scene graph resolved).
version: 1
extends: ../replicate.yaml
description: "Stage 5 ablation: no relation rules"
remove: [scene]
rewire:
  export.scene: layout.scene
  sim.scene: layout.scene
  previews.scene: layout.scene
