//! The controller's parameters, their defaults, and their validation.
//!
//! Every number has a unit in its name's doc and a default chosen for the simulated
//! PowerCube arm of `shm_types::arm::ArmDescription::powercube` and a human operator
//! pushing with a few newtons. The defaults are listed in docs/CONTROLLER.md.

use serde::{Deserialize, Serialize};

/// How much the virtual fixture assists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AssistMode {
    /// No fixture: plain admittance (c_τ = 1).
    Off,
    /// A fixed fixture stiffness (c_τ = [`FixtureConfig::hard_c_tau`]) along the trained path;
    /// the sub-task is the path segment the tool is on (geometry, no recogniser).
    Hard,
    /// c_τ from the recogniser's probability that the operator is in the fixture's sub-task,
    /// fading to `Off` as the newest intent ages; the sub-task is the most probable one.
    #[default]
    Adaptive,
}

impl AssistMode {
    /// The mode's name as the command line and the config file spell it.
    pub fn name(self) -> &'static str {
        match self {
            AssistMode::Off => "off",
            AssistMode::Hard => "hard",
            AssistMode::Adaptive => "adaptive",
        }
    }
}

/// A mode name that is not `off`, `hard` or `adaptive`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown assist mode {0:?} (expected off, hard or adaptive)")]
pub struct ParseAssistModeError(pub String);

impl std::str::FromStr for AssistMode {
    type Err = ParseAssistModeError;
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text {
            "off" => Ok(AssistMode::Off),
            "hard" => Ok(AssistMode::Hard),
            "adaptive" => Ok(AssistMode::Adaptive),
            other => Err(ParseAssistModeError(other.to_string())),
        }
    }
}

/// Admittance: wrench → tool twist.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdmittanceConfig {
    /// Translational compliance c, (m/s)/N.
    pub translational_compliance: f64,
    /// Rotational compliance, (rad/s)/(N·m).
    pub rotational_compliance: f64,
    /// Force deadband, N: the force's magnitude is reduced by this much (never below 0).
    pub force_deadband: f64,
    /// Torque deadband, N·m, applied the same way.
    pub torque_deadband: f64,
    /// Cut-off of the first-order low-pass on the wrench, Hz.
    pub low_pass_cutoff_hz: f64,
    /// Largest commanded tool speed, m/s (the linear twist is scaled down to it).
    pub max_linear_speed: f64,
    /// Largest commanded tool angular speed, rad/s.
    pub max_angular_speed: f64,
}

impl Default for AdmittanceConfig {
    fn default() -> Self {
        AdmittanceConfig {
            translational_compliance: 0.01,
            rotational_compliance: 0.1,
            force_deadband: 0.5,
            torque_deadband: 0.05,
            low_pass_cutoff_hz: 10.0,
            max_linear_speed: 0.25,
            max_angular_speed: 0.5,
        }
    }
}

