#!/usr/bin/env bash
# Installs missing Debian packages, builds (Release, with handeye-bench) and runs every test with
# ctest; then installs into a temporary prefix, checks that no installed file names this
# checkout, and configures, builds and runs the SDK example (examples/) against that prefix.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/build.sh" -DHANDEYE_BUILD_BENCHMARKS=ON
build="${HANDEYE_BUILD_DIR:-$root/build}"
ctest --test-dir "$build" --output-on-failure -j"$(nproc)"

work=$(mktemp -d "${TMPDIR:-/tmp}/handeye-install.XXXXXX")
trap 'rm -rf "$work"' EXIT
prefix="$work/usr"
echo "test: installing into $prefix"
cmake --install "$build" --prefix "$prefix" >/dev/null
if leaks=$(grep -rlF "$root" "$prefix"); then
  echo "test: installed files name the build machine's $root:" >&2
  printf '  %s\n' $leaks >&2
  exit 1
fi
"$prefix/bin/handeye" --version
"$prefix/bin/handeye" generate --out "$work/data" --seed 2 >/dev/null
# The installed executable finds its installed vision module (a reference solver needs it).
"$prefix/bin/handeye" calibrate --base-T-ee "$work/data/base_T_ee.tum" \
  --cam-T-target "$work/data/cam_T_target.tum" --method tsai >/dev/null
PKG_CONFIG_PATH="$(dirname "$(find "$prefix" -name handeye.pc)")" \
  pkg-config --exists --print-errors handeye

echo "test: building examples/ against $prefix"
cmake -S "$root/examples" -B "$work/example" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$prefix" >/dev/null
cmake --build "$work/example" >/dev/null
"$work/example/calibrate_synthetic" --out "$work/example-data"
