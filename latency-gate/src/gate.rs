//! The decision: is this run's stage slower than the baseline's, by more than the noise?
//!
//! In the manner of criterion's change detection: the change is estimated (the ratio of
//! the medians of the block statistics, this run over the baseline), given a bootstrap
//! confidence interval, and called a regression only when the *whole* interval lies above
//! `1 + threshold`. The threshold is the noise floor: changes smaller than it are not
//! worth a red build on a shared machine, however significant. A change whose interval
//! excludes 1 but not the threshold band is reported as within the noise.

use crate::stats::{bootstrap_ratio_of_medians, mann_whitney_p, Interval, Percentile};
use serde::{Deserialize, Serialize};

/// What a comparison concluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The whole interval is above `1 + threshold`: slower, beyond the noise.
    Regressed,
    /// The whole interval is below `1 / (1 + threshold)`: faster, beyond the noise.
    Improved,
    /// The interval excludes 1 but reaches into the noise band.
    WithinNoise,
    /// The interval contains 1.
    NoChange,
    /// Slower beyond the noise, but this percentile is reported only, not gated.
    RegressedUngated,
}

impl Verdict {
    /// Whether the run fails on it.
    pub fn fails(self) -> bool {
        self == Verdict::Regressed
    }

    /// A short word for the report.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Regressed => "REGRESSED",
            Verdict::Improved => "improved",
            Verdict::WithinNoise => "within noise",
            Verdict::NoChange => "no change",
            Verdict::RegressedUngated => "slower (not gated)",
        }
    }
}

/// Noise thresholds per percentile: the relative change below which nothing fails
/// (0.25 = a ratio up to 1.25 is noise).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// For p50.
    pub p50: f64,
    /// For p99.
    pub p99: f64,
    /// For p99.9.
    pub p999: f64,
}

impl Thresholds {
    /// The threshold of one percentile.
    pub fn get(&self, p: Percentile) -> f64 {
        match p {
            Percentile::P50 => self.p50,
            Percentile::P99 => self.p99,
            Percentile::P999 => self.p999,
        }
    }
}

/// How comparisons are decided.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gate {
    /// Confidence level of the bootstrap interval, 0…1.
    pub level: f64,
    /// Bootstrap resamples.
    pub resamples: usize,
    /// Seed of the bootstrap (each comparison mixes in its index).
    pub seed: u64,
    /// The noise thresholds.
    pub thresholds: Thresholds,
    /// Percentiles whose regression fails the run; the others are reported only.
    pub gated: Vec<Percentile>,
    /// Multiplier of every threshold (1: the baseline's machine; larger on another
    /// machine, see [`crate::Fingerprint::differences`]).
    pub widen: f64,
}

impl Gate {
    /// The threshold of `p`, widened.
    pub fn threshold(&self, p: Percentile) -> f64 {
        self.thresholds.get(p) * self.widen
    }

