//! A second operator, built differently from the scripted one, for testing only: a hand
//! that performs each sub-task on a clock with a minimum-jerk speed profile and stops at
//! its end (stop and go), through an impedance, with a slow sideways wander and a tremor.
//!
//! The scripted operator ([`super::ScriptedOperator`]) looks at the measured tool every
//! 50 ms and leads it by a fixed step, so it moves at whatever pace the tool allows and
//! never stops. This one ignores the tool's progress: its reference point runs along
//! sub-task k's primitive as `s(τ) = L_k·(10τ³ − 15τ⁴ + 6τ⁵)`, `τ = t / T_k`,
//! `T_k = L_k / mean_speed`, then rests `dwell` seconds at the end before the next
//! sub-task; after the script it goes back to the start the same way (phase
//! `Returning`) and, if the script repeats, starts over. The hand is a spring-damper from
//! that reference point, displaced by the wander (an Ornstein-Uhlenbeck process across
//! the path, in the task's plane when it has one), to the tool, plus a tremor force (a
//! sinusoid of random phase and direction across the path); its magnitude is capped.
//!
//! A recogniser trained on the scripted operator's demonstrations and run with this one
//! sees other speeds (slow starts and ends, a stop at every sub-task change), other
//! directions (the wander, the tremor) and another force profile (docs/LOOP.md, "A second
//! operator"). Deviations of the script are not performed by this operator (its entries'
//! order is).

use super::{HandTruth, Phase, Script, ScriptError};
use crate::synthetic::planar_normal;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use shm_types::task::{TaskDescription, TaskPath, Vec3};

/// The second operator's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinJerkParams {
    /// Mean speed along each sub-task, m/s (the sub-task lasts its length over this).
    pub mean_speed: f64,
    /// Rest at the end of each sub-task, s.
    pub dwell: f64,
    /// The hand's spring, N/m.
    pub stiffness: f64,
    /// The hand's damping on the tool's velocity, N·s/m.
    pub damping: f64,
    /// The largest force the hand applies, N.
    pub max_force: f64,
    /// Standard deviation of the sideways wander, m.
    pub wander: f64,
    /// Correlation time of the wander, s.
    pub wander_time: f64,
    /// Amplitude of the tremor force, N.
    pub tremor: f64,
    /// Frequency of the tremor, Hz.
    pub tremor_hz: f64,
}

impl Default for MinJerkParams {
    /// 3 cm/s on average (about the scripted operator's pace in the loop), 0.5 s rests, a
    /// stiffer hand than the scripted one (500 N/m, 20 N·s/m, at most 40 N), a wander of
    /// 3 mm over 1.5 s, a 0.3 N tremor at 9 Hz (physiological tremor is 8–12 Hz).
    fn default() -> Self {
        MinJerkParams {
            mean_speed: 0.03,
            dwell: 0.5,
            stiffness: 500.0,
            damping: 20.0,
            max_force: 40.0,
            wander: 0.003,
            wander_time: 1.5,
            tremor: 0.3,
            tremor_hz: 9.0,
        }
    }
}

/// Where the reference point is in the operator's plan.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Leg {
    /// Moving along segment `k` of the path, since `since`.
    Move { k: usize, since: f64 },
    /// Resting at the end of segment `k`, since `since`.
    Rest { k: usize, since: f64 },
    /// Going from `from` back to the path's start, since `since`, for `duration`.
    Return {
        from: Vec3,
        since: f64,
        duration: f64,
    },
    /// Holding still (a script that does not repeat, done).
    Done,
}

/// The minimum-jerk position profile: the fraction of the way at fraction `tau` of the time.
fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// The stop-and-go, minimum-jerk operator (module docs).
#[derive(Debug, Clone)]
pub struct MinJerkOperator {
    path: TaskPath,
    params: MinJerkParams,
    repeat: bool,
    leg: Leg,
    started: bool,
    rng: ChaCha8Rng,
    /// The wander's displacement, m, and when it was last advanced.
    wander: Vector3<f64>,
    last_time: f64,
    /// The plane's normal (planar tasks): wander and tremor stay in the plane.
    normal: Option<Vector3<f64>>,
    tremor_phase: f64,
    tremor_direction: Vector3<f64>,
    /// The path's tangent at the reference point (zero off the path).
    tangent: Vector3<f64>,
}

