//! Where the loop's three processes run (`controller demo --cpus`, `controller latency
//! --cpus`): the one layout both the launcher and the benchmark's references use, so that
//! the references are timed on the CPUs the loop runs on.

/// `--cpus`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CpusArg {
    /// Realtime: the plant and the controller share the last CPU, the recogniser gets the
    /// others.
    Auto,
    /// No pinning.
    None,
}

impl CpusArg {
    /// The option's value (`auto`, `none`).
    pub fn name(self) -> &'static str {
        match self {
            CpusArg::Auto => "auto",
            CpusArg::None => "none",
        }
    }
}

/// The CPU lists (`--cpu`) for the plant and controller, and for the recogniser, or None
/// for no pinning.
///
/// Why together: the tick's critical path is plant → controller → plant, two wake-ups.
/// On the same CPU a wake-up is a context switch; across CPUs it is an inter-processor
/// interrupt, which on the 2-vCPU development VM cost 40–50 µs each way: with the two on
/// different CPUs the loop's median sensor-to-command was 104 µs at 1 kHz, on the same
/// CPU 26–28 µs, and at 8 kHz deadline misses fell from 15–18 % to 0.3–0.4 % of the ticks
/// (docs/LATENCY.md, "Earlier latency figures"). The recogniser, which must not delay that
/// path, goes elsewhere.
/// On a machine with isolated cores for each process one would rather pin each to its own
/// (`--cpu` of each process).
pub fn cpu_layout(cpus: CpusArg, realtime: bool) -> Option<(String, String)> {
    layout_on(&shm_types::rt::allowed_cpus(), cpus, realtime)
}

/// [`cpu_layout`] on the CPUs `allowed`.
fn layout_on(allowed: &[usize], cpus: CpusArg, realtime: bool) -> Option<(String, String)> {
    if cpus == CpusArg::None || !realtime || allowed.len() < 2 {
        return None;
    }
    let (last, others) = allowed.split_last()?;
    let list = |c: &[usize]| {
        c.iter()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    Some((last.to_string(), list(others)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_and_controller_share_the_last_cpu_in_realtime_only() {
        let l = |a: &[usize], c, r| layout_on(a, c, r);
        assert_eq!(
            l(&[0, 1], CpusArg::Auto, true),
            Some(("1".into(), "0".into()))
        );
        assert_eq!(
            l(&[0, 2, 3, 5], CpusArg::Auto, true),
            Some(("5".into(), "0,2,3".into()))
        );
        assert_eq!(l(&[0, 1], CpusArg::Auto, false), None, "lockstep");
        assert_eq!(l(&[0, 1], CpusArg::None, true), None);
        assert_eq!(l(&[3], CpusArg::Auto, true), None, "one CPU");
        assert_eq!(CpusArg::Auto.name(), "auto");
    }
}
