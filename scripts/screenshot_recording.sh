#!/usr/bin/env bash
# A screenshot of a recording in the stock Rerun viewer (0.36.3, web mode) at a given step.
#
#   scripts/screenshot_recording.sh [RECORDING.rrd | demo | PAGE_URL] [STEP[,STEP2,...]] [OUT.png]
#   (defaults: demo, step 95, docs/demo_viewer.png; WIDTH/HEIGHT, default 1600x900; CLICK=X,Y
#   clicks there once the recording is open, e.g. on a tab of the layout)
#
# Several steps are shot in one page load, each to OUT_<step>.png. A PAGE_URL (http://…, e.g. the
# page `gamap demo --web` prints) is a web viewer already serving: it is only opened.
#
# `demo` records the demo episode (`gamap demo`, the same run as recordings/demo.rrd) with
# `--record-until STEP`: a whole long recording can exceed the web viewer's memory budget
# (it stops answering while it evicts data), and steps after STEP do not change the picture at
# STEP except for the time axis of the plots. GAMAP=path/to/gamap uses that binary instead of
# `cargo run --release`.
#
# Uses .venv/bin/rerun (made with `pip install rerun-sdk==0.36.3` if missing), Debian's chromium
# (installed with apt-get when missing and running as root) and the npm package playwright-core,
# installed into a scratch folder ($GAMAP_SCREENSHOT_DEPS, default ~/.cache/gamap/screenshot),
# never into the repository. The viewer binds 127.0.0.1 on free ports and is stopped on exit.
set -euo pipefail
cd "$(dirname "$0")/.."

RRD=${1:-demo}
STEP=${2:-95}
OUT=${3:-docs/demo_viewer.png}
WIDTH=${WIDTH:-1600}
HEIGHT=${HEIGHT:-900}
TIMEOUT_S=${TIMEOUT_S:-300}
DEPS=${GAMAP_SCREENSHOT_DEPS:-${XDG_CACHE_HOME:-$HOME/.cache}/gamap/screenshot}
PLAYWRIGHT_VERSION=1.66.0
export RERUN_ANALYTICS=0

die() { echo "screenshot_recording: $*" >&2; exit 1; }

SCRATCH=$(mktemp -d -t gamap-screenshot.XXXXXX)
VIEWER_PID=
NODE_PID=
cleanup() {
  # Node first (playwright closes its Chromium when node exits), then the viewer.
  for pid in $NODE_PID $VIEWER_PID; do
    if kill -0 "$pid" 2>/dev/null; then
      kill "$pid" 2>/dev/null || true
      wait "$pid" 2>/dev/null || true
    fi
  done
  rm -rf "$SCRATCH"
}
trap cleanup EXIT INT TERM
PAGE=
case "$RRD" in http://*) PAGE=$RRD ;; esac
if [ "$RRD" = demo ]; then
  [ "${STEP#*,}" = "$STEP" ] || die "the demo is recorded up to one step: give one STEP, or a recording"
  RRD="$SCRATCH/demo_until_$STEP.rrd"
  if [ -n "${GAMAP:-}" ]; then
    "$GAMAP" demo --out "$SCRATCH/demo" --record "$RRD" --record-until "$STEP" >&2
  else
    cargo run --release --quiet -- demo --out "$SCRATCH/demo" --record "$RRD" --record-until "$STEP" >&2
  fi
fi
[ -n "$PAGE" ] || [ -f "$RRD" ] || die "no recording $RRD; make one with: cargo run --release -- demo"

if [ ! -x .venv/bin/rerun ]; then
  python3 -m venv .venv
  .venv/bin/pip install --quiet --disable-pip-version-check rerun-sdk==0.36.3
fi
# The viewer binary itself: .venv/bin/rerun is a Python wrapper whose child would outlive a kill.
RERUN_BIN=$(.venv/bin/python -c 'import os, rerun_cli; print(os.path.join(os.path.dirname(rerun_cli.__file__), "rerun"))')
[ -x "$RERUN_BIN" ] || die "no rerun binary at $RERUN_BIN; reinstall with .venv/bin/pip install rerun-sdk==0.36.3"
CHROMIUM=${CHROMIUM:-/usr/bin/chromium}
if [ ! -x "$CHROMIUM" ]; then
  [ "$(id -u)" = 0 ] || die "no $CHROMIUM: install Debian's chromium (apt-get install chromium) or set CHROMIUM"
  apt-get install -y -qq chromium >/dev/null
fi
if [ ! -f "$DEPS/node_modules/playwright-core/package.json" ]; then
  mkdir -p "$DEPS"
  npm install --prefix "$DEPS" --no-save --no-audit --no-fund --silent "playwright-core@$PLAYWRIGHT_VERSION"
fi

if [ -z "$PAGE" ]; then
  free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
  GRPC_PORT=$(free_port)
  WEB_PORT=$(free_port)
  [ "$GRPC_PORT" != "$WEB_PORT" ] || WEB_PORT=$(free_port)

  LOG="$SCRATCH/viewer.log"

  "$RERUN_BIN" --serve-web --bind 127.0.0.1 --port "$GRPC_PORT" \
    --web-viewer-port "$WEB_PORT" "$RRD" >"$LOG" 2>&1 &
  VIEWER_PID=$!

  for _ in $(seq 1 120); do
    kill -0 "$VIEWER_PID" 2>/dev/null || { cat "$LOG" >&2; die "the viewer exited"; }
    curl -fsS -o /dev/null "http://127.0.0.1:$WEB_PORT/" 2>/dev/null && break
    sleep 0.5
  done
  curl -fsS -o /dev/null "http://127.0.0.1:$WEB_PORT/" || { cat "$LOG" >&2; die "the web viewer did not answer on port $WEB_PORT"; }

  URL="rerun+http://127.0.0.1:$GRPC_PORT/proxy"
  PAGE="http://127.0.0.1:$WEB_PORT/?url=$(python3 -c 'import sys, urllib.parse; print(urllib.parse.quote(sys.argv[1], safe=""))' "$URL")"
fi
mkdir -p "$(dirname "$OUT")"
PLAYWRIGHT_DIR="$DEPS" CHROMIUM="$CHROMIUM" node scripts/screenshot_recording.mjs \
  --page "$PAGE" --out "$OUT" --step "$STEP" --width "$WIDTH" --height "$HEIGHT" \
  --timeout-s "$TIMEOUT_S" ${CLICK:+--click "$CLICK"} &
NODE_PID=$!
wait "$NODE_PID"

# Smaller files, same pixels.
if [ "${STEP#*,}" = "$STEP" ]; then
  OUTS=("$OUT")
else
  OUTS=()
  for s in ${STEP//,/ }; do OUTS+=("${OUT%.png}_$s.png"); done
fi
if .venv/bin/python -c 'import PIL' 2>/dev/null; then
  .venv/bin/python - "${OUTS[@]}" <<'EOF'
import sys
from PIL import Image
for path in sys.argv[1:]:
    Image.open(path).convert("RGB").save(path, optimize=True)
EOF
fi
for o in "${OUTS[@]}"; do
  echo "wrote $o ($(du -k "$o" | cut -f1) KiB): $RRD, ${WIDTH}x${HEIGHT}"
done
