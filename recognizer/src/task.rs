//! The task HMM (level 1 of the LHMM): its states are the operator's labelled sub-tasks.
//!
//! Its observation is the gesteme bank's output: the index of the winning gesteme
//! (*winner takes all*), or the bank's whole normalised distribution (*soft*, the paper's
//! "probability generator": b_i(o_t) = Σ_k B[i][k]·P_t(k)).
//!
//! Plain Baum-Welch would not keep the states' meaning, so (paper §3.3, eq. 5) B is
//! counted from labelled training data — b_i(j) = S_ij / Σ_k S_ik, S_ij the number of times
//! gesteme j won while the operator was in state i — with zeros raised to a floor; π and A
//! then come from Baum-Welch with B held. Before Baum-Welch, A and π start from the
//! labelled state sequences' counts. Every transition is floored too (our addition): a
//! task performed in an order never trained must stay reachable, which is what the
//! paper's unseen-order experiment shows.

use crate::hmm::{FitOptions, Hmm, HmmError, ParamMask};
use crate::place::PlaceCue;
use crate::rest::RestCue;
use serde::{Deserialize, Serialize};

/// How the bank's output enters the task HMM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum, Default)]
#[serde(rename_all = "snake_case")]
pub enum TaskInput {
    /// The index of the winning gesteme (the paper's winner-takes-all).
    Winner,
    /// The bank's normalised distribution over gestemes.
    Soft,
    /// Composed inference (our improvement, the default): the task states expanded into
    /// their gesteme models' states and filtered as one flat HMM on the raw observations;
    /// see [`crate::composed`]. Trained like `winner`. [`OnlineTask`] alone cannot run it
    /// (it needs the gesteme models) and treats it as `winner`; [`crate::lhmm::OnlineLhmm`]
    /// runs it.
    #[default]
    Composed,
}

/// Free motion: the composed filter's "none of the sub-tasks" state (see
/// [`crate::composed`], "Free motion").
///
/// Online, the operator sometimes moves in a way no sub-task explains: the transit from the
/// task's end back to its start when the script repeats, a wander. Without this state the
/// filter must still put all its probability on some sub-task, and the fixture pulls the
/// tool toward that wrong path. With it, such motion moves the probability to free motion:
/// every sub-task's probability falls, and with it the adaptive fixture's stiffness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FreeMotion {
    /// Per symbol, the probability of leaving any sub-task for free motion, in (0, 1).
    pub enter: f64,
    /// Per symbol, the probability of free motion ending, in (0, 1); the task then
    /// resumes by its start distribution π if the state it left was the task's last (the
    /// task starts over after the transit back to its start), else by the task HMM's row
    /// of that state (a detour mid-task carries on).
    pub leave: f64,
    /// Of free motion ending after a state in the middle of the task, the share that starts
    /// the task over by π instead, in [0, 1) (0 in files written before it). A transit
    /// back to the start that was taken, on its way, for some sub-task in the middle
    /// (it passed near one) otherwise resumes by that sub-task's row, which reaches the
    /// first sub-task only through the transition floor: the first symbols of the next
    /// pass go to the wrong sub-task until the evidence overturns a 1e−7 prior.
    #[serde(default)]
    pub restart: f64,
}

/// A [`FreeMotion`] probability out of (0, 1): which one, and its value.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("free motion {name} must be in {}, not {value}", if *name == "restart" { "[0, 1)" } else { "(0, 1)" })]
pub struct FreeMotionError {
    /// `enter`, `leave` or `restart`.
    pub name: &'static str,
    /// The value given.
    pub value: f64,
}

impl FreeMotion {
    /// Why the pair is no free-motion setting, if it is not one.
    pub fn check(&self) -> Result<(), FreeMotionError> {
        for (name, value) in [("enter", self.enter), ("leave", self.leave)] {
            if !(value.is_finite() && value > 0.0 && value < 1.0) {
                return Err(FreeMotionError { name, value });
            }
        }
        if !(self.restart.is_finite() && (0.0..1.0).contains(&self.restart)) {
            return Err(FreeMotionError {
                name: "restart",
                value: self.restart,
            });
        }
        Ok(())
    }
}

