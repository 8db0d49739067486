#!/bin/bash
# Copies the carried scripts/ and graphs/ (the folder above this one, and graphs/ beside it) into
# $W/tree, where the test binaries' compiled-in paths (/work/wt-gpu-cuda -> $W/tree) find them.
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
mkdir -p $W/tree/nodes/backends /work
rm -rf $W/tree/scripts $W/tree/graphs
cp -r "$HERE/.." $W/tree/scripts
cp -r "$HERE/../../graphs" $W/tree/graphs 2>/dev/null || echo "sync: no graphs/ beside scripts/"
[ -e /work/wt-gpu-cuda ] || ln -s $W/tree /work/wt-gpu-cuda
