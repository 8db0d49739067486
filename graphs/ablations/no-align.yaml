# yaml-language-server: $schema=../../docs/graph.schema.json
# Ablation `no-align` (paper Stage 4): the full method without the iteration scope; the object
# keeps the asset generator's T0 (scored once, for the report).
version: 1
extends: ../replicate.yaml
description: "Stage 4 ablation: keep the asset generator's initial pose T0"
remove: [objects/align]
replace:
  objects/pose: { type: align.object, inputs: { asset: asset.asset, view: view.view, pose: t0.pose, iou: score0.iou }, params: { label: none } }
