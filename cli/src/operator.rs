//! The simulated operator's flags, defined once: `plant-sim run` and `synth` read them,
//! `controller demo` takes the same ones and passes them on ([`OperatorFlags::plant_args`]).

use clap::{Args, ValueEnum};

/// Who pushes the tool.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OperatorModelName {
    /// The scripted operator (the paper's rule, leading the measured tool): what the loop
    /// is built and its recogniser trained for.
    Scripted,
    /// A second operator built differently, for tests only: stop-and-go minimum-jerk
    /// sub-tasks, a stiffer hand, wander and tremor (docs/LOOP.md, "A second operator").
    MinJerk,
}

impl OperatorModelName {
    /// The flag's value (`scripted`, `min-jerk`).
    pub fn name(self) -> &'static str {
        match self {
            OperatorModelName::Scripted => "scripted",
            OperatorModelName::MinJerk => "min-jerk",
        }
    }
}

/// Which operator, and the second one's speed (`plant-sim synth --operator hand` takes
/// these; the demonstrations' operator).
#[derive(Debug, Clone, Copy, PartialEq, Args)]
pub struct OperatorModelFlags {
    /// Test only: who pushes the tool — `scripted` or `min-jerk`, a second operator built
    /// differently (it performs the script's order, not its deviations; docs/LOOP.md, "A
    /// second operator").
    #[arg(long, value_enum, default_value = "scripted")]
    pub operator_model: OperatorModelName,
    /// The min-jerk operator's mean speed along each sub-task, m/s.
    #[arg(long, default_value_t = 0.03)]
    pub min_jerk_speed: f64,
}

/// The operator of a loop run (`plant-sim run`; `controller demo` for its loop, while its
/// demonstrations keep the scripted operator's defaults).
#[derive(Debug, Clone, Copy, PartialEq, Args)]
pub struct OperatorFlags {
    #[command(flatten)]
    pub model: OperatorModelFlags,
    /// The scripted operator's lead δ, m: how far the hand leads the tool (its speed scales
    /// with it; robustness tests run 0.5–2× the default).
    #[arg(long, default_value_t = 0.01)]
    pub operator_step: f64,
    /// The scripted operator's noise κ.
    #[arg(long, default_value_t = 0.15)]
    pub operator_noise: f64,
    /// The scripted operator's look-ahead ξ, m [default: 2δ].
    #[arg(long)]
    pub operator_lookahead: Option<f64>,
    /// Pauses: every this many seconds the scripted hand lets go of the tool for 1 s
    /// (0: never).
    #[arg(long, default_value_t = 0.0)]
    pub pause_every: f64,
}

impl OperatorFlags {
    /// The same flags as arguments of `plant-sim run`.
    pub fn plant_args(&self) -> Vec<String> {
        let mut args = vec![
            "--operator-model".to_string(),
            self.model.operator_model.name().to_string(),
            "--min-jerk-speed".to_string(),
            self.model.min_jerk_speed.to_string(),
            "--operator-step".to_string(),
            self.operator_step.to_string(),
            "--operator-noise".to_string(),
            self.operator_noise.to_string(),
            "--pause-every".to_string(),
            self.pause_every.to_string(),
        ];
        if let Some(xi) = self.operator_lookahead {
            args.extend(["--operator-lookahead".to_string(), xi.to_string()]);
        }
        args
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        operator: OperatorFlags,
    }

    #[test]
    fn the_flags_passed_on_parse_back_to_the_same_flags() {
        for given in [
            vec![],
            vec!["--operator-model", "min-jerk", "--min-jerk-speed", "0.05"],
            vec![
                "--operator-step",
                "0.02",
                "--operator-lookahead",
                "0.02",
                "--pause-every",
                "7",
            ],
        ] {
            let first = Cli::parse_from(std::iter::once("x").chain(given.iter().copied())).operator;
            let again = Cli::parse_from(std::iter::once("x".to_string()).chain(first.plant_args()))
                .operator;
            assert_eq!(again, first, "{given:?}");
        }
    }
}
