#!/bin/bash
# Runs the measuring steps after ready.sh, in order, as far as one call's time allows, and
# remembers what is done ($W/log/step.NAME.done) so that the next call goes on where this one
# stopped: `bash $T/go.sh SECONDS [STEPS...]`.
# A step starts only if its estimated duration fits in what is left of SECONDS; otherwise the
# call ends there (rc 3: steps remain). Estimates: EST_<step> env, else the defaults below; the
# fp16 scene's estimate is the fp32 scene's measured wall time when that exists.
# Steps (default order): check32 (models check on the fp32 exports), scene32 (whole scene + stage
# table), bench32 (per-model load/latency/peak memory), eq (CPU vs CUDA on the real exports),
# scene16, bench16 (the same with the fp16 VGGT/MASt3R exports), trt (TensorRT models check).
# Each step's results are packed into $OUT/results.tgz as soon as it ends.
# Timing steps wait for every export to end first (nothing is timed while an export runs on the
# card); KILL_EXPORTS=1 ends the exports still running instead (setup.sh's process group).
set -o pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
C=$HERE/configs
LIMIT=${1:-540}; shift
STEPS=${*:-check32 scene32 bench32 eq scene16 bench16 trt}
t0=$(date +%s)
left() { echo $(( LIMIT - ($(date +%s) - t0) )); }
declare -A EST=([check32]=60 [scene32]=300 [bench32]=150 [eq]=200 [scene16]=300 [bench16]=110 [trt]=40)
pack() { (cd $W && tar czf ${OUT:-/tmp}/results.tgz --exclude='*.mem.csv' log out/*/run.json out/*/scene.json 2>/dev/null); }

step() {
  case $1 in
    check32) [ -s $W/log/check-fp32.txt ] && { cat $W/log/check-fp32.txt; return 0; }  # ready.sh did it
      timeout "$2" $RAS models check --config $C/gpu-fp32.yaml 2>&1 | tee $W/log/check-fp32.txt ;;
    scene32) timeout "$2" bash "$HERE/run_scene.sh" scene-fp32 $C/gpu-fp32.yaml ;;
    bench32) RUNS=${RUNS:-3} timeout "$2" bash "$HERE/bench_models.sh" fp32 $C/gpu-fp32.yaml geometry segment match 2>&1 | grep -v "^\s*$" ;;
    eq)
      RAS_GPU_EQ_FILES=$W/m/vggt-s2-fp32.onnx,$W/m/mast3r-fp32.onnx,$W/m/mast3r-fp16.onnx,$W/m/sam3/sam3_image_encoder.onnx \
        timeout "$2" $W/bin/gpu_equality --ignored --nocapture --test-threads 1 2>&1 | tee $W/log/equality.txt \
        | grep -E "^(ok|FAIL)|test result|panicked|rel|test " | cut -c1-300 ;;
    scene16) timeout "$2" bash "$HERE/run_scene.sh" scene-fp16 $C/gpu-fp16.yaml ;;
    bench16) RUNS=${RUNS:-3} timeout "$2" bash "$HERE/bench_models.sh" fp16 $C/gpu-fp16.yaml geometry match 2>&1 | grep -v "^\s*$" ;;
    trt) timeout "$2" $RAS models check --config $C/gpu-trt-fp16.yaml 2>&1 | tail -5 | cut -c1-600 | tee $W/log/check-trt.txt ;;
    *) echo "go.sh: unknown step $1"; return 2 ;;
  esac
}

if [ -n "${KILL_EXPORTS:-}" ] && [ ! -e $W/log/exports.done ] && [ -s $W/log/exports.pid ]; then
  echo "== go.sh: ending the exports still running: $(ls $W/log/*.log | xargs grep -L '^EXPORTED' | tr '\n' ' ')"
  kill -- -"$(cat $W/log/exports.pid)"; sleep 3; touch $W/log/exports.done
fi

for s in $STEPS; do
  [ -e $W/log/step.$s.done ] && continue
  est=${EST[$s]:-120}
  v=EST_$s; [ -n "${!v:-}" ] && est=${!v}
  if [ $s = scene16 ] && [ -z "${EST_scene16:-}" ] && [ -e $W/log/scene-fp32.time ]; then
    est=$(awk '{for (i = 1; i <= NF; i++) if ($i == "wall") {printf "%d", $(i + 1) + 30; exit}}' $W/log/scene-fp32.time)
    est=${est:-300}
  fi
  if [ $s != check32 ] && [ $s != trt ]; then
    while [ ! -e $W/log/exports.done ] && [ "$(left)" -gt "$est" ]; do sleep 5; done
    [ -e $W/log/exports.done ] || { echo "== go.sh: exports still running, $(left) s left: stopping (next: $s)"; pack; exit 3; }
  fi
  l=$(left)
  if [ "$l" -lt "$est" ]; then
    echo "== go.sh: $s needs ~${est} s, ${l} s left in this call: stopping (next: $s)"
    pack; exit 3
  fi
  echo "== go.sh: $s (est ${est} s, ${l} s left) $(date -u +%T)"
  ts=$(date +%s)
  step $s $(( l - 5 ))
  rc=${PIPESTATUS[0]}
  echo "== go.sh: $s rc $rc in $(( $(date +%s) - ts )) s"
  touch $W/log/step.$s.done
  pack
done
echo "== go.sh: all steps done $(date -u +%T)"
