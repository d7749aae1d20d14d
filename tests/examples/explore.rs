//! Tuning aid: offline accuracy of one setting on the target task (25 mixed 2D gestemes,
//! 5 samples) over 10 trials. `cargo run --release --example explore -- NOISE STATES SYMBOLS RESAMPLE_FACTOR JUMP ITER`
use plant_sim::synthetic::GestemeKind;
use recognizer::features::Kind;
use recognizer::hmm::Topology;
use teleop_tests::experiments::{offline_trial, train_config, Variant};
use teleop_tests::stats::mean_std;
use teleop_tests::synth::{GestemeData, TrialSeeds};

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().unwrap())
        .collect();
    let (noise, states, symbols, factor, jump, iter) = (
        a[0],
        a[1] as usize,
        a[2] as usize,
        a[3],
        a[4] as usize,
        a[5] as usize,
    );
    let kind = if a.len() > 6 && a[6] == 1.0 {
        Kind::Md
    } else {
        Kind::Od
    };
    let data = GestemeData {
        kind: GestemeKind::Mixed,
        dim: 2,
        gestemes: 25,
        train: 5,
        test: 5,
        noise,
    };
    let mut v = Vec::new();
    for t in 0..10 {
        let seeds = TrialSeeds::of(100, t);
        let mut cfg = train_config(Variant::Paper, kind, 2, seeds.set);
        cfg.bank.states = states;
        cfg.front.symbols = symbols;
        cfg.front.resample = if factor > 0.0 {
            Some(0.05 * factor)
        } else {
            None
        };
        cfg.bank.topology = Topology::LeftRight { max_jump: jump };
        cfg.bank.fit.iterations = iter;
        if a.len() > 7 {
            cfg.bank.fit.emission_floor = a[7];
        }
        v.push(100.0 * offline_trial(&data, &cfg, seeds).unwrap());
    }
    let (m, s) = mean_std(&v);
    println!("noise {noise} states {states} symbols {symbols} factor {factor} jump {jump} iter {iter} kind {kind:?}: {m:.1} ± {s:.1}");
}
