//! How the plant paces the loop: [`ClockMode`], the one choice every process of a run
//! agrees on (the plant steps by it; the controller and recogniser follow the plant).

/// How the plant paces the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum ClockMode {
    /// The plant steps when the tick's command and intent arrived: no deadline, as fast
    /// as the three can go; no budget is enforced, nothing is deferred, the run repeats
    /// bit for bit.
    Lockstep,
    /// Wall clock: the plant keeps absolute deadlines; every process keeps its budget (a
    /// late peer misses its tick).
    Realtime,
}

/// A clock mode name that is neither `lockstep` nor `realtime`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("clock mode {0:?} is unknown (lockstep or realtime)")]
pub struct UnknownClockMode(pub String);

impl ClockMode {
    /// `lockstep` or `realtime`.
    pub fn name(self) -> &'static str {
        match self {
            ClockMode::Lockstep => "lockstep",
            ClockMode::Realtime => "realtime",
        }
    }

    /// Whether this is [`ClockMode::Lockstep`].
    pub fn is_lockstep(self) -> bool {
        self == ClockMode::Lockstep
    }
}

impl core::fmt::Display for ClockMode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for ClockMode {
    type Err = UnknownClockMode;
    fn from_str(s: &str) -> Result<ClockMode, UnknownClockMode> {
        match s {
            "lockstep" => Ok(ClockMode::Lockstep),
            "realtime" => Ok(ClockMode::Realtime),
            other => Err(UnknownClockMode(other.to_string())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_ones_are_refused() {
        for mode in [ClockMode::Lockstep, ClockMode::Realtime] {
            assert_eq!(mode.name().parse::<ClockMode>(), Ok(mode));
            assert_eq!(mode.to_string(), mode.name());
        }
        let err = "wallclock".parse::<ClockMode>().unwrap_err();
        assert_eq!(
            err.to_string(),
            "clock mode \"wallclock\" is unknown (lockstep or realtime)"
        );
    }
}
