#!/usr/bin/env bash
# The project's test command (README "Run the tests"; .ci/run calls it).
# One release build; unit, integration and doc tests all reuse it.
set -euo pipefail
cd "$(dirname "$0")/.."

# Every file the README and docs/ name exists (relative links, backticked repo paths).
python3 scripts/check_docs.py

# The cross-check against hmmlearn, the Python example driver (iceoryx2) and the bridge's
# Zenoh client test (eclipse-zenoh) need Python packages; install them if missing.
if ! python3 -c 'import hmmlearn, numpy, iceoryx2, zenoh' 2>/dev/null; then
  echo "installing the Python reference packages (scripts/python-requirements.txt)…"
  python3 -m pip install --quiet --disable-pip-version-check -r scripts/python-requirements.txt
fi

if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --release --workspace --no-fail-fast
else
  cargo test --release --workspace --no-fail-fast
fi
cargo test --release --workspace --doc

# One build serves every command the docs show: after the build above, `cargo run --release
# -p P` of any documented package compiles nothing (the workspace-hack crate unifies features).
python3 scripts/check_one_build.py controller plant-sim recognizer teleop-plot teleop-topic \
  teleop-view teleop-tests driver-check example-driver teleop-bridge

# The latency gate's short mode (docs/LATENCY.md): about half a minute, against the baseline
# in the repository; exit 1 on a regression, 2 on a bad baseline, 3 when the measurement
# failed. A regression must show twice: on exit 1 the short mode runs once more and only a
# second exit 1 fails (a false alarm has to repeat; docs/LATENCY.md, "CI"). On another
# machine than the baseline's (another fingerprint) the gate widens its thresholds x2 and its
# error rates are not measured there, so a regression is reported, not fatal, unless
# LATENCY_GATE_STRICT=1; LATENCY_GATE_STRICT=0 makes it report-only everywhere. A bad
# baseline or a failed measurement is always fatal. The binary the tests built is run
# directly (no second build with other features).
bin="${CARGO_TARGET_DIR:-target}/release/controller"
ci_out="${CARGO_TARGET_DIR:-target}/latency-ci"
latency_gate() {
  set +e
  "$bin" latency --out "$1" | tee "$1.stdout"
  local code=${PIPESTATUS[0]}
  set -e
  return "$code"
}
mkdir -p "$ci_out"
gate=0
latency_gate "$ci_out/first" || gate=$?
if [ "$gate" -eq 1 ]; then
  echo "latency gate: a regression in the first run; confirming with a second run"
  gate=0
  latency_gate "$ci_out/confirm" || gate=$?
  if [ "$gate" -eq 0 ]; then
    echo "latency gate: not confirmed by the second run (a false alarm); passed"
  fi
fi
strict=${LATENCY_GATE_STRICT:-}
if [ -z "$strict" ]; then
  if grep -q "measured on another machine" "$ci_out/first.stdout"; then strict=0; else strict=1; fi
fi
if [ "$gate" -eq 1 ] && [ "$strict" != "1" ]; then
  echo "latency gate: regression reported twice (not fatal: another machine than the baseline's, or LATENCY_GATE_STRICT=0; see above)"
elif [ "$gate" -ne 0 ]; then
  [ "$gate" -eq 1 ] && echo "latency gate: the regression was confirmed by a second run (see above)"
  exit "$gate"
fi
