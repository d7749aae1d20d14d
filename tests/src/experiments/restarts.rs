//! Online restarts (Fig. 3, 16): the paper's CUSUM-RLS test vs Li & Okamura's
//! starter/reset states, on held-out runs of the 5-state task.
//!
//! For every true gesteme change (in symbols) we measure
//! - **winner delay**: symbols until the bank's winner first names the new gesteme (both
//!   schemes);
//! - **change-time error** k* − true change and **alarm delay** t_a − true change of the
//!   first CUSUM alarm after the change (CUSUM only; an alarm before the next change);
//! - **false alarms**: alarms that match no change.

use super::{ensure_out, f, train_config, ExperimentError, Options, Variant};
use crate::parallel;
use crate::plot::{draw, write_csv, Panel, Series, Style};
use crate::stats::{mean_std, median};
use crate::synth::{task_dataset, TrialSeeds};
use recognizer::bank::{OnlineBank, RestartMode};
use recognizer::features::Kind;
use recognizer::pipeline::{train, PipelineError};
use shm_types::task::TaskDescription;

/// The first run of a trial: per symbol (y_t, g_t); true change symbols; alarms (k*, t_a).
type RestartTrace = (Vec<(f64, f64)>, Vec<usize>, Vec<(u64, u64)>);

#[derive(Debug, Clone, Default)]
struct RestartTrial {
    winner_delay: [Vec<f64>; 2],
    accuracy: [f64; 2],
    change_error: Vec<f64>,
    alarm_delay: Vec<f64>,
    false_alarms: usize,
    missed: usize,
    /// First run: per symbol (y_t, g_t), true changes, alarms (k*, t_a).
    trace: RestartTrace,
}

fn restart_trial(opts: &Options, seeds: TrialSeeds) -> Result<RestartTrial, ExperimentError> {
    let task = TaskDescription::builtin("five_state")?;
    let order: Vec<usize> = (0..task.states.len()).collect();
    let runs = if opts.quick { 3 } else { 10 };
    let train_set = task_dataset(&task, &order, 3, 0.15, seeds.train)?;
    let test_set = task_dataset(&task, &order, runs, 0.15, seeds.test)?;
    let cfg = train_config(Variant::Paper, Kind::Od, 3, seeds.set);
    let model = train(&train_set, &cfg, |_| {})?;
    let bank = &model.bank;
    let dims = bank.front.dims();
    let mut out = RestartTrial::default();
    for (m, mode) in [cfg.restart, RestartMode::StarterReset]
        .into_iter()
        .enumerate()
    {
        let mut online = OnlineBank::new(bank, mode);
        let (mut right, mut total) = (0usize, 0usize);
        for (r, seq) in test_set.sequences.iter().enumerate() {
            let enc = bank
                .front
                .encode(&seq.samples)
                .map_err(PipelineError::from)?;
            let labels: Vec<usize> = enc.source.iter().map(|&i| seq.labels[i]).collect();
            let changes: Vec<usize> = (1..labels.len())
                .filter(|&t| labels[t] != labels[t - 1])
                .collect();
            online.reset();
            let mut winners = Vec::with_capacity(labels.len());
            let mut alarms = Vec::new();
            for obs in enc.symbols.chunks_exact(dims) {
                let Some(step) = online.push(obs) else {
                    continue;
                };
                winners.push(step.winner);
                if let Some(a) = step.alarm {
                    alarms.push((a.change_time, a.alarm_time));
                }
                if m == 0 && r == 0 {
                    let c = online.cusum().expect("cusum mode");
                    out.trace.0.push((c.filtered(), c.statistic()));
                }
            }
            for (t, &w) in winners.iter().enumerate() {
                total += 1;
                right += usize::from(w == labels[t]);
            }
            let mut matched = vec![false; alarms.len()];
            for (i, &c) in changes.iter().enumerate() {
                let end = changes.get(i + 1).copied().unwrap_or(labels.len());
                let caught = (c..end).find(|&t| winners.get(t) == Some(&labels[c]));
                out.winner_delay[m].push(caught.map_or((end - c) as f64, |t| (t - c) as f64));
                if m == 0 {
                    // The change happens between symbols c−1 and c; k* names the last
                    // symbol before it, so the true k is c − 1.
                    let k = c as i64 - 1;
                    match alarms
                        .iter()
                        .position(|&(_, ta)| ta as usize >= c && (ta as usize) < end)
                    {
                        Some(j) => {
                            matched[j] = true;
                            out.change_error.push((alarms[j].0 as i64 - k) as f64);
                            out.alarm_delay.push((alarms[j].1 as i64 - k) as f64);
                        }
                        None => out.missed += 1,
                    }
                }
            }
            if m == 0 {
                out.false_alarms += matched.iter().filter(|&&x| !x).count();
                if r == 0 {
                    out.trace.1 = changes.clone();
                    out.trace.2 = alarms.clone();
                }
            }
        }
        out.accuracy[m] = right as f64 / total.max(1) as f64;
    }
    Ok(out)
}

