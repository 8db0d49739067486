# Environment for running ras and its tests from the repository root: `source scripts/env.sh`.
_ras_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  _ort_dir="$(python3 -c 'import onnxruntime, os; print(os.path.join(os.path.dirname(onnxruntime.__file__), "capi"))' 2>/dev/null || true)"
  if [ -n "$_ort_dir" ]; then
    _ort_lib="$(ls "$_ort_dir"/libonnxruntime.so* 2>/dev/null | head -n1 || true)"
    [ -n "$_ort_lib" ] && export ORT_DYLIB_PATH="$_ort_lib"
  fi
fi
export GLTF_VALIDATOR_DIR="${GLTF_VALIDATOR_DIR:-$_ras_root/.tools/node_modules/gltf-validator}"