/// The virtual fixture along the task path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FixtureConfig {
    /// The assist mode.
    pub mode: AssistMode,
    /// c_τ of the `hard` mode, in [0, 1].
    pub hard_c_tau: f64,
    /// Gain k_e of the correction towards the path, 1/m: D = t + k_e·e.
    pub error_gain: f64,
    /// k_e of a sub-task's fixture just after the switch to it, 1/m, falling linearly to
    /// `error_gain` over `switch_capture_time`: a switch usually finds the tool off the new
    /// primitive (the operator cut the corner while the recogniser caught up), and at the
    /// path's k_e the return takes about 1/(k_e·v) ≈ 1 s.
    pub switch_error_gain: f64,
    /// Time over which `switch_error_gain` falls back to `error_gain`, s.
    pub switch_capture_time: f64,
    /// c_τ of the adaptive fixture when the recogniser is sure (p ≥ `p_sure`), in [0, 1].
    pub c_tau_sure: f64,
    /// c_τ of the adaptive fixture when it is unsure (p ≤ `p_unsure`), in [0, 1].
    pub c_tau_unsure: f64,
    /// Probability at or below which the adaptive fixture is at `c_tau_unsure`.
    pub p_unsure: f64,
    /// Probability at or above which the adaptive fixture is at `c_tau_sure`.
    pub p_sure: f64,
    /// Intent age up to which the adaptive fixture has its full effect, s — at least
    /// `fade_start_periods` tick periods (see [`FixtureConfig::at_period`]).
    pub fade_start_age: f64,
    /// Intent age from which the adaptive fixture has no effect (c_τ = 1), s — at least
    /// `fade_end_periods` tick periods.
    pub fade_end_age: f64,
    /// The fade's start in tick periods: the fade starts at max(`fade_start_age`,
    /// `fade_start_periods` · period). The recogniser answers once per tick, so an intent
    /// is at least one period old when a command uses it; an age fade fixed in seconds
    /// would, at 100 Hz (10 ms), find every intent already past 8 ms and the fixture off.
    pub fade_start_periods: f64,
    /// The fade's end in tick periods: the fixture is gone at max(`fade_end_age`,
    /// `fade_end_periods` · period).
    pub fade_end_periods: f64,
    /// Distance from the path up to which the fixture has its full effect, m.
    pub capture_distance: f64,
    /// Distance from the path beyond which the fixture has no effect, m.
    pub release_distance: f64,
    /// Adaptive mode: how far past either end of its primitive a sub-task's fixture fades
    /// out, m (its effect falls linearly from the end to this distance beyond it). A
    /// sub-task's fixture must not hold the operator at its end: there the operator goes on
    /// to the next sub-task, and the recogniser can only see that once the tool moves.
    pub end_release: f64,
    /// Adaptive mode: share |⟨D⟩f|/|f| of the operator's force across the fixture (low-
    /// passed) at which the fixture starts to soften: the operator is deviating.
    pub deviation_start: f64,
    /// Share of the force across the fixture at which the adaptive fixture is gone.
    pub deviation_full: f64,
    /// Time constant of the low-pass on that share, s.
    pub deviation_time_constant: f64,
    /// Time over which the fixture blends from one sub-task's primitive to the next, s.
    pub switch_time: f64,
    /// Fastest change of the probability-driven stiffness, 1/s (removes steps when the
    /// recogniser's probability jumps; the age fade is not slowed by it).
    pub c_tau_rate: f64,
    /// Half-width of the arc-length window searched around the previous closest point, m.
    pub search_window: f64,
    /// Polyline step for parry3d's closest-point search, m.
    pub polyline_step: f64,
}

impl Default for FixtureConfig {
    fn default() -> Self {
        FixtureConfig {
            mode: AssistMode::Adaptive,
            hard_c_tau: 0.1,
            // At the loop's ≈ 1.6 cm/s the tool returns to the path with a time constant
            // 1/(k_e·v) ≈ 1 s; 20 /m took 3 s and left half of the adaptive fixture's
            // error; much stiffer, a fixture still on the previous sub-task bends the
            // operator's motion enough to slow the recogniser (loop runs, seeds 1–6).
            error_gain: 60.0,
            switch_error_gain: 180.0,
            switch_capture_time: 1.0,
            c_tau_sure: 0.1,
            c_tau_unsure: 1.0,
            p_unsure: 0.5,
            p_sure: 0.9,
            // The loop's recogniser answers every tick (1 ms); issue 7 wants the fixture
            // gone within 10 ms of the recogniser's death.
            fade_start_age: 0.003,
            fade_end_age: 0.008,
            // The same ages in periods at 1 kHz: below 1 kHz the fade keeps its shape in
            // intents (full effect with two intents lost, none after seven); above, it
            // keeps its 3 / 8 ms, so the fixture is still gone within 10 ms of the
            // recogniser's death.
            fade_start_periods: 3.0,
            fade_end_periods: 8.0,
            capture_distance: 0.05,
            release_distance: 0.10,
            end_release: 0.002,
            // The scripted operator's hand wanders ±20–30° about the path while following
            // (its noise and lookahead); a turn into the next sub-task or off the path
            // pushes at 45–90°.
            deviation_start: 0.6,
            deviation_full: 0.9,
            deviation_time_constant: 0.3,
            switch_time: 0.1,
            c_tau_rate: 10.0,
            search_window: 0.05,
            polyline_step: 0.005,
        }
    }
}

