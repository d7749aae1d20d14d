//! Isolated-gesteme figures: accuracy vs number of gestemes (Fig. 5 left, 8, 9), training
//! samples (Fig. 5 right), noise (Fig. 6, 7), number of symbols (Fig. 10, 11), fraction
//! observed online (Fig. 12), and the headline targets.

use super::{choose, ensure_out, f, kind_label, train_config, ExperimentError, Options, Variant};
use crate::parallel;
use crate::plot::{draw, write_csv, Panel, Series};
use crate::stats::mean_std;
use crate::synth::{GestemeData, TrialSeeds};
use plant_sim::synthetic::GestemeKind;
use recognizer::bank::{OnlineBank, RestartMode};
use recognizer::features::Kind;
use recognizer::pipeline::{train, TrainConfig};
use recognizer::select::{Grid, Preset};
use std::collections::BTreeMap;

/// Offline accuracy of one trial: train on `data`'s training performances, classify
/// every held-out test performance whole. Returns the share correct.
pub fn offline_trial(
    data: &GestemeData,
    config: &TrainConfig,
    seeds: TrialSeeds,
) -> Result<f64, ExperimentError> {
    offline_trial_with(data, config, seeds, None)
}

/// [`offline_trial`], with model selection by cross-validation on the training
/// performances alone when `grid` is given (the test performances are drawn only after).
pub fn offline_trial_with(
    data: &GestemeData,
    config: &TrainConfig,
    seeds: TrialSeeds,
    grid: Option<&Grid>,
) -> Result<f64, ExperimentError> {
    let (train_set, test_set) = data.make(seeds)?;
    let config = choose(&train_set, config, grid)?;
    let model = train(&train_set, &config, |_| {})?;
    let bank = &model.bank;
    let (mut right, mut total) = (0usize, 0usize);
    for seq in &test_set.sequences {
        let enc = bank
            .front
            .encode(&seq.samples)
            .map_err(recognizer::pipeline::PipelineError::from)?;
        total += 1;
        if enc.symbols.is_empty() {
            continue; // no decision: counted wrong
        }
        right += usize::from(bank.classify(&enc.symbols).best == seq.labels[0]);
    }
    Ok(right as f64 / total.max(1) as f64)
}

/// Online accuracy of one trial against the fraction of each test gesteme seen: the
/// online bank starts at the gesteme's known start (no restarts, as in the paper's
/// Fig. 12) and its winner after ⌈f·T⌉ of the T symbols is compared with the label.
pub fn online_fraction_trial(
    data: &GestemeData,
    config: &TrainConfig,
    seeds: TrialSeeds,
    fractions: &[f64],
) -> Result<Vec<f64>, ExperimentError> {
    let (train_set, test_set) = data.make(seeds)?;
    let model = train(&train_set, config, |_| {})?;
    let bank = &model.bank;
    let dims = bank.front.dims();
    let mut online = OnlineBank::new(bank, RestartMode::None);
    let mut right = vec![0usize; fractions.len()];
    let mut winners = Vec::new();
    for seq in &test_set.sequences {
        let enc = bank
            .front
            .encode(&seq.samples)
            .map_err(recognizer::pipeline::PipelineError::from)?;
        online.reset();
        winners.clear();
        for obs in enc.symbols.chunks_exact(dims) {
            if let Some(step) = online.push(obs) {
                winners.push(step.winner);
            }
        }
        if winners.is_empty() {
            continue;
        }
        for (i, &fr) in fractions.iter().enumerate() {
            let t = ((fr * winners.len() as f64).ceil() as usize).clamp(1, winners.len());
            right[i] += usize::from(winners[t - 1] == seq.labels[0]);
        }
    }
    let n = test_set.sequences.len().max(1) as f64;
    Ok(right.iter().map(|&r| r as f64 / n).collect())
}

/// One curve point's job.
#[derive(Debug, Clone)]
struct Job {
    key: (usize, usize),
    x: f64,
    data: GestemeData,
    variant: Variant,
    kind: Kind,
    symbols: Option<usize>,
    seeds: TrialSeeds,
}

/// Mean ± std per (panel, series, x) of the offline accuracies (in %).
type Curves = BTreeMap<(usize, usize), Vec<(f64, f64, f64, usize)>>;

