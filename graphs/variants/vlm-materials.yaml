# yaml-language-server: $schema=../../docs/graph.schema.json
# The full method, plus a VLM query for each object's material (wood, metal, glass, ...), which
# export.sim then uses for mass, friction and restitution instead of the category's material.
# Not an ablation: an option for sim-ready scenes where a category says too little (a metal
# chair, a glass table). Costs one VLM query per object; cached like every node.
version: 1
extends: ../replicate.yaml
description: "Full method with VLM-chosen materials for the simulator export"
add:
  materials: { type: refine.materials, inputs: { objects: objects.object, instances: labels.instances, frames: frames.frames } }
rewire:
  sim.materials: materials.materials
