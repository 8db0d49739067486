#!/bin/bash
# Copies the carried scripts/ and graphs/ (the folder above this one, and graphs/ beside it) into
# $W/tree, where the test binaries' compiled-in paths find them: the checkouts the binaries may
# have been built in (/work/wt-gpu-cuda, /work/wt-gpu-run; RAS_BUILD_DIRS to name others) are
# linked to $W/tree.
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
mkdir -p $W/tree/crates/ras-backends /work
rm -rf $W/tree/scripts $W/tree/graphs
cp -r "$HERE/.." $W/tree/scripts
cp -r "$HERE/../../graphs" $W/tree/graphs 2>/dev/null || echo "sync: no graphs/ beside scripts/"
for d in ${RAS_BUILD_DIRS:-/work/wt-gpu-cuda /work/wt-gpu-run}; do [ -e $d ] || ln -s $W/tree $d; done
