#!/usr/bin/env bash
# Installs Debian's chromium (headless, for the web viewer test in tests/it/web_viewer.rs and
# scripts/screenshot_recording.sh) when it is missing. Idempotent; needs apt-get as root or
# through sudo. It waits for the package lock, since other installs may run beside it.
set -euo pipefail
CHROMIUM=${CHROMIUM:-/usr/bin/chromium}
[ -x "$CHROMIUM" ] && exit 0
if [ "$(id -u)" = 0 ]; then sudo=""; elif command -v sudo >/dev/null; then sudo="sudo -n"; else
  echo "scripts/chromium.sh: install Debian's chromium (needs root), or set CHROMIUM" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
lock=(-o DPkg::Lock::Timeout=900)
$sudo apt-get "${lock[@]}" install -y -qq chromium >/dev/null 2>&1 \
  || { $sudo apt-get "${lock[@]}" update -qq >/dev/null && $sudo apt-get "${lock[@]}" install -y -qq chromium >/dev/null; }
