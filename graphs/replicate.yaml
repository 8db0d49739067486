# yaml-language-server: $schema=../docs/graph.schema.json
# The full ReplicateAnyScene method (paper Section 3): casual video in, compositional scene out.
# Every model-backed node takes its backend from the config (configs/*.yaml), so swapping a
# foundation model never touches this file. Ablations (graphs/ablations/) are rewirings of it:
# they remove nodes, replace them by another node type, or wire a port to another source.
version: 1
description: ReplicateAnyScene, full method (discovery, deduplication, optimal view, alignment, refinement)
inputs: { video: Path }
params:
  keyframes: 20          # N_k, space-aware sampling
  iterations: 5          # K
  radius: 3              # r
nodes:
  frames:     { type: io.load_frames, inputs: { source: $video } }
  geometry:   { type: geometry.estimate, inputs: { frames: frames.frames } }
  keyframes:  { type: frames.space_aware_sample, inputs: { geometry: geometry.geometry }, params: { k: $keyframes } }
  closeups:   { type: frames.close_views, inputs: { geometry: geometry.geometry, keyframes: keyframes.indices } }   # + frames that see surfaces much closer (small objects)
  categories: { type: discovery.progressive, inputs: { frames: frames.frames, keyframes: closeups.indices } }
  tracks:     { type: segment.track, inputs: { frames: frames.frames, categories: categories.categories } }
  instances:  { type: dedup.spatial, inputs: { tracks: tracks.tracks, geometry: geometry.geometry }, params: { tau_scale: 3.0, overlap: 0.5 } }
  labels:     { type: dedup.canonical_labels, inputs: { instances: instances.instances, frames: frames.frames } }   # one VLM-voted label per instance
  objects:
    map: labels.instances
    as: instance
    nodes:
      view:  { type: view.select, inputs: { instance: $instance, geometry: geometry.geometry } }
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
      pose:    { type: align.object, inputs: { asset: asset.asset, view: view.view, pose: align.pose, iou_history: align.iou_history, pose_history: align.pose_history } }
    outputs: { object: pose.object, view: view.view }
  room:       { type: refine.room_frame, inputs: { geometry: geometry.geometry } }
  relations:  { type: refine.infer_relations, inputs: { objects: objects.object, instances: labels.instances, frames: frames.frames } }
  # Stage 5: the scene assembled in the room frame, then the relation rules (Scene -> Scene).
  layout:     { type: scene.assemble, inputs: { objects: objects.object, relations: relations.relations, room: room.room, geometry: geometry.geometry, instances: labels.instances } }   # + objects aligned onto a look-alike neighbour moved onto their own lifted points; the worse-aligned copy of an object reconstructed twice dropped
  scene:      { type: refine.apply_rules, inputs: { scene: layout.scene } }
  export:     { type: export.scene, inputs: { scene: scene.scene } }
  sim:        { type: export.sim, inputs: { scene: scene.scene, files: export.files } }   # sim/: MJCF, USD, URDF; adds physics to scene.json
  previews:   { type: export.previews, inputs: { scene: scene.scene, views: objects.view, frames: frames.frames } }   # previews/overview.png, previews/objects.png
outputs: { files: sim.files, previews: previews.files, categories: categories.categories, relations: relations.relations }
