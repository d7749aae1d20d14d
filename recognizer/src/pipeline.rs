//! Training and evaluation on labelled datasets: what `recognizer train` and
//! `recognizer eval` do, as library calls the experiment harness can use too.
//!
//! Training: the front-end learns from every sample; each sequence is encoded whole and
//! its observations are split into runs of one label, which train that gesteme's model.
//! With a `state` column, every training sequence is then run through the online bank
//! (with the configured restarts, exactly as at run time) and the winners, paired with the
//! true states, train the task HMM. With composed inference ([`TaskInput::Composed`]) the
//! task HMM is counted from the true gesteme labels instead (it is never fed winners).
//!
//! Evaluation: each label run is classified offline (the whole-sequence accuracy and the
//! confusion matrix); the online engine then runs over every sequence sample by sample,
//! and each sample's current winner (and task state) is compared with its label. Samples
//! before the first symbol of a sequence carry no decision and are not counted.

use crate::bank::{BankConfig, BankError, GestemeBank, OnlineBank, RestartMode};
use crate::data::Dataset;
use crate::features::{FeatureError, FrontEnd, FrontEndConfig};
use crate::hmm::HmmError;
use crate::lhmm::{Lhmm, OnlineLhmm};
use crate::task::{LabelledRun, TaskConfig, TaskHmm, TaskInput};
use serde::Serialize;

/// Everything that decides a trained model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainConfig {
    /// Front-end.
    pub front: FrontEndConfig,
    /// Gesteme models.
    pub bank: BankConfig,
    /// Online restarts.
    pub restart: RestartMode,
    /// Task layer.
    pub task: TaskConfig,
    /// How the bank feeds the task layer.
    pub task_input: TaskInput,
}

