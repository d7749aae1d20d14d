//! The LHMM on task runs: the 5-state task l1, c1, l2, c1, l3 (Fig. 13) and the planar
//! task in its trained and an unseen order (Fig. 17).
//!
//! A trial trains the LHMM (gesteme bank and task HMM, `recognizer::pipeline::train`) on
//! `train_runs` runs of the trained order and runs the online engine
//! ([`OnlineLhmm::push_sample`]) over `test_runs` held-out runs, sample by sample. Beside
//! it runs a **single flat HMM** — one HMM whose states are the task states, observing the
//! quantised directions directly, B counted from the labels exactly like the task HMM's —
//! which is what the paper compares the LHMM's discriminative margin against.

use super::{choose, ensure_out, f, task_config, ExperimentError, Options, Variant};
use crate::parallel;
use crate::plot::{draw, write_csv, Panel, Series, Style};
use crate::stats::{mean_std, median};
use crate::synth::{task_dataset, TrialSeeds};
use recognizer::composed::{ComposedFilter, FixedLag};
use recognizer::data::Dataset;
use recognizer::features::{Encoded, Encoder};
use recognizer::lhmm::OnlineLhmm;
use recognizer::pipeline::{train, PipelineError, TrainConfig};
use recognizer::select::{Grid, Preset};
use recognizer::task::{LabelledRun, OnlineTask, TaskConfig, TaskHmm, TaskInput};
use shm_types::task::TaskDescription;

/// What a task experiment runs.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSetup {
    /// Builtin task name.
    pub task: &'static str,
    /// Order (state indices) of the test runs; training always uses the trained order.
    pub test_order: Vec<usize>,
    /// Training runs.
    pub train_runs: usize,
    /// Held-out test runs.
    pub test_runs: usize,
    /// Noise κ.
    pub noise: f64,
}

/// Per-sample trace of the first test run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    /// True task state per sample.
    pub true_state: Vec<usize>,
    /// True gesteme per sample.
    pub true_gesteme: Vec<usize>,
    /// The LHMM's state per sample (None before the first symbol).
    pub state: Vec<Option<usize>>,
    /// The LHMM's per-state probabilities per sample.
    pub state_probs: Vec<Vec<f64>>,
    /// The gesteme layer's winner per sample.
    pub gesteme: Vec<usize>,
    /// The flat HMM's per-state probabilities per sample.
    pub flat_probs: Vec<Vec<f64>>,
    /// Samples at which the CUSUM raised an alarm.
    pub alarms: Vec<usize>,
}

/// Results of one task trial over its test runs.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskTrial {
    /// Share of samples whose online gesteme winner equals the true gesteme.
    pub gesteme_accuracy: f64,
    /// Share of samples whose LHMM task state equals the true state.
    pub state_accuracy: f64,
    /// The same for the single flat HMM.
    pub flat_state_accuracy: f64,
    /// Mean of (best − second) state probability, LHMM.
    pub margin: f64,
    /// The same for the flat HMM.
    pub flat_margin: f64,
    /// Samples from each true state change until the LHMM first names the new state
    /// (the rest of the segment if it never does).
    pub delays: Vec<f64>,
    /// Changes the LHMM never caught within the new segment.
    pub missed: usize,
    /// Wrong task-state samples by their distance since the last true change: 0–4,
    /// 5–9, 10–19, 20 or more samples.
    pub errors_by_distance: [usize; 4],
    /// Wrong task-state samples as confusion counts [true][estimated].
    pub confusion: Vec<Vec<usize>>,
    /// The first test run, sample by sample.
    pub trace: Trace,
    /// Composed inference with a fixed-lag smoother: per lag of [`SMOOTHING_LAGS`]
    /// (symbols), the share of samples whose smoothed task state equals the true state
    /// (empty when the task layer is not composed).
    pub smoothed_state_accuracy: Vec<f64>,
}

/// The look-aheads (symbols) of the fixed-lag smoother evaluated beside the causal filter;
/// the last one exceeds any run, so it is the offline (whole-run) posterior: the best any
/// per-sample decision can do with these trained models.
pub const SMOOTHING_LAGS: [usize; 4] = [1, 3, 10, OFFLINE_LAG];