fn run_jobs(opts: &Options, name: &str, jobs: &[Job]) -> Result<Curves, ExperimentError> {
    opts.say(&format!("{name}: {} trainings", jobs.len()));
    let results = parallel::map(
        jobs,
        opts.workers,
        |j| {
            let mut cfg = train_config(j.variant, j.kind, j.data.dim, j.seeds.set);
            if let Some(m) = j.symbols {
                cfg.front.symbols = m;
            }
            let grid = j.variant.grid(Preset::Gestemes, &cfg);
            offline_trial_with(&j.data, &cfg, j.seeds, grid.as_ref())
        },
        opts.ticker(name),
    );
    // (panel, series), x's bits → x and the trial values.
    type Samples = BTreeMap<((usize, usize), u64), (f64, Vec<f64>)>;
    let mut acc: Samples = BTreeMap::new();
    for (j, r) in jobs.iter().zip(results) {
        acc.entry((j.key, j.x.to_bits()))
            .or_insert((j.x, Vec::new()))
            .1
            .push(100.0 * r?);
    }
    let mut curves: Curves = BTreeMap::new();
    for ((key, _), (x, v)) in acc {
        let (m, s) = mean_std(&v);
        curves.entry(key).or_default().push((x, m, s, v.len()));
    }
    for c in curves.values_mut() {
        c.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(curves)
}

/// Writes curves as CSV (panel, series, x, mean, std, trials) and a PNG.
#[allow(clippy::too_many_arguments)]
fn emit(
    opts: &Options,
    file: &str,
    title: &str,
    x_label: &str,
    panels: &[String],
    series: &[String],
    curves: &Curves,
    columns: usize,
    size: (u32, u32),
) -> Result<(), ExperimentError> {
    let mut rows = Vec::new();
    let mut charts = Vec::new();
    for (p, pname) in panels.iter().enumerate() {
        let mut chart = Panel {
            title: pname.clone(),
            x_label: x_label.into(),
            y_label: "accuracy %".into(),
            x_range: (f64::INFINITY, f64::NEG_INFINITY),
            y_range: (0.0, 100.0),
            series: Vec::new(),
            vlines: Vec::new(),
        };
        for (s, sname) in series.iter().enumerate() {
            let Some(c) = curves.get(&(p, s)) else {
                continue;
            };
            for &(x, m, sd, n) in c {
                rows.push(vec![
                    pname.clone(),
                    sname.clone(),
                    f(x),
                    f(m),
                    f(sd),
                    n.to_string(),
                ]);
                chart.x_range = (chart.x_range.0.min(x), chart.x_range.1.max(x));
            }
            chart.series.push(Series::with_err(
                sname.clone(),
                c.iter().map(|&(x, m, sd, _)| (x, m, sd)).collect(),
            ));
        }
        charts.push(chart);
    }
    write_csv(
        &opts.path(&format!("{file}.csv")),
        &["panel", "series", "x", "mean", "std", "trials"],
        &rows,
    )?;
    draw(
        &opts.path(&format!("{file}.png")),
        title,
        &charts,
        columns,
        size,
    )?;
    Ok(())
}

const KINDS: [Kind; 3] = [Kind::Od, Kind::Md, Kind::MdFt];

fn kind_name(k: GestemeKind) -> &'static str {
    match k {
        GestemeKind::Line => "line",
        GestemeKind::Circle => "circle",
        GestemeKind::Mixed => "mixed",
    }
}

/// Low and medium noise κ of the gesteme-count figures.
pub const LOW_NOISE: f64 = 0.1;
/// Medium noise (the targets' κ).
pub const MEDIUM_NOISE: f64 = 0.2;