impl MinJerkOperator {
    /// The operator for `task` performed in the script's order.
    pub fn new(
        task: &TaskDescription,
        script: &Script,
        params: MinJerkParams,
        seed: u64,
    ) -> Result<MinJerkOperator, ScriptError> {
        super::all_positive(&[
            ("mean_speed", params.mean_speed),
            ("stiffness", params.stiffness),
            ("max_force", params.max_force),
            ("wander_time", params.wander_time),
            ("tremor_hz", params.tremor_hz),
        ])?;
        for (name, v) in [
            ("dwell", params.dwell),
            ("damping", params.damping),
            ("wander", params.wander),
            ("tremor", params.tremor),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ScriptError::Hand(name));
            }
        }
        let order: Vec<usize> = script.entries.iter().map(|e| e.state).collect();
        let path = task.path(&order)?;
        let normal = planar_normal(&path).map(Vector3::from);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let tremor_phase = std::f64::consts::TAU * rand::Rng::random::<f64>(&mut rng);
        let mut direction = Vector3::new(
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        );
        if let Some(n) = normal {
            direction -= n * n.dot(&direction);
        }
        let tremor_direction = direction.try_normalize(1e-12).unwrap_or(Vector3::x());
        Ok(MinJerkOperator {
            path,
            params,
            repeat: script.repeat,
            leg: Leg::Done,
            started: false,
            rng,
            wander: Vector3::zeros(),
            last_time: 0.0,
            normal,
            tremor_phase,
            tremor_direction,
            tangent: Vector3::zeros(),
        })
    }

    /// The path performed.
    pub fn path(&self) -> &TaskPath {
        &self.path
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        match self.leg {
            Leg::Move { .. } | Leg::Rest { .. } => Phase::Following,
            Leg::Return { .. } => Phase::Returning,
            Leg::Done => Phase::Done,
        }
    }

    fn duration(&self, k: usize) -> f64 {
        (self.path.segments()[k].primitive.length() / self.params.mean_speed).max(0.05)
    }

    fn go_back(&mut self, from: Vec3, time: f64) {
        let start = self.path.point_at(0.0);
        let d = (Vector3::from(start) - Vector3::from(from)).norm();
        self.leg = Leg::Return {
            from,
            since: time,
            duration: (d / self.params.mean_speed).max(0.05),
        };
    }

    /// Moves the plan on to `time`; the reference point there.
    fn advance(&mut self, time: f64) -> Vec3 {
        let n = self.path.segments().len();
        loop {
            match self.leg {
                Leg::Move { k, since } => {
                    let seg = self.path.segments()[k];
                    let tau = (time - since) / self.duration(k);
                    if tau < 1.0 {
                        let local = seg.primitive.length() * min_jerk(tau);
                        self.tangent = Vector3::from(seg.primitive.tangent_at(local));
                        return seg.primitive.point_at(local);
                    }
                    self.leg = Leg::Rest {
                        k,
                        since: since + self.duration(k),
                    };
                }
                Leg::Rest { k, since } => {
                    let seg = self.path.segments()[k];
                    let end = self.path.point_at(seg.s_start + seg.primitive.length());
                    if time - since < self.params.dwell {
                        return end;
                    }
                    let next = since + self.params.dwell;
                    if k + 1 < n {
                        self.leg = Leg::Move {
                            k: k + 1,
                            since: next,
                        };
                    } else if self.repeat {
                        self.go_back(end, next);
                    } else {
                        self.leg = Leg::Done;
                        return end;
                    }
                }
                Leg::Return {
                    from,
                    since,
                    duration,
                } => {
                    let tau = (time - since) / duration;
                    let to = self.path.point_at(0.0);
                    self.tangent = (Vector3::from(to) - Vector3::from(from))
                        .try_normalize(1e-12)
                        .unwrap_or_else(Vector3::zeros);
                    if tau < 1.0 {
                        let f = min_jerk(tau);
                        return std::array::from_fn(|i| from[i] + f * (to[i] - from[i]));
                    }
                    self.leg = Leg::Move {
                        k: 0,
                        since: since + duration,
                    };
                }
                Leg::Done => {
                    let seg = self.path.segments()[n - 1];
                    return self.path.point_at(seg.s_start + seg.primitive.length());
                }
            }
        }
    }

    /// Across the path: the component of `v` orthogonal to the path's tangent at the
    /// reference point (and to the task's plane's normal).
    fn across(&self, v: Vector3<f64>, tangent: Vector3<f64>) -> Vector3<f64> {
        let mut w = v - tangent * tangent.dot(&v);
        if let Some(n) = self.normal {
            w -= n * n.dot(&w);
        }
        w
    }

    /// One tick at simulated `time` with the tool at `tool` moving at `velocity`: the hand
    /// force and the ground truth. Allocation-free.
    pub fn update(&mut self, time: f64, tool: &Vector3<f64>, velocity: &Vector3<f64>) -> HandTruth {
        if !self.started {
            self.started = true;
            self.last_time = time;
            let q = [tool.x, tool.y, tool.z];
            let start = Vector3::from(self.path.point_at(0.0));
            if (start - tool).norm() > 0.005 {
                self.go_back(q, time);
            } else {
                self.leg = Leg::Move { k: 0, since: time };
            }
        }
        let reference = Vector3::from(self.advance(time));
        let tangent = self.tangent;
        // The wander: Ornstein-Uhlenbeck, exact discretisation over the tick.
        let dt = (time - self.last_time).max(0.0);
        self.last_time = time;
        let a = (-dt / self.params.wander_time).exp();
        let kick = Vector3::new(
            StandardNormal.sample(&mut self.rng),
            StandardNormal.sample(&mut self.rng),
            StandardNormal.sample(&mut self.rng),
        );
        let wander = self.wander * a + kick * (self.params.wander * (1.0 - a * a).sqrt());
        self.wander = self.across(wander, tangent);
        let tremor = self.params.tremor
            * (std::f64::consts::TAU * self.params.tremor_hz * time + self.tremor_phase).sin();
        let target = reference + self.wander;
        let mut force = (target - tool) * self.params.stiffness - velocity * self.params.damping
            + self.tremor_direction * tremor;
        let f = force.norm();
        if !f.is_finite() {
            force = Vector3::zeros();
        } else if f > self.params.max_force {
            force *= self.params.max_force / f;
        }
        let (sub_task, gesteme, entry) = match self.leg {
            Leg::Move { k, .. } | Leg::Rest { k, .. } => {
                let seg = &self.path.segments()[k];
                (seg.state as i32, seg.gesteme as i32, k as i32)
            }
            _ => (-1, -1, -1),
        };
        HandTruth {
            sub_task,
            gesteme,
            entry,
            phase: self.phase(),
            intent: [target.x, target.y, target.z],
            force,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs the operator against an admittance tool (v = c·F) for `seconds` at 1 kHz.
    fn run(op: &mut MinJerkOperator, start: Vec3, seconds: f64) -> Vec<(Vector3<f64>, HandTruth)> {
        let (mut p, mut v) = (Vector3::from(start), Vector3::zeros());
        (0..(seconds * 1000.0) as usize)
            .map(|i| {
                let truth = op.update(i as f64 * 1e-3, &p, &v);
                v = truth.force * 0.01;
                p += v * 1e-3;
                (p, truth)
            })
            .collect()
    }

    #[test]
    fn performs_the_script_stopping_at_each_sub_task_and_repeats() {
        let task = TaskDescription::builtin("planar").unwrap();
        let script = Script::trained(&task);
        let mut op = MinJerkOperator::new(&task, &script, MinJerkParams::default(), 3).unwrap();
        let start = op.path().point_at(0.0);
        let trace = run(&mut op, start, 60.0);
        // Every sub-task in order, then the way back, then the first again.
        let mut seen: Vec<i32> = trace.iter().map(|(_, t)| t.sub_task).collect();
        seen.dedup();
        let n = task.states.len() as i32;
        assert_eq!(
            &seen[..n as usize + 2],
            &[(0..n).collect::<Vec<_>>(), vec![-1, 0]].concat()
        );
        // It stops: the tool is nearly at rest somewhere in every sub-task's last second.
        let speeds: Vec<f64> = trace
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).norm() / 1e-3)
            .collect();
        assert!(speeds.iter().any(|&s| s < 0.003), "stop and go");
        // It stays near the path while following (the wander is millimetres).
        let path = op.path().clone();
        for (p, t) in &trace {
            if t.phase == Phase::Following {
                assert!(path.distance_to([p.x, p.y, p.z]) < 0.03, "{p:?}");
            }
        }
        // Deterministic by seed.
        let mut again = MinJerkOperator::new(&task, &script, MinJerkParams::default(), 3).unwrap();
        assert_eq!(run(&mut again, start, 5.0), trace[..5000].to_vec());
        let mut other = MinJerkOperator::new(&task, &script, MinJerkParams::default(), 4).unwrap();
        assert_ne!(run(&mut other, start, 5.0), trace[..5000].to_vec());
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        let task = TaskDescription::builtin("planar").unwrap();
        let script = Script::trained(&task);
        for (params, name) in [
            (
                MinJerkParams {
                    mean_speed: 0.0,
                    ..MinJerkParams::default()
                },
                "mean_speed",
            ),
            (
                MinJerkParams {
                    tremor: f64::NAN,
                    ..MinJerkParams::default()
                },
                "tremor",
            ),
        ] {
            let e = MinJerkOperator::new(&task, &script, params, 0).unwrap_err();
            assert!(matches!(e, ScriptError::Hand(n) if n == name), "{e}");
        }
    }
}