/// A look-ahead longer than any task run (a run of the 5-state task has ≈ 125 symbols).
pub const OFFLINE_LAG: usize = 1000;

/// How a look-ahead is named in the CSV and the log.
pub fn lag_name(lag: usize) -> String {
    if lag >= OFFLINE_LAG {
        "offline".into()
    } else {
        format!("lag{lag}")
    }
}

/// Per sample of one run (`samples` of them, encoded as `enc`), the task state the
/// fixed-lag smoother gives the newest symbol at or before it (None before the first
/// symbol), with the smoother's own look-ahead.
fn smoothed_states(
    smoother: &mut FixedLag,
    enc: &Encoded,
    dims: usize,
    samples: usize,
) -> Vec<Option<usize>> {
    let lag = smoother.lag();
    let k = enc.source.len();
    let mut by_symbol = vec![0usize; k];
    smoother.reset();
    let argmax = recognizer::bank::argmax;
    for (i, obs) in enc.symbols.chunks_exact(dims).enumerate() {
        smoother.push(obs);
        if i >= lag {
            by_symbol[i - lag] = argmax(smoother.lagged(lag).expect("a symbol was pushed"));
        }
    }
    // The run's last symbols: as much look-ahead as there is.
    for d in (0..lag.min(k)).rev() {
        by_symbol[k - 1 - d] = argmax(smoother.lagged(d).expect("a symbol was pushed"));
    }
    let mut out = vec![None; samples];
    let mut next = 0;
    for (t, o) in out.iter_mut().enumerate() {
        while next < k && enc.source[next] <= t {
            next += 1;
        }
        if next > 0 {
            *o = Some(by_symbol[next - 1]);
        }
    }
    out
}

fn best_two(p: &[f64]) -> f64 {
    let (mut a, mut b) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for &v in p {
        if v > a {
            b = a;
            a = v;
        } else if v > b {
            b = v;
        }
    }
    if b.is_finite() {
        a - b
    } else {
        a
    }
}

/// Trains the flat HMM: task states observing the front-end's symbols (dims 1).
fn train_flat(
    model_front: &recognizer::features::FrontEnd,
    data: &Dataset,
) -> Result<TaskHmm, ExperimentError> {
    let mut runs = Vec::new();
    for seq in &data.sequences {
        let enc = model_front
            .encode(&seq.samples)
            .map_err(PipelineError::from)?;
        let states = seq.states.as_ref().expect("task data have states");
        runs.push(LabelledRun {
            winners: enc.symbols.clone(),
            states: enc.source.iter().map(|&i| states[i]).collect(),
        });
    }
    let m = model_front.symbols()[0];
    TaskHmm::train(
        data.states.clone(),
        m,
        &runs,
        TaskInput::Winner,
        &TaskConfig::default(),
    )
    .map_err(|e| ExperimentError::Pipeline(PipelineError::Task(e)))
}

/// One trial of a task setup with `config` (its front-end must be OD: the flat HMM
/// observes its single symbol stream).
pub fn task_trial(
    setup: &TaskSetup,
    config: &TrainConfig,
    seeds: TrialSeeds,
) -> Result<TaskTrial, ExperimentError> {
    task_trial_with(setup, config, seeds, None)
}