/// A parameter that cannot work at the loop's tick rate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "controller parameter {field} = {value} cannot work at {rate_hz} Hz (period {period_ms} ms): {why}",
    rate_hz = 1.0 / self.period,
    period_ms = self.period * 1e3
)]
pub struct RateError {
    /// Dotted name of the parameter, e.g. `fixture.fade_end_age`.
    pub field: &'static str,
    /// Its value (for a fade age: the effective one at this period), in its unit.
    pub value: f64,
    /// The tick period, s.
    pub period: f64,
    /// Why, and what to change.
    pub why: &'static str,
}

impl FixtureConfig {
    /// The intent-age fade's start at tick period `period` (s):
    /// max(`fade_start_age`, `fade_start_periods` · period).
    pub fn fade_start_at(&self, period: f64) -> f64 {
        self.fade_start_age.max(self.fade_start_periods * period)
    }

    /// The fade's end at tick period `period` (s):
    /// max(`fade_end_age`, `fade_end_periods` · period).
    pub fn fade_end_at(&self, period: f64) -> f64 {
        self.fade_end_age.max(self.fade_end_periods * period)
    }

    /// This configuration as it acts at tick period `period` (s): the fade ages replaced
    /// by their effective values ([`Self::fade_start_at`], [`Self::fade_end_at`]), or the
    /// reason why it cannot work at that rate. Every other time constant of the fixture
    /// (switch blend and capture, deviation low-pass, stiffness rate) is in seconds and
    /// integrated with the measured tick, so it works at any rate.
    pub fn at_period(&self, period: f64) -> Result<FixtureConfig, RateError> {
        let refuse = |field, value, why| RateError {
            field,
            value,
            period,
            why,
        };
        if !(period.is_finite() && period > 0.0) {
            return Err(refuse(
                "nominal_period",
                period,
                "the tick period must be finite and > 0",
            ));
        }
        let (start, end) = (self.fade_start_at(period), self.fade_end_at(period));
        if start < period {
            // In lockstep every intent is exactly one period old, in realtime a little more.
            return Err(refuse(
                "fixture.fade_start_age",
                start,
                "an intent is at least one tick period old when a command uses it, so the \
                 adaptive fixture would never act fully; raise fixture.fade_start_periods to \
                 ≥ 1 (default 3) or fixture.fade_start_age to ≥ one period",
            ));
        }
        if end <= start {
            return Err(refuse(
                "fixture.fade_end_age",
                end,
                "the fade's end, max(fade_end_age, fade_end_periods · period), must be above \
                 its start, max(fade_start_age, fade_start_periods · period)",
            ));
        }
        Ok(FixtureConfig {
            fade_start_age: start,
            fade_end_age: end,
            ..*self
        })
    }
}

/// The keep-out around the task's obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KeepOutConfig {
    /// Distance from the obstacle's surface where the approach speed starts being reduced, m.
    pub margin: f64,
    /// Distance from the surface at which the approach speed is zero, m.
    pub contact_distance: f64,
}

impl Default for KeepOutConfig {
    fn default() -> Self {
        // The object3d path keeps 4 cm from its sphere: a 3 cm margin leaves the path
        // itself untouched and acts only when the tool strays towards the object.
        KeepOutConfig {
            margin: 0.03,
            contact_distance: 0.01,
        }
    }
}

/// Damped least squares from tool twist to joint velocities (position first, orientation
/// in its null space; see [`crate::ik`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkConfig {
    /// Largest damping λ₁ of the position task, m (reached at a position singularity).
    pub position_max_damping: f64,
    /// Smallest singular value of the position Jacobian below which it is damped, m/rad.
    pub position_singular_threshold: f64,
    /// Largest damping λ₂ of the orientation task (KTH's PowerCube arm used λ ≈ 0.3).
    pub orientation_max_damping: f64,
    /// Smallest singular value of the orientation Jacobian in the position task's null
    /// space below which it is damped.
    pub orientation_singular_threshold: f64,
    /// Distance to a joint limit inside which a joint heading for it is scaled down, rad.
    pub joint_limit_margin: f64,
    /// A joint this close to a limit (or beyond it) is locked while it heads that way, rad.
    pub joint_lock_distance: f64,
    /// Fraction of each joint's maximum velocity that the command may use (uniform scaling).
    pub velocity_fraction: f64,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            position_max_damping: 0.05,
            position_singular_threshold: 0.05,
            orientation_max_damping: 0.3,
            orientation_singular_threshold: 0.3,
            joint_limit_margin: 0.2,
            joint_lock_distance: 0.01,
            velocity_fraction: 0.95,
        }
    }
}

