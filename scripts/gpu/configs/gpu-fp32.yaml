# Real architectures (seeded random weights, exported by scripts/gpu/export_models.py and
# export_sam3_random.py) on ONNX Runtime's CUDA provider; W=/root/w as in scripts/gpu/env.sh.
# No cpu fallback on purpose: a GPU that cannot be used is an error, not a slow CPU run.
# VLM: the simulated OpenAI-compatible server; SAM 3D: scripts/sam3d_service.py --fake.
backends:
  geometry: { backend: vggt-onnx, model: /root/w/m/vggt-s16-fp32.onnx, max_frames: 16, overlap: 4, providers: [cuda] }
  segment:  { backend: sam3-onnx, dir: /root/w/m/sam3/, score_threshold: 0.0, providers: [cuda] }
  match:    { backend: mast3r-onnx, model: /root/w/m/mast3r-fp32.onnx, input_width: 512, providers: [cuda] }
  asset:    { backend: sam3d-http, url: "http://127.0.0.1:8765", timeout_s: 120 }
  vlm:      { backend: sim }
resources: { gpu: 1, net: 4 }
objects: { concurrency: 4, on_failure: continue }
