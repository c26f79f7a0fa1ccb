#!/usr/bin/env bash
# Provisions the project's .venv with what gamap loads at run time (no Python runs): ONNX Runtime
# for CLIP perception (.venv/.../onnxruntime/capi/libonnxruntime.so*, found by gamap without
# configuration) and the Rerun viewer/CLI matching the rerun crate (0.36.3). Idempotent: a
# complete .venv costs nothing. Sourced by scripts/demo.sh and scripts/test.sh.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
if [ ! -x .venv/bin/rerun ] || ! .venv/bin/python -c 'import onnxruntime' 2>/dev/null; then
  .venv/bin/pip install --quiet --disable-pip-version-check rerun-sdk==0.36.3 onnxruntime==1.32.0
fi
