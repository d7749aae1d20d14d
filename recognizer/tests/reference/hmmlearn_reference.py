#!/usr/bin/env python3
"""Reference values from hmmlearn for the recognizer's cross-check test.

Writes one JSON document to stdout: random categorical HMMs (fixed seed), observation
sequences, and what hmmlearn's CategoricalHMM computes for them: per-sequence score,
Viterbi path and log-probability, posteriors, and the parameters after K Baum-Welch
iterations from the given model (with some parameters held fixed).
"""
import json
import sys

import numpy as np
from hmmlearn import hmm


def random_stochastic(rng, rows, cols):
    m = rng.uniform(0.05, 1.0, size=(rows, cols))
    return m / m.sum(axis=1, keepdims=True)


def main():
    rng = np.random.default_rng(20261214)
    cases = []
    for n, m, lengths, params, iters in [
        (2, 2, [5, 9], "ste", 5),
        (3, 4, [12, 7, 30], "ste", 10),
        (5, 25, [40, 60, 25, 80], "st", 8),  # emissions held
        (4, 6, [15, 22], "te", 6),  # start held
    ]:
        start = random_stochastic(rng, 1, n)[0]
        trans = random_stochastic(rng, n, n)
        emit = random_stochastic(rng, n, m)
        seqs = [rng.integers(0, m, size=L).tolist() for L in lengths]
        model = hmm.CategoricalHMM(n_components=n, n_features=m, init_params="")
        model.startprob_, model.transmat_, model.emissionprob_ = start, trans, emit
        scores, paths, logprobs, posteriors = [], [], [], []
        for s in seqs:
            x = np.array(s).reshape(-1, 1)
            scores.append(float(model.score(x)))
            lp, path = model.decode(x, algorithm="viterbi")
            paths.append([int(v) for v in path])
            logprobs.append(float(lp))
            posteriors.append(model.predict_proba(x).tolist())
        fit = hmm.CategoricalHMM(n_components=n, n_features=m, init_params="", params=params,
                                 n_iter=iters, tol=-1e300)
        fit.startprob_, fit.transmat_, fit.emissionprob_ = start.copy(), trans.copy(), emit.copy()
        x = np.concatenate([np.array(s) for s in seqs]).reshape(-1, 1)
        fit.fit(x, lengths)
        cases.append({
            "model": {"start": start.tolist(), "trans": trans.tolist(), "emit": emit.tolist()},
            "sequences": seqs,
            "score": scores,
            "paths": paths,
            "log_prob": logprobs,
            "posteriors": posteriors,
            "fit": {
                "params": params,
                "iterations": iters,
                "start": fit.startprob_.tolist(),
                "trans": fit.transmat_.tolist(),
                "emit": fit.emissionprob_.tolist(),
                "last_log_likelihood": float(fit.monitor_.history[-1]),
            },
        })
    json.dump({"hmmlearn": __import__("hmmlearn").__version__, "cases": cases}, sys.stdout)


if __name__ == "__main__":
    main()