/// [`task_trial`], with model selection by cross-validation over the training runs alone
/// when `grid` is given.
pub fn task_trial_with(
    setup: &TaskSetup,
    config: &TrainConfig,
    seeds: TrialSeeds,
    grid: Option<&Grid>,
) -> Result<TaskTrial, ExperimentError> {
    let task = TaskDescription::builtin(setup.task)?;
    let trained: Vec<usize> = (0..task.states.len()).collect();
    let train_set = task_dataset(&task, &trained, setup.train_runs, setup.noise, seeds.train)?;
    let test_set = task_dataset(
        &task,
        &setup.test_order,
        setup.test_runs,
        setup.noise,
        seeds.test,
    )?;
    let config = choose(&train_set, config, grid)?;
    let model = train(&train_set, &config, |_| {})?;
    let flat = train_flat(&model.bank.front, &train_set)?;
    let mut online = OnlineLhmm::new(&model);
    let mut flat_online = OnlineTask::new(&flat);
    let mut flat_encoder = Encoder::new(&model.bank.front);
    let mut obs = vec![0usize; model.bank.front.dims()];
    let (mut judged, mut g_right, mut s_right, mut f_right) = (0usize, 0usize, 0usize, 0usize);
    let (mut margin, mut flat_margin) = (0.0, 0.0);
    let mut delays = Vec::new();
    let mut missed = 0;
    let mut trace = Trace::default();
    let mut errors_by_distance = [0usize; 4];
    let ns = test_set.states.len();
    let mut confusion = vec![vec![0usize; ns]; ns];
    let mut smoothers: Vec<FixedLag> = model
        .task
        .as_ref()
        .filter(|t| t.input == TaskInput::Composed)
        .map(|t| {
            SMOOTHING_LAGS
                .iter()
                .map(|&lag| FixedLag::new(ComposedFilter::new(&model.bank.models, t), lag))
                .collect()
        })
        .unwrap_or_default();
    let mut smoothed_right = vec![0usize; smoothers.len()];
    for (r, seq) in test_set.sequences.iter().enumerate() {
        let smoothed: Vec<Vec<Option<usize>>> = if smoothers.is_empty() {
            Vec::new()
        } else {
            // One encoding of the run for every look-ahead.
            let front = &model.bank.front;
            let enc = front.encode(&seq.samples).map_err(PipelineError::from)?;
            smoothers
                .iter_mut()
                .map(|sm| smoothed_states(sm, &enc, front.dims(), seq.len()))
                .collect()
        };
        online.reset();
        flat_online.reset();
        flat_encoder.reset();
        let states = seq.states.as_ref().expect("task data have states");
        let mut flat_started = false;
        let mut est_states: Vec<Option<usize>> = Vec::with_capacity(seq.len());
        let mut last_change = 0;
        for (t, sample) in seq.samples.chunks_exact(3).enumerate() {
            if t > 0 && states[t] != states[t - 1] {
                last_change = t;
            }
            online.push_sample(sample);
            flat_encoder.push(sample, &mut obs, |o| {
                flat_online.push(o[0], &[]);
                flat_started = true;
            });
            let est = online.estimate();
            est_states.push(est.state);
            if r == 0 {
                trace.true_state.push(states[t]);
                trace.true_gesteme.push(seq.labels[t]);
                trace.state.push(est.state);
                trace.state_probs.push(est.state_probs.clone());
                trace.gesteme.push(est.gesteme);
                trace.flat_probs.push(flat_online.probabilities().to_vec());
                if est.alarm {
                    trace.alarms.push(t);
                }
            }
            if est.symbols == 0 || !flat_started {
                continue;
            }
            judged += 1;
            for (right, states_l) in smoothed_right.iter_mut().zip(&smoothed) {
                *right += usize::from(states_l[t] == Some(states[t]));
            }
            g_right += usize::from(est.gesteme == seq.labels[t]);
            s_right += usize::from(est.state == Some(states[t]));
            if let Some(q) = est.state.filter(|&q| q != states[t]) {
                let d = t - last_change;
                errors_by_distance[match d {
                    0..=4 => 0,
                    5..=9 => 1,
                    10..=19 => 2,
                    _ => 3,
                }] += 1;
                confusion[states[t]][q] += 1;
            }
            let fp = flat_online.probabilities();
            f_right += usize::from(recognizer::bank::argmax(fp) == states[t]);
            margin += best_two(&est.state_probs);
            flat_margin += best_two(fp);
        }
        // Delay after each change of the true state.
        let mut t0 = 0;
        for t in 1..=states.len() {
            if t < states.len() && states[t] == states[t - 1] {
                continue;
            }
            if t0 > 0 {
                let caught = (t0..t).find(|&u| est_states[u] == Some(states[t0]));
                match caught {
                    Some(u) => delays.push((u - t0) as f64),
                    None => {
                        missed += 1;
                        delays.push((t - t0) as f64);
                    }
                }
            }
            t0 = t;
        }
    }
    let n = judged.max(1) as f64;
    Ok(TaskTrial {
        gesteme_accuracy: g_right as f64 / n,
        state_accuracy: s_right as f64 / n,
        flat_state_accuracy: f_right as f64 / n,
        margin: margin / n,
        flat_margin: flat_margin / n,
        delays,
        missed,
        errors_by_distance,
        confusion,
        trace,
        smoothed_state_accuracy: smoothed_right.iter().map(|&r| r as f64 / n).collect(),
    })
}

