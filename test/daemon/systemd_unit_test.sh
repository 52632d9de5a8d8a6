#!/bin/sh
# Checks config/handeyed.service with systemd-analyze:
#   - verify, on a copy whose ExecStart names the built handeyed (verify needs the binary to
#     exist), must pass without a single message (it exits 0 on warnings such as unknown keys);
#   - security --offline=true must report an overall exposure of at most 2.0 (printed);
#   - the settings the daemon needs must still be there (notify, watchdog, AF_INET, the camera,
#     the state directory) and nothing may take away the host network or /dev.
# Usage: systemd_unit_test.sh UNIT_FILE HANDEYED_BINARY
# Fails (exit 1) when systemd-analyze is missing: scripts/deps.sh installs it (package systemd).
set -eu
unit="$1"
binary="$2"
max_exposure=2.0

fail() {
  echo "FAIL: $*" >&2
  exit 1
}

command -v systemd-analyze >/dev/null 2>&1 ||
  fail "systemd-analyze not found; install the Debian package systemd (scripts/deps.sh)"
[ -f "$unit" ] || fail "no unit file $unit"
[ -x "$binary" ] || fail "no handeyed binary $binary"

work=$(mktemp -d "${TMPDIR:-/tmp}/handeyed-unit.XXXXXX")
trap 'rm -rf "$work"' EXIT

# The unit as shipped starts /usr/bin/handeyed; the copy starts the built one.
grep -qx 'ExecStart=/usr/bin/handeyed --config /etc/handeyed/handeyed.yaml --state-dir /var/lib/handeyed' "$unit" ||
  fail "$unit: ExecStart is not '/usr/bin/handeyed --config /etc/handeyed/handeyed.yaml --state-dir /var/lib/handeyed'"
copy="$work/handeyed.service"
escaped=$(printf '%s' "$binary" | sed 's/[&|\\]/\\&/g')
sed "s|^ExecStart=/usr/bin/handeyed |ExecStart=$escaped |" "$unit" >"$copy"

echo "systemd-analyze verify (ExecStart=$binary):"
if ! out=$(systemd-analyze verify "$copy" 2>&1); then
  printf '%s\n' "$out" >&2
  fail "systemd-analyze verify failed"
fi
if [ -n "$out" ]; then
  printf '%s\n' "$out" >&2
  fail "systemd-analyze verify printed the messages above"
fi
echo "  ok, no messages"

if ! report=$(systemd-analyze security --offline=true "$copy" 2>&1); then
  printf '%s\n' "$report" >&2
  fail "systemd-analyze security --offline=true failed"
fi
exposure=$(printf '%s\n' "$report" |
  sed -n 's/.*Overall exposure level for handeyed\.service: \([0-9][0-9.]*\).*/\1/p')
[ -n "$exposure" ] || {
  printf '%s\n' "$report" >&2
  fail "no 'Overall exposure level' in the output of systemd-analyze security"
}
echo "systemd-analyze security --offline=true: exposure $exposure (at most $max_exposure)"
if ! awk -v e="$exposure" -v m="$max_exposure" 'BEGIN { exit !(e <= m) }'; then
  printf '%s\n' "$report" | grep '✗' >&2 || true
  fail "exposure $exposure above $max_exposure"
fi

# What the daemon needs must survive any further hardening.
for line in 'Type=notify' 'NotifyAccess=main' 'Restart=on-failure' 'StateDirectory=handeyed' \
  'SupplementaryGroups=video' 'DeviceAllow=char-video4linux rw'; do
  grep -qx "$line" "$unit" || fail "$unit: missing '$line'"
done
grep -q '^WatchdogSec=[1-9]' "$unit" || fail "$unit: no WatchdogSec= (the daemon pings it)"
grep -q '^RestrictAddressFamilies=.*AF_INET' "$unit" || fail "$unit: AF_INET (LCM udpm) not allowed"
grep -q '^RestrictAddressFamilies=.*AF_UNIX' "$unit" || fail "$unit: AF_UNIX (NOTIFY_SOCKET) not allowed"
if grep -Eq '^(PrivateNetwork|PrivateDevices)=(yes|true|on|1)' "$unit"; then
  fail "$unit: PrivateNetwork= or PrivateDevices= would cut the daemon off the LCM bus or the camera"
fi
echo "PASS"
