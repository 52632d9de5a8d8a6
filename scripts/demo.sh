#!/usr/bin/env bash
# The main job on a built-in default, no robot and no camera needed: installs missing Debian
# packages, builds (Release), generates a synthetic data set (the OpenCV calibrateHandEye
# regression protocol, 15 stations, its noise), calibrates it with `handeye calibrate` and
# prints the result against the ground truth, beside OpenCV's Tsai and ViSP on the same files.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/build.sh" >/dev/null
handeye="${HANDEYE_BUILD_DIR:-$root/build}/src/app/handeye"
work=$(mktemp -d "${TMPDIR:-/tmp}/handeye-demo.XXXXXX")
trap 'rm -rf "$work"' EXIT

"$handeye" generate --out "$work" --seed "${SEED:-1}" --stations 15
files=(--base-T-ee "$work/base_T_ee.tum" --cam-T-target "$work/cam_T_target.tum")
echo
"$handeye" calibrate "${files[@]}" --output "$work/calibration.json" --truth "$work/truth.json"
echo
echo "Same files, reference methods:"
for method in joint tsai visp; do
  printf '  %-9s' "$method"
  "$handeye" calibrate "${files[@]}" --method "$method" --truth "$work/truth.json" | grep "vs truth" | sed 's/ *vs truth: *//; s/ (.*//'
done
