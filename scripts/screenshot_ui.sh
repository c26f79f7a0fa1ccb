#!/usr/bin/env bash
# The pictures of the panel in docs/panel.md:
#   docs/ui_panel.png   the panel (`gamap ui`) under Xvfb, eframe's OpenGL backend on Mesa
#                       llvmpipe, after it ran one episode (`--run --screenshot`), with the
#                       preview on step PREVIEW_STEP of that run, pinned (Compare), after the
#                       edit EDIT (`--preview-step`, `--edit`);
#   docs/ui_viewer.png  the .rrd that run wrote, in the stock Rerun web viewer
#                       (scripts/screenshot_recording.sh: headless Chromium).
#
#   scripts/screenshot_ui.sh [EPISODE] [STEP]     (defaults: 1000-0, the run's last step)
#
# Env: GAMAP (default: the release binary under $CARGO_TARGET_DIR or target/), EVAL (a
# `gamap eval --out` folder to open, so the episode list shows its outcomes), PREVIEW_STEP
# (default 10), EDIT (default "geometric 1=screen"), PANEL_ONLY=1 (skip the viewer picture,
# which needs headless Chromium), SIZE (the screen and window, default 1400x1000), PANEL_OUT
# (default docs/ui_panel.png).
# Needs Xvfb (apt-get install xvfb) and Mesa's libGL (libgl1-mesa-dri).
set -euo pipefail
cd "$(dirname "$0")/.."

EPISODE=${1:-1000-0}
STEP=${2:-}
GAMAP=${GAMAP:-${CARGO_TARGET_DIR:-target}/release/gamap}
[ -x "$GAMAP" ] || { echo "screenshot_ui: no $GAMAP; cargo build --release first" >&2; exit 1; }
command -v Xvfb >/dev/null || { echo "screenshot_ui: no Xvfb; apt-get install xvfb" >&2; exit 1; }

SCRATCH=$(mktemp -d -t gamap-ui-shot.XXXXXX)
XVFB_PID=
cleanup() {
  if [ -n "$XVFB_PID" ] && kill -0 "$XVFB_PID" 2>/dev/null; then
    kill "$XVFB_PID" 2>/dev/null || true
    wait "$XVFB_PID" 2>/dev/null || true
  fi
  rm -rf "$SCRATCH"
}
trap cleanup EXIT INT TERM

# A free display number.
D=99
while [ -e "/tmp/.X11-unix/X$D" ] || [ -e "/tmp/.X$D-lock" ]; do D=$((D + 1)); done
SIZE=${SIZE:-1400x1000}
Xvfb ":$D" -screen 0 "${SIZE}x24" -nolisten tcp >"$SCRATCH/xvfb.log" 2>&1 &
XVFB_PID=$!
for _ in $(seq 50); do [ -e "/tmp/.X11-unix/X$D" ] && break; sleep 0.1; done

EVAL_ARGS=()
[ -n "${EVAL:-}" ] && EVAL_ARGS=(--eval "$EVAL")
DISPLAY=":$D" LIBGL_ALWAYS_SOFTWARE=1 "$GAMAP" ui --episode "$EPISODE" "${EVAL_ARGS[@]}" \
  --record-dir "$SCRATCH/recordings" --run --preview-step "${PREVIEW_STEP:-10}" \
  --edit "${EDIT:-geometric 1=screen}" --window-size "$SIZE" --screenshot "${PANEL_OUT:-docs/ui_panel.png}" \
  | tee "$SCRATCH/ui.out"
[ "${PANEL_ONLY:-0}" = 1 ] && exit 0
RRD=$(ls "$SCRATCH"/recordings/*.rrd | head -1)
[ -f "$RRD" ] || { echo "screenshot_ui: the panel wrote no recording" >&2; exit 1; }
if [ -z "$STEP" ]; then
  # The run's last step (steps are numbered from 0): its outcome line says how many it took.
  STEPS=$(grep -o '[0-9]* steps' "$SCRATCH/ui.out" | head -1 | cut -d' ' -f1)
  STEP=$((STEPS - 1))
fi
cp "$RRD" "$SCRATCH/panel_run.rrd"
GAMAP="$GAMAP" scripts/screenshot_recording.sh "$SCRATCH/panel_run.rrd" "$STEP" docs/ui_viewer.png
