#!/usr/bin/env bash
# The project's test command (README "Run the tests"; .ci/run calls it).
# One release build; unit, integration and doc tests all reuse it.
set -euo pipefail
cd "$(dirname "$0")/.."

# The cross-check against hmmlearn and the Python example driver (iceoryx2) need Python
# packages; install them if missing.
if ! python3 -c 'import hmmlearn, numpy, iceoryx2' 2>/dev/null; then
  echo "installing the Python reference packages (scripts/python-requirements.txt)…"
  python3 -m pip install --quiet --disable-pip-version-check -r scripts/python-requirements.txt
fi

if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --release --workspace --no-fail-fast
else
  cargo test --release --workspace --no-fail-fast
fi
cargo test --release --workspace --doc

# The latency gate's short mode (docs/LATENCY.md): under a minute, against the baseline in
# the repository; exit 1 on a regression, 2 on a bad baseline. On another machine than the
# baseline's it says so and widens its thresholds ×2.
cargo run --release -q -p controller -- latency --out target/latency-ci
