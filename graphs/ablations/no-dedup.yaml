# yaml-language-server: $schema=../../docs/graph.schema.json
# Ablation `no-dedup` (paper Stage 2): every 2D track is its own instance, by the node type
# `dedup.none` in place of spatial deduplication. The label vote after it still renames and
# drops, but must not merge instances again (that would be deduplication by another door), so
# its merge step is off here, and so is the scene assembly's merge of objects reconstructed
# twice (deduplication after alignment).
version: 1
extends: ../replicate.yaml
description: "Stage 2 ablation: every 2D track is its own instance"
replace:
  instances: { type: dedup.none, inputs: { tracks: tracks.tracks, geometry: geometry.geometry } }
  labels:    { type: dedup.canonical_labels, inputs: { instances: instances.instances, frames: frames.frames }, params: { merge: false } }
  layout:    { type: scene.assemble, inputs: { objects: objects.object, relations: relations.relations, room: room.room, geometry: geometry.geometry, instances: labels.instances }, params: { merge_duplicates: false } }
