//! Presets and model selection on the training data alone.
//!
//! A [`Preset`] is a complete training configuration: [`Preset::Paper`] is the method as
//! the paper writes it; [`Preset::Gestemes`] and [`Preset::Task`] are the project's best
//! settings for isolated gestemes and for tasks (how each was chosen: docs/EXPERIMENTS.md,
//! "How the defaults were chosen"). [`Preset::for_data`] picks Task when the data have a
//! `state` column and Gestemes otherwise — what `recognizer train` does without options.
//!
//! [`select`] then chooses the capacity (gesteme states, symbols, emission kernel) from a
//! small [`Grid`] around the preset by **k-fold cross-validation over the training
//! sequences**: every candidate is trained on all folds but one and scored on the one left
//! out, for every fold; the candidate with the best mean validation score wins and is
//! retrained on all the data by the caller. Folds never look past the training file, so
//! no choice sees test data.
//!
//! - Isolated gestemes (no `state` column): the i-th performance of every gesteme goes to
//!   fold i mod k (stratified, k ≤ the fewest performances of any gesteme); the score is
//!   the share of held-out performances classified correctly.
//! - Tasks: fold = sequence i mod k (leave-one-sequence-out when there are at most k
//!   sequences); the score is the per-sample online task-state accuracy.
//!
//! Ties (frequent: a few dozen validation items) go to the candidate listed first, and the
//! grid lists the preset's own setting first, so selection only moves away from the preset
//! when the training data say so. Deterministic: folds follow file order, every candidate
//! trains with the configuration's seed, and the parallel workers only share out the
//! candidates.

use crate::bank::{BankConfig, RestartMode};
use crate::data::Dataset;
use crate::features::{Features, FrontEndConfig, Kind};
use crate::hmm::Topology;
use crate::pipeline::{evaluate, train, PipelineError, TrainConfig};
use crate::task::{TaskConfig, TaskInput};

/// A named, complete training configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The paper's method as written: 25 k-means centres (OD) or 10 bins (MD, MD-FT), one
    /// direction per resampling step of the median sample spacing, 4-state left-right
    /// gesteme HMMs (jumps up to 2) with emission floor 1e-3, CUSUM restarts,
    /// winner-takes-all task input.
    Paper,
    /// Best known for isolated gestemes: 3-state models with emission floor 0.03; OD in 2D
    /// uses 20 centres (the paper's 25 elsewhere).
    Gestemes,
    /// Best known for tasks: composed task inference over strictly left-right gesteme
    /// models (every state visited: a minimum duration) with as many states as the
    /// gesteme's shortest demonstration has resampled steps (direction features; 20 states
    /// otherwise), 40 OD direction symbols whose emissions a von Mises kernel of width
    /// 0.2 rad spreads over neighbouring directions.
    Task,
}

/// Gesteme states of [`Preset::Gestemes`].
pub const GESTEMES_STATES: usize = 3;
/// Gesteme emission floor of [`Preset::Gestemes`]: keeps a model from ruling out a
/// direction its few training runs happened not to show.
pub const GESTEMES_EMISSION_FLOOR: f64 = 0.03;
/// OD centres of [`Preset::Gestemes`] for 2D directions (fewer centres generalise better
/// on the circle; the sphere of 3D directions keeps the paper's 25).
pub const GESTEMES_SYMBOLS_2D: usize = 20;
/// The second gesteme emission floor that selection tries for raw signals in MD bins.
/// Each bin dimension has its own floor, so 0.03 over 10 bins is a 30 % uniform part of
/// every emission row and blurs the small differences a raw signal's classes may differ
/// by (GunPoint, 5-fold on its training split, 30 states × 10 bins: 82.7 % at 0.03,
/// 92.7 % at 10⁻³; docs/EXPERIMENTS.md).
pub const BINS_EMISSION_FLOOR: f64 = 1e-3;
/// Gesteme states of [`Preset::Task`] where they do not follow the gesteme's length.
pub const TASK_STATES: usize = 20;
/// Resampling steps per labelled segment that [`task_resample_step`] asks of data
/// sampled densely: the median segment's path length over this. Chosen on demonstrations
/// as the loop records them (a position every 10 ms, 0.2–0.3 mm apart; 3 runs of planar,
/// staircase and hook from seeds 1–4, each trained on one seed and scored on the next),
/// by the scripted hand and by the minimum-jerk operator: mean task-state accuracy at the
/// median sample spacing 89.0 / 88.6 %, at 25 / 40 / 64 / 100 steps per segment
/// 96.8 / 85.0, 96.8 / 87.9, 96.3 / 88.8, 92.7 / 88.8 % (scripted / minimum jerk; 10–30
/// steps on the scripted hand 95.4–97.1 %). 40 and 64 tie over both (92.4 / 92.5 %);
/// 40 costs fewer states and symbols. The paper's generator (5 mm apart, about 25 steps
/// per segment) keeps its own spacing (docs/EXPERIMENTS.md).
pub const TASK_STEPS_PER_SEGMENT: f64 = 40.0;

