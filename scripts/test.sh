#!/usr/bin/env bash
# The tests, on a fresh machine (Rust toolchain, Python 3 with pip): the README's test command,
# and what CI (.ci/run) runs.
set -euo pipefail
cd "$(dirname "$0")/.."
# The project's .venv holds what gamap loads at run time (no Python runs): ONNX Runtime for the
# CLIP perception tests (.venv/.../onnxruntime/capi/libonnxruntime.so*) and the Rerun CLI matching
# the rerun crate (0.36.3), with which the recording tests also check files (`rerun rrd verify`).
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
if [ ! -x .venv/bin/rerun ] || ! .venv/bin/python -c 'import onnxruntime' 2>/dev/null; then
  .venv/bin/pip install --quiet --disable-pip-version-check rerun-sdk==0.36.3 onnxruntime==1.32.0
fi
# The full run (no arguments, as CI) also executes the figures notebook on the committed sweep
# fixture (it installs matplotlib, nbclient, nbformat, ipykernel into .venv when missing); first,
# so that cargo's summary closes the output.
if [ $# -eq 0 ]; then
  scripts/notebook.sh
fi
cargo test --release "$@"
