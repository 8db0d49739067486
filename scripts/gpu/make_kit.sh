#!/bin/bash
# Builds the device kit (runs HERE, on the development machine, which reaches the package
# registries; the GPU machine reaches nothing) into DEST (default .gpu, an ignored folder of the
# checkout that the device tool sends: add `/.gpu/` to that checkout's .git/info/exclude):
#
#   DEST/kit/kit.tar    src/vggt (VGGT's package), src/mast3r_src (mast3r/, dust3r/dust3r,
#                       dust3r/croco/{models,utils}: the submodule layout export_models.py checks),
#                       src/bpe_simple_vocab_16e6.txt.gz (CLIP's BPE vocab, from the open_clip_torch
#                       wheel: sam3 0.1.4 does not ship it), whl/ (sam3 0.1.4 and the pure-python
#                       or abi3 packages it imports that the GPU image lacks: ftfy, wcwidth, iopath,
#                       pycocotools)
#   DEST/kit/gl/*.deb   the Vulkan/EGL loaders (the device README's list)
#   DEST/p0..pN/        onnxruntime-gpu's libraries (capi/*.so), tar + xz, split in PART_MB parts
#   DEST/bin/*.xz       the release `ras` and the `gpu_equality` test binary of this checkout
#   DEST/sh/            copies of this checkout's scripts/ and graphs/ (what setup.sh syncs)
#
# Sources are git directories (bare mirrors are fine) given by env: VGGT_GIT (+ VGGT_REV),
# MAST3R_GIT, DUST3R_GIT, CROCO_GIT; dust3r and croco are taken at the commits MASt3R's and
# dust3r's submodule entries name when those commits are present, else at HEAD.
# Steps can be skipped: SKIP="src ort gl bin sh" (any of them).
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
DEST=$(mkdir -p "${1:-.gpu}" && cd "${1:-.gpu}" && pwd)
export CARGO_PROFILE_RELEASE_DEBUG=${CARGO_PROFILE_RELEASE_DEBUG:-false}  # smaller binaries to carry
ORT_VERSION=${ORT_VERSION:-1.32.0}
PART_MB=${PART_MB:-54}  # call 1 carries the tree + kit + sh + p0: under 64 MiB
SKIP=${SKIP:-}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
PIPX="--only-binary=:all: --python-version 3.12 --implementation cp --platform manylinux_2_28_x86_64
  --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64"
skip() { [[ " $SKIP " == *" $1 "* ]]; }

if ! skip src; then
  S=$TMP/kit/src; mkdir -p $S/mast3r_src/dust3r/croco $TMP/kit/whl
  git --git-dir="$VGGT_GIT" archive "${VGGT_REV:-HEAD}" vggt | tar x -C $S
  git --git-dir="$MAST3R_GIT" archive HEAD mast3r | tar x -C $S/mast3r_src
  sub() { git --git-dir="$1" ls-tree HEAD "$2" | awk '$2 == "commit" {print $3}'; }
  have() { [ -n "$2" ] && git --git-dir="$1" cat-file -e "$2^{commit}" 2>/dev/null && echo "$2" || echo HEAD; }
  DREV=$(have "$DUST3R_GIT" "$(sub "$MAST3R_GIT" dust3r)")
  CREV=$(have "$CROCO_GIT" "$(git --git-dir="$DUST3R_GIT" ls-tree "$DREV" croco | awk '{print $3}')")
  echo "dust3r at $DREV, croco at $CREV"
  git --git-dir="$DUST3R_GIT" archive "$DREV" dust3r | tar x -C $S/mast3r_src/dust3r
  git --git-dir="$CROCO_GIT" archive "$CREV" models utils | tar x -C $S/mast3r_src/dust3r/croco
  python3 -m pip download -q --no-deps -d $TMP/dl sam3==0.1.4 open_clip_torch
  unzip -p $TMP/dl/open_clip_torch-*.whl open_clip/bpe_simple_vocab_16e6.txt.gz > $S/bpe_simple_vocab_16e6.txt.gz
  cp $TMP/dl/sam3-*.whl $TMP/kit/whl/
  # shellcheck disable=SC2086
  python3 -m pip download -q --no-deps $PIPX -d $TMP/kit/whl ftfy==6.3.1 wcwidth pycocotools
  python3 -m pip wheel -q --no-deps -w $TMP/kit/whl iopath==0.1.10  # sdist only: built here (pure python)
  mkdir -p $DEST/kit
  tar cf $DEST/kit/kit.tar -C $TMP/kit src whl
  echo "kit.tar: $(du -h $DEST/kit/kit.tar | cut -f1)"
fi

if ! skip gl; then
  mkdir -p $DEST/kit/gl /tmp/amd64/partial
  o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64'
  # shellcheck disable=SC2086
  apt-get $o update > /dev/null
  # shellcheck disable=SC2086
  (cd $DEST/kit/gl && apt-get $o download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
fi

if ! skip ort; then
  # shellcheck disable=SC2086
  python3 -m pip download -q --no-deps $PIPX -d $TMP/ort onnxruntime-gpu==$ORT_VERSION
  (cd $TMP/ort && unzip -q onnxruntime_gpu-*.whl 'onnxruntime/capi/*.so*')
  rm -rf $DEST/p[0-9]*
  (cd $TMP/ort/onnxruntime/capi && tar cf - libonnxruntime.so.$ORT_VERSION libonnxruntime_providers_cuda.so \
     libonnxruntime_providers_shared.so libonnxruntime_providers_tensorrt.so) | xz -9 -T0 > $TMP/ort.tar.xz
  (cd $TMP && split -b ${PART_MB}M -d ort.tar.xz ort.part)
  i=0; for f in $TMP/ort.part*; do mkdir -p $DEST/p$i; mv $f $DEST/p$i/; i=$((i + 1)); done
  ls -la $DEST/p*/
fi

if ! skip bin; then
  (cd $ROOT && cargo build --release -p ras && cargo test --release -p ras-backends --test gpu_equality --no-run)
  T=$(cd $ROOT && cargo test --release -p ras-backends --test gpu_equality --no-run --message-format=json 2>/dev/null \
      | python3 -c 'import json,sys; print([j["executable"] for j in map(json.loads, sys.stdin) if j.get("executable")][-1])')
  mkdir -p $DEST/bin
  xz -9 -T0 -c $ROOT/target/release/ras > $DEST/bin/ras.xz
  xz -9 -T0 -c "$T" > $DEST/bin/gpu_equality.xz
  ls -la $DEST/bin
fi

if ! skip sh; then
  rm -rf $DEST/sh; mkdir -p $DEST/sh
  cp -r $ROOT/scripts $ROOT/graphs $DEST/sh/
fi
du -sh $DEST/*
