#!/usr/bin/env bash
# Measures the latency gate's error rates (docs/LATENCY.md, "Error rates"): N runs of
# `controller latency` on unchanged code (false alarms), or N runs with an injected
# slowdown (catches), each against the baseline given. Prints one line per run (exit
# status, failed comparisons) and the tally; keeps each run's latency.json.
#
#   scripts/latency-error-rates.sh unchanged 20 out/rates
#   scripts/latency-error-rates.sh inject 20 out/rates controller_compute:10 recognizer_compute:1 plant_publish:44
#
# Injections rotate over the STAGE:MICROS given. Extra `controller latency` arguments go
# in LATENCY_ARGS (e.g. LATENCY_ARGS="--baseline my-baseline.json"). LATENCY_BIN_DIR runs
# copies of the three binaries from there (so that a build meanwhile does not swap them
# under a running campaign); without it they are built and run from target/release.
set -euo pipefail
cd "$(dirname "$0")/.."
kind=${1:?unchanged or inject}
runs=${2:?number of runs}
out=${3:?output folder}
shift 3
injections=("$@")
if [[ $kind == inject && ${#injections[@]} -eq 0 ]]; then
  echo "inject: give at least one STAGE:MICROS" >&2
  exit 2
fi
bin_dir=${LATENCY_BIN_DIR:-}
if [[ -z $bin_dir ]]; then
  cargo build --release -q -p controller -p plant-sim -p recognizer
  bin_dir=target/release
fi
bin=$bin_dir/controller
mkdir -p "$out"
tally="$out/$kind.tsv"
printf 'run\tinject\texit\tseconds\tload\tfailed\n' >"$tally"
for ((n = 1; n <= runs; n++)); do
  inject=()
  label=-
  if [[ $kind == inject ]]; then
    label=${injections[$(((n - 1) % ${#injections[@]}))]}
    inject=(--inject "$label")
  fi
  dir="$out/$kind-$n"
  load=$(cut -d' ' -f1 /proc/loadavg)
  start=$(date +%s)
  set +e
  # shellcheck disable=SC2086
  "$bin" latency --no-build --bin-dir "$bin_dir" --out "$dir" "${inject[@]}" ${LATENCY_ARGS:-} >"$dir.stdout" 2>"$dir.stderr"
  code=$?
  set -e
  seconds=$(($(date +%s) - start))
  failed=$(grep -o '^  FAIL [a-z_]* at [0-9.]* Hz, p[0-9.]*' "$dir.stdout" | sed 's/^  FAIL //' | paste -sd ';' - || true)
  printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$n" "$label" "$code" "$seconds" "$load" "${failed:--}" | tee -a "$tally"
done
echo "exit statuses over $runs runs ($kind): $(cut -f3 "$tally" | tail -n +2 | sort | uniq -c | tr '\n' ' ')"
