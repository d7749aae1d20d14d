//! The CUSUM-RLS change detector of the paper's eq. (2)–(3).
//!
//! Input: y_t, the low-pass filtered derivative of the best gesteme model's
//! log-likelihood — per symbol, the best model's ln c_t. While one gesteme goes on, y_t
//! wanders around a mean; when the gesteme ends, the model that explained it starts to see
//! unlikely symbols and y_t drops. The detector tracks the mean ŷ by recursive least squares
//! (a running mean since the last restart) and sums the drops below it:
//!
//! ```text
//! g_{t+1} = g_t − (y_t − ŷ_t) − v
//! g < 0  → g = 0, k* = t          (candidate change time)
//! g > h  → g = 0, t_a = t, alarm  (alarm time)
//! ŷ_{t+1} = ŷ_t (T − 1)/T + y_t / T,   T = t − t0
//! ```
//!
//! The paper prints the first line as `g_t − y_t − v − ŷ_t`; taken literally it would
//! compare y with −ŷ and alarm on every gesteme (y is a log-probability, always negative).
//! We read it as the standard CUSUM for a negative change of the mean, y_t − ŷ_t.
//!
//! On an alarm the classifiers restart at k*, so the caller keeps at least Δd = t_a − k*
//! symbols. After a restart the mean estimate starts afresh (t0 = the restart), and no
//! alarm is raised during the first `min_segment` symbols, while that estimate settles.

use serde::{Deserialize, Serialize};

/// Detector settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CusumConfig {
    /// Drift v: how far below the mean y must fall before it counts (per symbol).
    pub drift: f64,
    /// Threshold h > 0 of the alarm.
    pub threshold: f64,
    /// Low-pass factor a of y_t = a·y_{t−1} + (1 − a)·(ln c_t); 0 = no filter.
    pub lowpass: f64,
    /// Symbols after a restart during which no alarm is raised.
    pub min_segment: u64,
}

impl Default for CusumConfig {
    fn default() -> Self {
        CusumConfig {
            drift: 0.5,
            threshold: 6.0,
            lowpass: 0.3,
            min_segment: 4,
        }
    }
}

/// A [`CusumConfig`] number that makes no detector: the field, its value and the rule.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("cusum {field} must be {rule}, not {value}")]
pub struct CusumConfigError {
    /// `threshold`, `drift` or `lowpass`.
    pub field: &'static str,
    /// The value given.
    pub value: f64,
    /// What it must be.
    pub rule: &'static str,
}

impl CusumConfig {
    /// Checks that the numbers make a detector.
    pub fn validate(&self) -> Result<(), CusumConfigError> {
        let bad = |field, value, rule| Err(CusumConfigError { field, value, rule });
        if !(self.threshold.is_finite() && self.threshold > 0.0) {
            return bad("threshold", self.threshold, "> 0");
        }
        if !(self.drift.is_finite() && self.drift >= 0.0) {
            return bad("drift", self.drift, "≥ 0");
        }
        if !(0.0..1.0).contains(&self.lowpass) {
            return bad("lowpass", self.lowpass, "in [0, 1)");
        }
        Ok(())
    }
}

/// An alarm: the change happened at `change_time` (k*), it was noticed at `alarm_time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Alarm {
    /// k*, the estimated change time (index of the last symbol before the change).
    pub change_time: u64,
    /// t_a, the symbol at which g crossed h.
    pub alarm_time: u64,
}

/// The running detector. Allocation-free.
#[derive(Debug, Clone)]
pub struct Cusum {
    config: CusumConfig,
    /// g_t.
    g: f64,
    /// ŷ_t.
    mean: f64,
    /// Filtered input y_t.
    filtered: f64,
    /// Symbols since the last restart (T).
    count: u64,
    /// k*.
    candidate: u64,
}

