//! The experiment suite's quick mode: structure and sanity of its results (CI runs this).

use plant_sim::synthetic::GestemeKind;
use recognizer::features::Kind;
use std::path::Path;
use teleop_tests::experiments::{offline_trial, run_all, train_config, Options, Variant};
use teleop_tests::synth::{GestemeData, TrialSeeds};

fn rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn quick_suite_writes_every_figure_with_sane_numbers() {
    let out = std::env::temp_dir().join(format!("teleop-experiments-{}", std::process::id()));
    let mut opts = Options::new(&out);
    opts.quick = true;
    opts.progress = false;
    run_all(&opts).unwrap();
    for name in [
        "gestemes_low",
        "gestemes_medium",
        "samples",
        "noise",
        "symbols",
        "online",
        "five_state_trace_paper",
        "five_state_trace_ours",
        "orders_trained_ours",
        "orders_unseen_ours",
        "restarts",
    ] {
        let png = std::fs::read(out.join(format!("{name}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{name}");
        assert!(out.join(format!("{name}.csv")).exists() || name == "restarts");
    }
    // One gesteme: nothing to confuse, 100 % for every method.
    let g = rows(&out.join("gestemes_low.csv"));
    let ones: Vec<&Vec<String>> = g.iter().filter(|r| r[2] == "1.0000").collect();
    assert!(!ones.is_empty());
    for r in ones {
        assert_eq!(r[3], "100.0000", "{r:?}");
    }
    // Accuracy falls as noise rises (first vs last κ, every curve).
    let n = rows(&out.join("noise.csv"));
    let mut curves: std::collections::BTreeMap<(String, String), Vec<(f64, f64)>> =
        Default::default();
    for r in &n {
        curves
            .entry((r[0].clone(), r[1].clone()))
            .or_default()
            .push((r[2].parse().unwrap(), r[3].parse().unwrap()));
    }
    assert!(curves.len() >= 8);
    for (k, c) in &curves {
        let (lo, hi) = (c.first().unwrap(), c.last().unwrap());
        assert!(lo.0 < hi.0 && lo.1 > hi.1 + 10.0, "{k:?}: {c:?}");
    }
    // Every accuracy is a percentage; the 5-state summary has every variant (default = preset + cross-validated selection).
    for r in &g {
        let v: f64 = r[3].parse().unwrap();
        assert!((0.0..=100.0).contains(&v));
    }
    let five = rows(&out.join("five_state.csv"));
    for variant in ["paper", "ours", "default"] {
        let acc: f64 = five
            .iter()
            .find(|r| r[0] == variant && r[1] == "state_accuracy_pct")
            .unwrap()[2]
            .parse()
            .unwrap();
        assert!(acc > 40.0 && acc <= 100.0, "{variant}: {acc}");
    }
    // The fixed-lag smoother of composed inference: reported for ours, and hindsight over
    // the whole run is not worse than the causal filter.
    let metric = |name: &str| -> f64 {
        five.iter()
            .find(|r| r[0] == "ours" && r[1] == name)
            .unwrap_or_else(|| panic!("five_state.csv lacks {name}"))[2]
            .parse()
            .unwrap()
    };
    let causal = metric("state_accuracy_pct");
    let offline = metric("smoothed_offline_state_accuracy_pct");
    assert!(
        offline >= causal - 1.0,
        "offline {offline} vs causal {causal}"
    );
    assert!(metric("smoothed_lag3_state_accuracy_pct") <= 100.0);
    assert!(!five
        .iter()
        .any(|r| r[0] == "paper" && r[1].starts_with("smoothed")));
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn held_out_test_data_and_trials_are_deterministic() {
    let data = GestemeData {
        kind: GestemeKind::Mixed,
        dim: 2,
        gestemes: 5,
        train: 3,
        test: 3,
        noise: 0.15,
    };
    let seeds = TrialSeeds::of(7, 1);
    assert_ne!(seeds.train, seeds.test);
    let cfg = train_config(Variant::Paper, Kind::Od, 2, seeds.set);
    let a = offline_trial(&data, &cfg, seeds).unwrap();
    assert_eq!(a, offline_trial(&data, &cfg, seeds).unwrap());
    assert!(a > 0.5, "{a}");
}