/// Accuracy vs number of gestemes 1…25: line / circle / mixed × 2D / 3D panels, OD / MD /
/// MD-FT (paper variant) and OD (ours) curves, at low and medium noise (Fig. 5 left, 8, 9).
pub fn fig_gestemes(opts: &Options) -> Result<(), ExperimentError> {
    ensure_out(opts)?;
    let counts: Vec<usize> = if opts.quick {
        vec![1, 5, 25]
    } else {
        vec![1, 2, 3, 4, 5, 7, 10, 13, 16, 20, 25]
    };
    let kinds: Vec<GestemeKind> = if opts.quick {
        vec![GestemeKind::Mixed]
    } else {
        vec![GestemeKind::Line, GestemeKind::Circle, GestemeKind::Mixed]
    };
    let methods: Vec<(Variant, Kind)> = KINDS
        .iter()
        .map(|&k| (Variant::Paper, k))
        .chain([(Variant::Ours, Kind::Od)])
        .collect();
    let series: Vec<String> = methods
        .iter()
        .map(|(v, k)| format!("{} {}", kind_label(*k), v.label()))
        .collect();
    for (noise, tag) in [(LOW_NOISE, "low"), (MEDIUM_NOISE, "medium")] {
        let mut panels = Vec::new();
        let mut jobs = Vec::new();
        for &dim in &[2usize, 3] {
            for &gk in &kinds {
                let p = panels.len();
                panels.push(format!("{} {}D", kind_name(gk), dim));
                for (s, &(variant, kind)) in methods.iter().enumerate() {
                    for &k in &counts {
                        for trial in 0..opts.trials() {
                            jobs.push(Job {
                                key: (p, s),
                                x: k as f64,
                                data: GestemeData {
                                    kind: gk,
                                    dim,
                                    gestemes: k,
                                    train: 5,
                                    test: 5,
                                    noise,
                                },
                                variant,
                                kind,
                                symbols: None,
                                seeds: TrialSeeds::of(opts.seed, trial),
                            });
                        }
                    }
                }
            }
        }
        let curves = run_jobs(opts, &format!("gestemes ({tag} noise)"), &jobs)?;
        let cols = kinds.len();
        emit(
            opts,
            &format!("gestemes_{tag}"),
            &format!("Accuracy vs number of gestemes, κ = {noise}, 5 training samples"),
            "gestemes",
            &panels,
            &series,
            &curves,
            cols,
            ((240 * cols as u32).max(520), 440),
        )?;
    }
    Ok(())
}

/// Accuracy vs training samples per gesteme 1…10 (Fig. 5 right): 10 mixed 2D gestemes,
/// κ = 0.15.
pub fn fig_samples(opts: &Options) -> Result<(), ExperimentError> {
    ensure_out(opts)?;
    let samples: Vec<usize> = if opts.quick {
        vec![1, 2, 5]
    } else {
        (1..=10).collect()
    };
    let methods: Vec<(Variant, Kind)> = KINDS
        .iter()
        .map(|&k| (Variant::Paper, k))
        .chain([(Variant::Ours, Kind::Od)])
        .collect();
    let series: Vec<String> = methods
        .iter()
        .map(|(v, k)| format!("{} {}", kind_label(*k), v.label()))
        .collect();
    let mut jobs = Vec::new();
    for (s, &(variant, kind)) in methods.iter().enumerate() {
        for &n in &samples {
            for trial in 0..opts.trials() {
                jobs.push(Job {
                    key: (0, s),
                    x: n as f64,
                    data: GestemeData {
                        kind: GestemeKind::Mixed,
                        dim: 2,
                        gestemes: 10,
                        train: n,
                        test: 5,
                        noise: 0.15,
                    },
                    variant,
                    kind,
                    symbols: None,
                    seeds: TrialSeeds::of(opts.seed, trial),
                });
            }
        }
    }
    let curves = run_jobs(opts, "samples", &jobs)?;
    emit(
        opts,
        "samples",
        "Accuracy vs training samples (10 mixed 2D gestemes, κ = 0.15)",
        "training samples per gesteme",
        &["10 mixed 2D gestemes".into()],
        &series,
        &curves,
        1,
        (560, 360),
    )
}