/// What makes a tick unsafe.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// A force magnitude above this counts as saturated, N.
    pub max_force: f64,
    /// A torque magnitude above this counts as saturated, N·m.
    pub max_torque: f64,
    /// Sensor data older than this is stale, s.
    pub max_sensor_age: f64,
    /// Joint status bits that mean the joint cannot follow a command (see
    /// [`crate::joint_status`]).
    pub halted_status_mask: u32,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            // Below the JR3's full scale (100, 100, 200 N; 5 N·m): a human push is a few N.
            max_force: 90.0,
            max_torque: 4.5,
            // Two ticks at 1 kHz plus margin.
            max_sensor_age: 0.005,
            halted_status_mask: crate::joint_status::HALTED
                | crate::joint_status::ERROR
                | crate::joint_status::BEYOND_LIMIT,
        }
    }
}

/// All the controller's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Tick period assumed for the first tick (before two time stamps exist), s.
    pub nominal_period: f64,
    /// Admittance.
    pub admittance: AdmittanceConfig,
    /// Virtual fixture.
    pub fixture: FixtureConfig,
    /// Keep-out.
    pub keep_out: KeepOutConfig,
    /// Damped least squares.
    pub ik: IkConfig,
    /// Safety.
    pub safety: SafetyConfig,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            nominal_period: 0.001,
            admittance: AdmittanceConfig::default(),
            fixture: FixtureConfig::default(),
            keep_out: KeepOutConfig::default(),
            ik: IkConfig::default(),
            safety: SafetyConfig::default(),
        }
    }
}

impl ControllerConfig {
    /// The defaults with another assist mode.
    pub fn with_mode(mode: AssistMode) -> Self {
        let mut c = ControllerConfig::default();
        c.fixture.mode = mode;
        c
    }
}

impl ControllerConfig {
    /// This configuration as it acts at tick period `period` (s): `nominal_period` set to
    /// it and the fixture's fade ages resolved ([`FixtureConfig::at_period`]); or why it
    /// cannot work at that rate. Checked before a loop starts (`controller demo`) and for
    /// each plant session (`controller run`, which learns the period from the state).
    pub fn at_period(&self, period: f64) -> Result<ControllerConfig, RateError> {
        Ok(ControllerConfig {
            nominal_period: period,
            fixture: self.fixture.at_period(period)?,
            ..*self
        })
    }
}

/// What is wrong with a [`ControllerConfig`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("controller parameter {field} = {value}: {why}")]
pub struct ConfigError {
    /// Dotted name of the parameter, e.g. `fixture.hard_c_tau`.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub why: &'static str,
}