/// The resampling step of [`Preset::Task`] for direction features when none is given:
/// the median sample spacing, or the median labelled segment's path length over
/// [`TASK_STEPS_PER_SEGMENT`] if that is longer. `None` when the data have no spacing at
/// all (every sample the same).
///
/// Why: a left-right gesteme model needs as many steps per segment as it has states, and
/// the directions of tiny chords are the sensor's and the hand's jitter, not the motion.
/// Demonstrations recorded by a robot at 100 Hz–1 kHz lie 0.1–0.3 mm apart, so the
/// median spacing made each sub-task hundreds of symbols of noise (and training slow);
/// the paper's generator, 5 mm apart, has about 25 steps per segment, and keeps its own
/// spacing.
pub fn task_resample_step(data: &Dataset) -> Option<f64> {
    let c = data.channel_count();
    let samples: Vec<&[f64]> = data
        .sequences
        .iter()
        .map(|s| s.samples.as_slice())
        .collect();
    let spacing = crate::features::median_spacing(c, &samples)?;
    let mut lengths: Vec<f64> = Vec::new();
    for seq in &data.sequences {
        // The path length of each run of one label.
        let points = seq.samples.chunks_exact(c.max(1));
        let mut length = 0.0;
        for (t, (a, b)) in points.clone().zip(points.skip(1)).enumerate() {
            if seq.labels[t + 1] != seq.labels[t] {
                lengths.push(length);
                length = 0.0;
            } else {
                let d = crate::place::squared_distance(a, b).sqrt();
                if d.is_finite() {
                    length += d;
                }
            }
        }
        lengths.push(length);
    }
    lengths.retain(|l| *l > 0.0);
    if lengths.is_empty() {
        return Some(spacing);
    }
    lengths.sort_by(f64::total_cmp);
    let scale = lengths[lengths.len() / 2] / TASK_STEPS_PER_SEGMENT;
    Some(spacing.max(scale))
}

/// [`BankConfig::length_states`] of [`Preset::Task`] for direction features: each gesteme
/// model as many states as its shortest demonstration has steps (5-state task, choice seed
/// 100: 20 states 95.8 %, shares 0.8 / 0.9 / 1.0 / 1.1 → 95.4 / 96.2 / 97.2 / 90.1 %;
/// docs/EXPERIMENTS.md).
pub const TASK_LENGTH_STATES: f64 = 1.0;
/// OD direction symbols of [`Preset::Task`].
pub const TASK_SYMBOLS: usize = 40;
/// Emission-kernel width (rad, ≈ 11°) of [`Preset::Task`].
pub const TASK_EMISSION_KERNEL: f64 = 0.2;

impl Preset {
    /// The preset `recognizer train` uses for these data: Task with a `state` column,
    /// Gestemes without.
    pub fn for_data(data: &Dataset) -> Preset {
        if data.states.is_empty() {
            Preset::Gestemes
        } else {
            Preset::Task
        }
    }

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Gestemes => "gestemes",
            Preset::Task => "task",
        }
    }

    /// The full configuration for quantiser `kind` and `features` on data of `channels`
    /// channels, every random choice seeded by `seed`.
    pub fn config(self, kind: Kind, features: Features, channels: usize, seed: u64) -> TrainConfig {
        let mut front = FrontEndConfig::new(kind, features);
        front.seed = seed;
        let mut c = TrainConfig {
            front,
            bank: BankConfig {
                seed,
                ..BankConfig::default()
            },
            restart: RestartMode::default(),
            task: TaskConfig::default(),
            task_input: TaskInput::Winner,
        };
        let directions = features == Features::Direction && kind == Kind::Od;
        match self {
            Preset::Paper => {}
            Preset::Gestemes => {
                c.task_input = TaskInput::Composed;
                // Path length is a gesteme's property only where the samples are resampled
                // at a fixed spatial step; a raw signal's length is its duration.
                c.bank.length_model = features.is_direction();
                c.bank.states = GESTEMES_STATES;
                c.bank.fit.emission_floor = GESTEMES_EMISSION_FLOOR;
                if directions && channels == 2 {
                    c.front.symbols = GESTEMES_SYMBOLS_2D;
                }
            }
            Preset::Task => {
                c.task_input = TaskInput::Composed;
                c.bank.states = TASK_STATES;
                if features.is_direction() {
                    c.bank.length_states = Some(TASK_LENGTH_STATES);
                }
                c.bank.topology = Topology::LeftRight { max_jump: 1 };
                if kind == Kind::Od {
                    c.front.symbols = TASK_SYMBOLS;
                }
                if directions {
                    c.bank.emission_kernel = Some(TASK_EMISSION_KERNEL);
                }
            }
        }
        c
    }
}

