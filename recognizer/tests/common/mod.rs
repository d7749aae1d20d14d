//! Test data: noisy runs along shm-types task paths, and isolated noisy gestemes.
//!
//! A small stand-in for the plant simulator's synthetic operator (which the recogniser
//! must not link): the walker aims at the path point `lookahead` ahead of its progress,
//! averages that direction with its current one, adds Gaussian noise and steps.
#![allow(dead_code)]

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use recognizer::data::Dataset;
use shm_types::task::{TaskDescription, TaskPath};

/// Walks `path`, returning (position, segment index) per sample.
pub fn walk(path: &TaskPath, step: f64, noise: f64, seed: u64) -> Vec<([f64; 3], usize)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gauss = Normal::new(0.0, 1.0).unwrap();
    let lookahead = 2.0 * step;
    let mut q = path.point_at(0.0);
    let mut dir = path.tangent_at(0.0);
    let mut s = 0.0f64;
    let mut out = vec![(q, 0)];
    while s < path.length() - step {
        // Progress: the closest path point near the last one (searched forward).
        let mut best = (f64::INFINITY, s);
        let mut u = s;
        while u <= (s + 4.0 * step).min(path.length()) {
            let p = path.point_at(u);
            let d = (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>();
            if d < best.0 {
                best = (d, u);
            }
            u += step / 10.0;
        }
        s = best.1;
        let target = path.point_at(s + lookahead);
        let mut to = [0.0; 3];
        let mut norm = 0.0;
        for k in 0..3 {
            to[k] = target[k] - q[k];
            norm += to[k] * to[k];
        }
        let norm = norm.sqrt().max(1e-12);
        let mut d = [0.0; 3];
        for k in 0..3 {
            d[k] = 0.5 * (to[k] / norm + dir[k]) + noise * gauss.sample(&mut rng);
        }
        let dn = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
        let len = step * (1.0 + 2.0 * noise * gauss.sample(&mut rng)).max(0.1);
        for k in 0..3 {
            dir[k] = d[k] / dn;
            q[k] += len * dir[k];
        }
        out.push((q, path.segment_index_at(s)));
    }
    out
}

/// CSV text of `runs` noisy runs of the task in its trained order (x, y, z channels).
pub fn task_csv(
    task: &TaskDescription,
    order: &[usize],
    runs: usize,
    step: f64,
    noise: f64,
    seed: u64,
) -> String {
    let path = task.path(order).unwrap();
    let mut csv = String::from("sequence,label,state,x,y,z\n");
    for r in 0..runs {
        for (q, seg) in walk(&path, step, noise, seed * 1000 + r as u64) {
            let segment = &path.segments()[seg];
            csv.push_str(&format!(
                "{r},{},{},{},{},{}\n",
                task.gestemes[segment.gesteme].name,
                task.states[segment.state].name,
                q[0],
                q[1],
                q[2]
            ));
        }
    }
    csv
}

/// Isolated gestemes: `samples` noisy runs of each of the task's gesteme shapes (2D: x, y).
pub fn gesteme_csv(
    task: &TaskDescription,
    samples: usize,
    step: f64,
    noise: f64,
    seed: u64,
) -> String {
    let mut csv = String::from("sequence,label,x,y\n");
    let mut id = 0;
    for (g, gesteme) in task.gestemes.iter().enumerate() {
        let single = TaskDescription {
            states: vec![shm_types::task::SubTask {
                name: "S".into(),
                gesteme: gesteme.name.clone(),
            }],
            ..task.clone()
        };
        for k in 0..samples {
            for (q, _) in walk(
                &single.trained_path(),
                step,
                noise,
                seed * 7919 + (g * 100 + k) as u64,
            ) {
                csv.push_str(&format!("{id},{},{},{}\n", gesteme.name, q[0], q[1]));
            }
            id += 1;
        }
    }
    csv
}

/// Parses CSV text made above.
pub fn dataset(text: &str) -> Dataset {
    Dataset::parse(text, "generated").unwrap()
}
