# The full ReplicateAnyScene method (paper Section 3): casual video in, compositional scene out.
# Every model-backed node takes its backend from the config (configs/*.yaml), so swapping a
# foundation model never touches this file. Ablations (graphs/ablations/) differ only in params
# and wiring.
version: 1
description: ReplicateAnyScene, full method (discovery, deduplication, optimal view, alignment, refinement)
inputs: { video: Path }
params:
  keyframes: 20          # N_k, space-aware sampling
  discovery: progressive # progressive | single_frame | global
  dedup: true            # spatial-guided deduplication
  view: surface_area     # surface_area | pixel_area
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
  labels:     { type: dedup.canonical_labels, inputs: { instances: instances.instances, frames: frames.frames }, params: { merge: $dedup } }   # one VLM-voted label per instance
  objects:
    map: labels.instances
    as: instance
    nodes:
      view:  { type: view.select, inputs: { instance: $instance, geometry: geometry.geometry }, params: { criterion: $view } }
      asset: { type: asset.generate, inputs: { frames: frames.frames, geometry: geometry.geometry, view: view.view } }
      # Stage 4: views V = k*±r; T0 rendered and scored; then K iterations of
      # render T(i-1) → match real vs rendered → lift both sides → robust Umeyama → render → IoU,
      # keeping the iterate with the best mean mask IoU (T0 included).
      views:   { type: align.views, inputs: { view: view.view, instance: $instance, asset: asset.asset, frames: frames.frames, geometry: geometry.geometry }, params: { radius: $radius } }
      t0:      { type: asset.initial_pose, inputs: { asset: asset.asset } }
      render0: { type: render.views, inputs: { asset: asset.asset, pose: t0.pose, views: views.views } }
      score0:  { type: score.mask_iou, inputs: { renders: render0.renders, views: views.views } }
      align:
        iterate: { times: $iterations, keep: best_by(iou), stop: solve.stop }
        as: i
        state: { pose: t0.pose, renders: render0.renders, iou: score0.iou }
        nodes:
          match:  { type: match.correspondences, inputs: { views: views.views, renders: $renders, pose: $pose, iteration: $i } }
          lift:   { type: geometry.lift, inputs: { matches: match.matches, renders: $renders, views: views.views } }
          solve:  { type: solve.umeyama, inputs: { pairs: lift.pairs, pose: $pose, views: views.views, iteration: $i } }
          render: { type: render.views, inputs: { asset: asset.asset, pose: solve.pose, views: views.views } }
          score:  { type: score.mask_iou, inputs: { renders: render.renders, views: views.views } }
        next: { pose: solve.pose, renders: render.renders, iou: score.iou }
      pose:    { type: align.object, inputs: { asset: asset.asset, view: view.view, pose: align.pose, iou_history: align.iou_history } }
    outputs: { object: pose.object }
  room:       { type: refine.room_frame, inputs: { geometry: geometry.geometry } }
  relations:  { type: refine.infer_relations, inputs: { objects: objects.object, instances: labels.instances, frames: frames.frames } }
  scene:      { type: refine.apply_rules, inputs: { objects: objects.object, relations: relations.relations, room: room.room, geometry: geometry.geometry, frames: frames.frames }, params: { enabled: $refine, align_axes: $refine_axes } }
  export:     { type: export.scene, inputs: { scene: scene.scene } }
  sim:        { type: export.sim, inputs: { scene: scene.scene, files: export.files } }   # sim/: MJCF, USD, URDF; adds physics to scene.json
outputs: { files: sim.files, categories: categories.categories, relations: relations.relations }
