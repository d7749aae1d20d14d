//! The decision: is this run's stage slower than the baseline's, by more than the noise?
//!
//! In the manner of criterion's change detection: the change is estimated (the ratio of
//! the medians of the block statistics, this run over the baseline), given a bootstrap
//! confidence interval, and called a regression only when the *whole* interval lies above
//! `1 + threshold`. The threshold is the noise floor: changes smaller than it are not
//! worth a red build on a shared machine, however significant. A change whose interval
//! excludes 1 but not the threshold band is reported as within the noise.

use crate::stats::{
    bootstrap_ratio_of_quantile_ratios, mann_whitney_p, Interval, Pair, Percentile,
};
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
    /// Which quantile over the blocks is compared: 0.5 the median; lower (0.25) looks at
    /// the quieter blocks — the machine's load only ever adds latency, so a block it left
    /// alone shows the code's own, while a slower code moves every block.
    pub block_quantile: f64,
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

    /// Judges one comparison: `current` and `baseline` are the blocks of percentile `p`,
    /// each (stage, its reference); `index` makes the bootstrap stream of each comparison
    /// its own.
    pub fn judge(
        &self,
        current: &[Pair],
        baseline: &[Pair],
        p: Percentile,
        index: u64,
    ) -> Judgement {
        let seed = self
            .seed
            .wrapping_add(index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let interval = bootstrap_ratio_of_quantile_ratios(
            current,
            baseline,
            self.block_quantile,
            self.level,
            self.resamples,
            seed,
        );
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
            mann_whitney_p: mann_whitney_p(&per_block(current), &per_block(baseline)),
            verdict,
        }
    }
}

/// Each block's stage / reference.
fn per_block(blocks: &[Pair]) -> Vec<f64> {
    blocks.iter().map(|b| b.0 / b.1).collect()
}

/// The outcome of one comparison.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Judgement {
    /// The change (this run / baseline, see [`crate::stats::quantile_ratio`]) and its
    /// interval.
    pub interval: Interval,
    /// The (widened) noise threshold applied.
    pub threshold: f64,
    /// Mann-Whitney's two-sided p-value on the blocks' stage / reference (reported only).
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
            block_quantile: 0.5,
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
    fn blocks(rng: &mut ChaCha8Rng, n: usize, centre: f64, sigma: f64) -> Vec<Pair> {
        let d = LogNormal::new(centre.ln(), sigma).unwrap();
        (0..n).map(|_| (d.sample(rng), 1.0)).collect()
    }

    /// Blocks of a constant reference.
    fn flat(v: &[f64]) -> Vec<Pair> {
        v.iter().map(|&x| (x, 1.0)).collect()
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
    fn the_lower_quartile_sees_through_stalled_blocks() {
        // Half of this run's blocks hit by the machine's stalls (×10 tails, as on the VM
        // under four parallel builds): the lower quartile over blocks judges the quiet
        // half — no false alarm on unchanged code, and a 1.5-fold slowdown still caught.
        let g = Gate {
            block_quantile: 0.25,
            ..gate()
        };
        let (mut flagged, mut false_alarms) = (0, 0);
        for seed in 0..100u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let baseline = blocks(&mut rng, 24, 2.0, 0.08);
            // The stalls hit the stage's tail only (the reference's half of the block was
            // spared): the case a run-level ratio cannot cancel.
            let stalled = |mut v: Vec<Pair>| {
                for x in v.iter_mut().take(3) {
                    x.0 *= 10.0;
                }
                v
            };
            let same = stalled(blocks(&mut rng, 6, 2.0, 0.08));
            let slow = stalled(blocks(&mut rng, 6, 3.0, 0.08));
            false_alarms += g
                .judge(&same, &baseline, Percentile::P99, seed)
                .verdict
                .fails() as u32;
            flagged += g
                .judge(&slow, &baseline, Percentile::P99, seed)
                .verdict
                .fails() as u32;
        }
        assert_eq!(false_alarms, 0);
        assert!(flagged >= 95, "{flagged} of 100");
    }

    #[test]
    fn small_significant_changes_are_within_the_noise_and_ungated_percentiles_do_not_fail() {
        let g = gate();
        let baseline: Vec<f64> = (0..20).map(|i| 1.0 + 0.001 * i as f64).collect();
        let ten_percent: Vec<f64> = baseline.iter().map(|x| x * 1.1).collect();
        let j = g.judge(&flat(&ten_percent), &flat(&baseline), Percentile::P99, 0);
        assert_eq!(j.verdict, Verdict::WithinNoise, "{j:?}");
        let double: Vec<f64> = baseline.iter().map(|x| x * 2.0).collect();
        assert_eq!(
            g.judge(&flat(&double), &flat(&baseline), Percentile::P50, 0)
                .verdict,
            Verdict::RegressedUngated
        );
        assert!(!Verdict::RegressedUngated.fails());
        let half: Vec<f64> = baseline.iter().map(|x| x * 0.5).collect();
        assert_eq!(
            g.judge(&flat(&half), &flat(&baseline), Percentile::P99, 0)
                .verdict,
            Verdict::Improved
        );
        assert_eq!(
            g.judge(&flat(&baseline), &flat(&baseline), Percentile::P99, 0)
                .verdict,
            Verdict::NoChange
        );
    }

    #[test]
    fn widening_raises_the_bar() {
        let mut g = gate();
        let baseline: Vec<f64> = (0..20).map(|i| 1.0 + 0.001 * i as f64).collect();
        let slow: Vec<f64> = baseline.iter().map(|x| x * 1.5).collect();
        assert!(g
            .judge(&flat(&slow), &flat(&baseline), Percentile::P99, 0)
            .verdict
            .fails());
        g.widen = 2.5;
        let j = g.judge(&flat(&slow), &flat(&baseline), Percentile::P99, 0);
        assert_eq!(j.verdict, Verdict::WithinNoise);
        assert!((j.threshold - 0.625).abs() < 1e-12);
    }
}
