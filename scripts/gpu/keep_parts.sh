#!/bin/bash
# Copies whatever parts of onnxruntime-gpu this call carried (REPO/.gpu/p*/ort.part*) into
# $W/parts. Needed because each call's carry replaces the carried folder: a part sent in an
# earlier call is gone from the working tree by the next one.
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
mkdir -p $W/parts
cp "${1:-.gpu}"/p*/ort.part* $W/parts/ 2>/dev/null
ls -la $W/parts
