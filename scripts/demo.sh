#!/usr/bin/env bash
# The main job on the built-in default, on a fresh machine (Rust toolchain, Python 3 with pip):
# provisions .venv (ONNX Runtime + the Rerun viewer, once), then runs `gamap demo`, which
# navigates one val-mini episode with the shipped simulator-trained model (models/sim-clip) and
# zero-shot detection, and writes its views, map and Rerun recording. Extra arguments go to
# `gamap demo` (e.g. --spawn to watch it live).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/venv.sh
exec cargo run --release -- demo "$@"
