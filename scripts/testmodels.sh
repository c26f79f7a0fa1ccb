#!/usr/bin/env bash
# Installs Debian's assimp-testmodels (glTF/GLB files written by others, for the scene-file
# tests in tests/it/scene_files.rs) when they are missing. Idempotent; needs apt-get, as root
# or through sudo. Elsewhere, point GAMAP_ASSIMP_MODELS at a copy of its models/glTF2 folder.
set -euo pipefail
if [ -n "${GAMAP_ASSIMP_MODELS:-}" ] || [ -d /usr/share/assimp/models/glTF2 ]; then
  exit 0
fi
if [ "$(id -u)" = 0 ]; then sudo=""; elif command -v sudo >/dev/null; then sudo="sudo -n"; else
  echo "scripts/testmodels.sh: install the Debian package assimp-testmodels (needs root)" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get -o DPkg::Lock::Timeout=900 install -y -qq assimp-testmodels >/dev/null 2>&1 \
  || { $sudo apt-get -o DPkg::Lock::Timeout=900 update -qq >/dev/null && $sudo apt-get -o DPkg::Lock::Timeout=900 install -y -qq assimp-testmodels >/dev/null; }