/// Accuracy vs noise κ 0.05…0.55 (Fig. 6 2D, Fig. 7 3D): 10 mixed gestemes, 5 samples.
pub fn fig_noise(opts: &Options) -> Result<(), ExperimentError> {
    ensure_out(opts)?;
    let noises: Vec<f64> = if opts.quick {
        vec![0.05, 0.3, 0.55]
    } else {
        (1..=11).map(|i| 0.05 * i as f64).collect()
    };
    let methods: Vec<(Variant, Kind)> = KINDS
        .iter()
        .map(|&k| (Variant::Paper, k))
        .chain([(Variant::Ours, Kind::Od)])
        .collect();
    let series: Vec<String> = methods
        .iter()
        .map(|(v, k)| format!("{} {}", kind_label(*k), v.label()))
        .collect();
    let mut jobs = Vec::new();
    for (p, dim) in [2usize, 3].into_iter().enumerate() {
        for (s, &(variant, kind)) in methods.iter().enumerate() {
            for &noise in &noises {
                for trial in 0..opts.trials() {
                    jobs.push(Job {
                        key: (p, s),
                        x: noise,
                        data: GestemeData {
                            kind: GestemeKind::Mixed,
                            dim,
                            gestemes: 10,
                            train: 5,
                            test: 5,
                            noise,
                        },
                        variant,
                        kind,
                        symbols: None,
                        seeds: TrialSeeds::of(opts.seed, trial),
                    });
                }
            }
        }
    }
    let curves = run_jobs(opts, "noise", &jobs)?;
    emit(
        opts,
        "noise",
        "Accuracy vs noise κ (10 mixed gestemes, 5 training samples)",
        "noise κ",
        &["2D (Fig. 6)".into(), "3D (Fig. 7)".into()],
        &series,
        &curves,
        2,
        (760, 320),
    )
}

/// Accuracy vs number of symbols (Fig. 10 2D, Fig. 11 3D): OD centres 2…40 and MD / MD-FT
/// bins per dimension 2…20; 10 mixed gestemes, κ = 0.15. Paper variant.
pub fn fig_symbols(opts: &Options) -> Result<(), ExperimentError> {
    ensure_out(opts)?;
    let od: Vec<usize> = if opts.quick {
        vec![2, 10, 25]
    } else {
        vec![2, 4, 6, 8, 10, 15, 20, 25, 30, 40]
    };
    let md: Vec<usize> = if opts.quick {
        vec![2, 10]
    } else {
        vec![2, 3, 4, 6, 8, 10, 12, 15, 20]
    };
    let series: Vec<String> = KINDS.iter().map(|k| kind_label(*k).to_string()).collect();
    let mut jobs = Vec::new();
    for (p, dim) in [2usize, 3].into_iter().enumerate() {
        for (s, &kind) in KINDS.iter().enumerate() {
            let grid = if kind == Kind::Od { &od } else { &md };
            for &m in grid {
                for trial in 0..opts.trials() {
                    jobs.push(Job {
                        key: (p, s),
                        x: m as f64,
                        data: GestemeData {
                            kind: GestemeKind::Mixed,
                            dim,
                            gestemes: 10,
                            train: 5,
                            test: 5,
                            noise: 0.15,
                        },
                        variant: Variant::Paper,
                        kind,
                        symbols: Some(m),
                        seeds: TrialSeeds::of(opts.seed, trial),
                    });
                }
            }
        }
    }
    let curves = run_jobs(opts, "symbols", &jobs)?;
    emit(
        opts,
        "symbols",
        "Accuracy vs number of symbols (OD: centres; MD, MD-FT: bins per dimension)",
        "symbols",
        &["2D (Fig. 10)".into(), "3D (Fig. 11)".into()],
        &series,
        &curves,
        2,
        (760, 320),
    )
}

/// The fractions of a gesteme at which online accuracy is read.
pub fn fractions(quick: bool) -> Vec<f64> {
    if quick {
        vec![0.1, 0.2, 0.5, 1.0]
    } else {
        (1..=20).map(|i| 0.05 * i as f64).collect()
    }
}

