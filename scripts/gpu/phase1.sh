#!/bin/bash
# Main run 1: models check on the GPU, then one whole scene (fp32 exports) and its stage table.
# Copies the small results to $OUT.
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
C=$HERE/configs
echo "== models check (fp32)"; $RAS models check --config $C/gpu-fp32.yaml 2>&1 | tee $W/log/check-fp32.txt
echo "== models check (TensorRT)"; timeout 120 $RAS models check --config $C/gpu-trt-fp16.yaml 2>&1 | tail -5 | cut -c1-600 | tee $W/log/check-trt.txt
bash "$HERE/run_scene.sh" scene-fp32 $C/gpu-fp32.yaml
cd $W && tar czf $OUT/results1.tgz --exclude='*.mem.csv' log out/*/run.json out/*/scene.json 2>/dev/null
true
