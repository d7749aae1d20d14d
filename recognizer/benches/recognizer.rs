//! Speed of the recogniser's hot paths (criterion):
//! - forward scoring throughput for (N=5, M=25) and (N=10, M=125);
//! - one online bank update (K=25 gestemes, N=10 states) — the per-symbol tick cost;
//! - training a 25-gesteme bank from 5 examples each;
//! - one symbol step of the whole LHMM as the loop demo trains it (composed inference over
//!   10-state left-right gestemes, CUSUM restarts): the recogniser's worst regular tick.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use recognizer::bank::{BankConfig, GestemeBank, OnlineBank, RestartMode};
use recognizer::data::Dataset;
use recognizer::features::FrontEndConfig;
use recognizer::features::{Features, FrontEnd, Kind, Quantiser};
use recognizer::hmm::{Hmm, Topology};
use recognizer::lhmm::OnlineLhmm;
use recognizer::pipeline::{train, TrainConfig};
use recognizer::task::{TaskConfig, TaskInput};

fn symbols(rng: &mut ChaCha8Rng, m: usize, t: usize) -> Vec<usize> {
    (0..t).map(|_| rng.random_range(0..m)).collect()
}

/// A front-end that only fixes the symbol alphabet (the bank benchmarks feed symbols).
fn alphabet(m: usize) -> FrontEnd {
    FrontEnd {
        kind: Kind::Od,
        features: Features::Raw,
        channels: 1,
        resample_step: None,
        quantiser: Quantiser::Centres {
            centres: (0..m).map(|k| vec![k as f64]).collect(),
        },
    }
}

fn scoring(c: &mut Criterion) {
    let mut group = c.benchmark_group("forward_score");
    for (n, m) in [(5usize, 25usize), (10, 125)] {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let hmm = Hmm::random(n, &[m], Topology::Ergodic, &mut rng);
        let seq = symbols(&mut rng, m, 1000);
        group.throughput(Throughput::Elements(seq.len() as u64));
        group.bench_with_input(
            BenchmarkId::new("symbols", format!("N{n}_M{m}")),
            &seq,
            |b, seq| b.iter(|| black_box(hmm.log_likelihood(black_box(seq)))),
        );
    }
    group.finish();
}

fn online_update(c: &mut Criterion) {
    let (k, n, m) = (25usize, 10usize, 25usize);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let bank = GestemeBank {
        front: alphabet(m),
        labels: (0..k).map(|i| format!("g{i:02}")).collect(),
        models: (0..k)
            .map(|_| Hmm::random(n, &[m], Topology::LeftRight { max_jump: 2 }, &mut rng))
            .collect(),
        lengths: None,
    };
    let stream = symbols(&mut rng, m, 4096);
    let mut group = c.benchmark_group("online_bank_update");
    for (name, mode) in [
        ("none", RestartMode::None),
        ("cusum", RestartMode::default()),
        ("starter_reset", RestartMode::StarterReset),
    ] {
        let mut online = OnlineBank::new(&bank, mode);
        let mut i = 0;
        group.bench_function(format!("K25_N10_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) % stream.len();
                if i == 0 {
                    online.reset();
                }
                black_box(online.push(&stream[i..i + 1]))
            })
        });
    }
    group.finish();
}

fn training(c: &mut Criterion) {
    let (k, m) = (25usize, 25usize);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // Five examples per gesteme drawn from a random left-right "true" model each.
    let truth: Vec<Hmm> = (0..k)
        .map(|_| Hmm::random(4, &[m], Topology::LeftRight { max_jump: 1 }, &mut rng))
        .collect();
    let data: Vec<Vec<Vec<usize>>> = truth
        .iter()
        .map(|_| (0..5).map(|_| symbols(&mut rng, m, 30)).collect())
        .collect();
    let examples: Vec<Vec<&[usize]>> = data
        .iter()
        .map(|ex| ex.iter().map(|s| s.as_slice()).collect())
        .collect();
    let labels: Vec<String> = (0..k).map(|i| format!("g{i:02}")).collect();
    let mut group = c.benchmark_group("train_bank");
    group.sample_size(10);
    group.bench_function("K25_5examples_N4", |b| {
        b.iter(|| {
            GestemeBank::train(
                alphabet(m),
                labels.clone(),
                &examples,
                &BankConfig::default(),
                |_, _| {},
            )
            .unwrap()
        })
    });
    group.finish();
}

fn lhmm_symbol_step(c: &mut Criterion) {
    // The five-state demo data (`plant-sim synth`), trained like `controller demo` trains.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let data = Dataset::load(&dir.join("five_state_train.csv")).expect("demo data");
    let test = Dataset::load(&dir.join("five_state_test.csv")).expect("demo data");
    let config = TrainConfig {
        front: FrontEndConfig::new(Kind::Od, Features::Direction),
        bank: BankConfig {
            states: 10,
            topology: Topology::LeftRight { max_jump: 1 },
            ..BankConfig::default()
        },
        restart: RestartMode::default(),
        task: TaskConfig {
            transition_floor: 1e-7,
            ..TaskConfig::default()
        },
        task_input: TaskInput::Composed,
    };
    let model = train(&data, &config, |_| {}).expect("trains");
    // The same with free motion, as the loop's model has it (M + 1 more flat states per
    // task state).
    let free = TrainConfig {
        task: TaskConfig {
            free_motion: Some(recognizer::train::LOOP_FREE_MOTION),
            ..config.task
        },
        ..config
    };
    let free_model = train(&data, &free, |_| {}).expect("trains");
    // And with the place cue on top, as the loop's model has both.
    let placed = TrainConfig {
        task: TaskConfig {
            place: Some(recognizer::train::LOOP_PLACE_CUE),
            ..free.task
        },
        ..free
    };
    let placed_model = train(&data, &placed, |_| {}).expect("trains");
    // Keep only the samples that complete a symbol, so that every push is a symbol step.
    let mut probe = OnlineLhmm::new(&model);
    let channels = test.channel_count();
    let mut symbol_samples: Vec<Vec<f64>> = Vec::new();
    for seq in &test.sequences {
        probe.reset();
        for sample in seq.samples.chunks(channels) {
            if probe.push_sample(sample) > 0 {
                symbol_samples.push(sample.to_vec());
            }
        }
    }
    // Replayed as a stream, consecutive symbol samples are one resampling step or more
    // apart, so (nearly) each push emits a symbol.
    let mut online = OnlineLhmm::new(&model);
    let emitted: usize = symbol_samples.iter().map(|s| online.push_sample(s)).sum();
    eprintln!(
        "lhmm_symbol_step: {emitted} symbols from {} pushes; a {}-state composed model",
        symbol_samples.len(),
        5 * 10
    );
    let mut group = c.benchmark_group("lhmm_symbol_step");
    for (name, model) in [
        ("composed_5states_3gestemes_N10", &model),
        ("composed_5states_3gestemes_N10_free_motion", &free_model),
        (
            "composed_5states_3gestemes_N10_free_motion_place",
            &placed_model,
        ),
    ] {
        let mut online = OnlineLhmm::new(model);
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % symbol_samples.len();
                if i == 0 {
                    online.reset();
                }
                black_box(online.push_sample(black_box(&symbol_samples[i])))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, scoring, online_update, training, lhmm_symbol_step);
criterion_main!(benches);
