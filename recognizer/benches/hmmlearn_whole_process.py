#!/usr/bin/env python3
"""Whole-process scoring: `recognizer hmm score` (start, read and parse the files, score,
print JSON, exit) against hmmlearn's CategoricalHMM.score in-process, on 10^6 symbols.

For each model size it draws a random model and 1000 sequences of 1000 symbols (fixed
seed), times hmmlearn's score with both of its implementations ("log" and "scaling",
median of 3 calls each, the data already in memory), writes the model and the sequences
as the JSON files `recognizer hmm score` reads, and times the whole command as a
subprocess (median of 5 runs, wall clock, output read back). It checks that the
log-likelihoods agree and prints the medians and ratios. Same machine, one run of the
script: the figures are side by side.

Run: python3 recognizer/benches/hmmlearn_whole_process.py   (from the repository root)
"""
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np
from hmmlearn import hmm


def median_time(fn, repeats):
    """Median wall time and median CPU time (this process's for in-process calls, the
    children's for a subprocess) of `repeats` calls, and the last result."""
    walls, cpus = [], []
    out = None
    for _ in range(repeats):
        c0 = time.process_time() + children_cpu()
        t0 = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() + children_cpu() - c0)
    return float(np.median(walls)), float(np.median(cpus)), out


def children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main():
    rng = np.random.default_rng(7)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "recognizer", "--bin", "recognizer"],
                   cwd=root, check=True)
    exe = os.path.join(root, "target", "release", "recognizer")
    n_seq, t_len = 1000, 1000
    print("wall clock (CPU time in brackets; on a loaded machine the CPU ratios are the steadier):")
    print(f"{'model':>12} {'hmmlearn log':>20} {'hmmlearn scaling':>20} {'recognizer process':>20} "
          f"{'vs log':>14} {'vs scaling':>14}")
    with tempfile.TemporaryDirectory() as tmp:
        for n, m in [(5, 25), (10, 125)]:
            start = rng.uniform(0.1, 1, n); start /= start.sum()
            trans = rng.uniform(0.1, 1, (n, n)); trans /= trans.sum(1, keepdims=True)
            emit = rng.uniform(0.1, 1, (n, m)); emit /= emit.sum(1, keepdims=True)
            seqs = rng.integers(0, m, (n_seq, t_len))
            x = seqs.reshape(-1, 1)
            lengths = [t_len] * n_seq
            ms, cpu, total = {}, {}, {}
            for impl in ["log", "scaling"]:
                model = hmm.CategoricalHMM(n_components=n, n_features=m, init_params="",
                                           implementation=impl)
                model.startprob_, model.transmat_, model.emissionprob_ = start, trans, emit
                ms[impl], cpu[impl], total[impl] = median_time(lambda: model.score(x, lengths), 3)
            model_path = os.path.join(tmp, f"hmm{n}.json")
            obs_path = os.path.join(tmp, f"obs{n}.json")
            with open(model_path, "w") as f:
                json.dump({"start": start.tolist(), "trans": trans.tolist(), "emit": emit.tolist()}, f)
            with open(obs_path, "w") as f:
                json.dump({"sequences": seqs.tolist()}, f)
            cmd = [exe, "hmm", "score", "--model", model_path, "--obs", obs_path]
            ours, ours_cpu, out = median_time(
                lambda: subprocess.run(cmd, capture_output=True, check=True).stdout, 5)
            ll = json.loads(out)["log_likelihood"]
            ours_total = float(np.sum(ll))
            if abs(ours_total - total["log"]) > 1e-8 * abs(total["log"]):
                sys.exit(f"N={n}: totals disagree: recognizer {ours_total}, hmmlearn {total['log']}")
            print(f"{f'N={n} M={m}':>12} {ms['log'] * 1e3:7.1f} ({cpu['log'] * 1e3:6.1f}) ms "
                  f"{ms['scaling'] * 1e3:7.1f} ({cpu['scaling'] * 1e3:6.1f}) ms "
                  f"{ours * 1e3:7.1f} ({ours_cpu * 1e3:6.1f}) ms "
                  f"{ms['log'] / ours:5.1f}x ({cpu['log'] / ours_cpu:5.1f}x) "
                  f"{ms['scaling'] / ours:5.1f}x ({cpu['scaling'] / ours_cpu:5.1f}x)")
    print(f"{n_seq * t_len} symbols per call; hmmlearn {__import__('hmmlearn').__version__}, "
          f"numpy {np.__version__}, {os.cpu_count()} CPUs; targets: >= 10x log, >= 2x scaling",
          file=sys.stderr)


if __name__ == "__main__":
    main()
