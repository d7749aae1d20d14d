//! One 1 ms plant step: arm (rapier multibody) + 8 JR3 samples + scripted operator + scene.
//!
//! Criterion measures the mean/median; a second pass times 20 000 single steps with
//! `Instant` and prints their median, p99 and p99.9 (criterion reports no percentiles).

use criterion::{criterion_group, Criterion};
use plant_sim::plant::{JointCommand, Plant, PlantConfig};
use shm_types::task::TaskDescription;
use std::hint::black_box;
use std::time::Instant;

fn plant(task: &str) -> Plant {
    Plant::new(PlantConfig::new(TaskDescription::builtin(task).unwrap())).unwrap()
}

/// A command that keeps the arm moving gently without reaching a limit.
fn command(tick: u64) -> JointCommand {
    let t = tick as f64 * 0.001;
    JointCommand::velocity(std::array::from_fn(|i| 0.05 * (t * 0.7 + i as f64).sin()))
}

fn bench_step(c: &mut Criterion) {
    for task in ["planar", "object3d"] {
        let mut p = plant(task);
        let mut tick = 0u64;
        c.bench_function(&format!("plant_step_1ms/{task}"), |b| {
            b.iter(|| {
                tick += 1;
                black_box(p.step(&command(tick)));
            })
        });
    }
}

fn percentiles() {
    for task in ["planar", "object3d"] {
        let mut p = plant(task);
        let n = 20_000;
        let mut times = Vec::with_capacity(n);
        for tick in 0..n as u64 {
            let cmd = command(tick);
            let t0 = Instant::now();
            black_box(p.step(&cmd));
            times.push(t0.elapsed().as_nanos() as u64);
        }
        times.sort_unstable();
        let q = |f: f64| times[((n as f64 * f) as usize).min(n - 1)] as f64 / 1000.0;
        println!(
            "plant_step_1ms/{task}: {n} steps: median {:.2} µs, p99 {:.2} µs, p99.9 {:.2} µs, max {:.2} µs",
            q(0.5),
            q(0.99),
            q(0.999),
            *times.last().unwrap() as f64 / 1000.0
        );
    }
}

criterion_group!(benches, bench_step);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    percentiles();
}
