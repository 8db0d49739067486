# Real foundation models. Swapping a model is a change here, never in a graph.
# Check that everything loads with:   ras models check --config configs/real-models.yaml
# Relative paths resolve against this file's folder (configs/), so models/ means configs/models/.
# No weights can be downloaded by ras: export or place them yourself.
# GPU: the ONNX backends run on the first usable entry of `providers` (cpu, cuda, cuda:N,
# tensorrt). CUDA needs ONNX Runtime's GPU build: `pip install onnxruntime-gpu` and point
# ORT_DYLIB_PATH at its onnxruntime/capi/libonnxruntime.so.* (onnxruntime-gpu 1.32 is built
# for CUDA 13 and cuDNN 9, which must be on the library path). `cpu` last in the list is the
# fallback; without it a missing GPU is an error, not a silent 100x slow-down. Leaving
# `providers` out uses env RAS_ORT_PROVIDERS (e.g. `cuda,cpu`), else cpu. `ras models check`
# prints which provider each model got.
backends:
  # VGGT exported to ONNX: input `images` [S,3,H,518] in [0,1]; outputs `extrinsics` [S,3,4] and
  # `intrinsics` [S,3,3] (or `pose_enc` / `pose_encoding` [S,9]), `depth_map`, `depth_confidence`,
  # `point_map`, `point_confidence`; extra outputs are ignored, so the common community exporter's
  # file (static 518x518, also `unprojected_points`) drops in. Long videos run in chunks of
  # max_frames, aligned by Sim3 on `overlap` frames.
  # A static-size export (the exporter's default 518x518) gets VGGT's own "pad" preprocessing
  # (frame centred on white), not a squash. If ONNX Runtime refuses a dynamo-exported file with
  # "Einsum bound to different types (tensor(float) and tensor(double))", the exporter dropped
  # the float32 -> float64 promotion of VGGT's DPT sin/cos position embedding: cast the float32
  # operand of those Einsum nodes to double (what PyTorch computes) and save the graph again.
  geometry: { backend: vggt-onnx, model: models/vggt-1b.onnx, input_width: 518, max_frames: 32, overlap: 4, providers: [cuda, cpu] }
  # SAM3 image path, a three-file export + CLIP tokenizer in one folder. Either public layout works
  # unchanged (recognised by file name; set image_encoder / language_encoder / decoder for others,
  # e.g. quantised *-q4f16.onnx files):
  #  - exported from the `sam3` package: sam3_image_encoder.onnx (`image` uint8 [3,1008,1008]),
  #    sam3_language_encoder.onnx (`tokens` int64 [1,32]), sam3_decoder.onnx (boxes, scores,
  #    masks), plus CLIP's merges file bpe_simple_vocab_16e6.txt.gz next to them (or set
  #    `tokenizer:`). Make them from a local checkpoint with
  #      python3 scripts/export_sam3_onnx.py --checkpoint sam3.pt --bpe bpe_simple_vocab_16e6.txt.gz --out configs/models/sam3-onnx
  #    The image encoder takes about 75 s per frame on 2 CPU cores: use a GPU (`providers`);
  #  - exported from `transformers` (Sam3Model): vision-encoder.onnx, text-encoder.onnx,
  #    geo-encoder-mask-decoder.onnx (or decoder.onnx), tokenizer.json.
  # Tracking across frames is ras's (mask IoU).
  segment:  { backend: sam3-onnx, dir: models/sam3-onnx/, score_threshold: 0.5, providers: [cuda, cpu] }
  # MASt3R exported to ONNX (`img1`, `img2` -> `desc1`, `desc2`, f32 or f16); the community
  # exporter's file (`true_shape1/2` inputs, `desc_1`, `desc_2` outputs) also drops in.
  # Matching is MASt3R's own fast_reciprocal_NNs (stride-8 start grid, dense reciprocal search,
  # 3 px border filter in model pixels).
  # `backend: classical` needs no weights (Shi-Tomasi + BRIEF + mutual check).
  match:    { backend: mast3r-onnx, model: models/mast3r.onnx, input_width: 512, stride: 8, border_px: 3, providers: [cuda, cpu] }
  # SAM 3D Objects runs as a Python service beside its weights, in SAM 3D's own environment:
  #   SAM3D_OBJECTS_DIR=/path/to/sam-3d-objects \
  #     python3 scripts/sam3d_service.py --port 8765 --adapter sam3d_objects_adapter:generate
  # (scripts/sam3d_objects_adapter.py calls its public Inference API and converts the frames;
  # `python3 scripts/verify_sam3d_adapter.py --sam3d-objects /path/to/sam-3d-objects` checks
  # those conversions against SAM 3D's own code; another adapter module:function works too,
  # see sam3d_service.py's docstring).
  asset:    { backend: sam3d-http, url: "http://127.0.0.1:8765", timeout_s: 600 }
  # Any OpenAI-compatible server: vLLM (`vllm serve Qwen/Qwen3-VL-8B-Instruct`), SGLang,
  # llama.cpp server (with --mmproj), or Ollama (`base_url: http://127.0.0.1:11434/v1`).
  vlm:      { backend: openai, base_url: "http://127.0.0.1:8000/v1", model: Qwen/Qwen3-VL-8B-Instruct, api_key_env: OPENAI_API_KEY, timeout_s: 120, max_retries: 3, max_concurrency: 4 }
resources: { gpu: 1, net: 4 }
objects: { concurrency: 4, on_failure: continue }
