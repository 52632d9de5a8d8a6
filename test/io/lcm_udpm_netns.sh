#!/bin/sh
# Runs the [udpm] tests of the given test binary inside a private network namespace whose only
# interface is lo, with the multicast route on lo: nothing can leave the host.
# Exit 77 (ctest SKIP_RETURN_CODE) when the namespace cannot be created here.
set -u
binary="$1"
if ! unshare -n true 2>/dev/null; then
  echo "SKIP: unshare -n refused (needs root or user namespaces); udpm test not run" >&2
  exit 77
fi
exec unshare -n sh -c \
  'ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo && exec "$0" "[udpm]"' \
  "$binary"
