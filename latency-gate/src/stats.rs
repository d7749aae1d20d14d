//! Block statistics and the bootstrap interval of a ratio of medians.
//!
//! A run is measured in *blocks* (a few seconds each, reference and loop alternating);
//! each block gives one p50, p99 and p99.9 per stage. The decision works on those block
//! statistics, not on the pooled samples: ticks within a block are not independent (a
//! stall of the machine delays many in a row), blocks a few seconds apart nearly are, and
//! the median over blocks ignores the one block that a stall ruined.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A percentile the gate looks at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Percentile {
    /// The median.
    #[serde(rename = "p50")]
    P50,
    /// The 99th percentile.
    #[serde(rename = "p99")]
    P99,
    /// The 99.9th percentile.
    #[serde(rename = "p99.9")]
    P999,
}

impl Percentile {
    /// All three, in order.
    pub const ALL: [Percentile; 3] = [Percentile::P50, Percentile::P99, Percentile::P999];

    /// The quantile, 0…1.
    pub fn quantile(self) -> f64 {
        match self {
            Percentile::P50 => 0.5,
            Percentile::P99 => 0.99,
            Percentile::P999 => 0.999,
        }
    }

    /// `p50`, `p99`, `p99.9`.
    pub fn name(self) -> &'static str {
        match self {
            Percentile::P50 => "p50",
            Percentile::P99 => "p99",
            Percentile::P999 => "p99.9",
        }
    }
}

impl std::fmt::Display for Percentile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One block's percentiles of one stage, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BlockStats {
    /// Median, µs.
    pub p50: f64,
    /// 99th percentile, µs.
    pub p99: f64,
    /// 99.9th percentile, µs.
    pub p999: f64,
    /// Samples in the block.
    pub count: u64,
}

impl BlockStats {
    /// The block statistics of samples in nanoseconds (sorted in place); `None` when empty.
    pub fn of_ns(samples: &mut [u64]) -> Option<BlockStats> {
        if samples.is_empty() {
            return None;
        }
        samples.sort_unstable();
        let us = |p: Percentile| quantile_of_sorted(samples, p.quantile()) as f64 / 1000.0;
        Some(BlockStats {
            p50: us(Percentile::P50),
            p99: us(Percentile::P99),
            p999: us(Percentile::P999),
            count: samples.len() as u64,
        })
    }

    /// The value of one percentile, µs.
    pub fn get(&self, p: Percentile) -> f64 {
        match p {
            Percentile::P50 => self.p50,
            Percentile::P99 => self.p99,
            Percentile::P999 => self.p999,
        }
    }
}

/// The nearest-rank quantile of sorted values (the smallest value with at least a
/// fraction `q` of the values at or below it). `sorted` must not be empty.
pub fn quantile_of_sorted<T: Copy>(sorted: &[T], q: f64) -> T {
    let n = sorted.len();
    let rank = (q * n as f64).ceil() as usize;
    sorted[rank.clamp(1, n) - 1]
}

/// The median of values (the mean of the middle two for an even count); NaN when empty.
pub fn median(values: &[f64]) -> f64 {
    quantile(values, 0.5)
}

/// The `q` quantile of values, interpolated linearly between order statistics (position
/// `(n − 1) q`; 0.5 is the median); NaN when empty.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v = values.to_vec();
    quantile_in_place(&mut v, q)
}

fn quantile_in_place(v: &mut [f64], q: f64) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    v.sort_unstable_by(f64::total_cmp);
    let h = (n - 1) as f64 * q.clamp(0.0, 1.0);
    let (lo, frac) = (h.floor() as usize, h - h.floor());
    if lo + 1 < n {
        v[lo] + frac * (v[lo + 1] - v[lo])
    } else {
        v[lo]
    }
}

/// An estimate with its confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The point estimate.
    pub estimate: f64,
    /// Lower end of the interval.
    pub lo: f64,
    /// Upper end of the interval.
    pub hi: f64,
    /// The interval's confidence level, 0…1.
    pub level: f64,
}

/// The ratio median(`current`) / median(`baseline`) with a percentile-bootstrap interval;
/// [`bootstrap_ratio_of_quantiles`] at 0.5.
pub fn bootstrap_ratio_of_medians(
    current: &[f64],
    baseline: &[f64],
    level: f64,
    resamples: usize,
    seed: u64,
) -> Interval {
    bootstrap_ratio_of_quantiles(current, baseline, 0.5, level, resamples, seed)
}

