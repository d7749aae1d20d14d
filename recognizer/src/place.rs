//! The place cue: where the tool is tells sub-tasks of the same gesteme apart.
//!
//! Direction symbols say how the tool moves, not where. A task that performs one gesteme
//! twice (planar's c1 in S3 and S5) is told apart only by the order, and an operator who
//! cuts the short line between them (fast, with a long lead) leaves the order nothing to
//! hold on to: the first arc's gesteme explains the cut and the second arc, and the
//! recogniser never names the line or the second arc (docs/LOOP.md, "The place cue"). In
//! the closed loop the task sits at one place in the robot's frame, and the
//! demonstrations show where each sub-task is done.
//!
//! [`Places`] keeps, per task state, points along its demonstrations (one every
//! [`PlaceCue::step`] of path, [`places_of`]); online, each symbol's emission in task state
//! `s` is weighted by
//!
//! w_s(x) = max(floor, exp(−(d_s(x)² − min_q d_q(x)²) / 2σ²)),
//!
//! d_s the tool's distance to the nearest of `s`'s points. Relative to the nearest state,
//! so the place only ranks the sub-tasks against each other: the one whose path is
//! nearest is weighted 1, and free motion (none of the sub-tasks) keeps 1 too — whether
//! the tool is on some sub-task at all stays with the directions. Near a boundary both
//! states are near and nothing changes; σ (5 mm in the loop's model) is how far off the
//! demonstrations' paths the tool may be before a farther sub-task loses weight, and
//! the floor bounds what one symbol's place can do.
//!
//! Per symbol the cost is one distance per stored point (a few hundred for planar);
//! nothing is allocated.

use crate::data::Dataset;
use serde::{Deserialize, Serialize};

/// How much the place weighs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaceCue {
    /// The distance scale σ, m: a sub-task σ farther than the nearest one weighs e^−½.
    pub sigma: f64,
    /// The least weight of a sub-task however far, in (0, 1].
    pub floor: f64,
    /// The spacing of the stored points along each sub-task's demonstrations, m.
    pub step: f64,
}

impl PlaceCue {
    /// Whether every field is in range (σ and step positive and finite, floor in (0, 1]);
    /// else what is wrong.
    pub fn check(&self) -> Result<(), String> {
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(format!("place sigma {} must be positive", self.sigma));
        }
        if !(self.step.is_finite() && self.step > 0.0) {
            return Err(format!("place step {} must be positive", self.step));
        }
        if !(self.floor > 0.0 && self.floor <= 1.0) {
            return Err(format!("place floor {} must be in (0, 1]", self.floor));
        }
        Ok(())
    }
}

/// At most this many points per task state (a day-long demonstration stays cheap).
pub const MAX_POINTS_PER_STATE: usize = 512;

/// Per task state, points along its demonstrations: a sample is kept when it lies at
/// least `step` from every point kept for that state so far (so repeated runs over the
/// same path add little), up to [`MAX_POINTS_PER_STATE`]. Flat, `channels` values per
/// point; a state no demonstration shows gets none (and is never weighted down).
pub fn places_of(data: &Dataset, step: f64) -> Vec<Vec<f64>> {
    let c = data.channel_count();
    let mut places = vec![Vec::new(); data.states.len()];
    for seq in &data.sequences {
        let Some(states) = &seq.states else { continue };
        for (t, &q) in states.iter().enumerate() {
            let p = &seq.samples[t * c..(t + 1) * c];
            let kept: &mut Vec<f64> = &mut places[q];
            if kept.len() / c.max(1) >= MAX_POINTS_PER_STATE || p.iter().any(|v| !v.is_finite()) {
                continue;
            }
            let near = kept
                .chunks_exact(c)
                .any(|k| squared_distance(k, p) < step * step);
            if !near {
                kept.extend_from_slice(p);
            }
        }
    }
    places
}

pub(crate) fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// The places of every task state, ready for the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Places {
    cue: PlaceCue,
    /// Per state, its points (flat, as many values per point as a position has).
    points: Vec<Vec<f64>>,
}