/// Runs `setup` for every variant over the trials.
fn run_setup(
    opts: &Options,
    name: &str,
    setup: &TaskSetup,
) -> Result<Vec<(Variant, Vec<TaskTrial>)>, ExperimentError> {
    let variants = [Variant::Paper, Variant::Ours, Variant::Default];
    let jobs: Vec<(Variant, usize)> = variants
        .iter()
        .flat_map(|&v| (0..opts.trials()).map(move |t| (v, t)))
        .collect();
    opts.say(&format!("{name}: {} trials", jobs.len()));
    let results = parallel::map(
        &jobs,
        opts.workers,
        |&(v, t)| {
            let seeds = TrialSeeds::of(opts.seed, t);
            let cfg = task_config(v, seeds.set);
            task_trial_with(setup, &cfg, seeds, v.grid(Preset::Task, &cfg).as_ref())
        },
        opts.ticker(name),
    );
    let mut out: Vec<(Variant, Vec<TaskTrial>)> =
        variants.iter().map(|&v| (v, Vec::new())).collect();
    for (&(v, _), r) in jobs.iter().zip(results) {
        let slot = out
            .iter_mut()
            .find(|(w, _)| *w == v)
            .expect("known variant");
        slot.1.push(r?);
    }
    Ok(out)
}

/// Summary rows: variant, metric, mean, std, trials.
fn summary_rows(
    opts: &Options,
    name: &str,
    results: &[(Variant, Vec<TaskTrial>)],
) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    for (v, trials) in results {
        let delays: Vec<f64> = trials
            .iter()
            .flat_map(|t| t.delays.iter().copied())
            .collect();
        let missed: usize = trials.iter().map(|t| t.missed).sum();
        let metrics: [(&str, Vec<f64>); 6] = [
            (
                "state_accuracy_pct",
                trials.iter().map(|t| 100.0 * t.state_accuracy).collect(),
            ),
            (
                "flat_hmm_state_accuracy_pct",
                trials
                    .iter()
                    .map(|t| 100.0 * t.flat_state_accuracy)
                    .collect(),
            ),
            (
                "gesteme_accuracy_pct",
                trials.iter().map(|t| 100.0 * t.gesteme_accuracy).collect(),
            ),
            ("margin", trials.iter().map(|t| t.margin).collect()),
            (
                "flat_hmm_margin",
                trials.iter().map(|t| t.flat_margin).collect(),
            ),
            (
                "mean_delay_samples",
                trials.iter().map(|t| mean_std(&t.delays).0).collect(),
            ),
        ];
        for (metric, vals) in metrics {
            let (m, s) = mean_std(&vals);
            rows.push(vec![
                v.label().into(),
                metric.into(),
                f(m),
                f(s),
                vals.len().to_string(),
            ]);
            opts.result(&format!("  {name} {}: {metric} {m:.3} ± {s:.3}", v.label()));
        }
        for (li, lag) in SMOOTHING_LAGS.iter().enumerate() {
            let vals: Vec<f64> = trials
                .iter()
                .filter_map(|t| t.smoothed_state_accuracy.get(li))
                .map(|a| 100.0 * a)
                .collect();
            if vals.is_empty() {
                continue;
            }
            let (m, s) = mean_std(&vals);
            let metric = format!("smoothed_{}_state_accuracy_pct", lag_name(*lag));
            rows.push(vec![
                v.label().into(),
                metric.clone(),
                f(m),
                f(s),
                vals.len().to_string(),
            ]);
            opts.result(&format!(
                "  {name} {}: {metric} {m:.3} ± {s:.3} (fixed-lag smoother, {} symbols late)",
                v.label(),
                if *lag >= OFFLINE_LAG {
                    "whole run".to_string()
                } else {
                    lag.to_string()
                }
            ));
        }
        let near: usize = trials.iter().map(|t| t.errors_by_distance[0]).sum();
        let all: usize = trials
            .iter()
            .map(|t| t.errors_by_distance.iter().sum::<usize>())
            .sum();
        let share = 100.0 * near as f64 / all.max(1) as f64;
        rows.push(vec![
            v.label().into(),
            "errors_within_4_samples_after_change_pct".into(),
            f(share),
            String::new(),
            all.to_string(),
        ]);
        opts.result(&format!("  {name} {}: {share:.0} % of the {all} wrong samples lie within 4 samples after a change", v.label()));
        let med = median(&delays);
        rows.push(vec![
            v.label().into(),
            "median_delay_samples".into(),
            f(med),
            String::new(),
            delays.len().to_string(),
        ]);
        rows.push(vec![
            v.label().into(),
            "missed_changes".into(),
            missed.to_string(),
            String::new(),
            delays.len().to_string(),
        ]);
        opts.result(&format!(
            "  {name} {}: median delay {med:.1} samples over {} changes, {missed} missed",
            v.label(),
            delays.len()
        ));
    }
    rows
}

