#!/bin/bash
# Joins the carried parts of onnxruntime-gpu's libraries (ort.tar.xz split into parts; default:
# $W/parts/ort.part*, see keep_parts.sh) into $W/ort and says what the CUDA and TensorRT
# providers link against.
HERE=$(cd "$(dirname "$0")" && pwd)
source "$HERE/env.sh"
mkdir -p $W/ort
[ $# -gt 0 ] || set -- $W/parts/ort.part*
cat "$@" | xz -d -T0 | tar x -C $W/ort || { echo "ORT parts incomplete"; exit 1; }
ls -la $W/ort
echo "== CUDA provider: unresolved libraries"; ldd $W/ort/libonnxruntime_providers_cuda.so | grep "not found" || echo "(none)"
echo "== TensorRT provider: unresolved libraries"; ldd $W/ort/libonnxruntime_providers_tensorrt.so | grep "not found" || echo "(none)"