/// The ratio of the `q` quantiles, `current` over `baseline`, with a percentile-bootstrap
/// interval at `level`: `resamples` times, each sample is resampled with replacement on
/// its own and the ratio taken; the interval is the central `level` of those ratios.
/// `seed` makes it repeat exactly. Both samples must be non-empty and positive (the
/// caller checks; a non-positive quantile gives a NaN or infinite ratio).
pub fn bootstrap_ratio_of_quantiles(
    current: &[f64],
    baseline: &[f64],
    q: f64,
    level: f64,
    resamples: usize,
    seed: u64,
) -> Interval {
    let estimate = quantile(current, q) / quantile(baseline, q);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut c = vec![0.0; current.len()];
    let mut b = vec![0.0; baseline.len()];
    let mut ratios = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        for x in c.iter_mut() {
            *x = current[rng.random_range(0..current.len())];
        }
        for x in b.iter_mut() {
            *x = baseline[rng.random_range(0..baseline.len())];
        }
        ratios.push(quantile_in_place(&mut c, q) / quantile_in_place(&mut b, q));
    }
    ratios.sort_unstable_by(f64::total_cmp);
    let tail = (1.0 - level) / 2.0;
    let (lo, hi) = if ratios.is_empty() {
        (estimate, estimate)
    } else {
        (
            quantile_of_sorted(&ratios, tail),
            quantile_of_sorted(&ratios, 1.0 - tail),
        )
    };
    Interval {
        estimate,
        lo,
        hi,
        level,
    }
}

/// One block of a stage: (the stage's percentile, its reference's same percentile), µs.
pub type Pair = (f64, f64);

/// The `q` quantile over blocks of the stage divided by the `q` quantile over blocks of
/// its reference: how many references one stage is, with the load of the run cancelled at
/// the run's level rather than block by block.
pub fn quantile_ratio(blocks: &[Pair], q: f64) -> f64 {
    let stage: Vec<f64> = blocks.iter().map(|b| b.0).collect();
    let reference: Vec<f64> = blocks.iter().map(|b| b.1).collect();
    quantile(&stage, q) / quantile(&reference, q)
}

/// [`quantile_ratio`] of `current` over that of `baseline`, with a percentile-bootstrap
/// interval at `level`: `resamples` times, each side's blocks are resampled with
/// replacement on their own (a block's stage and reference stay together) and the ratio
/// taken; the interval is the central `level` of those ratios. `seed` makes it repeat
/// exactly. Both sides must be non-empty and positive.
pub fn bootstrap_ratio_of_quantile_ratios(
    current: &[Pair],
    baseline: &[Pair],
    q: f64,
    level: f64,
    resamples: usize,
    seed: u64,
) -> Interval {
    let estimate = quantile_ratio(current, q) / quantile_ratio(baseline, q);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut c = vec![(0.0, 0.0); current.len()];
    let mut b = vec![(0.0, 0.0); baseline.len()];
    let mut ratios = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        for x in c.iter_mut() {
            *x = current[rng.random_range(0..current.len())];
        }
        for x in b.iter_mut() {
            *x = baseline[rng.random_range(0..baseline.len())];
        }
        ratios.push(quantile_ratio(&c, q) / quantile_ratio(&b, q));
    }
    ratios.sort_unstable_by(f64::total_cmp);
    let tail = (1.0 - level) / 2.0;
    let (lo, hi) = if ratios.is_empty() {
        (estimate, estimate)
    } else {
        (
            quantile_of_sorted(&ratios, tail),
            quantile_of_sorted(&ratios, 1.0 - tail),
        )
    };
    Interval {
        estimate,
        lo,
        hi,
        level,
    }
}

/// The two-sided p-value of the Mann-Whitney U test that `a` and `b` come from the same
/// distribution (normal approximation with the tie correction; good from about 5 values
/// per side). Reported beside the bootstrap interval as a second, rank-based opinion.
pub fn mann_whitney_p(a: &[f64], b: &[f64]) -> f64 {
    let (n1, n2) = (a.len() as f64, b.len() as f64);
    if a.is_empty() || b.is_empty() {
        return 1.0;
    }
    let mut all: Vec<(f64, bool)> = a
        .iter()
        .map(|&x| (x, true))
        .chain(b.iter().map(|&x| (x, false)))
        .collect();
    all.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
    // Mid-ranks for ties, and the tie correction term Σ(t³ − t).
    let (mut rank_sum_a, mut ties) = (0.0, 0.0);
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j + 1 < all.len() && all[j + 1].0 == all[i].0 {
            j += 1;
        }
        let mid = (i + j) as f64 / 2.0 + 1.0;
        let t = (j - i + 1) as f64;
        ties += t * t * t - t;
        rank_sum_a += all[i..=j].iter().filter(|x| x.1).count() as f64 * mid;
        i = j + 1;
    }
    let u = rank_sum_a - n1 * (n1 + 1.0) / 2.0;
    let n = n1 + n2;
    let var = n1 * n2 / 12.0 * ((n + 1.0) - ties / (n * (n - 1.0)));
    if var <= 0.0 {
        return 1.0;
    }
    let z = (u - n1 * n2 / 2.0).abs() / var.sqrt();
    (2.0 * normal_upper_tail(z)).min(1.0)
}

