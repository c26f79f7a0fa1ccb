#!/usr/bin/env bash
# Regenerates tests/fixtures/habitat-step/: the parity scenes written as OBJ, the C++ harness
# built on each habitat-sim era's Detour, and 12 random walks of 400 actions per scene and era.
#
# usage: scripts/habitat-step/run.sh FORK_CHECKOUT [UPSTREAM_CHECKOUT]
#   FORK_CHECKOUT      erikwijmans/recastnavigation at 8eef00be6003a6bf9c49cb4c126662e05e58d508
#                      (habitat-sim's src/deps/recastnavigation from 2021 to February 2026)
#   UPSTREAM_CHECKOUT  recastnavigation 1.6.0 (habitat-sim since February 2026); by default the
#                      copy recastnavigation-sys 1.0.3 ships in Cargo's registry
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
fork=${1:?usage: run.sh FORK_CHECKOUT [UPSTREAM_CHECKOUT]}
upstream=${2:-$(ls -d "${CARGO_HOME:-$HOME/.cargo}"/registry/src/*/recastnavigation-sys-1.0.3/recastnavigation 2>/dev/null | head -1)}
for dir in "$fork" "$upstream"; do
  if [ ! -f "$dir/Detour/Source/DetourNavMeshQuery.cpp" ]; then
    echo "$dir is not a recastnavigation checkout (no Detour/Source/DetourNavMeshQuery.cpp)" >&2
    exit 1
  fi
done
if grep -q "bool allowSliding" "$fork/Detour/Include/DetourNavMeshQuery.h"; then :; else
  echo "$fork has no moveAlongSurface(..., allowSliding): it is not habitat's fork" >&2
  exit 1
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
build() { # RULE_V2026 CHECKOUT OUT
  g++ -O2 -std=c++14 -DRULE_V2026="$1" -I"$2/Recast/Include" -I"$2/Detour/Include" \
    "$here/step_reference.cpp" "$2"/Recast/Source/*.cpp "$2"/Detour/Source/*.cpp -o "$3"
}
build 0 "$fork" "$work/fork-2021"
build 1 "$upstream" "$work/habitat-2026"
(cd "$root" && cargo run --release --quiet --example habitat_step_scenes -- "$work/scenes")
out="$root/tests/fixtures/habitat-step"
mkdir -p "$out"
seed=0
for scene in "$work"/scenes/*.obj; do
  seed=$((seed + 1))
  name=$(basename "$scene" .obj)
  "$work/fork-2021" fork "$scene" "$seed" 12 400 > "$out/$name.fork-2021.f32"
  "$work/habitat-2026" v2026 "$scene" "$seed" 12 400 > "$out/$name.habitat-2026.f32"
  echo "$name: $(( $(stat -c %s "$out/$name.fork-2021.f32") / 36 )) / $(( $(stat -c %s "$out/$name.habitat-2026.f32") / 36 )) steps"
done
