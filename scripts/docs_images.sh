#!/usr/bin/env bash
# Regenerates the simulator pictures in docs/ (RGB | depth | parts strips and a top-down map).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=target/release/gamap
tmp=$(mktemp -d)
render() { # name x y yaw
  "$bin" sim render --house 1000 --x "$2" --y "$3" --yaw-deg "$4" --out "$tmp/$1" >/dev/null
  cp "$tmp/$1/strip.png" "docs/render_$1.png"
}
render living_room 1.2 6.0 60
render sofa 2.5 9.5 -120
render bedroom 6.5 9.8 -115
"$bin" sim map --split val-mini --episode 1000-1 --out docs/topdown_1000-1.png >/dev/null
rm -rf "$tmp"
echo "wrote docs/render_{living_room,sofa,bedroom}.png and docs/topdown_1000-1.png"
