#!/usr/bin/env bash
# The closed loop's figures of docs/LOOP.md ("Figures" and "Tasks beyond planar"): the
# lockstep demo (60 simulated s, default deviation, the recogniser trained on the spot) on
# planar seeds 1–18 with assist off, hard and adaptive, and on the staircase and the hook
# (assets/tasks) seeds 4–7 with off and adaptive. Prints the per-seed table of seeds 1–6,
# the summary of the eighteen, and the two tasks' lines, as markdown.
# Runs are not recorded (--no-record: the summaries and ticks.csv are what the figures
# need; a recording is 28 MB a run).
#
#   scripts/loop-figures.sh OUT
#
# Uses target/release, or the folder BIN names (build first: cargo build --release -p
# controller -p plant-sim -p recognizer). About 90 runs of 6–10 s each on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?output folder}
bin=${BIN:-target/release}/controller
mkdir -p "$out"
run() { # dir, demo arguments…
  local dir=$1
  shift
  [[ -f $dir/summary.json ]] || "$bin" demo -q --no-plots --no-record --duration 60 --out "$dir" "$@" >/dev/null
}
for seed in $(seq 1 18); do
  for assist in off hard adaptive; do
    run "$out/planar-$seed-$assist" --seed "$seed" --assist "$assist"
  done
  echo "planar seed $seed done" >&2
done
for task in staircase hook; do
  for seed in 4 5 6 7; do
    for assist in off adaptive; do
      run "$out/$task-$seed-$assist" --task "assets/tasks/$task.json" --seed "$seed" --assist "$assist"
    done
  done
  echo "$task done" >&2
done
python3 - "$out" <<'EOF'
import json, sys
out = sys.argv[1]
s = lambda task, seed, assist: json.load(open(f"{out}/{task}-{seed}-{assist}/summary.json"))
cut = lambda task, seed: 100 * (1 - s(task, seed, "adaptive")["tracking_rms_mm"] / s(task, seed, "off")["tracking_rms_mm"])
acc = lambda task, seed: 100 * s(task, seed, "adaptive")["state_accuracy"]
print("| seed | assist | tracking RMS to the path (max) | to the current sub-task | hand force deviating "
      "| distance deviating (mean / max) | state accuracy following / with deviation |")
print("|---|---|---|---|---|---|---|")
for seed in range(1, 7):
    for assist in ("off", "hard", "adaptive"):
        x = s("planar", seed, assist)
        print(f"| {seed} | {assist} | {x['tracking_rms_mm']:.2f} mm ({x['max_deviation_mm']:.1f}) "
              f"| {x['sub_task_rms_mm']:.2f} mm | {x['deviation_force_n']:.2f} N "
              f"| {x['deviation_offset_mm']:.1f} / {x['deviation_max_offset_mm']:.1f} mm "
              f"| {100 * x['state_accuracy']:.1f} / {100 * x['state_accuracy_all']:.1f} % |")
print()
groups = [range(1, 7), range(7, 13), range(13, 19)]
row = lambda name, f: print(f"| {name} | " + " | ".join(f(g) for g in groups) + " |")
print("| | seeds 1–6 | seeds 7–12 | seeds 13–18 |")
print("|---|---|---|---|")
row("adaptive's cut of the tracking RMS against off", lambda g: ", ".join(f"{cut('planar', k):.1f}" for k in g) + " %")
row("adaptive's task-state accuracy while following", lambda g: ", ".join(f"{acc('planar', k):.1f}" for k in g) + " %")
span = lambda g, key, assist, d=1: (min(s("planar", k, assist)[key] for k in g), max(s("planar", k, assist)[key] for k in g))
row("hand force deviating, hard / adaptive", lambda g: "%.1f–%.1f / %.1f–%.1f N" % (*span(g, "deviation_force_n", "hard"), *span(g, "deviation_force_n", "adaptive")))
row("farthest off the path deviating, hard / adaptive", lambda g: "%.1f–%.1f / %.1f–%.1f mm" % (*span(g, "deviation_max_offset_mm", "hard"), *span(g, "deviation_max_offset_mm", "adaptive")))
cuts = [cut("planar", k) for k in range(1, 19)]
accs = [acc("planar", k) for k in range(1, 19)]
ratio = [s("planar", k, "hard")["deviation_force_n"] / s("planar", k, "adaptive")["deviation_force_n"] for k in range(1, 19)]
free = [s("planar", k, "adaptive")["transit_free_motion"] for k in range(1, 19)]
print()
print(f"Eighteen seeds: cut {min(cuts):.1f}–{max(cuts):.1f} % (mean {sum(cuts) / 18:.1f} %, ≥ 50 % on "
      f"{sum(c >= 50 for c in cuts)} of 18: short on seeds {', '.join(str(k + 1) for k, c in enumerate(cuts) if c < 50) or 'none'}); "
      f"accuracy {min(accs):.1f}–{max(accs):.1f} % (mean {sum(accs) / 18:.1f} %, ≥ 90 % on {sum(a >= 90 for a in accs)} of 18); "
      f"hard / adaptive force deviating {min(ratio):.1f}–{max(ratio):.1f}×; transit free motion "
      f"{100 * min(free):.0f}–{100 * max(free):.0f} % of its ticks.")
for task in ("staircase", "hook"):
    print(f"{task} seeds 4–7: cut " + ", ".join(f"{cut(task, k):.1f}" for k in range(4, 8))
          + " %; accuracy " + ", ".join(f"{acc(task, k):.1f}" for k in range(4, 8)) + " %")
EOF
