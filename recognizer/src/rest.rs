//! The rest cue: the operator's hand has stopped.
//!
//! Operators who stop at a sub-task's end start the next one slowly: a minimum-jerk start
//! covers its first 5 mm chord in about a second, and until that chord no symbol shows
//! the new sub-task. A rest is itself evidence: where the recogniser's gesteme is at its
//! end, the sub-task is probably done. [`RestDetector`] watches the tool position and
//! says once per rest when the tool has stayed within `radius` of one point for `hold`
//! seconds (by the samples' own time, so at any rate); [`crate::composed::ComposedFilter::rest`]
//! then hands part of each sub-task's end on to the next sub-task — only where the tool is
//! near where that sub-task's demonstrations ended ([`crate::task::TaskHmm::ends`]): an
//! operator who pauses in the middle of a sub-task, or moves slowly, is not at its end.

use serde::{Deserialize, Serialize};

/// When a stop counts as a rest, and what it does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestCue {
    /// The tool stays within this distance of where the rest began, m.
    pub radius: f64,
    /// For this long, s.
    pub hold: f64,
    /// Which of a gesteme's states count as its end: the last `tail` fraction of them
    /// (at least one), in (0, 1].
    pub tail: f64,
    /// The share of each sub-task's end-of-gesteme mass handed on to the next sub-task,
    /// in (0, 1].
    pub share: f64,
    /// Only within this distance of where the sub-task's demonstrations ended, m.
    pub reach: f64,
}

impl RestCue {
    /// Whether every field is in range (finite, radius and hold > 0, tail and share in
    /// (0, 1]); else what is wrong.
    pub fn check(&self) -> Result<(), String> {
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(format!("rest radius {} must be positive", self.radius));
        }
        if !(self.hold.is_finite() && self.hold > 0.0) {
            return Err(format!("rest hold {} must be positive", self.hold));
        }
        if !(self.reach.is_finite() && self.reach > 0.0) {
            return Err(format!("rest reach {} must be positive", self.reach));
        }
        if !(self.tail > 0.0 && self.tail <= 1.0) {
            return Err(format!("rest tail {} must be in (0, 1]", self.tail));
        }
        if !(self.share > 0.0 && self.share <= 1.0) {
            return Err(format!("rest share {} must be in (0, 1]", self.share));
        }
        Ok(())
    }

    /// Whether [`RestCue::check`] passes (no allocation: for the tick path).
    pub fn is_valid(&self) -> bool {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        positive(self.radius)
            && positive(self.hold)
            && positive(self.reach)
            && self.tail > 0.0
            && self.tail <= 1.0
            && self.share > 0.0
            && self.share <= 1.0
    }

    /// How many of `n` gesteme states are its end: ⌈tail · n⌉, 1 to n.
    pub fn tail_states(&self, n: usize) -> usize {
        ((self.tail * n as f64).ceil() as usize).clamp(1, n.max(1))
    }
}

/// Finds rests in a stream of positions with times. Allocation-free.
#[derive(Debug, Clone)]
pub struct RestDetector {
    cue: RestCue,
    anchor: [f64; 3],
    since: f64,
    started: bool,
    fired: bool,
}

impl RestDetector {
    /// A detector for `cue`.
    pub fn new(cue: RestCue) -> RestDetector {
        RestDetector {
            cue,
            anchor: [0.0; 3],
            since: 0.0,
            started: false,
            fired: false,
        }
    }

    /// The cue.
    pub fn cue(&self) -> &RestCue {
        &self.cue
    }

    /// Forgets the past.
    pub fn reset(&mut self) {
        self.started = false;
        self.fired = false;
    }

    /// Takes one position (up to 3 channels) at `time` s; true once per rest, when the
    /// position has stayed within the radius for the hold time. A position outside the
    /// radius starts a new candidate rest there; a time that goes backwards does too.
    pub fn push(&mut self, position: &[f64], time: f64) -> bool {
        let c = position.len().min(3);
        if !time.is_finite() || position[..c].iter().any(|v| !v.is_finite()) {
            return false;
        }
        let d2: f64 = (0..c).map(|k| (position[k] - self.anchor[k]).powi(2)).sum();
        if !self.started || d2 > self.cue.radius * self.cue.radius || time < self.since {
            self.anchor[..c].copy_from_slice(&position[..c]);
            self.since = time;
            self.started = true;
            self.fired = false;
            return false;
        }
        if !self.fired && time - self.since >= self.cue.hold {
            self.fired = true;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUE: RestCue = RestCue {
        radius: 0.001,
        hold: 0.3,
        tail: 0.4,
        share: 0.5,
        reach: 0.015,
    };

    #[test]
    fn a_rest_is_told_once_after_the_hold_at_any_rate() {
        for rate in [100.0, 1000.0, 8000.0] {
            let mut d = RestDetector::new(CUE);
            let mut fired = Vec::new();
            let ticks = (2.0 * rate) as usize;
            for i in 0..ticks {
                let t = i as f64 / rate;
                // Moving at 2 cm/s for 1 s, then still (a 0.2 mm tremor) for 1 s.
                let x = if t < 1.0 { 0.02 * t } else { 0.02 };
                let tremor = 0.0002 * (60.0 * t).sin();
                if d.push(&[x + tremor, 0.0, 0.0], t) {
                    fired.push(t);
                }
            }
            assert_eq!(fired.len(), 1, "{rate} Hz: {fired:?}");
            // The candidate rest starts where the tool last left the radius (within 1 mm
            // of the stop, up to 0.05 s before it, or a little after it with the tremor):
            // told 0.3 s later.
            assert!(fired[0] > 1.2 && fired[0] < 1.4, "{rate} Hz: {fired:?}");
        }
    }

    #[test]
    fn moving_on_rearms_and_bad_samples_are_ignored() {
        let mut d = RestDetector::new(CUE);
        let mut count = 0;
        for i in 0..300 {
            let t = i as f64 * 0.01;
            // Still, a jump of 5 mm at 1 s, still again.
            let x = if t < 1.0 { 0.0 } else { 0.005 };
            count += d.push(&[x, 0.0, 0.0], t) as usize;
            assert!(!d.push(&[f64::NAN, 0.0, 0.0], t));
        }
        assert_eq!(count, 2);
        assert!(CUE.check().is_ok());
        assert!(RestCue { share: 0.0, ..CUE }.check().is_err());
        assert!(RestCue {
            hold: f64::NAN,
            ..CUE
        }
        .check()
        .is_err());
        assert!(RestCue { tail: 1.5, ..CUE }.check().is_err());
        assert!(!RestCue { share: 0.0, ..CUE }.is_valid() && CUE.is_valid());
        assert_eq!(
            (CUE.tail_states(10), CUE.tail_states(20), CUE.tail_states(1)),
            (4, 8, 1)
        );
    }
}
