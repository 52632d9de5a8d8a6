#!/usr/bin/env bash
# Builds handeyed, prepares the PyPI OpenCV venv (scripts/bench_env.sh) and runs the benchmark
# (build/src/app/handeye-bench, built with -DHANDEYE_BUILD_BENCHMARKS=ON) with its default
# arguments: 200 trials per scenario, seed 1, the report on stdout and in build/bench.md, the
# figure in build/bench.png. Extra arguments go to `handeye-bench` and
# override these (e.g. --quick for a smoke run, --seed 2). Takes about ten minutes on 2 cores,
# most of it ViSP on 100 stations (about 5 s per calibration).
#
#   HANDEYE_BUILD_DIR   build directory (default: <repo>/build), as for scripts/build.sh
#
# Without network access for the venv the benchmark still runs, against OpenCV 4.6 and ViSP
# only, and says so in its report.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build="${HANDEYE_BUILD_DIR:-$root/build}"

# The build log goes to stderr: stdout is the report.
"$root/scripts/build.sh" -DHANDEYE_BUILD_BENCHMARKS=ON >&2

python_args=()
if env_out=$("$root/scripts/bench_env.sh"); then
  python=$(printf '%s\n' "$env_out" | sed -n 's/^python //p')
  [ -n "$python" ] && python_args=(--pypi-python "$python")
else
  echo "bench: scripts/bench_env.sh failed; comparing against OpenCV 4.6 and ViSP only" >&2
fi

exec "$build/src/app/handeye-bench" --trials 200 --seed 1 \
  --plot "$build/bench.png" --markdown "$build/bench.md" "${python_args[@]}" "$@"
