#!/usr/bin/env bash
# The daemon's performance: (1) handeyed-bench plays the demo's synthetic log (640x480 MJPEG at
# 30 fps, joint states at 250 Hz, a chessboard) lap after lap for HOURS of robot time through
# daemon::Daemon and prints the per-message cost (delivery to handler return; for the image
# that closes a station, to the estimate published), the replay speed and resident memory
# every simulated minute, with the refinement on the worker thread as handeyed runs live (the
# station frame's figure is then the linear estimate's); then with --refinement inline for
# INLINE_HOURS (the station frame's figure is the refinement itself, as a replay runs it); then
# with --track-target for TRACK_HOURS (every image decoded and its target tracked: the
# per-frame cost of tracking); (2) `handeyed --replay` on the log,
# whole process (GNU time);
# (3) live at real time: inside a private network namespace (only lo, so nothing leaves the
# host) handeyed listens on udpm while lcm-logplayer plays the log at 1x, and its CPU time over
# the wall time of the playback is read from /proc. Needs root (or user namespaces) for (3).
# Builds first (scripts/build.sh with the benchmarks).
#
#   HOURS               robot time for (1) (default 1)
#   INLINE_HOURS        robot time for (1) with the refinement inline (default 0.3: the
#                       200-station cap is reached)
#   TRACK_HOURS         robot time for (1) with tracking (default 0.05; 0 skips it)
#   SCENARIO            the scenario synthesised and played (default
#                       config/scenarios/ur5e_chessboard.yaml; ur5e_targetless.yaml measures the
#                       targetless mode, whose per-frame row is the tracking)
#   HANDEYE_BUILD_DIR   build directory (default: <repo>/build)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build="${HANDEYE_BUILD_DIR:-$root/build}"
"$root/scripts/build.sh" -DHANDEYE_BUILD_BENCHMARKS=ON >&2
scenario="${SCENARIO:-$root/config/scenarios/ur5e_chessboard.yaml}"
work=$(mktemp -d "${TMPDIR:-/tmp}/handeyed-bench.XXXXXX")
trap 'rm -rf "$work"' EXIT
synth=$("$build/src/app/handeye" synth "$scenario" --out "$work")
duration=$(echo "$synth" | sed -n 's/^ *\([0-9.]*\) s, [0-9]* waypoints.*/\1/p')
echo "log: $duration s of robot time ($(echo "$synth" | sed -n 's/.*waypoints[^,]*, //p'))"

echo "## (1) handeyed-bench, ${HOURS:-1} h of robot time"
"$build/src/daemon/handeyed-bench" --config "$scenario" --log "$work/synth.lcm" \
  --hours "${HOURS:-1}" --state-dir "$work/bench-state"

echo
echo "## (1) handeyed-bench --refinement inline, ${INLINE_HOURS:-0.3} h of robot time"
"$build/src/daemon/handeyed-bench" --config "$scenario" --log "$work/synth.lcm" \
  --hours "${INLINE_HOURS:-0.3}" --state-dir "$work/bench-inline-state" --refinement inline

if [ "${TRACK_HOURS:-0.05}" != 0 ]; then
  echo
  echo "## (1) handeyed-bench --track-target, ${TRACK_HOURS:-0.05} h of robot time"
  "$build/src/daemon/handeyed-bench" --config "$scenario" --log "$work/synth.lcm" \
    --hours "${TRACK_HOURS:-0.05}" --state-dir "$work/bench-track-state" --track-target
fi

echo
echo "## (2) handeyed --replay, whole process"
/usr/bin/time -f "%e s wall, %U s user, %M KB peak resident" \
  "$build/src/daemon/handeyed" --config "$scenario" --replay "$work/synth.lcm" \
  --state-dir "$work/replay-state" 2>&1 | grep -E "stopped|wall"
echo "(the log holds $duration s of robot time)"

echo
echo "## (3) live at real time (udpm in a private network namespace)"
if ! unshare -n true 2>/dev/null; then
  echo "skipped: unshare -n refused here (needs root or user namespaces)"
  exit 0
fi
unshare -n bash -s "$build" "$scenario" "$work" <<'LIVE'
set -euo pipefail
build=$1 scenario=$2 work=$3
ip link set lo up multicast on
ip route add 224.0.0.0/4 dev lo
url='udpm://239.255.76.67:7667?ttl=0'
"$build/src/daemon/handeyed" --config "$scenario" --lcm-url "$url" --state-dir "$work/live-state" \
  2>"$work/live.log" &
pid=$!
sleep 1
ticks=$(getconf CLK_TCK)
cpu() { awk '{print $14 + $15}' "/proc/$pid/stat"; }
before=$(cpu)
start=$(date +%s.%N)
lcm-logplayer --speed=1 --lcm-url="$url" "$work/synth.lcm" >/dev/null
sleep 1  # the last station's calibration
after=$(cpu)
end=$(date +%s.%N)
kill -TERM "$pid"
wait "$pid" || true
awk -v b="$before" -v a="$after" -v s="$start" -v e="$end" -v t="$ticks" \
  'BEGIN { printf "CPU of handeyed: %.1f %% of one core over %.1f s of playback\n", 100 * (a - b) / t / (e - s), e - s }'
grep -E "stopped" "$work/live.log" || true
LIVE
