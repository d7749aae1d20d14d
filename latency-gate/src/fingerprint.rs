//! Where a measurement was made: the machine fingerprint.
//!
//! Latency figures belong to a machine. A baseline carries the fingerprint of the machine
//! that measured it; a comparison on another fingerprint says which fields differ, and
//! then widens the thresholds or refuses (the caller's choice) rather than failing or
//! passing silently.

use serde::{Deserialize, Serialize};

/// The machine and the way the processes ran.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fingerprint {
    /// `model name` of /proc/cpuinfo.
    pub cpu_model: String,
    /// CPUs this process may use.
    pub cores: usize,
    /// The kernel release (`uname -r`).
    pub kernel: String,
    /// Whether the processes asked for SCHED_FIFO and mlockall (`--rt`).
    pub realtime_scheduling: bool,
    /// Where the processes ran (`--cpus`), or empty: not pinned.
    pub cpu_pinning: String,
}

impl Fingerprint {
    /// This machine's fingerprint, with the run's scheduling and pinning.
    pub fn of_this_machine(realtime_scheduling: bool, cpu_pinning: String) -> Fingerprint {
        let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|m| m.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .map(|k| k.trim().to_string())
            .unwrap_or_else(|_| "unknown".into());
        Fingerprint {
            cpu_model,
            cores: std::thread::available_parallelism().map_or(0, |n| n.get()),
            kernel,
            realtime_scheduling,
            cpu_pinning,
        }
    }

    /// The fields that differ from `other`, each as `field: ours vs theirs`; empty when the
    /// fingerprints match.
    pub fn differences(&self, other: &Fingerprint) -> Vec<String> {
        let mut d = Vec::new();
        let mut field = |name: &str, a: String, b: String| {
            if a != b {
                d.push(format!("{name}: {a:?} vs {b:?}"));
            }
        };
        field("cpu_model", self.cpu_model.clone(), other.cpu_model.clone());
        field("cores", self.cores.to_string(), other.cores.to_string());
        field("kernel", self.kernel.clone(), other.kernel.clone());
        field(
            "realtime_scheduling",
            self.realtime_scheduling.to_string(),
            other.realtime_scheduling.to_string(),
        );
        field(
            "cpu_pinning",
            self.cpu_pinning.clone(),
            other.cpu_pinning.clone(),
        );
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_name_each_field() {
        let a = Fingerprint {
            cpu_model: "Xeon".into(),
            cores: 2,
            kernel: "6.1".into(),
            realtime_scheduling: false,
            cpu_pinning: "1; 0".into(),
        };
        assert!(a.differences(&a).is_empty());
        let mut b = a.clone();
        b.kernel = "6.8".into();
        b.cores = 4;
        assert_eq!(
            a.differences(&b),
            vec!["cores: \"2\" vs \"4\"", "kernel: \"6.1\" vs \"6.8\""]
        );
        let here = Fingerprint::of_this_machine(true, String::new());
        assert!(here.cores >= 1 && !here.kernel.is_empty(), "{here:?}");
    }
}
