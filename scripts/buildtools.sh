#!/usr/bin/env bash
# The build tools the navmesh's Recast/Detour (recastnavigation-sys) needs: CMake builds the
# vendored library, bindgen loads libclang. Installed with apt-get (as root or through sudo)
# when missing; idempotent. Elsewhere: install cmake and libclang with your package manager
# (Debian/Ubuntu: cmake libclang-dev; Fedora: cmake clang-devel; macOS: brew install cmake llvm).
set -euo pipefail
have_libclang() {
  [ -n "${LIBCLANG_PATH:-}" ] || compgen -G "/usr/lib/llvm-*/lib/libclang.so*" >/dev/null \
    || compgen -G "/usr/lib*/libclang.so*" >/dev/null \
    || compgen -G "/usr/lib/x86_64-linux-gnu/libclang*.so*" >/dev/null
}
if command -v cmake >/dev/null && have_libclang; then
  exit 0
fi
if [ "$(id -u)" = 0 ]; then sudo=""; elif command -v sudo >/dev/null; then sudo="sudo -n"; else
  echo "scripts/buildtools.sh: install cmake and libclang (Debian: apt-get install cmake libclang-dev), then run this again" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get install -y -qq --no-install-recommends cmake libclang-dev >/dev/null 2>&1 \
  || { $sudo apt-get update -qq >/dev/null && $sudo apt-get install -y -qq --no-install-recommends cmake libclang-dev >/dev/null; }