/// Why training or evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The front-end could not be built.
    #[error("front-end: {0}")]
    Features(#[from] FeatureError),
    /// A gesteme model could not be trained.
    #[error("{0}")]
    Bank(#[from] BankError),
    /// The task HMM could not be trained.
    #[error("task HMM: {0}")]
    Task(HmmError),
    /// The data do not fit the model or the request.
    #[error("{0}")]
    Data(String),
    /// Cross-validation cannot run on the data.
    #[error("{0}")]
    Folds(#[from] crate::select::FoldError),
}

/// One sequence encoded: observations, and per observation its label and state.
struct EncodedSequence {
    symbols: Vec<usize>,
    labels: Vec<usize>,
    states: Option<Vec<usize>>,
}

fn encode_all(front: &FrontEnd, data: &Dataset) -> Result<Vec<EncodedSequence>, PipelineError> {
    data.sequences
        .iter()
        .map(|seq| {
            let enc = front.encode(&seq.samples)?;
            Ok(EncodedSequence {
                labels: enc.source.iter().map(|&i| seq.labels[i]).collect(),
                states: seq
                    .states
                    .as_ref()
                    .map(|st| enc.source.iter().map(|&i| st[i]).collect()),
                symbols: enc.symbols,
            })
        })
        .collect()
}

/// Trains a bank (and, when the data have states, the task HMM). `progress` gets short
/// messages about long steps.
pub fn train(
    data: &Dataset,
    config: &TrainConfig,
    mut progress: impl FnMut(&str),
) -> Result<Lhmm, PipelineError> {
    let channels = data.channel_count();
    let samples: Vec<&[f64]> = data
        .sequences
        .iter()
        .map(|s| s.samples.as_slice())
        .collect();
    progress("front-end");
    let front = FrontEnd::train(&config.front, channels, &samples)?;
    let dims = front.dims();
    let encoded = encode_all(&front, data)?;
    // Split every sequence's observations into runs of one label.
    let mut examples: Vec<Vec<&[usize]>> = vec![Vec::new(); data.labels.len()];
    for e in &encoded {
        let mut start = 0;
        for t in 1..=e.labels.len() {
            if t == e.labels.len() || e.labels[t] != e.labels[start] {
                examples[e.labels[start]].push(&e.symbols[start * dims..t * dims]);
                start = t;
            }
        }
    }
    for (label, ex) in data.labels.iter().zip(&examples) {
        if ex.is_empty() {
            return Err(PipelineError::Data(format!(
                "{}: gesteme {label:?} produces no symbols (its samples are shorter than one resampling step of {:?})",
                data.origin, front.resample_step
            )));
        }
    }
    let k = data.labels.len();
    let bank = GestemeBank::train(
        front,
        data.labels.clone(),
        &examples,
        &config.bank,
        |i, n| {
            if i < n {
                progress(&format!("gesteme {}/{n}: {}", i + 1, data.labels[i]));
            }
        },
    )?;
    let task = if data.states.is_empty() {
        None
    } else {
        progress("task HMM");
        let mut online = OnlineBank::new(&bank, config.restart);
        let composed = config.task_input == TaskInput::Composed;
        let runs: Vec<LabelledRun> = encoded
            .iter()
            .map(|e| {
                if composed {
                    // Composed inference never sees the winners: its task layer needs
                    // which gesteme each state performs and how long states last, which
                    // the labels give exactly.
                    return LabelledRun {
                        winners: e.labels.clone(),
                        states: e.states.clone().unwrap_or_default(),
                    };
                }
                online.reset();
                let winners = e
                    .symbols
                    .chunks_exact(dims)
                    .map(|obs| online.push(obs).map_or(0, |s| s.winner))
                    .collect();
                LabelledRun {
                    winners,
                    states: e.states.clone().unwrap_or_default(),
                }
            })
            .collect();
        let mut task = TaskHmm::train(
            data.states.clone(),
            k,
            &runs,
            config.task_input,
            &config.task,
        )
        .map_err(PipelineError::Task)?;
        task.ends = state_ends(data, config.task.rest.map(|r| r.reach));
        if let Some(place) = config.task.place {
            task.places = crate::place::places_of(data, place.step);
        }
        Some(task)
    };
    Ok(Lhmm {
        bank,
        restart: config.restart,
        task,
    })
}

/// Per task state, where its demonstrations ended, averaged over its segments; a state with
/// no segment gets the mean of all.
///
/// A segment's end is where its label changes, unless `corner` (a length, the rest cue's
/// reach) is given and the motion turns there: a demonstrator who leads the tool (the
/// scripted hand is 1 cm ahead) moves on to the next sub-task before the tool reaches the
/// corner, and cuts it, so the change point lies short of the corner by a centimetre or
/// two. The corner is then where the two sub-tasks' tangents meet: the line through the
/// tool's motion from 2 to ⅔ `corner` before the change and the one from ⅔ to 2 `corner`
/// after it (their closest points' midpoint), kept if they cross at 30° or more and the
/// corner lies within 2 `corner` of the change point.
fn state_ends(data: &Dataset, corner: Option<f64>) -> Vec<Vec<f64>> {
    let c = data.channel_count();
    let mut sum = vec![vec![0.0; c]; data.states.len()];
    let mut count = vec![0usize; data.states.len()];
    for seq in &data.sequences {
        let Some(states) = &seq.states else { continue };
        let at = |t: usize| &seq.samples[t * c..(t + 1) * c];
        for t in 0..states.len() {
            if t + 1 == states.len() || states[t + 1] != states[t] {
                let end = corner
                    .filter(|_| t + 1 < states.len())
                    .and_then(|scale| tangent_corner(&at, t, states.len(), scale))
                    .unwrap_or_else(|| at(t).to_vec());
                sum[states[t]]
                    .iter_mut()
                    .zip(&end)
                    .for_each(|(s, v)| *s += v);
                count[states[t]] += 1;
            }
        }
    }
    let total = count.iter().sum::<usize>().max(1) as f64;
    let all: Vec<f64> = (0..c)
        .map(|k| sum.iter().map(|s| s[k]).sum::<f64>() / total)
        .collect();
    sum.into_iter()
        .zip(count)
        .map(|(s, n)| {
            if n == 0 {
                all.clone()
            } else {
                s.iter().map(|v| v / n as f64).collect()
            }
        })
        .collect()
}

/// Where the tangents before and after the change at sample `t` meet ([`state_ends`]), or
/// `None` when the motion does not turn there or the samples are too few.
fn tangent_corner<'a>(
    at: &impl Fn(usize) -> &'a [f64],
    t: usize,
    len: usize,
    scale: f64,
) -> Option<Vec<f64>> {
    let dist = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    // The sample whose path distance from the change point first reaches `d`, walking
    // backwards (`back`) or forwards.
    let walk = |d: f64, back: bool| -> Option<usize> {
        let mut i = t;
        let mut travelled = 0.0;
        while travelled < d {
            let j = if back {
                i.checked_sub(1)?
            } else {
                (i + 1 < len).then_some(i + 1)?
            };
            travelled += dist(at(i), at(j));
            i = j;
        }
        Some(i)
    };
    let (near, far) = (scale * 2.0 / 3.0, scale * 2.0);
    let (b_near, b_far) = (walk(near, true)?, walk(far, true)?);
    let (a_near, a_far) = (walk(near, false)?, walk(far, false)?);
    let (p, q) = (at(b_near), at(a_near));
    let u: Vec<f64> = p.iter().zip(at(b_far)).map(|(x, y)| x - y).collect();
    let v: Vec<f64> = at(a_far).iter().zip(q).map(|(x, y)| x - y).collect();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let (uu, vv, uv) = (dot(&u, &u), dot(&v, &v), dot(&u, &v));
    let det = uu * vv - uv * uv;
    // sin² of the angle between the tangents below sin² 30°: no corner.
    if !(uu > 0.0 && vv > 0.0 && det > 0.25 * uu * vv) {
        return None;
    }
    let w: Vec<f64> = p.iter().zip(q).map(|(x, y)| x - y).collect();
    let (uw, vw) = (dot(&u, &w), dot(&v, &w));
    let lambda = (uv * vw - vv * uw) / det;
    let mu = (uu * vw - uv * uw) / det;
    let corner: Vec<f64> = (0..p.len())
        .map(|k| 0.5 * (p[k] + lambda * u[k] + q[k] + mu * v[k]))
        .collect();
    (dist(&corner, at(t)) <= far).then_some(corner)
}

/// Figures of an evaluation; a figure that does not apply is `None` (JSON null).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Share of label runs (whole gestemes) classified correctly offline.
    pub accuracy: Option<f64>,
    /// Share of samples whose online winner equals their label.
    pub online_accuracy: Option<f64>,
    /// Share of samples whose online task state equals their `state` (LHMM + states).
    pub state_accuracy: Option<f64>,
    /// Gesteme names: the rows and columns of `confusion`.
    pub labels: Vec<String>,
    /// confusion[true][predicted], counts of label runs.
    pub confusion: Vec<Vec<u64>>,
    /// Label runs classified offline.
    pub segments: u64,
    /// Samples judged online.
    pub samples: u64,
    /// CUSUM restarts during the online pass.
    pub restarts: u64,
}

