#!/usr/bin/env bash
# Lockstep speed of `controller demo` (issue: ≥ 30× real time, training included), with each
# spin setting of shm_types::serve (TELEOP_LOCKSTEP_SPIN=BUSY_US,YIELD_US; "0,0" = block at
# once, the default), interleaved in rounds so that the machine's load hits each alike.
# Prints, per setting, the median over rounds of the whole command's wall time (training
# included) and of the loop's own wall time, and the speed-up over real time.
# The demo records by default (run.mcap); NO_RECORD=1 measures it without the recording.
#   scripts/lockstep-speed.sh [ROUNDS] [DURATION_S] [SETTING...]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
duration=${2:-60}
shift $(( $# >= 2 ? 2 : $# )) || true
settings=("$@")
[ ${#settings[@]} -gt 0 ] || settings=("0,0" "20,0" "0,200" "5,50")
bin="${CARGO_TARGET_DIR:-target}/release/controller"
[ -x "$bin" ] || { echo "build first: cargo build --release --workspace" >&2; exit 2; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for r in $(seq 1 "$rounds"); do
  for s in "${settings[@]}"; do
    out="$tmp/r$r-${s/,/_}"
    start=$(date +%s.%N)
    TELEOP_LOCKSTEP_SPIN="$s" "$bin" demo --no-build ${NO_RECORD:+--no-record} --clock lockstep \
      --duration "$duration" --out "$out" -q >/dev/null 2>&1
    end=$(date +%s.%N)
    loop=$(python3 -c "import json;print(json.load(open('$out/summary.json'))['wall_seconds'])")
    echo "$s $(python3 -c "print($end-$start)") $loop" >> "$tmp/times"
    echo "round $r spin $s: total $(python3 -c "print(f'{$end-$start:.2f}')") s, loop $loop s" >&2
  done
done
python3 - "$tmp/times" "$duration" <<'PY'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1])]
duration = float(sys.argv[2])
print(f"{'spin (busy µs, yield µs)':>26} {'total s':>8} {'loop s':>7} {'×real (total)':>14} {'×real (loop)':>13}")
for s in dict.fromkeys(r[0] for r in rows):
    tot = statistics.median(float(r[1]) for r in rows if r[0] == s)
    lp = statistics.median(float(r[2]) for r in rows if r[0] == s)
    print(f"{s:>26} {tot:8.2f} {lp:7.2f} {duration / tot:14.1f} {duration / lp:13.1f}")
PY
