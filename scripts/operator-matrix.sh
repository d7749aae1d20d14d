#!/usr/bin/env bash
# The loop's task-state accuracy over operator variations (docs/EXPERIMENTS.md, "Operators
# unlike the training one"): the lockstep demo (planar, 60 s, default deviation, adaptive
# assist), the recogniser trained on the scripted hand's default demonstrations (RUNS of
# them), the loop run with the scripted hand at another speed (lead δ), noise κ, and with
# or without a 1 s pause every 7 s. Prints one line per cell: seed, speed factor, κ, runs,
# pauses, accuracy while following, median recognition delay, tracking RMS.
#
#   scripts/operator-matrix.sh OUT SEED...
#
# Uses target/release, or the folder BIN names (build first: cargo build --release -p
# controller -p plant-sim -p recognizer).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?output folder}
shift
bin=${BIN:-target/release}/controller
mkdir -p "$out"
printf 'seed\tspeed\tnoise\ttrain_runs\tpause_every_s\taccuracy\tdelay_median_s\ttracking_rms_mm\n'
for seed in "$@"; do
  for speed in 0.5 1 2; do
    step=$(python3 -c "print(0.01 * $speed)")
    for noise in 0.05 0.15 0.3; do
      for runs in 1 3 10; do
        for pause in 0 7; do
          dir="$out/s$seed-v$speed-k$noise-r$runs-p$pause"
          "$bin" demo --seed "$seed" --duration 60 --no-plots --no-record --json --operator-step "$step" \
            --operator-noise "$noise" --train-runs "$runs" --pause-every "$pause" --out "$dir" \
            >"$dir.json" 2>"$dir.stderr"
          python3 - "$dir.json" "$seed" "$speed" "$noise" "$runs" "$pause" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
f = lambda v, d=3: "null" if v is None else f"{v:.{d}f}"
print("\t".join(sys.argv[2:7] + [f(s["state_accuracy"]), f(s["recognition_delay_median_s"], 2),
                                 f(s["tracking_rms_mm"], 2)]))
PY
        done
      done
    done
  done
done