/// P(Z > z) of the standard normal (Abramowitz & Stegun 26.2.17, error < 7.5e-8).
fn normal_upper_tail(z: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.231_641_9 * z);
    let poly = t
        * (0.319_381_530
            + t * (-0.356_563_782
                + t * (1.781_477_937 + t * (-1.821_255_978 + t * 1.330_274_429))));
    (-z * z / 2.0).exp() / (2.0 * std::f64::consts::PI).sqrt() * poly
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles_and_block_stats() {
        let mut v: Vec<u64> = (1..=1000).rev().map(|x| x * 1000).collect();
        let s = BlockStats::of_ns(&mut v).unwrap();
        assert_eq!((s.p50, s.p99, s.p999, s.count), (500.0, 990.0, 999.0, 1000));
        assert_eq!(BlockStats::of_ns(&mut []), None);
        assert_eq!(quantile_of_sorted(&[7], 0.999), 7);
    }

    #[test]
    fn medians_odd_even_and_empty() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
        assert_eq!(quantile(&[4.0, 1.0, 2.0, 3.0, 5.0], 0.25), 2.0);
        assert_eq!(quantile(&[1.0, 2.0], 0.25), 1.25);
        assert_eq!(quantile(&[7.0], 0.1), 7.0);
    }

    #[test]
    fn the_bootstrap_repeats_with_its_seed_and_covers_the_estimate() {
        let c = [1.1, 1.2, 1.0, 1.3, 1.15, 1.25];
        let b = [1.0, 0.9, 1.1, 1.05, 0.95, 1.0, 1.02];
        let x = bootstrap_ratio_of_medians(&c, &b, 0.99, 2000, 7);
        assert_eq!(x, bootstrap_ratio_of_medians(&c, &b, 0.99, 2000, 7));
        assert!(x.lo <= x.estimate && x.estimate <= x.hi, "{x:?}");
        assert!((x.estimate - 1.175 / 1.0).abs() < 1e-12, "{x:?}");
        // A narrower level gives a narrower interval.
        let y = bootstrap_ratio_of_medians(&c, &b, 0.5, 2000, 7);
        assert!(y.hi - y.lo < x.hi - x.lo);
    }

    #[test]
    fn quantile_ratios_cancel_a_load_shared_by_stage_and_reference() {
        let quiet: Vec<Pair> = (0..8).map(|i| (10.0 + i as f64 * 0.1, 4.0)).collect();
        // The same code on a run the machine stalled throughout: stage and reference
        // tails both ten times longer.
        let stalled: Vec<Pair> = quiet.iter().map(|b| (b.0 * 10.0, b.1 * 10.0)).collect();
        let x = bootstrap_ratio_of_quantile_ratios(&stalled, &quiet, 0.25, 0.99, 1000, 1);
        assert!(
            (x.estimate - 1.0).abs() < 1e-12 && x.lo < 1.05 && x.hi > 0.95,
            "{x:?}"
        );
        let slower: Vec<Pair> = quiet.iter().map(|b| (b.0 * 1.5, b.1)).collect();
        let y = bootstrap_ratio_of_quantile_ratios(&slower, &quiet, 0.25, 0.99, 1000, 1);
        assert!((y.estimate - 1.5).abs() < 1e-12 && y.lo > 1.4, "{y:?}");
    }

    #[test]
    fn mann_whitney_separates_shifted_samples_only() {
        let a: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let far: Vec<f64> = (0..10).map(|i| 100.0 + i as f64).collect();
        assert!(mann_whitney_p(&a, &far) < 0.001);
        assert!(mann_whitney_p(&a, &a) > 0.9);
        // z = 1.96 ↔ p = 0.05.
        assert!((2.0 * normal_upper_tail(1.959_964) - 0.05).abs() < 1e-6);
    }
}
