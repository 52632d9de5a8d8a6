#!/usr/bin/env bash
# Creates the Python environment of the peer benchmark: a venv with the current PyPI OpenCV
# (opencv-python-headless) and numpy, so that `handeye-bench` can compare Debian's OpenCV 4.6
# with the current release through scripts/peer_opencv.py. Idempotent: a venv whose cv2
# imports is left alone. Prints the venv's python path and the cv2 version on stdout.
#
#   HANDEYE_BENCH_VENV   where the venv lives (default: <repo>/build/bench-venv)
#   HANDEYE_BENCH_UPGRADE=1   upgrade the packages of an existing venv
#
# ctest never runs this (nothing is downloaded at configure, build or test time): the tests
# that need the venv skip with a warning when it is missing.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="${HANDEYE_BENCH_VENV:-$root/build/bench-venv}"
python="$venv/bin/python"

if [ ! -x "$python" ]; then
  echo "bench_env: creating $venv" >&2
  mkdir -p "$(dirname "$venv")"
  python3 -m venv "$venv"
fi

if [ "${HANDEYE_BENCH_UPGRADE:-0}" = 1 ] || ! "$python" -c 'import cv2, numpy' 2>/dev/null; then
  echo "bench_env: installing opencv-python-headless and numpy into $venv" >&2
  "$python" -m pip install --quiet --disable-pip-version-check --upgrade \
    opencv-python-headless numpy >&2
fi

version=$("$python" -c 'import cv2; print(cv2.__version__)')
echo "python $python"
echo "cv2 $version"
