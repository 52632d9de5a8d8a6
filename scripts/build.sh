#!/usr/bin/env bash
# Configures and builds handeyed in build/ (Release). Idempotent; incremental on a second run.
# Arguments are CMake cache settings (-DNAME=VALUE, e.g. -DHANDEYE_BUILD_BENCHMARKS=ON); the
# build directory is reconfigured only when one of them is not yet in its cache.
#
#   HANDEYE_BUILD_DIR   build directory (default: <repo>/build)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/deps.sh"
build="${HANDEYE_BUILD_DIR:-$root/build}"
configure=0
[ -f "$build/build.ninja" ] || configure=1
for arg in "$@"; do
  setting=${arg#-D}
  name=${setting%%=*}
  value=${setting#*=}
  grep -qx "$name:[A-Z]*=$value" "$build/CMakeCache.txt" 2>/dev/null || configure=1
done
if [ "$configure" = 1 ]; then
  cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
fi
cmake --build "$build" -- -j"$(nproc)"
