#!/bin/bash
# Step 1 on a fresh GPU machine: unpack the kit (KIT=folder holding kit.tar and gl/*.deb),
# install the carried wheels, start the model exports in the background (MODE: full or fast, see
# exports.sh), make the test scene.
set -u
KIT=$1; MODE=${2:-full}
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
mkdir -p $W/m $W/log $W/out
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.sm,clocks.mem --format=csv
python3 -c 'import torch, onnx; print("torch", torch.__version__, torch.version.cuda, torch.cuda.get_device_name(0), "onnx", onnx.__version__)'
for f in "$KIT"/gl/*.deb; do dpkg -x "$f" /; done; ldconfig
tar xf "$KIT/kit.tar" -C $W
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target $W/site $W/whl/*.whl
bash "$HERE/sync.sh"
bash "$HERE/keep_parts.sh" "$(dirname "$KIT")"
setsid nohup bash "$HERE/exports.sh" $MODE > $W/log/exports.log 2>&1 < /dev/null &
echo $! > $W/log/exports.pid  # setsid: also the process group's id (go.sh's KILL_EXPORTS)
[ -d "$KIT/bin" ] && bash "$HERE/bins.sh" "$KIT/bin"