/// Settings for training the task HMM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskConfig {
    /// Floor of the counted B (paper: "a small non-zero value").
    pub emission_floor: f64,
    /// Floor of every transition, so unseen orders stay reachable.
    pub transition_floor: f64,
    /// Baum-Welch iterations for π and A with B held (0 = counted π and A only).
    pub iterations: usize,
    /// The free-motion state of composed inference (None: every symbol is some sub-task's).
    pub free_motion: Option<FreeMotion>,
    /// Composed inference's rest cue (None: a rest is no evidence; see [`crate::rest`]).
    pub rest: Option<RestCue>,
    /// Composed inference's place cue (None: where the tool is is no evidence; see
    /// [`crate::place`]).
    pub place: Option<PlaceCue>,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            emission_floor: 1e-3,
            transition_floor: 1e-5,
            iterations: 10,
            free_motion: None,
            rest: None,
            place: None,
        }
    }
}

/// One labelled training run for the task HMM: per observation, the bank's winning
/// gesteme and the operator's true state.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledRun {
    /// Winning gesteme per observation.
    pub winners: Vec<usize>,
    /// True state per observation.
    pub states: Vec<usize>,
}

/// The trained task HMM.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskHmm {
    /// State names (the labelled sub-tasks).
    pub states: Vec<String>,
    /// S states, K symbols (gestemes).
    pub hmm: Hmm,
    /// How the bank's output enters.
    pub input: TaskInput,
    /// Composed inference's free-motion state, if any (other inputs ignore it).
    pub free_motion: Option<FreeMotion>,
    /// Composed inference's rest cue, if any (used by [`crate::lhmm::OnlineLhmm::push_sample_at`]).
    pub rest: Option<RestCue>,
    /// Where each state's demonstrations ended: the mean of their last samples, one
    /// vector of the channels per state (empty: not known, e.g. trained from winners
    /// alone). The rest cue hands a state on only near its end.
    pub ends: Vec<Vec<f64>>,
    /// Composed inference's place cue, if any (used with positions, see
    /// [`crate::composed::ComposedFilter::locate`]).
    pub place: Option<PlaceCue>,
    /// Per state, points along its demonstrations, flat ([`crate::place::places_of`];
    /// empty: not known).
    pub places: Vec<Vec<f64>>,
}