impl Cusum {
    /// A detector at rest.
    pub fn new(config: CusumConfig) -> Cusum {
        Cusum {
            config,
            g: 0.0,
            mean: 0.0,
            filtered: 0.0,
            count: 0,
            candidate: 0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &CusumConfig {
        &self.config
    }

    /// The test statistic g_t.
    pub fn statistic(&self) -> f64 {
        self.g
    }

    /// The filtered input y_t.
    pub fn filtered(&self) -> f64 {
        self.filtered
    }

    /// The mean estimate ŷ_t.
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// The current candidate change time k*.
    pub fn candidate(&self) -> u64 {
        self.candidate
    }

    /// Starts afresh at symbol `t` (after a restart of the classifiers).
    pub fn restart(&mut self, t: u64) {
        self.g = 0.0;
        self.mean = 0.0;
        self.filtered = 0.0;
        self.count = 0;
        self.candidate = t;
    }

    /// Feeds ln c_t of the best model for symbol `t`; returns an alarm if g crossed h.
    /// A non-finite input is ignored.
    pub fn update(&mut self, t: u64, log_c: f64) -> Option<Alarm> {
        if !log_c.is_finite() {
            return None;
        }
        let a = self.config.lowpass;
        self.filtered = if self.count == 0 {
            log_c
        } else {
            a * self.filtered + (1.0 - a) * log_c
        };
        let y = self.filtered;
        self.count += 1;
        if self.count == 1 {
            // The first symbol of a segment sets the mean; nothing to compare with yet.
            self.mean = y;
            self.candidate = t;
            return None;
        }
        self.g += -(y - self.mean) - self.config.drift;
        // RLS mean (a running mean since the restart), updated after the test uses it.
        let n = self.count as f64;
        self.mean = self.mean * (n - 1.0) / n + y / n;
        if self.g < 0.0 {
            self.g = 0.0;
            self.candidate = t;
        }
        if self.g > self.config.threshold && self.count > self.config.min_segment {
            self.g = 0.0;
            return Some(Alarm {
                change_time: self.candidate,
                alarm_time: t,
            });
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn finds_a_step_down_within_a_bounded_delay() {
        for seed in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let noise = Normal::new(0.0, 0.3).unwrap();
            let mut det = Cusum::new(CusumConfig::default());
            let change = 60u64;
            let mut alarm = None;
            for t in 0..120u64 {
                let level = if t < change { -1.0 } else { -4.0 };
                if let Some(a) = det.update(t, level + noise.sample(&mut rng)) {
                    alarm = Some(a);
                    break;
                }
            }
            let a = alarm.expect("the step must be found");
            assert!(
                a.alarm_time >= change,
                "seed {seed}: alarm before the change: {a:?}"
            );
            assert!(a.alarm_time - change <= 5, "seed {seed}: delay {a:?}");
            assert!(
                a.change_time + 3 >= change && a.change_time <= a.alarm_time,
                "seed {seed}: k* {a:?}"
            );
        }
    }

    #[test]
    fn no_alarm_on_stationary_noise() {
        for seed in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
            let noise = Normal::new(0.0, 0.5).unwrap();
            let mut det = Cusum::new(CusumConfig::default());
            for t in 0..5000u64 {
                assert!(
                    det.update(t, -1.5 + noise.sample(&mut rng)).is_none(),
                    "seed {seed} t {t}"
                );
            }
        }
    }

    #[test]
    fn ignores_non_finite_input_and_validates_config() {
        let mut det = Cusum::new(CusumConfig::default());
        assert!(det.update(0, f64::NAN).is_none());
        assert!(det.update(1, f64::NEG_INFINITY).is_none());
        assert_eq!(det.statistic(), 0.0);
        assert!(CusumConfig {
            threshold: 0.0,
            ..Default::default()
        }
        .validate()
        .is_err());
        let err = CusumConfig {
            lowpass: 1.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!((err.field, err.value), ("lowpass", 1.0));
        assert_eq!(err.to_string(), "cusum lowpass must be in [0, 1), not 1");
    }
}
