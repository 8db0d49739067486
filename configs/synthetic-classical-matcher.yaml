# Like synthetic.yaml, but alignment uses the real classical matcher (no weights) instead of the simulated one.
# The default: simulated backends for C3DR-Synth scenes. Each reads the scene's ground truth and
# adds the errors the real model makes; every rate below is a knob. These are simulations, not
# the models: for real videos use configs/real-models.yaml.
backends:
  geometry: { backend: sim, depth_noise: 0.01, rotation_noise_deg: 0.2, translation_noise: 0.005 }
  vlm:      { backend: sim, miss_rate: 0.15, synonym_rate: 0.3, hallucination_rate: 0.05, context_penalty: 0.3, relation_error_rate: 0.05 }
  segment:  { backend: sim, miss_rate: 0.05, boundary_noise: 0.3 }
  asset:    { backend: sim, translation_error: 0.15, rotation_error_deg: 8.0, scale_error: 0.1, shape_noise: 0.0, view_sensitivity: 1.0, unseen_shrink: 0.3, unseen_jitter: 0.0, unseen_color_wash: 0.6 }
  match:    { backend: classical }
resources: { gpu: 1, net: 4 }
objects: { concurrency: 4, on_failure: continue }
