//! Tuning aid for the 5-state task: `explore_task EMIT_FLOOR TRANS_FLOOR SOFT(0/1) RESTART(0 cusum,1 reset,2 none) STATES DRIFT THRESH`
use recognizer::bank::RestartMode;
use recognizer::cusum::CusumConfig;
use recognizer::features::Kind;
use recognizer::task::TaskInput;
use teleop_tests::experiments::{five_state_setup, task_trial, train_config, Variant};
use teleop_tests::stats::{mean_std, median};
use teleop_tests::synth::TrialSeeds;

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().unwrap())
        .collect();
    let mut setup = five_state_setup(false);
    if a.len() > 11 && a[11] > 0.0 {
        setup = teleop_tests::experiments::TaskSetup {
            task: "planar",
            test_order: if a[11] == 1.0 {
                vec![0, 1, 2, 3, 4, 5]
            } else {
                vec![0, 1, 2, 5, 4, 3]
            },
            train_runs: 3,
            test_runs: 10,
            noise: 0.15,
        };
    }
    let (mut acc, mut g, mut d) = (Vec::new(), Vec::new(), Vec::new());
    for t in 0..5 {
        let seeds = TrialSeeds::of(100, t);
        let mut cfg = train_config(Variant::Paper, Kind::Od, 3, seeds.set);
        cfg.task.emission_floor = a[0];
        cfg.task.transition_floor = a[1];
        cfg.task_input = match a[2] as u32 {
            1 => TaskInput::Soft,
            2 => TaskInput::Composed,
            _ => TaskInput::Winner,
        };
        if a.len() > 7 {
            cfg.bank.fit.emission_floor = a[7];
        }
        if a.len() > 8 {
            cfg.front.symbols = a[8] as usize;
        }
        if a.len() > 9 && a[9] > 0.0 {
            cfg.front.resample = Some(a[9]);
        }
        if a.len() > 10 {
            cfg.bank.topology = recognizer::hmm::Topology::LeftRight {
                max_jump: a[10] as usize,
            };
        }
        cfg.restart = match a[3] as u32 {
            0 => RestartMode::Cusum {
                config: CusumConfig {
                    drift: a[5],
                    threshold: a[6],
                    ..CusumConfig::default()
                },
                buffer: 32,
            },
            1 => RestartMode::StarterReset,
            _ => RestartMode::None,
        };
        cfg.bank.states = a[4] as usize;
        let r = task_trial(&setup, &cfg, seeds).unwrap();
        if t == 0 {
            println!(
                "errors by distance {:?}, confusion {:?}",
                r.errors_by_distance, r.confusion
            );
        }
        acc.push(100.0 * r.state_accuracy);
        g.push(100.0 * r.gesteme_accuracy);
        d.extend(r.delays);
    }
    println!(
        "{a:?}: state {:.1} ± {:.1}  gesteme {:.1}  median delay {}",
        mean_std(&acc).0,
        mean_std(&acc).1,
        mean_std(&g).0,
        median(&d)
    );
}
