#!/usr/bin/env bash
# The main job on a built-in default, no robot and no camera needed: installs missing Debian
# packages, builds (Release), simulates a UR5e with a camera on its flange looking at a
# chessboard (config/scenarios/ur5e_chessboard.yaml: a 15-station calibration routine recorded
# as an LCM log of joint states at 250 Hz and rendered MJPEG images at 30 fps), calibrates from
# that log with `handeye calibrate --log` (kinematics, stillness, chessboard detection, the
# estimator, refinement) and prints the result against the ground truth, beside the joint
# linear solution, OpenCV's Tsai and ViSP on the same stations.
# SCENARIO=path/to/scenario.yaml runs another world.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/build.sh" >/dev/null
handeye="${HANDEYE_BUILD_DIR:-$root/build}/src/app/handeye"
scenario="${SCENARIO:-$root/config/scenarios/ur5e_chessboard.yaml}"
work=$(mktemp -d "${TMPDIR:-/tmp}/handeye-demo.XXXXXX")
trap 'rm -rf "$work"' EXIT

"$handeye" synth "$scenario" --out "$work"
inputs=(--log "$work/synth.lcm" --config "$scenario")
echo
"$handeye" calibrate "${inputs[@]}" --output "$work/calibration.json" --truth "$work/truth.json"
echo
echo "Same stations, other methods:"
for method in joint tsai visp; do
  printf '  %-9s' "$method"
  "$handeye" calibrate "${inputs[@]}" --method "$method" --truth "$work/truth.json" 2>/dev/null |
    grep "vs truth" | sed 's/ *vs truth: *//; s/ (.*//'
done
