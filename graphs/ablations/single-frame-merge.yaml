# Ablation `single-frame-merge`: generated from graphs/replicate.yaml, differing only in the graph param `discovery` (single_frame).
# The full ReplicateAnyScene method (paper Section 3): casual video in, compositional scene out.
# Every model-backed node takes its backend from the config (configs/*.yaml), so swapping a
# foundation model never touches this file. Ablations (graphs/ablations/) differ only in params
# and wiring.
version: 1
description: "Stage 1 ablation: query each keyframe independently and union the answers"
inputs: { video: Path }
params:
  keyframes: 20          # N_k, space-aware sampling
  discovery: single_frame # progressive | single_frame | global
  dedup: true            # spatial-guided deduplication
  view: surface_area     # surface_area | pixel_area
  align: visual          # visual | icp | none
  iterations: 5          # K
  radius: 3              # r
  refine: true           # relation rules
  refine_axes: true      # rules align canonical axes (false: scene-graph-only placement)
nodes:
  frames:     { type: io.load_frames, inputs: { source: $video } }
  geometry:   { type: geometry.estimate, inputs: { frames: frames.frames } }
  keyframes:  { type: frames.space_aware_sample, inputs: { geometry: geometry.geometry }, params: { k: $keyframes } }
  categories: { type: discovery.progressive, inputs: { frames: frames.frames, keyframes: keyframes.indices }, params: { mode: $discovery } }
  tracks:     { type: segment.track, inputs: { frames: frames.frames, categories: categories.categories } }
  instances:  { type: dedup.spatial, inputs: { tracks: tracks.tracks, geometry: geometry.geometry }, params: { enabled: $dedup, tau_scale: 3.0, overlap: 0.5 } }
  objects:
    map: instances.instances
    as: instance
    nodes:
      view:  { type: view.select, inputs: { instance: $instance, geometry: geometry.geometry }, params: { criterion: $view } }
      asset: { type: asset.generate, inputs: { frames: frames.frames, geometry: geometry.geometry, view: view.view } }
      pose:
        type: align.render_match_optimize
        inputs: { asset: asset.asset, view: view.view, instance: $instance, frames: frames.frames, geometry: geometry.geometry }
        params: { method: $align, iterations: $iterations, radius: $radius }
    outputs: { object: pose.object }
  room:       { type: refine.room_frame, inputs: { geometry: geometry.geometry } }
  relations:  { type: refine.infer_relations, inputs: { objects: objects.object, instances: instances.instances, frames: frames.frames } }
  scene:      { type: refine.apply_rules, inputs: { objects: objects.object, relations: relations.relations, room: room.room, geometry: geometry.geometry, frames: frames.frames }, params: { enabled: $refine, align_axes: $refine_axes } }
  export:     { type: export.scene, inputs: { scene: scene.scene } }
  sim:        { type: export.sim, inputs: { scene: scene.scene, files: export.files } }   # sim/: MJCF, USD, URDF; adds physics to scene.json
outputs: { files: sim.files, categories: categories.categories, relations: relations.relations }