/// The candidate values of each setting that selection searches; a setting with one value
/// is held. The first value of every axis is the preset's own.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// States per gesteme model.
    pub states: Vec<usize>,
    /// States from each gesteme's length ([`BankConfig::length_states`]; `None` = the
    /// `states` axis). A `Some` value ignores the `states` axis: it is tried once.
    pub length_states: Vec<Option<f64>>,
    /// Symbols (OD centres or bins per dimension).
    pub symbols: Vec<usize>,
    /// Emission kernel widths (None = off).
    pub emission_kernel: Vec<Option<f64>>,
    /// Gesteme emission floors.
    pub emission_floor: Vec<f64>,
}

impl Grid {
    /// Only `base` itself (no search).
    pub fn single(base: &TrainConfig) -> Grid {
        Grid {
            states: vec![base.bank.states],
            length_states: vec![base.bank.length_states],
            symbols: vec![base.front.symbols],
            emission_kernel: vec![base.bank.emission_kernel],
            emission_floor: vec![base.bank.fit.emission_floor],
        }
    }

    /// The search around `preset`'s configuration `base` (see docs/EXPERIMENTS.md, "How
    /// the defaults were chosen", for why these axes and values).
    pub fn around(preset: Preset, base: &TrainConfig) -> Grid {
        let mut g = Grid::single(base);
        let od_directions =
            base.front.kind == Kind::Od && base.front.features == Features::Direction;
        match preset {
            Preset::Paper => {}
            Preset::Gestemes if base.front.features.is_direction() => {
                g.states = vec![base.bank.states, 4, 6];
                if od_directions {
                    g.symbols = dedup(vec![base.front.symbols, 30]);
                    g.emission_kernel = vec![base.bank.emission_kernel, Some(0.2)];
                }
            }
            Preset::Gestemes => {
                // A raw signal is sampled in time, not resampled in space: one gesteme
                // spans a hundred samples or more, and its model needs more states to
                // follow its course (GunPoint, 5-fold on its training split: 3 states
                // 56–77 %, 20–30 states 85–92 %; docs/EXPERIMENTS.md).
                g.states = dedup(vec![base.bank.states, 10, 20, 30]);
                if base.front.kind != Kind::Od {
                    g.symbols = dedup(vec![base.front.symbols, 6]);
                    g.emission_floor =
                        dedup(vec![base.bank.fit.emission_floor, BINS_EMISSION_FLOOR]);
                }
            }
            Preset::Task => {
                g.states = vec![base.bank.states, 10];
                g.length_states = dedup(vec![base.bank.length_states, None]);
                if base.front.kind == Kind::Od {
                    g.symbols = vec![base.front.symbols, 25];
                }
            }
        }
        g
    }

    /// Every combination, first axis values first; each with `base`'s other settings.
    pub fn candidates(&self, base: &TrainConfig) -> Vec<TrainConfig> {
        let mut out = Vec::new();
        for &length_states in &self.length_states {
            for &states in self.state_counts(length_states) {
                for &symbols in &self.symbols {
                    for &kernel in &self.emission_kernel {
                        for &floor in &self.emission_floor {
                            let mut c = *base;
                            c.bank.length_states = length_states;
                            c.bank.states = states;
                            c.front.symbols = symbols;
                            c.bank.emission_kernel = kernel;
                            c.bank.fit.emission_floor = floor;
                            out.push(c);
                        }
                    }
                }
            }
        }
        out
    }

    /// The `states` values searched with this `length_states` value: all of them, or
    /// only the first when the states follow the gesteme lengths (the rest would repeat it).
    fn state_counts(&self, length_states: Option<f64>) -> &[usize] {
        match length_states {
            Some(_) => &self.states[..self.states.len().min(1)],
            None => &self.states,
        }
    }

