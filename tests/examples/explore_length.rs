//! Tuning aid: whole-gesteme accuracy of the `gestemes` preset with and without the
//! gesteme length model (`recognizer::bank::GestemeLength`), 25 mixed 2D gestemes, 10
//! trials. `cargo run --release -p teleop-tests --example explore_length -- NOISE SEED_BASE RUNS`
use plant_sim::synthetic::GestemeKind;
use recognizer::features::Kind;
use recognizer::pipeline::train;
use teleop_tests::experiments::{train_config, Variant};
use teleop_tests::synth::{GestemeData, TrialSeeds};

fn main() {
    let arg = |i: usize, d: f64| {
        std::env::args()
            .nth(i)
            .map_or(d, |s| s.parse().expect("a number"))
    };
    let (noise, base, runs) = (arg(1, 0.2), arg(2, 100.0) as u64, arg(3, 5.0) as usize);
    let data = GestemeData {
        kind: GestemeKind::Mixed,
        dim: 2,
        gestemes: 25,
        train: runs,
        test: 5,
        noise,
    };
    // Length weight 0 (symbols alone), 1 (the bank's), 2.
    let weights = [0.0, 1.0, 2.0];
    let mut right = [0usize; 3];
    let mut total = 0;
    for t in 0..10 {
        let seeds = TrialSeeds::of(base, t);
        let (train_set, test_set) = data.make(seeds).expect("data");
        let cfg = train_config(Variant::Ours, Kind::Od, 2, seeds.set);
        let model = train(&train_set, &cfg, |_| {}).expect("trains");
        let bank = &model.bank;
        let lengths = bank.lengths.clone().expect("the preset fits lengths");
        let mut symbols_only = bank.clone();
        symbols_only.lengths = None;
        for s in &test_set.sequences {
            let e = bank.front.encode(&s.samples).expect("encodes");
            total += 1;
            let c = symbols_only.classify(&e.symbols);
            let n = e.symbols.len();
            for (wi, w) in weights.iter().enumerate() {
                let score = |k: usize| c.log_likelihoods[k] + w * lengths[k].log_likelihood(n);
                let best = (0..bank.len())
                    .max_by(|&a, &b| score(a).total_cmp(&score(b)))
                    .expect("gestemes");
                right[wi] += usize::from(best == s.labels[0]);
            }
        }
    }
    for (wi, w) in weights.iter().enumerate() {
        println!(
            "noise {noise} seeds {base} runs {runs} length weight {w}: {:.1} %",
            100.0 * right[wi] as f64 / total as f64
        );
    }
}
