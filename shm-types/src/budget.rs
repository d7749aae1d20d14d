//! The per-tick work budget of the loop's processes, and the checks of the options that
//! set it and the rate.
//!
//! A hard deadline is a budget the code keeps: each process measures all the work it does
//! for a tick (before and after its send), defers what would not fit (the recogniser's
//! CUSUM replay) and counts every tick that still went over. The budget is a fraction of
//! the plant's period, so that it follows the rate (`--budget 0.5`: half a period).
//! Lockstep has no deadlines: there the budget is not enforced and nothing is deferred,
//! so that a run repeats exactly.
//!
//! ```
//! use shm_types::budget::Budget;
//! let b = Budget::from_fraction("--budget", 0.5).unwrap();
//! assert_eq!(b.ns(0.001), 500_000); // half of a 1 kHz period
//! let e = Budget::from_fraction("--budget", f64::NAN).unwrap_err();
//! assert_eq!(e.to_string(), "--budget NaN: must be a fraction of the period in (0, 1]");
//! ```

/// An option that cannot work: which, the value, and the rule it breaks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{option} {value}: {rule}")]
pub struct OptionError {
    /// The option, e.g. `--budget`.
    pub option: String,
    /// The value given.
    pub value: String,
    /// What a valid value is.
    pub rule: String,
}

/// The tick rates the loop is built and tested for, Hz.
pub const MIN_RATE_HZ: f64 = 100.0;
/// The JR3's 8 kHz.
pub const MAX_RATE_HZ: f64 = 8000.0;

/// Checks a tick rate option: finite, within [`MIN_RATE_HZ`] … [`MAX_RATE_HZ`].
pub fn check_rate(option: &str, hz: f64) -> Result<f64, OptionError> {
    if hz.is_finite() && (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&hz) {
        Ok(hz)
    } else {
        Err(OptionError {
            option: option.into(),
            value: format!("{hz}"),
            rule: format!("must be within {MIN_RATE_HZ} … {MAX_RATE_HZ} Hz"),
        })
    }
}

/// A per-tick work budget: a fraction of the plant's period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    fraction: f64,
}

impl Budget {
    /// The default: half a period (the recogniser reads half a period after a state was
    /// due, and must be done before the next read; the controller shares a CPU with the
    /// plant).
    pub const DEFAULT_FRACTION: f64 = 0.5;

    /// A budget of `fraction` of the period; `option` names the flag in the error. Valid:
    /// finite, 0 < fraction ≤ 1.
    pub fn from_fraction(option: &str, fraction: f64) -> Result<Budget, OptionError> {
        if fraction.is_finite() && fraction > 0.0 && fraction <= 1.0 {
            Ok(Budget { fraction })
        } else {
            Err(OptionError {
                option: option.into(),
                value: format!("{fraction}"),
                rule: "must be a fraction of the period in (0, 1]".into(),
            })
        }
    }

    /// The fraction of the period.
    pub fn fraction(&self) -> f64 {
        self.fraction
    }

    /// The budget for a tick of `period` s, ns (a period that is not finite and positive
    /// gives 1 ms: a driver that leaves `period` 0 still gets a bound).
    pub fn ns(&self, period: f64) -> u64 {
        let period = if period.is_finite() && period > 0.0 {
            period.min(1.0)
        } else {
            1e-3
        };
        (period * self.fraction * 1e9) as u64
    }
}

impl Default for Budget {
    fn default() -> Budget {
        Budget {
            fraction: Budget::DEFAULT_FRACTION,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budgets_and_rates_outside_their_range_are_refused_naming_the_option() {
        for bad in [0.0, -0.1, 1.5, f64::NAN, f64::INFINITY] {
            let e = Budget::from_fraction("--budget", bad).unwrap_err();
            assert_eq!(e.option, "--budget");
            assert!(e.to_string().contains("(0, 1]"), "{e}");
        }
        assert_eq!(
            Budget::from_fraction("--budget", 1.0).unwrap().ns(0.000125),
            125_000
        );
        assert_eq!(Budget::default().ns(0.0), 500_000);
        for bad in [99.0, 8001.0, f64::NAN, -1000.0] {
            let e = check_rate("--rate", bad).unwrap_err();
            assert!(e.to_string().starts_with("--rate "), "{e}");
            assert!(e.to_string().contains("100 … 8000 Hz"), "{e}");
        }
        assert_eq!(check_rate("--rate", 100.0), Ok(100.0));
        assert_eq!(check_rate("--rate", 8000.0), Ok(8000.0));
    }
}
