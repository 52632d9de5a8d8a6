#!/usr/bin/env bash
# The main job on a built-in default, no robot and no camera needed: installs missing Debian
# packages, builds (Release), simulates a UR5e with a camera on its flange looking at a
# chessboard (config/scenarios/ur5e_chessboard.yaml: a 15-station calibration routine recorded
# as an LCM log of joint states at 250 Hz and rendered MJPEG images at 30 fps), replays that log
# through the daemon handeyed (stations taken on line, the estimate published on LCM after each,
# everything it published recorded), prints what it published as `handeye monitor` shows it,
# with the error against the ground truth, then calibrates the same log offline with `handeye
# calibrate --log` beside the joint linear solution, OpenCV's Tsai and ViSP.
# SCENARIO=path/to/scenario.yaml runs another world.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/build.sh" >/dev/null
build="${HANDEYE_BUILD_DIR:-$root/build}"
handeye="$build/src/app/handeye"
handeyed="$build/src/daemon/handeyed"
scenario="${SCENARIO:-$root/config/scenarios/ur5e_chessboard.yaml}"
work=$(mktemp -d "${TMPDIR:-/tmp}/handeye-demo.XXXXXX")
trap 'rm -rf "$work"' EXIT

"$handeye" synth "$scenario" --out "$work"
echo
echo "handeyed --replay: the daemon on the recorded log, as fast as it can (log clock)"
"$handeyed" --config "$scenario" --replay "$work/synth.lcm" --record "$work/published.lcm" \
  --state-dir "$work/state" 2>&1 | grep -E "converged|stopped" | tail -n 2
echo
echo "What it published (handeye monitor --log), against the truth:"
"$handeye" monitor --log "$work/published.lcm" --truth "$work/truth.json" | grep -v " status "
echo
echo "The same log offline (handeye calibrate --log), and other methods on its stations:"
inputs=(--log "$work/synth.lcm" --config "$scenario")
# calibrate exits 3 for a partial result (the targetless mode's, or what Table 1 allows), which
# is an answer, not a failure of the demo.
calibrate() {
  local status=0
  "$handeye" calibrate "${inputs[@]}" "$@" || status=$?
  [ "$status" -eq 0 ] || [ "$status" -eq 3 ]
}
calibrate --output "$work/calibration.json" --truth "$work/truth.json" | grep -E "status|vs truth"
for method in joint tsai visp; do
  printf '  %-9s' "$method"
  line=$(calibrate --method "$method" --truth "$work/truth.json" 2>&1 |
    grep -E "vs truth|needs metric" || true)
  echo "$line" | sed 's/ *vs truth: *//; s/ (.*//; s/^handeye calibrate: //'
done
