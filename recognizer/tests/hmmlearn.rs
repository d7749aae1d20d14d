//! Cross-check against an independent implementation: hmmlearn's CategoricalHMM.
//!
//! `reference/hmmlearn_reference.py` (run with the machine's python3; the project's test
//! command installs hmmlearn) draws random models and sequences with a fixed seed and
//! prints what hmmlearn computes; every figure must match ours.

use recognizer::hmm::{FitOptions, Hmm, ParamMask};
use serde_json::Value;
use std::process::Command;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}
fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(floats).collect()
}
fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-8 * (1.0 + b.abs()),
        "{what}: ours {a}, hmmlearn {b}"
    );
}

/// ln P(path, O | λ), computed directly.
fn path_log_prob(hmm: &Hmm, seq: &[usize], path: &[usize]) -> f64 {
    let n = hmm.n_states();
    let b = &hmm.emission()[0];
    let mut lp = hmm.start()[path[0]].ln();
    for t in 0..seq.len() {
        if t > 0 {
            lp += hmm.trans()[path[t - 1] * n + path[t]].ln();
        }
        lp += b.probs[path[t] * b.symbols + seq[t]].ln();
    }
    lp
}

#[test]
fn scores_paths_posteriors_and_baum_welch_match_hmmlearn() {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/reference/hmmlearn_reference.py"
    );
    let out = Command::new("python3")
        .arg(script)
        .output()
        .expect("python3 must be installed");
    assert!(
        out.status.success(),
        "the hmmlearn reference failed (install it: pip install -r scripts/python-requirements.txt):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: Value = serde_json::from_slice(&out.stdout).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    assert!(cases.len() >= 4);
    for (c, case) in cases.iter().enumerate() {
        let m = &case["model"];
        let hmm = Hmm::new(
            floats(&m["start"]),
            matrix(&m["trans"]),
            vec![matrix(&m["emit"])],
        )
        .unwrap();
        let seqs: Vec<Vec<usize>> = case["sequences"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                s.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_u64().unwrap() as usize)
                    .collect()
            })
            .collect();
        for (i, seq) in seqs.iter().enumerate() {
            close(
                hmm.log_likelihood(seq),
                case["score"][i].as_f64().unwrap(),
                &format!("case {c} seq {i} score"),
            );
            let (path, lp) = hmm.viterbi(seq);
            let expected: Vec<usize> = case["paths"][i]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap() as usize)
                .collect();
            // Paths may differ only on an exact tie: then both have the same probability.
            if path != expected {
                close(
                    path_log_prob(&hmm, seq, &path),
                    path_log_prob(&hmm, seq, &expected),
                    &format!("case {c} seq {i} tied viterbi paths"),
                );
            }
            close(
                lp,
                case["log_prob"][i].as_f64().unwrap(),
                &format!("case {c} seq {i} viterbi log-prob"),
            );
            close(
                path_log_prob(&hmm, seq, &path),
                lp,
                &format!("case {c} seq {i} our path's log-prob"),
            );
            let post = hmm.posteriors(seq);
            let n = hmm.n_states();
            for (t, row) in matrix(&case["posteriors"][i]).iter().enumerate() {
                for (j, &p) in row.iter().enumerate() {
                    close(
                        post[t * n + j],
                        p,
                        &format!("case {c} seq {i} posterior t={t} j={j}"),
                    );
                }
            }
        }
        let fit = &case["fit"];
        let params = fit["params"].as_str().unwrap();
        let mut trained = hmm.clone();
        let refs: Vec<&[usize]> = seqs.iter().map(|s| s.as_slice()).collect();
        let report = trained
            .fit(
                &refs,
                &FitOptions {
                    iterations: fit["iterations"].as_u64().unwrap() as usize,
                    tolerance: 0.0,
                    emission_floor: 0.0,
                    mask: ParamMask {
                        start: params.contains('s'),
                        trans: params.contains('t'),
                        emit: params.contains('e'),
                    },
                },
            )
            .unwrap();
        close(
            *report.log_likelihood_history.last().unwrap(),
            fit["last_log_likelihood"].as_f64().unwrap(),
            &format!("case {c} last log-likelihood"),
        );
        for (ours, theirs, what) in [
            (trained.start().to_vec(), floats(&fit["start"]), "start"),
            (
                trained.trans().to_vec(),
                matrix(&fit["trans"]).concat(),
                "trans",
            ),
            (
                trained.emission()[0].probs.clone(),
                matrix(&fit["emit"]).concat(),
                "emit",
            ),
        ] {
            assert_eq!(ours.len(), theirs.len());
            for (k, (a, b)) in ours.iter().zip(&theirs).enumerate() {
                close(*a, *b, &format!("case {c} fitted {what}[{k}]"));
            }
        }
    }
}