impl Places {
    /// Places from `points` (per state, flat, a position's values per point).
    pub fn new(cue: PlaceCue, points: Vec<Vec<f64>>) -> Places {
        Places { cue, points }
    }

    /// The cue.
    pub fn cue(&self) -> &PlaceCue {
        &self.cue
    }

    /// Reads every cache line of the stored points; the sum is for `std::hint::black_box`
    /// (the warm-up, see [`crate::hmm::touch_lines`]).
    pub fn touch(&self) -> f64 {
        self.points.iter().map(|p| crate::hmm::touch_lines(p)).sum()
    }

    /// Each state's weight at `position`, into `out` (one per state). All 1 when the
    /// position is not finite, or no state has points of its size. Allocation-free.
    pub fn weigh(&self, position: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|w| *w = 1.0);
        let c = position.len();
        if c == 0
            || position.iter().any(|v| !v.is_finite())
            || self.points.iter().any(|p| p.len() % c != 0)
        {
            return;
        }
        let mut nearest = f64::INFINITY;
        for (w, pts) in out.iter_mut().zip(&self.points) {
            *w = pts
                .chunks_exact(c)
                .map(|p| squared_distance(p, position))
                .fold(f64::INFINITY, f64::min);
            nearest = nearest.min(*w);
        }
        if !nearest.is_finite() {
            out.iter_mut().for_each(|w| *w = 1.0);
            return;
        }
        let scale = 2.0 * self.cue.sigma * self.cue.sigma;
        for w in out.iter_mut() {
            // A state without points (infinite distance) is not weighed.
            *w = if w.is_finite() {
                (-(*w - nearest) / scale).exp().max(self.cue.floor)
            } else {
                1.0
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cue() -> PlaceCue {
        PlaceCue {
            sigma: 0.02,
            floor: 0.05,
            step: 0.01,
        }
    }

    #[test]
    fn the_nearest_state_weighs_one_and_far_ones_fall_to_the_floor() {
        // Two states in one channel: A's points at 0.00–0.10, B's at 0.10–0.20.
        let a: Vec<f64> = (0..=10).map(|i| i as f64 * 0.01).collect();
        let b: Vec<f64> = (10..=20).map(|i| i as f64 * 0.01).collect();
        let places = Places::new(cue(), vec![a, b]);
        let mut w = [0.0; 2];
        places.weigh(&[0.05], &mut w);
        assert_eq!(w[0], 1.0);
        // B is 5 cm (2.5 σ) away: e^(−3.125) ≈ 0.044, below the floor.
        assert_eq!(w[1], 0.05);
        places.weigh(&[0.12], &mut w);
        assert_eq!(w[1], 1.0);
        assert!((w[0] - (-(0.02f64 * 0.02) / (2.0 * 0.0004)).exp()).abs() < 1e-12);
        // At the boundary both are near.
        places.weigh(&[0.1], &mut w);
        assert_eq!(w, [1.0, 1.0]);
    }

    #[test]
    fn a_bad_position_or_a_state_without_points_weighs_nothing_down() {
        let places = Places::new(cue(), vec![vec![0.0], Vec::new()]);
        let mut w = [0.0; 2];
        places.weigh(&[f64::NAN], &mut w);
        assert_eq!(w, [1.0, 1.0]);
        places.weigh(&[0.0, 0.0], &mut w);
        assert_eq!(w, [1.0, 1.0]);
        places.weigh(&[0.5], &mut w);
        assert_eq!(w, [1.0, 1.0]);
    }

    #[test]
    fn checks_name_the_field() {
        assert!(cue().check().is_ok());
        let bad = PlaceCue {
            sigma: 0.0,
            ..cue()
        };
        assert!(bad.check().unwrap_err().contains("sigma"));
        let bad = PlaceCue {
            floor: 0.0,
            ..cue()
        };
        assert!(bad.check().unwrap_err().contains("floor"));
        let bad = PlaceCue {
            step: f64::NAN,
            ..cue()
        };
        assert!(bad.check().unwrap_err().contains("step"));
    }
}