    /// Number of candidates.
    pub fn len(&self) -> usize {
        self.length_states
            .iter()
            .map(|&l| self.state_counts(l).len())
            .sum::<usize>()
            * self.symbols.len()
            * self.emission_kernel.len()
            * self.emission_floor.len()
    }

    /// Whether the grid is empty (an axis without values).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn dedup<T: PartialEq>(mut v: Vec<T>) -> Vec<T> {
    let mut out = Vec::with_capacity(v.len());
    for x in v.drain(..) {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    out
}

/// One candidate's cross-validation result.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The configuration.
    pub config: TrainConfig,
    /// Mean validation score over the folds (share correct, 0–1).
    pub score: f64,
}

/// What [`select`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// The winner.
    pub best: Candidate,
    /// Every candidate in grid order.
    pub candidates: Vec<Candidate>,
    /// Folds used.
    pub folds: usize,
    /// What the score is ("held-out gesteme accuracy" or "held-out task-state accuracy").
    pub metric: &'static str,
}

/// Why cross-validation cannot run on a data set.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FoldError {
    /// Fewer than 2 folds asked for.
    #[error("cross-validation needs at least 2 folds, not {0}")]
    TooFewFolds(usize),
    /// Gesteme data: some gesteme is performed fewer than twice.
    #[error("{origin}: a gesteme has {fewest} performance(s); cross-validation needs at least 2 of each")]
    TooFewPerformances {
        /// The data set.
        origin: String,
        /// The fewest performances of a gesteme.
        fewest: usize,
    },
    /// Task data: fewer than 2 sequences.
    #[error("{origin}: {sequences} task sequence(s); cross-validation needs at least 2")]
    TooFewSequences {
        /// The data set.
        origin: String,
        /// Its sequences.
        sequences: usize,
    },
}

/// The fold of every sequence, or why cross-validation cannot run on these data.
pub fn fold_assignment(data: &Dataset, folds: usize) -> Result<(Vec<usize>, usize), FoldError> {
    if folds < 2 {
        return Err(FoldError::TooFewFolds(folds));
    }
    if data.states.is_empty() {
        // Stratified: the i-th performance of each gesteme (by its first label) → fold i mod k.
        let mut seen = vec![0usize; data.labels.len()];
        let mut fold = Vec::with_capacity(data.sequences.len());
        for s in &data.sequences {
            let l = s.labels.first().copied().unwrap_or(0);
            fold.push(seen[l]);
            seen[l] += 1;
        }
        let fewest = seen.iter().copied().min().unwrap_or(0);
        if fewest < 2 {
            return Err(FoldError::TooFewPerformances {
                origin: data.origin.clone(),
                fewest,
            });
        }
        let k = folds.min(fewest);
        Ok((fold.into_iter().map(|i| i % k).collect(), k))
    } else {
        let n = data.sequences.len();
        if n < 2 {
            return Err(FoldError::TooFewSequences {
                origin: data.origin.clone(),
                sequences: n,
            });
        }
        let k = folds.min(n);
        Ok(((0..n).map(|i| i % k).collect(), k))
    }
}

fn subset(data: &Dataset, fold: &[usize], keep: impl Fn(usize) -> bool) -> Dataset {
    Dataset {
        origin: data.origin.clone(),
        channels: data.channels.clone(),
        labels: data.labels.clone(),
        states: data.states.clone(),
        sequences: data
            .sequences
            .iter()
            .zip(fold)
            .filter(|(_, &f)| keep(f))
            .map(|(s, _)| s.clone())
            .collect(),
    }
}

/// Cross-validation score of one configuration on prepared folds.
fn cv_score(
    folds: &[(Dataset, Dataset)],
    config: &TrainConfig,
    task: bool,
) -> Result<f64, PipelineError> {
    let (mut right, mut total) = (0.0, 0.0);
    for (train_set, valid) in folds {
        let model = train(train_set, config, |_| {})?;
        if task {
            let r = evaluate(&model, valid)?;
            let n = r.samples as f64;
            right += r.state_accuracy.unwrap_or(0.0) * n;
            total += n;
        } else {
            // Every label run of every held-out sequence, classified whole.
            let bank = &model.bank;
            let dims = bank.front.dims();
            for seq in &valid.sequences {
                let enc = bank.front.encode(&seq.samples)?;
                let labels: Vec<usize> = enc.source.iter().map(|&i| seq.labels[i]).collect();
                let mut start = 0;
                for t in 1..=labels.len() {
                    if t == labels.len() || labels[t] != labels[start] {
                        let c = bank.classify(&enc.symbols[start * dims..t * dims]);
                        right += f64::from(u8::from(c.best == labels[start]));
                        total += 1.0;
                        start = t;
                    }
                }
            }
        }
    }
    Ok(if total > 0.0 { right / total } else { 0.0 })
}

