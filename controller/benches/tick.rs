//! One controller tick: criterion's estimate, then p50/p99/p99.9/max over individually
//! timed ticks of a closed-loop run (the figure docs/CONTROLLER.md reports; target p99 ≤ 20 µs).
//!
//! The scenario exercises the expensive path: the adaptive fixture on a three-state path
//! with switches, an obstacle inside the keep-out margin, and a varying push.

#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use controller::{AssistMode, Controller, ControllerConfig, ControllerInput, Intent};
use criterion::{criterion_group, Criterion};
use shm_types::arm::ArmDescription;
use std::hint::black_box;
use std::time::Instant;

/// The starting pose, found once (the search is slow; rebuilding a scenario must not be).
fn start_pose() -> [f64; 6] {
    static POSE: std::sync::OnceLock<[f64; 6]> = std::sync::OnceLock::new();
    *POSE.get_or_init(|| well_conditioned(&ArmDescription::powercube()))
}

fn scenario(mode: AssistMode) -> (Controller, Sim) {
    let arm = ArmDescription::powercube();
    let q = start_pose();
    let start = tool(&arm, &q);
    let task = three_lines_with_obstacle(start, 0.09);
    let controller = Controller::new(ControllerConfig::with_mode(mode), arm, &task).unwrap();
    (controller, Sim::new(arm, q))
}

fn input_at(sim: &mut Sim, k: u64) -> ControllerInput {
    let t = sim.time;
    let state = ((k / 500) % 3) as usize;
    let mut intent = Intent::certain(state, 3, t);
    intent.probabilities[(state + 1) % 3] = 0.2;
    intent.probabilities[state] = 0.8;
    let wrench = [
        8.0,
        4.0 * (t * 2.0).sin(),
        3.0 * (t * 1.3).cos(),
        0.05,
        0.0,
        -0.05,
    ];
    sim.input(wrench, Some(intent))
}

fn bench_tick(c: &mut Criterion) {
    for mode in [AssistMode::Off, AssistMode::Hard, AssistMode::Adaptive] {
        let (mut controller, mut sim) = scenario(mode);
        let mut k = 0u64;
        c.bench_function(&format!("tick/{mode:?}"), |b| {
            b.iter(|| {
                k += 1;
                // Stay in the scenario's region: restart the closed loop every 4000 ticks.
                if k.is_multiple_of(4000) {
                    (controller, sim) = scenario(mode);
                }
                let input = input_at(&mut sim, k);
                let command = *controller.tick(black_box(&input));
                sim.apply(&command);
                black_box(command)
            })
        });
    }
}

fn percentiles(mode: AssistMode) {
    let runs = 50;
    let ticks = 4000;
    let mut samples = Vec::with_capacity(runs * ticks);
    for _ in 0..runs {
        let (mut controller, mut sim) = scenario(mode);
        for k in 0..ticks as u64 {
            let input = input_at(&mut sim, k);
            let start = Instant::now();
            let command = *controller.tick(black_box(&input));
            samples.push(start.elapsed().as_nanos() as u64);
            sim.apply(&command);
        }
    }
    samples.sort_unstable();
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q) as usize] as f64 / 1000.0;
    println!(
        "tick latency, {mode:?}, {} closed-loop ticks (keep-out, switches): p50 {:.2} µs, p99 {:.2} µs, p99.9 {:.2} µs, max {:.2} µs",
        samples.len(),
        at(0.5),
        at(0.99),
        at(0.999),
        *samples.last().unwrap() as f64 / 1000.0
    );
}

criterion_group!(benches, bench_tick);

fn main() {
    percentiles(AssistMode::Hard);
    percentiles(AssistMode::Adaptive);
    benches();
    Criterion::default().configure_from_args().final_summary();
}