impl ControllerConfig {
    /// Checks every parameter; the first wrong one is named in the error.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |field, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ConfigError {
                    field,
                    value,
                    why: "must be finite and > 0",
                })
            }
        };
        let non_negative = |field, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError {
                    field,
                    value,
                    why: "must be finite and ≥ 0",
                })
            }
        };
        let unit = |field, value: f64| {
            if (0.0..=1.0).contains(&value) {
                Ok(())
            } else {
                Err(ConfigError {
                    field,
                    value,
                    why: "must be in [0, 1]",
                })
            }
        };
        let ordered = |field, low: f64, high: f64, why| {
            if low < high {
                Ok(())
            } else {
                Err(ConfigError {
                    field,
                    value: high,
                    why,
                })
            }
        };
        positive("nominal_period", self.nominal_period)?;
        let a = &self.admittance;
        positive(
            "admittance.translational_compliance",
            a.translational_compliance,
        )?;
        positive("admittance.rotational_compliance", a.rotational_compliance)?;
        non_negative("admittance.force_deadband", a.force_deadband)?;
        non_negative("admittance.torque_deadband", a.torque_deadband)?;
        positive("admittance.low_pass_cutoff_hz", a.low_pass_cutoff_hz)?;
        positive("admittance.max_linear_speed", a.max_linear_speed)?;
        positive("admittance.max_angular_speed", a.max_angular_speed)?;
        let f = &self.fixture;
        unit("fixture.hard_c_tau", f.hard_c_tau)?;
        non_negative("fixture.error_gain", f.error_gain)?;
        unit("fixture.c_tau_sure", f.c_tau_sure)?;
        unit("fixture.c_tau_unsure", f.c_tau_unsure)?;
        unit("fixture.p_unsure", f.p_unsure)?;
        unit("fixture.p_sure", f.p_sure)?;
        ordered(
            "fixture.p_sure",
            f.p_unsure,
            f.p_sure,
            "must be above fixture.p_unsure",
        )?;
        if f.c_tau_sure > f.c_tau_unsure {
            return Err(ConfigError {
                field: "fixture.c_tau_sure",
                value: f.c_tau_sure,
                why: "must not exceed fixture.c_tau_unsure (sure means stiffer)",
            });
        }
        non_negative("fixture.end_release", f.end_release)?;
        unit("fixture.deviation_start", f.deviation_start)?;
        unit("fixture.deviation_full", f.deviation_full)?;
        ordered(
            "fixture.deviation_full",
            f.deviation_start,
            f.deviation_full,
            "must be above fixture.deviation_start",
        )?;
        non_negative("fixture.deviation_time_constant", f.deviation_time_constant)?;
        non_negative("fixture.fade_start_age", f.fade_start_age)?;
        ordered(
            "fixture.fade_end_age",
            f.fade_start_age,
            f.fade_end_age,
            "must be above fixture.fade_start_age",
        )?;
        non_negative("fixture.fade_start_periods", f.fade_start_periods)?;
        non_negative("fixture.fade_end_periods", f.fade_end_periods)?;
        if f.fade_end_periods > 0.0 {
            ordered(
                "fixture.fade_end_periods",
                f.fade_start_periods,
                f.fade_end_periods,
                "must be above fixture.fade_start_periods (or 0: no period rule)",
            )?;
        }
        non_negative("fixture.capture_distance", f.capture_distance)?;
        ordered(
            "fixture.release_distance",
            f.capture_distance,
            f.release_distance,
            "must be above fixture.capture_distance",
        )?;
        non_negative("fixture.switch_time", f.switch_time)?;
        non_negative("fixture.switch_error_gain", f.switch_error_gain)?;
        non_negative("fixture.switch_capture_time", f.switch_capture_time)?;
        positive("fixture.c_tau_rate", f.c_tau_rate)?;
        positive("fixture.search_window", f.search_window)?;
        positive("fixture.polyline_step", f.polyline_step)?;
        let k = &self.keep_out;
        non_negative("keep_out.contact_distance", k.contact_distance)?;
        ordered(
            "keep_out.margin",
            k.contact_distance,
            k.margin,
            "must be above keep_out.contact_distance",
        )?;
        let i = &self.ik;
        non_negative("ik.position_max_damping", i.position_max_damping)?;
        positive(
            "ik.position_singular_threshold",
            i.position_singular_threshold,
        )?;
        non_negative("ik.orientation_max_damping", i.orientation_max_damping)?;
        positive(
            "ik.orientation_singular_threshold",
            i.orientation_singular_threshold,
        )?;
        non_negative("ik.joint_lock_distance", i.joint_lock_distance)?;
        ordered(
            "ik.joint_limit_margin",
            i.joint_lock_distance,
            i.joint_limit_margin,
            "must be above ik.joint_lock_distance",
        )?;
        if !(i.velocity_fraction > 0.0 && i.velocity_fraction <= 1.0) {
            return Err(ConfigError {
                field: "ik.velocity_fraction",
                value: i.velocity_fraction,
                why: "must be in (0, 1]",
            });
        }
        let s = &self.safety;
        positive("safety.max_force", s.max_force)?;
        positive("safety.max_torque", s.max_torque)?;
        positive("safety.max_sensor_age", s.max_sensor_age)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        let c = ControllerConfig::with_mode(AssistMode::Hard);
        c.validate().unwrap();
        let mut bad = c;
        bad.fixture.hard_c_tau = 1.5;
        assert_eq!(bad.validate().unwrap_err().field, "fixture.hard_c_tau");
        let mut bad = c;
        bad.admittance.translational_compliance = f64::NAN;
        let err = bad.validate().unwrap_err();
        assert_eq!(err.field, "admittance.translational_compliance");
        assert!(err.to_string().contains("finite"));
        let mut bad = c;
        bad.keep_out.margin = 0.005;
        assert_eq!(bad.validate().unwrap_err().field, "keep_out.margin");
    }

    #[test]
    fn the_default_fade_works_at_every_rate_and_keeps_its_shape_in_periods() {
        let c = FixtureConfig::default();
        for rate in [100.0, 125.0, 250.0, 333.0, 500.0, 1000.0, 2000.0, 8000.0] {
            let period = 1.0 / rate;
            let r = c.at_period(period).unwrap();
            // Full effect for an intent one period old (lockstep) and two lost ones.
            assert!(r.fade_start_age >= 3.0 * period - 1e-15, "{rate} Hz");
            assert!(r.fade_end_age > r.fade_start_age);
            // Never slower than 8 periods, never faster than 3 / 8 ms.
            assert!(r.fade_end_age <= (8.0 * period).max(0.008) + 1e-15);
            assert!(r.fade_start_age >= 0.003 && r.fade_end_age >= 0.008);
        }
        let r100 = c.at_period(0.01).unwrap();
        assert_eq!((r100.fade_start_age, r100.fade_end_age), (0.03, 0.08));
        let r1k = c.at_period(0.001).unwrap();
        assert_eq!((r1k.fade_start_age, r1k.fade_end_age), (0.003, 0.008));
        let r8k = c.at_period(1.0 / 8000.0).unwrap();
        assert_eq!((r8k.fade_start_age, r8k.fade_end_age), (0.003, 0.008));
    }

    #[test]
    fn a_fade_that_cannot_work_at_the_rate_is_refused_with_the_reason() {
        // Seconds only (the old rule): fine at 1 kHz, never acting at 100 Hz.
        let mut c = ControllerConfig::default();
        c.fixture.fade_start_periods = 0.0;
        c.fixture.fade_end_periods = 0.0;
        c.validate().unwrap();
        c.at_period(0.001).unwrap();
        let err = c.at_period(0.01).unwrap_err();
        assert_eq!(err.field, "fixture.fade_start_age");
        let text = err.to_string();
        assert!(
            text.contains("100 Hz") && text.contains("one tick period"),
            "{text}"
        );
        // An end that falls below the start at a long period.
        let mut c = FixtureConfig::default();
        c.fade_start_periods = 4.0;
        c.fade_end_periods = 0.0;
        c.fade_end_age = 0.01;
        assert_eq!(c.at_period(0.001).unwrap().fade_end_age, 0.01);
        assert_eq!(
            c.at_period(0.005).unwrap_err().field,
            "fixture.fade_end_age"
        );
        assert!(c.at_period(f64::NAN).is_err());
        assert!(c.at_period(0.0).is_err());
        // The period counts must be ordered and finite.
        let mut c = ControllerConfig::default();
        c.fixture.fade_end_periods = 2.0;
        assert_eq!(c.validate().unwrap_err().field, "fixture.fade_end_periods");
        c.fixture.fade_end_periods = f64::INFINITY;
        assert_eq!(c.validate().unwrap_err().field, "fixture.fade_end_periods");
    }

    #[test]
    fn assist_modes_parse_by_name() {
        for mode in [AssistMode::Off, AssistMode::Hard, AssistMode::Adaptive] {
            assert_eq!(mode.name().parse::<AssistMode>(), Ok(mode));
        }
        assert!("stiff"
            .parse::<AssistMode>()
            .unwrap_err()
            .to_string()
            .contains("stiff"));
    }

    #[test]
    fn config_reads_from_partial_json() {
        let c: ControllerConfig = serde_json::from_str(
            r#"{"nominal_period": 0.002, "fixture": {"mode": "hard", "hard_c_tau": 0.0}}"#,
        )
        .unwrap();
        assert_eq!(c.fixture.mode, AssistMode::Hard);
        assert_eq!(c.fixture.hard_c_tau, 0.0);
        assert_eq!(c.fixture.error_gain, FixtureConfig::default().error_gain);
        assert_eq!(c.nominal_period, 0.002);
        assert_eq!(c.admittance, AdmittanceConfig::default());
        assert!(serde_json::from_str::<ControllerConfig>(r#"{"nominal_perod": 1}"#).is_err());
    }
}