impl TaskHmm {
    /// Trains from labelled runs: B counted (eq. 5), π and A counted then refined by
    /// Baum-Welch with B held.
    pub fn train(
        states: Vec<String>,
        gestemes: usize,
        runs: &[LabelledRun],
        input: TaskInput,
        config: &TaskConfig,
    ) -> Result<TaskHmm, HmmError> {
        let s = states.len();
        if s == 0 || gestemes == 0 {
            return Err(HmmError::Empty);
        }
        let mut emit = vec![0.0; s * gestemes];
        let mut trans = vec![0.0; s * s];
        let mut start = vec![0.0; s];
        for (r, run) in runs.iter().enumerate() {
            if run.winners.len() != run.states.len() {
                return Err(HmmError::Shape {
                    what: format!("run {r} states"),
                    expected: run.winners.len(),
                    found: run.states.len(),
                });
            }
            for (t, (&g, &q)) in run.winners.iter().zip(&run.states).enumerate() {
                if g >= gestemes || q >= s {
                    return Err(HmmError::SymbolOutOfRange {
                        sequence: r,
                        step: t,
                        dim: 0,
                        symbol: if g >= gestemes { g } else { q },
                        symbols: if g >= gestemes { gestemes } else { s },
                    });
                }
                emit[q * gestemes + g] += 1.0;
                if t == 0 {
                    start[q] += 1.0;
                } else {
                    trans[run.states[t - 1] * s + q] += 1.0;
                }
            }
        }
        if runs.iter().all(|r| r.winners.is_empty()) {
            return Err(HmmError::NoTrainingData);
        }
        let rows = |m: &[f64], w: usize, floor: f64| -> Vec<Vec<f64>> {
            m.chunks(w)
                .map(|row| {
                    let sum: f64 = row.iter().sum();
                    let mut r: Vec<f64> = if sum > 0.0 {
                        row.iter().map(|v| v / sum).collect()
                    } else {
                        vec![1.0 / w as f64; w]
                    };
                    r.iter_mut().for_each(|v| *v = v.max(floor));
                    let sum: f64 = r.iter().sum();
                    r.iter_mut().for_each(|v| *v /= sum);
                    r
                })
                .collect()
        };
        let start = rows(&start, s, config.transition_floor).remove(0);
        let mut hmm = Hmm::new(
            start,
            rows(&trans, s, config.transition_floor),
            vec![rows(&emit, gestemes, config.emission_floor)],
        )?;
        if config.iterations > 0 {
            let seqs: Vec<&[usize]> = runs.iter().map(|r| r.winners.as_slice()).collect();
            hmm.fit(
                &seqs,
                &FitOptions {
                    iterations: config.iterations,
                    tolerance: 1e-6,
                    emission_floor: 0.0,
                    mask: ParamMask {
                        start: true,
                        trans: true,
                        emit: false,
                    },
                },
            )?;
            // Keep unseen transitions reachable after re-estimation as well.
            hmm.floor_transitions(config.transition_floor);
        }
        Ok(TaskHmm {
            states,
            hmm,
            input,
            free_motion: config.free_motion,
            rest: config.rest,
            ends: Vec::new(),
            place: config.place,
            places: Vec::new(),
        })
    }
}

/// What the task filter says after one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskStep {
    /// The most probable state.
    pub state: usize,
    /// Its probability.
    pub probability: f64,
    /// The observation's likelihood given the past, c_t = P(o_t | o_1…o_{t−1}): it drops
    /// sharply when unexpected gestemes appear (the paper's confidence).
    pub confidence: f64,
}

/// The online task filter. Allocation-free after construction.
#[derive(Debug, Clone)]
pub struct OnlineTask {
    hmm: Hmm,
    input: TaskInput,
    alpha: Vec<f64>,
    scratch: Vec<f64>,
    first: bool,
    log_likelihood: f64,
}

impl OnlineTask {
    /// Reads every cache line of the task HMM and the filter state; the sum is for
    /// `std::hint::black_box` (see [`Hmm::touch`]).
    pub fn touch(&self) -> f64 {
        crate::hmm::touch_all(
            std::slice::from_ref(&self.hmm),
            &[&self.alpha, &self.scratch],
        )
    }

    /// A filter at the start of a task.
    pub fn new(task: &TaskHmm) -> OnlineTask {
        let s = task.hmm.n_states();
        OnlineTask {
            hmm: task.hmm.clone(),
            input: task.input,
            alpha: task.hmm.start().to_vec(),
            scratch: vec![0.0; 2 * s],
            first: true,
            log_likelihood: 0.0,
        }
    }

    /// Back to the start of a task.
    pub fn reset(&mut self) {
        self.alpha.copy_from_slice(self.hmm.start());
        self.first = true;
        self.log_likelihood = 0.0;
    }

    /// Per-state probabilities P(q_t = i | o_1…o_t).
    pub fn probabilities(&self) -> &[f64] {
        &self.alpha
    }

    /// log P(o_1…o_t): the unnormalised likelihood, in log.
    pub fn log_likelihood(&self) -> f64 {
        self.log_likelihood
    }

