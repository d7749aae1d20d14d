//! Wall time of `recognizer train`'s model selection (5-fold cross-validation over the
//! training runs, the gestemes preset's grid) on 25 mixed 2D gestemes × 5 runs, κ = 0.2:
//! median, min and max over 5 repetitions with all cores (a bench command; the target is
//! ≤ 10 s on 2 cores). `cargo run --release -p teleop-tests --example select_cost`
use plant_sim::synthetic::GestemeKind;
use recognizer::features::{Features, Kind};
use recognizer::select::{select, Grid, Preset};
use std::time::Instant;
use teleop_tests::synth::{GestemeData, TrialSeeds};

fn main() {
    let data = GestemeData {
        kind: GestemeKind::Mixed,
        dim: 2,
        gestemes: 25,
        train: 5,
        test: 1,
        noise: 0.2,
    };
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut times = Vec::new();
    for rep in 0..5 {
        let (train_set, _) = data.make(TrialSeeds::of(900, rep)).unwrap();
        let base = Preset::Gestemes.config(Kind::Od, Features::Direction, 2, 0);
        let grid = Grid::around(Preset::Gestemes, &base);
        let t0 = Instant::now();
        let sel = select(&train_set, &base, &grid, 5, workers, |_, _, _| {}).unwrap();
        let dt = t0.elapsed().as_secs_f64();
        times.push(dt);
        eprintln!(
            "repetition {rep}: {} candidates × {} folds in {dt:.2} s (chose {} states, {} symbols, kernel {:?}; validation {:.1} %)",
            sel.candidates.len(),
            sel.folds,
            sel.best.config.bank.states,
            sel.best.config.front.symbols,
            sel.best.config.bank.emission_kernel,
            100.0 * sel.best.score
        );
    }
    times.sort_by(f64::total_cmp);
    println!(
        "model selection, 25 gestemes × 5 runs, {workers} threads: median {:.2} s, min {:.2} s, max {:.2} s (target ≤ 10 s)",
        times[2], times[0], times[4]
    );
}
