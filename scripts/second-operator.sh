#!/usr/bin/env bash
# The loop with a second operator (docs/LOOP.md, "A second operator"): for each seed, the
# lockstep demo trained on one operator's demonstrations and run with the other, both
# ways, beside the same operator on both sides; no deviation (the min-jerk operator
# performs none), 60 simulated seconds, the script repeating. Prints one line per run:
# train, run, seed, task-state accuracy while following, median and 90th-percentile
# recognition delay after a sub-task change, tracking RMS.
#
#   scripts/second-operator.sh OUT SEED... [-- extra demo arguments]
#
# Uses target/release, or the folder BIN names (build first: cargo build --release -p
# controller -p plant-sim -p recognizer).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?output folder}
shift
seeds=()
while [[ $# -gt 0 && $1 != -- ]]; do
  seeds+=("$1")
  shift
done
[[ ${1:-} == -- ]] && shift
extra=("$@")
bin=${BIN:-target/release}/controller
mkdir -p "$out"
printf 'train\trun\tseed\taccuracy\tdelay_median_s\tdelay_p90_s\ttracking_rms_mm\n'
for seed in "${seeds[@]}"; do
  for train in scripted min-jerk; do
    for run in scripted min-jerk; do
      dir="$out/$train-$run-$seed"
      "$bin" demo --seed "$seed" --deviation none --duration 60 --no-plots --no-record --json \
        --train-operator-model "$train" --operator-model "$run" --out "$dir" "${extra[@]}" \
        >"$dir.json" 2>"$dir.stderr"
      python3 - "$dir.json" "$train" "$run" "$seed" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
f = lambda v, k=1.0, d=3: "null" if v is None else f"{v * k:.{d}f}"
print("\t".join(sys.argv[2:5] + [f(s["state_accuracy"]), f(s["recognition_delay_median_s"], d=2),
                                 f(s["recognition_delay_p90_s"], d=2), f(s["tracking_rms_mm"], d=2)]))
EOF
    done
  done
done
