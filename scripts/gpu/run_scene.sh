#!/bin/bash
# One whole scene with real architectures: NAME CONFIG. Starts the fake SAM 3D service if needed,
# samples GPU memory every 200 ms while `ras run` works, then prints the per-stage table.
# Leaves $W/out/NAME (outputs, run.json), $W/log/NAME.{log,mem.csv,time}.
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
NAME=$1; CFG=$2
if ! (exec 3<>/dev/tcp/127.0.0.1/8765) 2>/dev/null; then
  setsid nohup python3 $W/tree/scripts/sam3d_service.py --fake --port 8765 > $W/log/sam3d.log 2>&1 < /dev/null &
  sleep 2
fi
nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits -lms 200 > $W/log/$NAME.mem.csv &
SMI=$!
t0=$(date +%s.%N)
$RAS -v run $W/tree/graphs/replicate.yaml -i video=$W/scene -o $W/out/$NAME --config $CFG \
  --cache-dir $W/cache-$NAME > $W/log/$NAME.log 2>&1
rc=$?
t1=$(date +%s.%N)
kill $SMI
echo "$NAME: rc $rc, wall $(awk "BEGIN{print $t1 - $t0}") s, GPU memory used: before $(head -1 $W/log/$NAME.mem.csv) MiB, peak $(sort -n $W/log/$NAME.mem.csv | tail -1) MiB" | tee $W/log/$NAME.time
grep -E "execution provider|WARN|ERROR" $W/log/$NAME.log | head -20
$RAS bench stages $W/out/$NAME | tee $W/log/$NAME.stages
