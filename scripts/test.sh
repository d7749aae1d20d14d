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