/// Online accuracy vs fraction of the gesteme observed (Fig. 12): MD, 3D mixed, 10
/// gestemes, κ = 0.15 (the paper's setting), and the target's setting (25 mixed 2D,
/// κ = 0.2) for both variants.
pub fn fig_online(opts: &Options) -> Result<(), ExperimentError> {
    ensure_out(opts)?;
    let fr = fractions(opts.quick);
    let setups: Vec<(String, GestemeData, Variant, Kind)> = vec![
        (
            "MD paper: 10 mixed 3D κ=0.15 (Fig. 12)".into(),
            GestemeData {
                kind: GestemeKind::Mixed,
                dim: 3,
                gestemes: 10,
                train: 5,
                test: 5,
                noise: 0.15,
            },
            Variant::Paper,
            Kind::Md,
        ),
        (
            "OD paper: 25 mixed 2D κ=0.2".into(),
            GestemeData {
                kind: GestemeKind::Mixed,
                dim: 2,
                gestemes: 25,
                train: 5,
                test: 5,
                noise: 0.2,
            },
            Variant::Paper,
            Kind::Od,
        ),
        (
            "OD ours: 25 mixed 2D κ=0.2".into(),
            GestemeData {
                kind: GestemeKind::Mixed,
                dim: 2,
                gestemes: 25,
                train: 5,
                test: 5,
                noise: 0.2,
            },
            Variant::Ours,
            Kind::Od,
        ),
    ];
    let jobs: Vec<(usize, usize)> = (0..setups.len())
        .flat_map(|s| (0..opts.trials()).map(move |t| (s, t)))
        .collect();
    opts.say(&format!("online: {} trainings", jobs.len()));
    let results = parallel::map(
        &jobs,
        opts.workers,
        |&(s, t)| {
            let (_, data, variant, kind) = &setups[s];
            let seeds = TrialSeeds::of(opts.seed, t);
            online_fraction_trial(
                data,
                &train_config(*variant, *kind, data.dim, seeds.set),
                seeds,
                &fr,
            )
        },
        opts.ticker("online"),
    );
    let mut per_setup: Vec<Vec<Vec<f64>>> = vec![Vec::new(); setups.len()];
    for (&(s, _), r) in jobs.iter().zip(results) {
        per_setup[s].push(r?);
    }
    let mut curves: Curves = BTreeMap::new();
    for (s, trials) in per_setup.iter().enumerate() {
        let c = curves.entry((0, s)).or_default();
        for (i, &x) in fr.iter().enumerate() {
            let v: Vec<f64> = trials.iter().map(|t| 100.0 * t[i]).collect();
            let (m, sd) = mean_std(&v);
            c.push((100.0 * x, m, sd, v.len()));
        }
    }
    let names: Vec<String> = setups.iter().map(|s| s.0.clone()).collect();
    emit(
        opts,
        "online",
        "Online accuracy vs share of the gesteme observed (known start)",
        "% of gesteme observed",
        &["online".into()],
        &names,
        &curves,
        1,
        (640, 400),
    )
}

/// The offline targets: 25 mixed 2D gestemes, 5 samples, κ = 0.2 and 0.3, every method,
/// both variants. Writes `targets.csv` (no plot: a table).
pub fn fig_targets(opts: &Options) -> Result<(), ExperimentError> {
    ensure_out(opts)?;
    let methods: Vec<(Variant, Kind)> = [Variant::Paper, Variant::Ours]
        .iter()
        .flat_map(|&v| KINDS.iter().map(move |&k| (v, k)))
        .chain([(Variant::Default, Kind::Od)])
        .collect();
    let noises = [0.2, 0.3];
    let mut jobs = Vec::new();
    for (p, &noise) in noises.iter().enumerate() {
        for (s, &(variant, kind)) in methods.iter().enumerate() {
            for trial in 0..opts.trials() {
                jobs.push(Job {
                    key: (p, s),
                    x: noise,
                    data: GestemeData {
                        kind: GestemeKind::Mixed,
                        dim: 2,
                        gestemes: 25,
                        train: 5,
                        test: 5,
                        noise,
                    },
                    variant,
                    kind,
                    symbols: None,
                    seeds: TrialSeeds::of(opts.seed, trial),
                });
            }
        }
    }
    let curves = run_jobs(opts, "targets", &jobs)?;
    let mut rows = Vec::new();
    for ((_, s), c) in &curves {
        let (variant, kind) = methods[*s];
        for &(x, m, sd, n) in c {
            rows.push(vec![
                variant.label().to_string(),
                kind_label(kind).to_string(),
                f(x),
                f(m),
                f(sd),
                n.to_string(),
            ]);
            opts.result(&format!(
                "  target 25 mixed 2D κ={x}: {} {}: {m:.1} ± {sd:.1} %",
                kind_label(kind),
                variant.label()
            ));
        }
    }
    write_csv(
        &opts.path("targets.csv"),
        &["variant", "method", "noise", "mean", "std", "trials"],
        &rows,
    )?;
    Ok(())
}
