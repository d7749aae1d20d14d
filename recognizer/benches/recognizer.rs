//! Speed of the recogniser's hot paths (criterion):
//! - forward scoring throughput for (N=5, M=25) and (N=10, M=125);
//! - one online bank update (K=25 gestemes, N=10 states) — the per-symbol tick cost;
//! - training a 25-gesteme bank from 5 examples each.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use recognizer::bank::{BankConfig, GestemeBank, OnlineBank, RestartMode};
use recognizer::features::{Features, FrontEnd, Kind, Quantiser};
use recognizer::hmm::{Hmm, Topology};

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

criterion_group!(benches, scoring, online_update, training);
criterion_main!(benches);
