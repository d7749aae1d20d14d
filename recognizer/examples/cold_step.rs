//! How long a symbol step takes when symbols are rare, with and without the warm-up of
//! the realtime recogniser ([`recognizer::lhmm::WarmUp`]).
//!
//! ```sh
//! cargo run --release -p recognizer --example cold_step -- out/loop/model.json out/loop/ticks.csv
//! ```
//!
//! Feeds the tool positions of a run (the `x`, `y`, `z` columns of a `ticks.csv` that
//! `controller demo` wrote; its `model.json`) to an engine three times: back to back
//! (*hot*), asleep 0.9 ms before each sample as the loop's recogniser at 1 kHz is
//! (*asleep*), and asleep with the warm-up after each sample (*asleep + warm-up*). Prints
//! the time of the samples that completed a symbol and of the others, µs.

use recognizer::lhmm::{OnlineLhmm, WarmUp};
use std::time::{Duration, Instant};

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let [_, model, ticks] = &args[..] else {
        return Err("usage: cold_step MODEL.json TICKS.csv".into());
    };
    let model =
        recognizer::model::load_lhmm(std::path::Path::new(model)).map_err(|e| e.to_string())?;
    let text = std::fs::read_to_string(ticks).map_err(|e| format!("{ticks}: {e}"))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or(format!("{ticks}: no {name} column"))
    };
    let (x, y, z) = (column("x")?, column("y")?, column("z")?);
    let mut points = Vec::new();
    for (n, line) in lines.enumerate().take(20_000) {
        let f: Vec<&str> = line.split(',').collect();
        let value = |i: usize| {
            f.get(i).and_then(|v| v.parse::<f64>().ok()).ok_or(format!(
                "{ticks}: line {}: not a number in column {i}",
                n + 2
            ))
        };
        points.push([value(x)?, value(y)?, value(z)?]);
    }
    println!("{} samples", points.len());
    for mode in ["hot", "asleep", "asleep + warm-up"] {
        let mut engine = OnlineLhmm::new(&model);
        let mut warm_up = WarmUp::new(&model);
        let (mut symbol, mut other) = (Vec::new(), Vec::new());
        for p in &points {
            if mode != "hot" {
                std::thread::sleep(Duration::from_micros(900));
            }
            let t = Instant::now();
            let n = engine.push_sample(p);
            std::hint::black_box(engine.estimate());
            let us = t.elapsed().as_nanos() as f64 / 1e3;
            if n > 0 { &mut symbol } else { &mut other }.push(us);
            if mode == "asleep + warm-up" {
                warm_up.run(&engine);
            }
        }
        let q = |v: &mut Vec<f64>, p: f64| {
            v.sort_by(f64::total_cmp);
            v.get(((v.len().max(1) - 1) as f64 * p) as usize)
                .copied()
                .unwrap_or(f64::NAN)
        };
        println!(
            "{mode:17} {:5} symbol steps: p50 {:6.2} p90 {:6.2} max {:6.2} | {:6} other samples: p50 {:5.2} p99 {:5.2}",
            symbol.len(),
            q(&mut symbol, 0.5),
            q(&mut symbol, 0.9),
            q(&mut symbol, 1.0),
            other.len(),
            q(&mut other, 0.5),
            q(&mut other, 0.99),
        );
    }
    Ok(())
}