/// Fig. 3 / 16: CUSUM-RLS vs starter/reset restarts on the 5-state task.
pub fn fig_restarts(opts: &Options) -> Result<(), ExperimentError> {
    ensure_out(opts)?;
    let trials: Vec<usize> = (0..opts.trials()).collect();
    opts.say(&format!("restarts: {} trials", trials.len()));
    let results = parallel::map(
        &trials,
        opts.workers,
        |&t| restart_trial(opts, TrialSeeds::of(opts.seed, t)),
        opts.ticker("restarts"),
    );
    let results: Vec<RestartTrial> = results.into_iter().collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    let mut push = |scheme: &str, metric: &str, v: &[f64]| {
        let (m, s) = mean_std(v);
        let med = median(v);
        opts.result(&format!(
            "  restarts {scheme}: {metric} mean {m:.2} ± {s:.2}, median {med:.1} (n = {})",
            v.len()
        ));
        rows.push(vec![
            scheme.into(),
            metric.into(),
            f(m),
            f(s),
            f(med),
            v.len().to_string(),
        ]);
    };
    for (m, scheme) in ["cusum", "starter_reset"].iter().enumerate() {
        let acc: Vec<f64> = results.iter().map(|r| 100.0 * r.accuracy[m]).collect();
        push(scheme, "online_gesteme_accuracy_pct", &acc);
        let wd: Vec<f64> = results
            .iter()
            .flat_map(|r| r.winner_delay[m].iter().copied())
            .collect();
        push(scheme, "winner_delay_symbols", &wd);
    }
    let ce: Vec<f64> = results
        .iter()
        .flat_map(|r| r.change_error.iter().copied())
        .collect();
    push("cusum", "change_time_error_symbols", &ce);
    let ad: Vec<f64> = results
        .iter()
        .flat_map(|r| r.alarm_delay.iter().copied())
        .collect();
    push("cusum", "alarm_delay_symbols", &ad);
    let fa: Vec<f64> = results.iter().map(|r| r.false_alarms as f64).collect();
    push("cusum", "false_alarms_per_trial", &fa);
    let mi: Vec<f64> = results.iter().map(|r| r.missed as f64).collect();
    push("cusum", "missed_changes_per_trial", &mi);
    write_csv(
        &opts.path("restarts.csv"),
        &["scheme", "metric", "mean", "std", "median", "n"],
        &rows,
    )?;
    // Trace of the first run of the first trial (Fig. 3 / 16 right).
    let (yg, changes, alarms) = &results[0].trace;
    let n = yg.len() as f64;
    let mut vlines: Vec<(f64, usize)> = changes.iter().map(|&c| (c as f64 - 0.5, 2)).collect();
    vlines.extend(alarms.iter().map(|&(k, _)| (k as f64 + 0.5, 3)));
    vlines.extend(alarms.iter().map(|&(_, ta)| (ta as f64, 1)));
    let ymin = yg.iter().map(|p| p.0).fold(0.0f64, f64::min);
    let gmax = yg.iter().map(|p| p.1).fold(1.0f64, f64::max);
    let trace_rows: Vec<Vec<String>> = yg
        .iter()
        .enumerate()
        .map(|(t, &(y, g))| vec![t.to_string(), f(y), f(g)])
        .collect();
    write_csv(
        &opts.path("restarts_trace.csv"),
        &["symbol", "y_filtered", "g"],
        &trace_rows,
    )?;
    let panel = |title: &str, ylab: &str, range: (f64, f64), pts: Vec<(f64, f64)>| Panel {
        title: title.into(),
        x_label: "symbol".into(),
        y_label: ylab.into(),
        x_range: (0.0, n),
        y_range: range,
        series: vec![Series::plain("", pts, Style::Step)],
        vlines: vlines.clone(),
    };
    draw(
        &opts.path("restarts.png"),
        "CUSUM-RLS on a 5-state run: green true change, red k*, orange alarm t_a",
        &[
            panel(
                "low-passed ln c_t of the best model (y_t)",
                "y",
                (ymin, 0.0),
                yg.iter()
                    .enumerate()
                    .map(|(t, p)| (t as f64, p.0))
                    .collect(),
            ),
            panel(
                "CUSUM statistic g_t",
                "g",
                (0.0, gmax),
                yg.iter()
                    .enumerate()
                    .map(|(t, p)| (t as f64, p.1))
                    .collect(),
            ),
        ],
        1,
        (720, 400),
    )?;
    Ok(())
}
