//! The intent the controller acts on: which sub-task the recogniser believes the operator is
//! doing, and how sure it is.

use shm_types::messages::IntentMsg;
use shm_types::task::MAX_TASK_STATES;

/// The recogniser's newest estimate of what the operator is doing, as the controller uses
/// it: the domain side of the wire's [`IntentMsg`] (which adds the recogniser's counters
/// and timings), taken over by [`Intent::from_msg`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intent {
    /// Sequence number of the plant state this intent was computed from.
    pub sequence: u64,
    /// Simulated time of that state (the clock of [`crate::ControllerInput::time`]), s.
    pub time: f64,
    /// Probability of each task state; entries at and beyond `state_count` are ignored.
    pub probabilities: [f64; MAX_TASK_STATES],
    /// How many task states the recogniser's model has (must equal the task's).
    pub state_count: usize,
    /// Index of the most probable task state.
    pub most_probable: usize,
    /// The task HMM's c_t, the unnormalised likelihood of the newest symbol (a confidence;
    /// reported, not used by the fixture).
    pub confidence: f64,
}

impl Intent {
    /// An intent certain of one state (for scripts and tests).
    pub fn certain(state: usize, state_count: usize, time: f64) -> Self {
        let mut probabilities = [0.0; MAX_TASK_STATES];
        if state < MAX_TASK_STATES {
            probabilities[state] = 1.0;
        }
        Intent {
            sequence: 0,
            time,
            probabilities,
            state_count,
            most_probable: state,
            confidence: 0.0,
        }
    }

    /// The controller's view of an intent message (its probabilities, counts and time; the
    /// message is checked by [`Intent::is_valid_for`] before use).
    pub fn from_msg(msg: &IntentMsg) -> Self {
        Intent {
            sequence: msg.sequence,
            time: msg.time,
            probabilities: msg.state_probs,
            state_count: msg.state_count as usize,
            most_probable: msg.most_probable as usize,
            confidence: msg.confidence,
        }
    }

    /// The probabilities of the model's states: the first `state_count` entries (all of
    /// them if the count is out of range).
    pub fn state_probabilities(&self) -> &[f64] {
        &self.probabilities[..self.state_count.min(MAX_TASK_STATES)]
    }

    /// Whether the fields are consistent with a task of `states` states (finite
    /// probabilities in 0…1, the model's state count, a most probable state in range).
    pub fn is_valid_for(&self, states: usize) -> bool {
        self.state_count == states
            && self.most_probable < states
            && self.time.is_finite()
            && self.probabilities[..states]
                .iter()
                .all(|p| p.is_finite() && (-1e-9..=1.0 + 1e-9).contains(p))
    }
}
