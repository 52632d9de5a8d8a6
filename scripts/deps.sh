#!/usr/bin/env bash
# Installs the Debian packages handeyed builds with, when any is missing (docs/architecture.md,
# "Dependencies").
# Runs apt-get directly as root, through sudo otherwise. Quick no-op when all are present.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev libopencv-dev libvisp-dev liblcm-dev liblcm-bin libjpeg-dev
  catch2 libyaml-cpp-dev nlohmann-json3-dev libcli11-dev liburdfdom-dev
  python3 iproute2
  systemd  # systemd-analyze, for the test daemon/systemd_unit
  liblcm-java  # lcm.jar: with a JDK present, the build makes a jar of our types for lcm-spy
)

# The Python subscriber of examples/python needs LCM's Python module, which Debian does not
# package: PyPI lcm, into the python3 on PATH. Without it that one test is skipped.
if ! python3 -c "import lcm" 2>/dev/null; then
  echo "deps: installing PyPI lcm for python3 ($(command -v python3))" >&2
  python3 -m pip install --quiet --root-user-action=ignore "lcm==1.5.3" ||
    echo "deps: PyPI lcm not installed; the test daemon/python_subscriber will be skipped" >&2
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

echo "deps: installing ${missing[*]}" >&2
if [ "$(id -u)" -eq 0 ]; then
  sudo=()
elif command -v sudo >/dev/null 2>&1; then
  sudo=(sudo)
else
  echo "deps: missing packages (${missing[*]}) and neither root nor sudo available" >&2
  exit 1
fi
"${sudo[@]}" apt-get update -qq
DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq "${missing[@]}"
