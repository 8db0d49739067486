#!/bin/bash
# Per model: load time, latency, peak GPU memory (one process per model, nvidia-smi sampled).
# Usage: bench_models.sh NAME CONFIG [sections...]
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
NAME=$1; CFG=$2; shift 2
for s in "${@:-geometry segment match}"; do
  for sec in $s; do
    nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits -lms 100 > $W/log/bm-$NAME-$sec.mem.csv &
    SMI=$!
    $RAS bench models --config $CFG --only $sec --runs ${RUNS:-5} 2>&1 | tee $W/log/bm-$NAME-$sec.log
    kill $SMI
    echo "$sec GPU memory used (whole card): before $(head -1 $W/log/bm-$NAME-$sec.mem.csv) MiB, peak $(sort -n $W/log/bm-$NAME-$sec.mem.csv | tail -1) MiB"
  done
done
