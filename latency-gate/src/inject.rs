//! `--inject STAGE:MICROS`: the test-only slowdown that shows the gate catches one.

/// Where the busy wait goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InjectStage {
    /// The controller's compute (`controller run --inject-busy-us`): `controller_compute`
    /// and, through it, `sensor_to_command`.
    ControllerCompute,
    /// The recogniser's compute (`recognizer run --inject-busy-us`): `recognizer_compute`.
    RecognizerCompute,
    /// The plant's publish, after the state's publication time is taken (`plant-sim run
    /// --inject-busy-us`): `sensor_to_command`.
    PlantPublish,
}

impl InjectStage {
    /// Every stage, with its name on the command line.
    pub const ALL: [(InjectStage, &'static str); 3] = [
        (InjectStage::ControllerCompute, "controller_compute"),
        (InjectStage::RecognizerCompute, "recognizer_compute"),
        (InjectStage::PlantPublish, "plant_publish"),
    ];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        InjectStage::ALL
            .iter()
            .find(|(s, _)| *s == self)
            .map_or("", |(_, n)| n)
    }
}

/// A busy wait of `micros` µs in every tick of `stage`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Injection {
    /// Where.
    pub stage: InjectStage,
    /// How long, µs (fractions allowed: a recogniser step takes about one).
    pub micros: f64,
}

impl Injection {
    /// How long, ns (what the processes' hidden `--inject-busy-ns` takes).
    pub fn nanos(&self) -> u64 {
        (self.micros * 1000.0).round() as u64
    }
}

/// Why `--inject` was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InjectError {
    /// Not STAGE:MICROS.
    #[error("--inject {0:?}: expected STAGE:MICROS (e.g. controller_compute:10)")]
    Shape(String),
    /// An unknown stage.
    #[error(
        "--inject: stage {0:?} is none of controller_compute, recognizer_compute, plant_publish"
    )]
    Stage(String),
    /// MICROS is not a number from 0.01 to 10 000.
    #[error("--inject: {0:?} µs is not a number from 0.01 to 10000")]
    Micros(String),
}

impl std::str::FromStr for Injection {
    type Err = InjectError;

    fn from_str(s: &str) -> Result<Injection, InjectError> {
        let (stage, micros) = s
            .split_once(':')
            .ok_or_else(|| InjectError::Shape(s.to_string()))?;
        let stage = InjectStage::ALL
            .iter()
            .find(|(_, n)| *n == stage)
            .map(|(st, _)| *st)
            .ok_or_else(|| InjectError::Stage(stage.to_string()))?;
        let micros = micros
            .parse::<f64>()
            .ok()
            .filter(|m| (0.01..=10_000.0).contains(m))
            .ok_or_else(|| InjectError::Micros(micros.to_string()))?;
        Ok(Injection { stage, micros })
    }
}

impl std::fmt::Display for Injection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.stage.name(), self.micros)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn injections_parse_and_bad_ones_say_why() {
        let i: Injection = "plant_publish:40".parse().unwrap();
        assert_eq!(
            i,
            Injection {
                stage: InjectStage::PlantPublish,
                micros: 40.0
            }
        );
        assert_eq!(i.to_string(), "plant_publish:40");
        let r: Injection = "recognizer_compute:1.1".parse().unwrap();
        assert_eq!(
            (r.nanos(), r.to_string().as_str()),
            (1100, "recognizer_compute:1.1")
        );
        assert_eq!(
            "x".parse::<Injection>(),
            Err(InjectError::Shape("x".into()))
        );
        assert_eq!(
            "planner:3".parse::<Injection>().unwrap_err().to_string(),
            "--inject: stage \"planner\" is none of controller_compute, recognizer_compute, plant_publish"
        );
        for bad in [
            "controller_compute:0",
            "controller_compute:-1",
            "controller_compute:NaN",
            "controller_compute:2e4",
        ] {
            assert!(
                matches!(bad.parse::<Injection>(), Err(InjectError::Micros(_))),
                "{bad}"
            );
        }
    }
}