/// Per-sample trace CSV and its three-panel plot (state probabilities, gesteme layer).
fn emit_trace(
    opts: &Options,
    file: &str,
    title: &str,
    trace: &Trace,
    state_names: &[String],
    gesteme_names: &[String],
    with_flat: bool,
) -> Result<(), ExperimentError> {
    let s = state_names.len();
    let mut header: Vec<String> = vec![
        "sample".into(),
        "true_state".into(),
        "state".into(),
        "true_gesteme".into(),
        "gesteme".into(),
    ];
    header.extend(state_names.iter().map(|n| format!("p_{n}")));
    if with_flat {
        header.extend(state_names.iter().map(|n| format!("flat_p_{n}")));
    }
    let header_ref: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut rows = Vec::new();
    for t in 0..trace.true_state.len() {
        let mut r = vec![
            t.to_string(),
            state_names[trace.true_state[t]].clone(),
            trace.state[t].map_or(String::new(), |q| state_names[q].clone()),
            gesteme_names[trace.true_gesteme[t]].clone(),
            gesteme_names[trace.gesteme[t]].clone(),
        ];
        r.extend(trace.state_probs[t].iter().map(|&p| f(p)));
        if with_flat {
            r.extend(trace.flat_probs[t].iter().map(|&p| f(p)));
        }
        rows.push(r);
    }
    write_csv(&opts.path(&format!("{file}.csv")), &header_ref, &rows)?;
    let n = trace.true_state.len() as f64;
    let changes: Vec<(f64, usize)> = (1..trace.true_state.len())
        .filter(|&t| trace.true_state[t] != trace.true_state[t - 1])
        .map(|t| (t as f64, 7))
        .collect();
    let probs = |p: &Vec<Vec<f64>>, name: &str| Panel {
        title: name.into(),
        x_label: "sample".into(),
        y_label: "P(state)".into(),
        x_range: (0.0, n),
        y_range: (0.0, 1.0),
        series: (0..s)
            .map(|i| {
                Series::plain(
                    state_names[i].clone(),
                    p.iter()
                        .enumerate()
                        .map(|(t, v)| (t as f64, v[i]))
                        .collect(),
                    Style::Step,
                )
            })
            .collect(),
        vlines: changes.clone(),
    };
    let mut panels = vec![probs(
        &trace.state_probs,
        "LHMM: per-state probability (grey: true changes)",
    )];
    if with_flat {
        panels.push(probs(
            &trace.flat_probs,
            "single flat HMM on the direction symbols",
        ));
    }
    let mut vl = changes.clone();
    vl.extend(trace.alarms.iter().map(|&t| (t as f64, 3)));
    panels.push(Panel {
        title: "gesteme layer: winner (blue), true gesteme (orange); red lines: CUSUM alarms"
            .into(),
        x_label: "sample".into(),
        y_label: "gesteme index".into(),
        x_range: (0.0, n),
        y_range: (-0.5, gesteme_names.len() as f64 - 0.5),
        series: vec![
            Series::plain(
                "winner",
                trace
                    .gesteme
                    .iter()
                    .enumerate()
                    .map(|(t, &g)| (t as f64, g as f64))
                    .collect(),
                Style::Dots,
            ),
            Series::plain(
                "true",
                trace
                    .true_gesteme
                    .iter()
                    .enumerate()
                    .map(|(t, &g)| (t as f64, g as f64))
                    .collect(),
                Style::Step,
            ),
        ],
        vlines: vl,
    });
    let h = 170 * panels.len() as u32 + 40;
    draw(
        &opts.path(&format!("{file}.png")),
        title,
        &panels,
        1,
        (720, h),
    )?;
    Ok(())
}