    /// Feeds the bank's output: the winner, and its distribution over gestemes (used in
    /// soft mode).
    pub fn push(&mut self, winner: usize, gesteme_probs: &[f64]) -> TaskStep {
        let s = self.hmm.n_states();
        let log_c = match self.input {
            TaskInput::Winner | TaskInput::Composed => {
                self.hmm
                    .forward_step(self.first, &mut self.alpha, &[winner], &mut self.scratch)
            }
            TaskInput::Soft => {
                let table = &self.hmm.emission()[0];
                let (emission, predicted) = self.scratch.split_at_mut(s);
                for (i, e) in emission.iter_mut().enumerate() {
                    let row = &table.probs[i * table.symbols..(i + 1) * table.symbols];
                    *e = row.iter().zip(gesteme_probs).map(|(b, p)| b * p).sum();
                }
                self.hmm
                    .forward_step_with(self.first, &mut self.alpha, emission, predicted)
            }
        };
        self.first = false;
        self.log_likelihood += log_c;
        let state = crate::bank::argmax(&self.alpha);
        TaskStep {
            state,
            probability: self.alpha[state],
            confidence: log_c.exp(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn runs() -> Vec<LabelledRun> {
        // States 0,1,2,3 performing gestemes 0,1,0,2 (the same gesteme in states 0 and 2);
        // the bank confuses gesteme 0 with 1 now and then.
        let one = || {
            let mut winners = Vec::new();
            let mut states = Vec::new();
            for (q, g) in [(0, 0), (1, 1), (2, 0), (3, 2)] {
                for t in 0..10 {
                    winners.push(if t == 3 && g == 0 { 1 } else { g });
                    states.push(q);
                }
            }
            LabelledRun { winners, states }
        };
        vec![one(), one(), one()]
    }

    #[test]
    fn counted_emissions_follow_eq_5_and_states_are_tracked() {
        let names: Vec<String> = (1..=4).map(|i| format!("S{i}")).collect();
        let task = TaskHmm::train(
            names,
            3,
            &runs(),
            TaskInput::Winner,
            &TaskConfig {
                iterations: 0,
                ..Default::default()
            },
        )
        .unwrap();
        // State 0 saw gesteme 0 nine times and gesteme 1 once in each run.
        let b = task.hmm.emit_rows(0);
        assert!((b[0][0] - 0.9).abs() < 0.01 && (b[0][1] - 0.1).abs() < 0.01 && b[0][2] > 0.0);
        let mut online = OnlineTask::new(&task);
        let run = &runs()[0];
        let mut correct = 0;
        for (&g, &q) in run.winners.iter().zip(&run.states) {
            let mut p = [0.0; 3];
            p[g] = 1.0;
            if online.push(g, &p).state == q {
                correct += 1;
            }
        }
        // States 0 and 2 see the same gesteme; the order tells them apart.
        assert!(correct >= 36, "{correct} of 40");
    }

    #[test]
    fn baum_welch_with_b_held_keeps_b_and_soft_input_agrees_with_hard_on_certain_input() {
        let names: Vec<String> = (1..=4).map(|i| format!("S{i}")).collect();
        let counted = TaskHmm::train(
            names.clone(),
            3,
            &runs(),
            TaskInput::Winner,
            &TaskConfig {
                iterations: 0,
                ..Default::default()
            },
        )
        .unwrap();
        let trained = TaskHmm::train(
            names.clone(),
            3,
            &runs(),
            TaskInput::Winner,
            &TaskConfig::default(),
        )
        .unwrap();
        assert_eq!(counted.hmm.emission(), trained.hmm.emission());
        let soft = TaskHmm {
            input: TaskInput::Soft,
            ..trained.clone()
        };
        let (mut a, mut b) = (OnlineTask::new(&trained), OnlineTask::new(&soft));
        for &g in &runs()[0].winners {
            let mut p = [0.0; 3];
            p[g] = 1.0;
            let (x, y) = (a.push(g, &p), b.push(g, &p));
            assert_eq!(x.state, y.state);
            assert!((x.confidence - y.confidence).abs() < 1e-12);
        }
        // Unseen transitions stay possible.
        assert!(trained.hmm.trans().iter().all(|&p| p > 0.0));
    }
}