/// Evaluates `model` on `data` (labels and states are matched by name).
pub fn evaluate(model: &Lhmm, data: &Dataset) -> Result<EvalReport, PipelineError> {
    let bank = &model.bank;
    if data.channel_count() != bank.front.channels {
        return Err(PipelineError::Data(format!(
            "{}: {} channels ({}), the model was trained on {}",
            data.origin,
            data.channel_count(),
            data.channels.join(", "),
            bank.front.channels
        )));
    }
    let label_map: Vec<usize> = data
        .labels
        .iter()
        .map(|l| {
            bank.label_index(l).ok_or_else(|| {
                PipelineError::Data(format!(
                    "{}: label {l:?} is not a gesteme of the model (it knows {})",
                    data.origin,
                    bank.labels.join(", ")
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    let state_map: Option<Vec<usize>> = match (&model.task, data.states.is_empty()) {
        (Some(task), false) => Some(
            data.states
                .iter()
                .map(|s| {
                    task.states.iter().position(|n| n == s).ok_or_else(|| {
                        PipelineError::Data(format!(
                            "{}: state {s:?} is not a state of the model's task ({})",
                            data.origin,
                            task.states.join(", ")
                        ))
                    })
                })
                .collect::<Result<_, _>>()?,
        ),
        _ => None,
    };
    let k = bank.len();
    let dims = bank.front.dims();
    let mut confusion = vec![vec![0u64; k]; k];
    let mut segments = 0u64;
    let encoded = encode_all(&bank.front, data)?;
    for e in &encoded {
        let mut start = 0;
        for t in 1..=e.labels.len() {
            if t == e.labels.len() || e.labels[t] != e.labels[start] {
                let c = bank.classify(&e.symbols[start * dims..t * dims]);
                confusion[label_map[e.labels[start]]][c.best] += 1;
                segments += 1;
                start = t;
            }
        }
    }
    let correct: u64 = (0..k).map(|i| confusion[i][i]).sum();
    let mut online = OnlineLhmm::new(model);
    let (mut judged, mut right, mut state_right) = (0u64, 0u64, 0u64);
    let mut restarts = 0;
    let c = bank.front.channels;
    for seq in &data.sequences {
        online.reset();
        let before = online.bank().restarts();
        for (t, sample) in seq.samples.chunks_exact(c).enumerate() {
            online.push_sample(sample);
            let est = online.estimate();
            if est.symbols == 0 {
                continue;
            }
            judged += 1;
            right += u64::from(est.gesteme == label_map[seq.labels[t]]);
            if let (Some(map), Some(states), Some(state)) = (&state_map, &seq.states, est.state) {
                state_right += u64::from(state == map[states[t]]);
            }
        }
        restarts += online.bank().restarts() - before;
    }
    let share = |a: u64, b: u64| {
        if b > 0 {
            Some(a as f64 / b as f64)
        } else {
            None
        }
    };
    Ok(EvalReport {
        accuracy: share(correct, segments),
        online_accuracy: share(right, judged),
        state_accuracy: state_map.and_then(|_| share(state_right, judged)),
        labels: bank.labels.clone(),
        confusion,
        segments,
        samples: judged,
        restarts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One demonstration of "right 10 cm, then up 10 cm" whose label changes 1 cm before
    /// the corner, the tool cutting it on a quarter circle of 1 cm radius (as a hand that
    /// leads the tool does), and one of "right, then on to the right" (no corner).
    fn demo(turn: bool) -> Dataset {
        let mut text = String::from("sequence,label,state,x,y\n");
        let mut row = |label: &str, x: f64, y: f64| {
            text.push_str(&format!("0,{label},{label},{x},{y}\n"));
        };
        for i in 0..=90 {
            row("a", 0.001 * i as f64, 0.0);
        }
        if turn {
            for k in 1..=15 {
                let phi = std::f64::consts::FRAC_PI_2 * k as f64 / 15.0;
                row("b", 0.09 + 0.01 * phi.sin(), 0.01 - 0.01 * phi.cos());
            }
            for i in 1..=90 {
                row("b", 0.1, 0.01 + 0.001 * i as f64);
            }
        } else {
            for i in 1..=100 {
                row("b", 0.09 + 0.001 * i as f64, 0.0);
            }
        }
        Dataset::parse(&text, "demo.csv").unwrap()
    }

    #[test]
    fn a_cut_corner_ends_where_the_tangents_meet() {
        let data = demo(true);
        // Without a scale: where the label changed, 1 cm short of the corner.
        let plain = state_ends(&data, None);
        assert!((plain[0][0] - 0.09).abs() < 1e-9 && plain[0][1].abs() < 1e-9);
        // With one: near the corner (0.1, 0), within 2 mm (the tangent after the change is
        // taken partly on the cut's arc).
        let ends = state_ends(&data, Some(0.015));
        assert!(
            (ends[0][0] - 0.1).abs() < 2e-3 && ends[0][1].abs() < 2e-3,
            "{:?}",
            ends[0]
        );
        // The last state has nothing after it: its last sample.
        assert!((ends[1][0] - 0.1).abs() < 1e-9 && (ends[1][1] - 0.1).abs() < 1e-9);
        // Straight on: no corner, the change point.
        let ends = state_ends(&demo(false), Some(0.015));
        assert!((ends[0][0] - 0.09).abs() < 1e-9, "{:?}", ends[0]);
    }
}
