#!/bin/sh
# The Python subscriber of examples/python reads what handeyed published and agrees with
# `handeye monitor`: a synthetic log (one rotation axis: partial, then the free axis) replayed
# through handeyed with --record, read by both.
# Arguments: handeye, handeyed, the generated Python types directory, the source tree.
# Exit 77 (ctest SKIP_RETURN_CODE) when Python has no lcm module (scripts/deps.sh installs it).
set -eu
handeye="$1" handeyed="$2" pythonpath="$3" source="$4"
if ! python3 -c "import lcm" 2>/dev/null; then
  echo "SKIP: python3 has no lcm module (PyPI lcm; scripts/deps.sh installs it)" >&2
  exit 77
fi
work=$(mktemp -d "${TMPDIR:-/tmp}/handeye-python.XXXXXX")
trap 'rm -rf "$work"' EXIT
scenario="$source/config/scenarios/ur5e_single_axis.yaml"
"$handeye" synth "$scenario" --out "$work" >/dev/null
"$handeyed" --config "$scenario" --replay "$work/synth.lcm" --record "$work/published.lcm" \
  --state-dir "$work/state" 2>/dev/null
PYTHONPATH="$pythonpath" python3 "$source/examples/python/handeye_subscriber.py" \
  --log "$work/published.lcm" >"$work/python.txt"
"$handeye" monitor --log "$work/published.lcm" >"$work/monitor.txt"
cat "$work/python.txt"
python_lines=$(grep -c '^#' "$work/python.txt" || true)
monitor_lines=$(grep -c ' #' "$work/monitor.txt" || true)
if [ "$python_lines" -eq 0 ] || [ "$python_lines" -ne "$monitor_lines" ]; then
  echo "FAIL: the Python subscriber printed $python_lines estimates, handeye monitor $monitor_lines" >&2
  exit 1
fi
# The last estimate's translation, as both print it.
python_t=$(grep '^#' "$work/python.txt" | tail -n 1 | sed -n 's/.* t \(\[[^]]*\]\) mm.*/\1/p')
monitor_t=$(grep ' #' "$work/monitor.txt" | tail -n 1 | sed -n 's/.* t \(\[[^]]*\]\) mm.*/\1/p')
if [ -z "$python_t" ] || [ "$python_t" != "$monitor_t" ]; then
  echo "FAIL: last translation: Python '$python_t', handeye monitor '$monitor_t'" >&2
  exit 1
fi
grep -q "partial" "$work/python.txt" || { echo "FAIL: no partial estimate printed" >&2; exit 1; }
echo "python subscriber and handeye monitor agree on $python_lines estimates"
