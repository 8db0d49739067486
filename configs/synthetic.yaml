# The default: simulated backends for C3DR-Synth scenes (crate ras-sim). Each reads a scene's
# ground truth and adds the errors the real model makes. These are simulations, not the models:
# for real videos use configs/real-models.yaml.
#
# Every error rate is a knob; each backend's defaults live in one place, its config type in
# ras-sim. See them all with:   ras config show configs/synthetic.yaml
# Override one by naming it, e.g.  vlm: { backend: sim, miss_rate: 0.3 }
#
# The ground truth is each section's `ground_truth: SCENE_FOLDER`; left out, `ras run` takes it
# from the --input scene and says so (on stderr and in scene.json's provenance).
backends:
  geometry: { backend: sim }
  vlm:      { backend: sim }
  segment:  { backend: sim }
  asset:    { backend: sim }
  match:    { backend: sim }
resources: { gpu: 1, net: 4 }
objects: { concurrency: 4, on_failure: continue }
