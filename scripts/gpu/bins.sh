#!/bin/bash
# Installs the carried binaries (DIR/*.xz: ras, gpu_equality) into $W/bin and, once, makes the
# test scene (C3DR-Synth seed 1, 120 frames, 640x480) with them.
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
mkdir -p $W/bin
for f in "$1"/*.xz; do xz -d -c "$f" > $W/bin/$(basename "$f" .xz); done
chmod +x $W/bin/*
ls -la $W/bin
if [ ! -d $W/scene ]; then
  t=$(date +%s)
  $RAS synth --seed 1 --frames 120 --out $W/scene 2>&1 | tail -3
  echo "synth: $(( $(date +%s) - t )) s"; ls $W/scene | head; ls $W/scene/frames | wc -l
fi