    /// Judges one comparison: `current` and `baseline` are the normalised block
    /// statistics (stage / reference, one per block) of percentile `p`; `index` makes the
    /// bootstrap stream of each comparison its own.
    pub fn judge(&self, current: &[f64], baseline: &[f64], p: Percentile, index: u64) -> Judgement {
        let seed = self
            .seed
            .wrapping_add(index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let interval =
            bootstrap_ratio_of_medians(current, baseline, self.level, self.resamples, seed);
        let threshold = self.threshold(p);
        let verdict = if interval.lo > 1.0 + threshold {
            if self.gated.contains(&p) {
                Verdict::Regressed
            } else {
                Verdict::RegressedUngated
            }
        } else if interval.hi < 1.0 / (1.0 + threshold) {
            Verdict::Improved
        } else if interval.lo > 1.0 || interval.hi < 1.0 {
            Verdict::WithinNoise
        } else {
            Verdict::NoChange
        };
        Judgement {
            interval,
            threshold,
            mann_whitney_p: mann_whitney_p(current, baseline),
            verdict,
        }
    }
}

/// The outcome of one comparison.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Judgement {
    /// Ratio of medians (this run / baseline) and its interval.
    pub interval: Interval,
    /// The (widened) noise threshold applied.
    pub threshold: f64,
    /// Mann-Whitney's two-sided p-value on the same block statistics (reported only).
    pub mann_whitney_p: f64,
    /// The verdict.
    pub verdict: Verdict,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, LogNormal};

    fn gate() -> Gate {
        Gate {
            level: 0.99,
            resamples: 2000,
            seed: 1,
            thresholds: Thresholds {
                p50: 0.2,
                p99: 0.25,
                p999: 0.5,
            },
            gated: vec![Percentile::P99],
            widen: 1.0,
        }
    }

    /// `n` block statistics around `centre` with a log-normal spread of `sigma`.
    fn blocks(rng: &mut ChaCha8Rng, n: usize, centre: f64, sigma: f64) -> Vec<f64> {
        let d = LogNormal::new(centre.ln(), sigma).unwrap();
        (0..n).map(|_| d.sample(rng)).collect()
    }

    #[test]
    fn a_one_and_a_half_fold_shift_is_flagged_and_identical_distributions_are_not() {
        let g = gate();
        let (mut flagged, mut false_alarms) = (0, 0);
        for seed in 0..200u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let baseline = blocks(&mut rng, 20, 2.0, 0.08);
            let same = blocks(&mut rng, 8, 2.0, 0.08);
            let slow = blocks(&mut rng, 8, 3.0, 0.08);
            if g.judge(&same, &baseline, Percentile::P99, seed)
                .verdict
                .fails()
            {
                false_alarms += 1;
            }
            let j = g.judge(&slow, &baseline, Percentile::P99, seed);
            if j.verdict.fails() {
                flagged += 1;
                assert!(j.interval.lo > 1.25 && j.interval.estimate > 1.3, "{j:?}");
            }
        }
        assert_eq!(false_alarms, 0);
        // The bar: at least 19 in 20 caught.
        assert!(flagged >= 190, "{flagged} of 200");
    }

    #[test]
    fn small_significant_changes_are_within_the_noise_and_ungated_percentiles_do_not_fail() {
        let g = gate();
        let baseline: Vec<f64> = (0..20).map(|i| 1.0 + 0.001 * i as f64).collect();
        let ten_percent: Vec<f64> = baseline.iter().map(|x| x * 1.1).collect();
        let j = g.judge(&ten_percent, &baseline, Percentile::P99, 0);
        assert_eq!(j.verdict, Verdict::WithinNoise, "{j:?}");
        let double: Vec<f64> = baseline.iter().map(|x| x * 2.0).collect();
        assert_eq!(
            g.judge(&double, &baseline, Percentile::P50, 0).verdict,
            Verdict::RegressedUngated
        );
        assert!(!Verdict::RegressedUngated.fails());
        let half: Vec<f64> = baseline.iter().map(|x| x * 0.5).collect();
        assert_eq!(
            g.judge(&half, &baseline, Percentile::P99, 0).verdict,
            Verdict::Improved
        );
        assert_eq!(
            g.judge(&baseline, &baseline, Percentile::P99, 0).verdict,
            Verdict::NoChange
        );
    }

    #[test]
    fn widening_raises_the_bar() {
        let mut g = gate();
        let baseline: Vec<f64> = (0..20).map(|i| 1.0 + 0.001 * i as f64).collect();
        let slow: Vec<f64> = baseline.iter().map(|x| x * 1.5).collect();
        assert!(g
            .judge(&slow, &baseline, Percentile::P99, 0)
            .verdict
            .fails());
        g.widen = 2.5;
        let j = g.judge(&slow, &baseline, Percentile::P99, 0);
        assert_eq!(j.verdict, Verdict::WithinNoise);
        assert!((j.threshold - 0.625).abs() < 1e-12);
    }
}
