#!/bin/bash
# Prints where the background work stands (logs' tails, GPU memory), optionally waiting up to
# $2 seconds for the marker file $1 (relative to $W/log) to appear.
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
if [ -n "${1:-}" ]; then
  end=$(( $(date +%s) + ${2:-0} ))
  while [ ! -e "$W/log/$1" ] && [ $(date +%s) -lt $end ]; do sleep 5; done
fi
date -u +%T
for f in $W/log/*.log; do echo "== $f"; tail -n ${TAILN:-4} "$f" | cut -c1-400; done
ls $W/log
nvidia-smi --query-gpu=memory.used,utilization.gpu --format=csv,noheader
ls -la $W/m 2>/dev/null | tail -n +2
