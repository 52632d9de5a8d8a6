#!/usr/bin/env bash
# Whole-process cost of `handeye calibrate` as the number of stations grows: for each N a
# protocol data set from `handeye generate` (all pairs, refined, screening on), timed with
# hyperfine (median of the runs) and measured for peak resident memory with GNU time.
# Prints a markdown table. Builds first (scripts/build.sh).
#
#   STATIONS   the station counts (default "10 30 100 300 1000 2000 10000")
#   HANDEYE_BUILD_DIR   build directory (default: <repo>/build)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build="${HANDEYE_BUILD_DIR:-$root/build}"
"$root/scripts/build.sh" >&2
for tool in hyperfine /usr/bin/time; do
  if ! command -v "$tool" >/dev/null 2>&1; then
    echo "bench_scale: needs $tool (apt-get install hyperfine time)" >&2
    exit 1
  fi
done
handeye="$build/src/app/handeye"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

echo "| stations | pairs | median wall time | peak memory | status |"
echo "|---:|---:|---:|---:|---|"
for n in ${STATIONS:-10 30 100 300 1000 2000 10000}; do
  dir="$work/n$n"
  "$handeye" generate --out "$dir" --stations "$n" --seed 1 >/dev/null
  cmd=("$handeye" calibrate --base-T-ee "$dir/base_T_ee.tum" --cam-T-target "$dir/cam_T_target.tum")
  status=$("${cmd[@]}" 2>/dev/null | sed -n 's/^  status: *\([a-z]*\).*/\1/p' || true)
  hyperfine -N --warmup 2 --min-runs 5 --export-json "$dir/t.json" \
    "${cmd[*]}" -i >/dev/null 2>&1
  median_ms=$(python3 -c "import json,sys; print('%.1f' % (1000*json.load(open(sys.argv[1]))['results'][0]['median']))" "$dir/t.json")
  /usr/bin/time -f '%M' -o "$dir/mem" "${cmd[@]}" >/dev/null 2>&1 || true
  peak_kb=$(tail -1 "$dir/mem")
  pairs=$((n * (n - 1) / 2))
  echo "| $n | $pairs | $median_ms ms | $((peak_kb / 1024)) MB | ${status:-?} |"
done
