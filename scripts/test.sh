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

# The latency gate's short mode (docs/LATENCY.md): under a minute, against the baseline in
# the repository; exit 1 on a regression, 2 on a bad baseline, 3 when the measurement
# failed. On another machine than the baseline's it says so and widens its thresholds ×2.
# Its false-alarm rate is not yet within target on this shared VM (docs/LATENCY.md: 3 of 20
# runs on unchanged code, measured under load), so here a regression verdict is reported,
# not fatal, unless LATENCY_GATE_STRICT=1; a bad baseline or a failed measurement is fatal.
# The binary the tests built is run directly (no second build with other features).
bin="${CARGO_TARGET_DIR:-target}/release/controller"
set +e
"$bin" latency --out "${CARGO_TARGET_DIR:-target}/latency-ci"
gate=$?
set -e
if [ "$gate" -eq 1 ] && [ "${LATENCY_GATE_STRICT:-0}" != "1" ]; then
  echo "latency gate: regression reported (not fatal without LATENCY_GATE_STRICT=1; see above)"
elif [ "$gate" -ne 0 ]; then
  exit "$gate"
fi
