#!/usr/bin/env bash
# The main job on the built-in default, on a fresh machine (Rust toolchain, Python 3 with pip):
# provisions .venv (ONNX Runtime + the Rerun viewer, once) while the release build compiles,
# then runs `gamap demo`, which navigates one val-mini episode with the shipped
# simulator-trained model (models/sim-clip-2) and zero-shot detection, and writes its views, map
# and Rerun recording. Extra arguments go to `gamap demo` (e.g. --spawn to watch it live in
# .venv's viewer).
set -euo pipefail
cd "$(dirname "$0")/.."
# pip's downloads overlap the compile instead of preceding it (a fresh machine's first run).
scripts/venv.sh &
venv=$!
# CMake and libclang for the navmesh library's build (apt-get, once).
scripts/buildtools.sh
cargo build --release
wait "$venv"
exec cargo run --release -- demo "$@"