/// Chooses among `grid`'s candidates around `base` by `folds`-fold cross-validation on
/// `data` (see the module documentation). `workers` threads share out the candidates;
/// `progress(done, total, candidate)` is called after each candidate, in grid order.
pub fn select(
    data: &Dataset,
    base: &TrainConfig,
    grid: &Grid,
    folds: usize,
    workers: usize,
    progress: impl Fn(usize, usize, &Candidate) + Sync,
) -> Result<Selection, PipelineError> {
    let (fold, k) = fold_assignment(data, folds)?;
    let prepared: Vec<(Dataset, Dataset)> = (0..k)
        .map(|f| {
            (
                subset(data, &fold, |g| g != f),
                subset(data, &fold, |g| g == f),
            )
        })
        .collect();
    let task = !data.states.is_empty();
    let configs = grid.candidates(base);
    let total = configs.len();
    if total == 0 {
        return Err(PipelineError::Data("model selection: an empty grid".into()));
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<Result<f64, PipelineError>>>> =
        std::sync::Mutex::new((0..total).map(|_| None).collect());
    let reported = std::sync::Mutex::new(0usize);
    std::thread::scope(|scope| {
        for _ in 0..workers.clamp(1, total) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= total {
                    break;
                }
                let r = cv_score(&prepared, &configs[i], task);
                let mut res = results.lock().unwrap_or_else(|e| e.into_inner());
                res[i] = Some(r);
                // Report finished candidates in grid order, so progress reads the same
                // however the workers interleave.
                let mut done = reported.lock().unwrap_or_else(|e| e.into_inner());
                while *done < total {
                    match &res[*done] {
                        Some(Ok(score)) => {
                            let c = Candidate {
                                config: configs[*done],
                                score: *score,
                            };
                            *done += 1;
                            progress(*done, total, &c);
                        }
                        Some(Err(_)) => *done += 1,
                        None => break,
                    }
                }
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    let mut candidates = Vec::with_capacity(total);
    for (config, r) in configs.iter().zip(results) {
        let score = r.expect("every candidate scored")?;
        candidates.push(Candidate {
            config: *config,
            score,
        });
    }
    let mut best = 0;
    for (i, c) in candidates.iter().enumerate() {
        if c.score > candidates[best].score {
            best = i;
        }
    }
    Ok(Selection {
        best: candidates[best].clone(),
        candidates,
        folds: k,
        metric: if task {
            "held-out task-state accuracy"
        } else {
            "held-out gesteme accuracy"
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two 10 cm segments (a along x, then b along y) sampled every `spacing` m.
    fn corner(spacing: f64) -> Dataset {
        let n = (0.1 / spacing).round() as usize;
        let mut text = String::from("sequence,label,state,x,y\n");
        for i in 0..=n {
            text.push_str(&format!("0,a,S1,{},0\n", i as f64 * spacing));
        }
        for i in 1..=n {
            text.push_str(&format!("0,b,S2,0.1,{}\n", i as f64 * spacing));
        }
        Dataset::parse(&text, "corner.csv").unwrap()
    }

    #[test]
    fn dense_data_are_resampled_at_the_motions_scale_sparse_ones_at_their_spacing() {
        // 0.2 mm apart: each segment would be 500 chords of jitter; 40 steps of 2.5 mm.
        let dense = task_resample_step(&corner(0.0002)).unwrap();
        assert!(
            (dense - 0.1 / TASK_STEPS_PER_SEGMENT).abs() < 1e-9,
            "{dense}"
        );
        // 5 mm apart (the paper's generator): 20 steps per segment, its own spacing.
        let sparse = task_resample_step(&corner(0.005)).unwrap();
        assert!((sparse - 0.005).abs() < 1e-9, "{sparse}");
        // No motion at all: no step.
        let still = Dataset::parse("sequence,label,x\n0,a,1\n0,a,1\n", "still.csv").unwrap();
        assert_eq!(task_resample_step(&still), None);
    }
}