/// Trials of the 5-state task (paper Fig. 13): 3 training runs, κ = 0.15.
pub fn five_state_setup(quick: bool) -> TaskSetup {
    TaskSetup {
        task: "five_state",
        test_order: (0..5).collect(),
        train_runs: 3,
        test_runs: if quick { 3 } else { 10 },
        noise: 0.15,
    }
}

/// Fig. 13: the LHMM on the 5-state task l1, c1, l2, c1, l3 against a single flat HMM.
pub fn fig_five_state(opts: &Options) -> Result<(), ExperimentError> {
    ensure_out(opts)?;
    let setup = five_state_setup(opts.quick);
    let results = run_setup(opts, "five_state", &setup)?;
    let rows = summary_rows(opts, "five_state", &results);
    write_csv(
        &opts.path("five_state.csv"),
        &["variant", "metric", "mean", "std", "n"],
        &rows,
    )?;
    let task = TaskDescription::builtin("five_state")?;
    let states: Vec<String> = task.states.iter().map(|s| s.name.clone()).collect();
    let gestemes: Vec<String> = task.gestemes.iter().map(|g| g.name.clone()).collect();
    for (v, trials) in &results {
        emit_trace(
            opts,
            &format!("five_state_trace_{}", v.label()),
            &format!(
                "5-state task l1,c1,l2,c1,l3 ({}), first held-out run",
                v.label()
            ),
            &trials[0].trace,
            &states,
            &gestemes,
            true,
        )?;
    }
    Ok(())
}

/// Fig. 17: the planar task (S1…S6 = l1,l2,c1,l2,c1,l1) trained in order, tested in the
/// trained order and in the unseen order S1,S2,S3,S6,S5,S4 (= l1,l2,c1,l1,c1,l2, the
/// paper's unseen sequence).
pub fn fig_orders(opts: &Options) -> Result<(), ExperimentError> {
    ensure_out(opts)?;
    let task = TaskDescription::builtin("planar")?;
    let states: Vec<String> = task.states.iter().map(|s| s.name.clone()).collect();
    let gestemes: Vec<String> = task.gestemes.iter().map(|g| g.name.clone()).collect();
    let mut rows = Vec::new();
    for (tag, order) in [
        ("trained", vec![0, 1, 2, 3, 4, 5]),
        ("unseen", vec![0, 1, 2, 5, 4, 3]),
    ] {
        let setup = TaskSetup {
            task: "planar",
            test_order: order,
            train_runs: 3,
            test_runs: if opts.quick { 2 } else { 10 },
            noise: 0.15,
        };
        let results = run_setup(opts, &format!("planar {tag}"), &setup)?;
        for mut r in summary_rows(opts, &format!("planar {tag}"), &results) {
            r.insert(0, tag.into());
            rows.push(r);
        }
        for (v, trials) in &results {
            emit_trace(
                opts,
                &format!("orders_{tag}_{}", v.label()),
                &format!(
                    "planar task, {tag} order ({}), first held-out run",
                    v.label()
                ),
                &trials[0].trace,
                &states,
                &gestemes,
                false,
            )?;
        }
    }
    write_csv(
        &opts.path("orders.csv"),
        &["order", "variant", "metric", "mean", "std", "n"],
        &rows,
    )?;
    Ok(())
}
