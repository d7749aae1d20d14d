#!/usr/bin/env python3
"""Side-by-side scoring throughput: hmmlearn's CategoricalHMM.score vs `recognizer`.

For each model size it draws a random model and 100 sequences of 1000 symbols (fixed
seed), times hmmlearn's score on them (median of several repeats, one call scoring all
sequences), writes the same model and sequences to JSON, and runs the Rust example
`score_throughput` on that file, which times `Hmm::log_likelihood` over the same
sequences in the same way and checks the scores agree. Prints both medians and the ratio.

Run: python3 recognizer/benches/hmmlearn_compare.py   (from the repository root)
"""
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from hmmlearn import hmm


def main():
    rng = np.random.default_rng(7)
    repeats = 7
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "recognizer", "--example", "score_throughput"],
                   cwd=root, check=True)
    exe = os.path.join(root, "target", "release", "examples", "score_throughput")
    print(f"{'model':>12} {'hmmlearn ns/sym':>16} {'recognizer ns/sym':>18} {'ratio':>7}")
    for n, m in [(5, 25), (10, 125)]:
        start = rng.uniform(0.1, 1, n); start /= start.sum()
        trans = rng.uniform(0.1, 1, (n, n)); trans /= trans.sum(1, keepdims=True)
        emit = rng.uniform(0.1, 1, (n, m)); emit /= emit.sum(1, keepdims=True)
        seqs = [rng.integers(0, m, 1000) for _ in range(100)]
        model = hmm.CategoricalHMM(n_components=n, n_features=m, init_params="")
        model.startprob_, model.transmat_, model.emissionprob_ = start, trans, emit
        x = np.concatenate(seqs).reshape(-1, 1)
        lengths = [len(s) for s in seqs]
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            total = model.score(x, lengths)
            times.append(time.perf_counter() - t0)
        hmm_ns = np.median(times) / x.shape[0] * 1e9
        with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
            json.dump({"model": {"start": start.tolist(), "trans": trans.tolist(), "emit": emit.tolist()},
                       "sequences": [s.tolist() for s in seqs], "expected_total": total,
                       "repeats": repeats}, f)
            path = f.name
        out = subprocess.run([exe, path], capture_output=True, text=True, check=True)
        os.unlink(path)
        ours = json.loads(out.stdout)
        print(f"{f'N={n} M={m}':>12} {hmm_ns:16.1f} {ours['median_ns_per_symbol']:18.1f} "
              f"{hmm_ns / ours['median_ns_per_symbol']:6.1f}x")
    print(f"hmmlearn {__import__('hmmlearn').__version__}, numpy {np.__version__}, "
          f"{os.cpu_count()} CPUs", file=sys.stderr)


if __name__ == "__main__":
    main()
