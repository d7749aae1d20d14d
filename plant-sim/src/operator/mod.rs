//! The scripted operator: a hand that pulls the tool along a task, by the paper's rule.
//!
//! The hand is a spring-damper between an **intent point** and the tool point:
//! `F = K·(intent − tool) − D·tool_velocity`, its magnitude capped at `max_force`. The
//! intent point moves by the synthetic operator's rule ([`crate::synthetic`]) driven by the
//! *measured* tool position: every `decision_period` the operator looks at where the tool
//! is, picks its target on the path farther than ξ ahead, and decides on a direction and a
//! step δ·(1 + 2κΓ); over the next period the intent point glides from where it was to
//! `tool + direction·step`. So the hand leads the tool by about δ, and the force it applies
//! (what the sensor feels, what the controller turns into motion) points where the operator
//! means to go.
//!
//! A [`Script`] is a sequence of sub-tasks (state indices of the task, in the trained order
//! or any other) laid out as one path. An entry may hold a [`Deviation`]: at a fraction of
//! its sub-task the operator leaves the path on purpose by an offset (for instance sideways
//! around an obstacle), travels parallel to it, and returns to the path at a later fraction.
//! When the script ends the operator brings the tool back to the start in a straight line
//! (phase `Returning`) and, if the script repeats, starts over. The same happens at start-up
//! when the tool is not at the path's start (the plant starts at the arm's home pose): the
//! approach is `Returning`, with no sub-task, so it is never mistaken for the first one.
//!
//! **The operator keeps its pace through a deviation.** While following, the hand leads the
//! tool by δ and the force is whatever that spring gives. During a deviation the operator
//! means to go round at the pace it had while following (the low-passed tool speed, see
//! [`PACE_TIME_CONSTANT`]): when the tool moves slower than that along the chosen
//! direction, the hand leads it farther (`extra lead`, growing with the speed deficit, up
//! to `max_lead`), so it pushes harder. A tool that follows freely keeps the pace with the
//! force it had; a tool held back by a stiff fixture gets pushed until it moves — a person
//! pushes harder against a fixture that does not let go, and that force is what the assist
//! comparison measures. The detour is taken corner by corner (out by the offset, along,
//! back onto the path): the operator heads for the next corner only once the tool is within
//! [`CORNER_TOLERANCE`] of this one, so a held-back tool is pushed all the way round
//! instead of the plan moving on without it.
//!
//! Ground truth per tick ([`HandTruth`]): the sub-task (state) and gesteme being performed,
//! the script entry, the phase (following, deviating, returning, done), the intent point and
//! the hand force.

use crate::synthetic::{OperatorParams, SyntheticOperator};
use nalgebra::Vector3;
use shm_types::task::{add, dot, norm, scale, sub, TaskDescription, TaskPath, Vec3};

/// The hand's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandParams {
    /// Spring from the intent point to the tool, N/m.
    pub stiffness: f64,
    /// Damping on the tool's velocity, N·s/m.
    pub damping: f64,
    /// The largest force the hand applies, N.
    pub max_force: f64,
    /// Time between the operator's decisions, s.
    pub decision_period: f64,
    /// During a deviation: the farthest the hand leads the tool beyond δ when the tool is
    /// slower than the operator's pace, m (module docs).
    pub max_lead: f64,
    /// Pauses, for robustness tests: every this many seconds the hand stops pushing for
    /// `pause_seconds` (it lets go of the tool: the spring's rest point is the tool), the
    /// script's sub-task unchanged; 0: never.
    pub pause_every: f64,
    /// How long a pause lasts, s (shorter than `pause_every`).
    pub pause_seconds: f64,
}

impl Default for HandParams {
    /// 300 N/m, 10 N·s/m, at most 40 N, a decision every 50 ms (20 Hz, about the rate of
    /// human visuo-motor corrections), a held-back hand leading by up to 8 cm more (≈ 27 N
    /// with the lead δ = 1 cm).
    fn default() -> Self {
        HandParams {
            stiffness: 300.0,
            damping: 10.0,
            max_force: 40.0,
            decision_period: 0.05,
            max_lead: 0.08,
            pause_every: 0.0,
            pause_seconds: 1.0,
        }
    }
}

/// Time constant of the operator's pace: the low-passed tool speed while following, s.
pub const PACE_TIME_CONSTANT: f64 = 1.0;

/// The slowest pace the operator keeps through a deviation, m/s (the tool may have been
/// nearly still when it began).
pub const MIN_PACE: f64 = 0.005;

/// How fast the extra lead grows with the speed deficit during a deviation: metres of lead
/// per metre the tool falls behind the pace (dimensionless).
pub const DEFICIT_GAIN: f64 = 5.0;

/// How near a detour's corner the tool must come before the operator heads for the next, m.
pub const CORNER_TOLERANCE: f64 = 0.005;

/// The longest the operator spends on one leg of a detour before heading for the next
/// corner anyway, s (a fixture that never lets go must not stop the script).
pub const MAX_LEG_TIME: f64 = 10.0;

mod demonstrations;
mod min_jerk;
mod polyline;
mod script;
pub use demonstrations::{admittance_runs, AdmittanceRunConfig};
pub use min_jerk::{MinJerkOperator, MinJerkParams};
use polyline::Polyline;
pub use script::{Deviation, Script, ScriptEntry, ScriptError};

/// Which operator pushes the tool.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum OperatorModel {
    /// The scripted operator (the paper's rule, leading the measured tool): the default,
    /// and what the loop's recogniser is trained on.
    #[default]
    Scripted,
    /// The stop-and-go, minimum-jerk operator with wander and tremor, for testing only
    /// ([`MinJerkOperator`]).
    MinJerk(MinJerkParams),
}

/// The operator of a plant: one of the [`OperatorModel`]s.
#[derive(Debug, Clone)]
pub enum Operator {
    /// [`ScriptedOperator`].
    Scripted(ScriptedOperator),
    /// [`MinJerkOperator`].
    MinJerk(MinJerkOperator),
}

impl Operator {
    /// The operator of `model` for `task` and `script`; `params` and `hand` are the
    /// scripted operator's.
    pub fn new(
        model: OperatorModel,
        task: &TaskDescription,
        script: &Script,
        params: OperatorParams,
        hand: HandParams,
        seed: u64,
    ) -> Result<Operator, ScriptError> {
        Ok(match model {
            OperatorModel::Scripted => {
                Operator::Scripted(ScriptedOperator::new(task, script, params, hand, seed)?)
            }
            OperatorModel::MinJerk(p) => {
                Operator::MinJerk(MinJerkOperator::new(task, script, p, seed)?)
            }
        })
    }

    /// The path performed.
    pub fn path(&self) -> &TaskPath {
        match self {
            Operator::Scripted(o) => o.path(),
            Operator::MinJerk(o) => o.path(),
        }
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        match self {
            Operator::Scripted(o) => o.phase(),
            Operator::MinJerk(o) => o.phase(),
        }
    }

    /// One tick (see each operator's `update`). Allocation-free.
    pub fn update(&mut self, time: f64, tool: &Vector3<f64>, velocity: &Vector3<f64>) -> HandTruth {
        match self {
            Operator::Scripted(o) => o.update(time, tool, velocity),
            Operator::MinJerk(o) => o.update(time, tool, velocity),
        }
    }
}

/// The operator's phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Phase {
    /// Following the script's path.
    #[default]
    Following = 0,
    /// Off the path on purpose (a deviation episode).
    Deviating = 1,
    /// Bringing the tool to the path's start: at start-up when it is elsewhere, and after
    /// the script's end.
    Returning = 2,
    /// Done, holding still (a script that does not repeat).
    Done = 3,
}

// The phase travels on the truth channel as the contract's value: the two must agree.
const _: () = {
    use shm_types::messages::truth_phase;
    assert!(Phase::Following as u32 == truth_phase::FOLLOWING);
    assert!(Phase::Deviating as u32 == truth_phase::DEVIATING);
    assert!(Phase::Returning as u32 == truth_phase::RETURNING);
    assert!(Phase::Done as u32 == truth_phase::DONE);
};

/// How near the path (m) the tool must be again after a deviation before the truth says
/// `Following` once more: the way back belongs to the deviation episode.
pub const REJOIN_TOLERANCE: f64 = 0.005;

/// The longest the way back after a deviation counts as part of it, s.
pub const MAX_REJOIN_TIME: f64 = 3.0;

/// Ground truth of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandTruth {
    /// Task state (sub-task) being performed, or −1 (returning, done).
    pub sub_task: i32,
    /// Gesteme being performed, or −1.
    pub gesteme: i32,
    /// Script entry, or −1.
    pub entry: i32,
    /// The phase.
    pub phase: Phase,
    /// The intent point, base frame, m.
    pub intent: Vec3,
    /// The hand's force on the tool, base frame, N.
    pub force: Vector3<f64>,
}

/// The scripted operator.
#[derive(Debug, Clone)]
pub struct ScriptedOperator {
    hand: HandParams,
    path: TaskPath,
    entries: Vec<ScriptEntry>,
    repeat: bool,
    operator: SyntheticOperator,
    phase: Phase,
    /// The detour or return line being followed, when not on the path.
    side_path: Polyline,
    /// Where the operator rejoins the path after a detour (arc length).
    rejoin_s: f64,
    /// After a detour: the operator follows the path again, but the tool is not back on
    /// it yet; the truth still says `Deviating` (see [`REJOIN_TOLERANCE`]).
    rejoining: bool,
    /// When the way back began, s.
    rejoin_started: f64,
    /// Low-passed tool speed while following, m/s, and when it was last updated, s.
    pace: f64,
    pace_time: f64,
    /// During a deviation: the pace the operator keeps (m/s) and the extra lead (m).
    deviation_pace: f64,
    extra_lead: f64,
    /// The detour's corners: where it left, out by the offset, along, back on the path.
    detour: [Vec3; 4],
    /// The corner aimed at, and when that leg began (decision time, s).
    leg: usize,
    leg_started: f64,
    /// Returning: when the way back came within ξ of the start (decision time, s); from
    /// then on the operator heads for the start point itself ([`decide_returning`]).
    ///
    /// [`decide_returning`]: ScriptedOperator::decide_returning
    approach_started: Option<f64>,
    /// Per entry: its deviation has been done in this round.
    deviated: Vec<bool>,
    current_entry: usize,
    next_decision: f64,
    decision_time: f64,
    intent_from: Vec3,
    intent_to: Vec3,
    intent: Vec3,
    started: bool,
}

impl ScriptedOperator {
    /// An operator for `script` on `task`. `params.step` is δ in metres: how far the hand
    /// leads the tool (e.g. 0.01); `seed` drives its noise.
    pub fn new(
        task: &TaskDescription,
        script: &Script,
        params: OperatorParams,
        hand: HandParams,
        seed: u64,
    ) -> Result<ScriptedOperator, ScriptError> {
        all_positive(&[
            ("stiffness", hand.stiffness),
            ("max_force", hand.max_force),
            ("decision_period", hand.decision_period),
            ("max_lead", hand.max_lead),
        ])?;
        if !(hand.damping.is_finite() && hand.damping >= 0.0) {
            return Err(ScriptError::Hand("damping"));
        }
        let pauses_fit = hand.pause_every == 0.0
            || (hand.pause_every.is_finite()
                && hand.pause_seconds > 0.0
                && hand.pause_seconds < hand.pause_every);
        if !pauses_fit {
            return Err(ScriptError::Hand("pause_every"));
        }
        let order: Vec<usize> = script.entries.iter().map(|e| e.state).collect();
        let path = task.path(&order)?;
        for (entry, e) in script.entries.iter().enumerate() {
            if let Some(d) = e.deviation {
                let ordered = (0.0..1.0).contains(&d.leave_at)
                    && d.return_at > d.leave_at
                    && d.return_at <= 1.0;
                if !ordered {
                    return Err(ScriptError::Deviation {
                        entry,
                        why: "need 0 ≤ leave_at < return_at ≤ 1",
                    });
                }
                if !d.offset.iter().all(|v| v.is_finite()) || norm(d.offset) <= 0.0 {
                    return Err(ScriptError::Deviation {
                        entry,
                        why: "the offset must be finite and non-zero",
                    });
                }
            }
        }
        let mut params = params;
        if params.noise_plane_normal.is_none() {
            params.noise_plane_normal = crate::synthetic::planar_normal(&path);
        }
        let operator = SyntheticOperator::new(params, seed)?;
        let start = path.point_at(0.0);
        Ok(ScriptedOperator {
            hand,
            deviated: vec![false; script.entries.len()],
            entries: script.entries.clone(),
            repeat: script.repeat,
            path,
            operator,
            phase: Phase::Following,
            side_path: Polyline::new(&[start]),
            rejoin_s: 0.0,
            rejoining: false,
            rejoin_started: 0.0,
            pace: 0.0,
            pace_time: 0.0,
            deviation_pace: MIN_PACE,
            extra_lead: 0.0,
            detour: [start; 4],
            leg: 1,
            leg_started: 0.0,
            approach_started: None,
            current_entry: 0,
            next_decision: 0.0,
            decision_time: 0.0,
            intent_from: start,
            intent_to: start,
            intent: start,
            started: false,
        })
    }

    /// The script's path.
    pub fn path(&self) -> &TaskPath {
        &self.path
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// One tick at simulated `time` with the tool measured at `tool` moving at `velocity`:
    /// decides when a decision is due, moves the intent point, returns the hand force and
    /// the ground truth. Allocation-free.
    pub fn update(&mut self, time: f64, tool: &Vector3<f64>, velocity: &Vector3<f64>) -> HandTruth {
        let q = [tool.x, tool.y, tool.z];
        let v = self.track_pace(time, velocity);
        if !self.started {
            self.start(time, q);
        }
        if self.paused(time) {
            // The hand lets go; after the pause it decides afresh from where the tool is.
            (self.intent, self.intent_from, self.intent_to) = (q, q, q);
            self.next_decision = time;
            let force = self.hand_force(tool, velocity);
            return self.truth(force);
        }
        if time >= self.next_decision {
            let was_rejoining = self.rejoining;
            self.decision_time = time;
            self.decide(q, v);
            if self.rejoining && !was_rejoining {
                self.rejoin_started = time;
            }
            self.intent_from = self.intent;
            self.next_decision = time + self.hand.decision_period;
        }
        let t = ((time - self.decision_time) / self.hand.decision_period).clamp(0.0, 1.0);
        self.intent = add(
            self.intent_from,
            scale(sub(self.intent_to, self.intent_from), t),
        );
        let force = self.hand_force(tool, velocity);
        self.track_rejoining(time, q);
        self.truth(force)
    }

    /// Within a pause ([`HandParams::pause_every`]): the last `pause_seconds` of every
    /// `pause_every`.
    fn paused(&self, time: f64) -> bool {
        let h = &self.hand;
        h.pause_every > 0.0 && time.rem_euclid(h.pause_every) >= h.pause_every - h.pause_seconds
    }

    /// The pace while following (the low-passed tool speed, [`PACE_TIME_CONSTANT`]); the
    /// velocity as the rule reads it (zero when not finite).
    fn track_pace(&mut self, time: f64, velocity: &Vector3<f64>) -> Vec3 {
        let speed = velocity.norm();
        let v = if speed.is_finite() {
            if self.phase == Phase::Following && !self.rejoining {
                let dt = (time - self.pace_time).max(0.0);
                self.pace += (1.0 - (-dt / PACE_TIME_CONSTANT).exp()) * (speed - self.pace);
            }
            [velocity.x, velocity.y, velocity.z]
        } else {
            [0.0; 3]
        };
        self.pace_time = time;
        v
    }

    /// The first tick: the intent point at the tool; a tool away from the path's start is
    /// brought there first (`Returning`, no sub-task).
    fn start(&mut self, time: f64, q: Vec3) {
        self.started = true;
        self.intent = q;
        self.intent_to = q;
        self.next_decision = time;
        let start = self.path.point_at(0.0);
        if norm(sub(start, q)) > self.operator.params().lookahead {
            self.phase = Phase::Returning;
            self.side_path = Polyline::new(&[q, start]);
            self.operator.restart_at(0.0, true);
        }
    }

    /// The spring-damper between the intent point and the tool, capped at `max_force`
    /// (zero when not finite).
    fn hand_force(&self, tool: &Vector3<f64>, velocity: &Vector3<f64>) -> Vector3<f64> {
        let mut force = (Vector3::from(self.intent) - tool) * self.hand.stiffness
            - velocity * self.hand.damping;
        let f = force.norm();
        if !f.is_finite() {
            force = Vector3::zeros();
        } else if f > self.hand.max_force {
            force *= self.hand.max_force / f;
        }
        force
    }

    /// The way back after a deviation ends when the tool is within [`REJOIN_TOLERANCE`]
    /// of any part of the path (at the latest after [`MAX_REJOIN_TIME`]).
    fn track_rejoining(&mut self, time: f64, q: Vec3) {
        if self.rejoining && self.phase == Phase::Following {
            let nearest = self.path.distance_to(q);
            if nearest <= REJOIN_TOLERANCE || time - self.rejoin_started >= MAX_REJOIN_TIME {
                self.rejoining = false;
            }
        } else {
            self.rejoining = false;
        }
    }

    /// This tick's ground truth (the way back after a deviation belongs to it).
    fn truth(&self, force: Vector3<f64>) -> HandTruth {
        let truth_phase = if self.rejoining {
            Phase::Deviating
        } else {
            self.phase
        };
        let (sub_task, gesteme, entry) = match self.phase {
            Phase::Following | Phase::Deviating => {
                let seg = &self.path.segments()[self.current_entry];
                (
                    seg.state as i32,
                    seg.gesteme as i32,
                    self.current_entry as i32,
                )
            }
            Phase::Returning | Phase::Done => (-1, -1, -1),
        };
        HandTruth {
            sub_task,
            gesteme,
            entry,
            phase: truth_phase,
            intent: self.intent,
            force,
        }
    }

    /// One decision at `decision_time`, the tool at `q` moving at `v`.
    fn decide(&mut self, q: Vec3, v: Vec3) {
        match self.phase {
            Phase::Following => self.decide_following(q),
            Phase::Deviating => self.decide_deviating(q, v),
            Phase::Returning => self.decide_returning(q),
            Phase::Done => self.intent_to = q,
        }
    }

    /// Following: the rule along the path; a deviation starts where its entry says, the
    /// end of the script returns to the start (or is done).
    fn decide_following(&mut self, q: Vec3) {
        let step = self.operator.next(&self.path, q);
        self.current_entry = self.path.segment_index_at(step.position_s);
        let seg = self.path.segments()[self.current_entry];
        let len = seg.primitive.length();
        if let Some(d) = self.entries[self.current_entry].deviation {
            let leave_s = seg.s_start + d.leave_at * len;
            if !self.deviated[self.current_entry] && step.position_s >= leave_s {
                self.start_deviation(
                    q,
                    step.position_s,
                    seg.s_start + d.return_at * len,
                    d.offset,
                );
                return;
            }
        }
        if step.finished {
            self.phase = if self.repeat {
                Phase::Returning
            } else {
                Phase::Done
            };
            self.side_path = Polyline::new(&[q, self.path.point_at(0.0)]);
            self.operator.restart_at(0.0, true);
            self.intent_to = q;
            return;
        }
        self.intent_to = step.apply(q);
    }

    /// Leaves the path at arc length `leave_at_s` for a detour by `offset` that rejoins it
    /// at `rejoin_s`: out by the offset, along, back (module docs).
    fn start_deviation(&mut self, q: Vec3, leave_at_s: f64, rejoin_s: f64, offset: Vec3) {
        self.deviated[self.current_entry] = true;
        let leave = self.path.point_at(leave_at_s);
        let rejoin = self.path.point_at(rejoin_s);
        self.detour = [q, add(leave, offset), add(rejoin, offset), rejoin];
        self.leg = 1;
        self.leg_started = self.decision_time;
        self.side_path = Polyline::new(&[q, self.detour[1]]);
        self.rejoin_s = rejoin_s;
        self.phase = Phase::Deviating;
        self.deviation_pace = self.pace.max(MIN_PACE);
        self.extra_lead = 0.0;
        self.operator.restart_at(0.0, false);
        let step = self.operator.next(&self.side_path, q);
        self.intent_to = step.apply(q);
    }

    /// Deviating: corner by corner round the detour, keeping the pace (module docs).
    fn decide_deviating(&mut self, q: Vec3, v: Vec3) {
        // Corner by corner (module docs): a leg is done when the tool is there.
        let corner = self.detour[self.leg];
        let there = norm(sub(q, corner)) <= CORNER_TOLERANCE
            || self.decision_time - self.leg_started >= MAX_LEG_TIME;
        if there && self.leg == self.detour.len() - 1 {
            self.phase = Phase::Following;
            self.rejoining = true;
            self.operator.restart_at(self.rejoin_s, false);
            let step = self.operator.next(&self.path, q);
            self.intent_to = step.apply(q);
            return;
        }
        if there {
            self.leg += 1;
            self.leg_started = self.decision_time;
            self.side_path = Polyline::new(&[q, self.detour[self.leg]]);
            self.operator.restart_at(0.0, false);
        }
        let corner = self.detour[self.leg];
        let step = self.operator.next(&self.side_path, q);
        // Near the corner the rule's target is the corner itself: aim at it.
        let to_corner = sub(corner, q);
        let direction = if step.finished && norm(to_corner) > 0.0 {
            scale(to_corner, 1.0 / norm(to_corner))
        } else {
            step.direction
        };
        // Keep the pace: lead farther while the tool is slower.
        let along = dot(v, direction);
        self.extra_lead = (self.extra_lead
            + DEFICIT_GAIN * (self.deviation_pace - along) * self.hand.decision_period)
            .clamp(0.0, self.hand.max_lead);
        self.intent_to = add(q, scale(direction, step.length + self.extra_lead));
    }

    /// Returning: straight to the path's start, then following from the start again.
    ///
    /// The rule's walk is done when its target is the end and the tool within ξ of it; a
    /// pass that started there would begin ξ (2 cm) off the path, with the first half
    /// second of "following" spent getting onto it. So the last stretch heads for the start
    /// point itself, a step at most as long as what is left, until the tool is within
    /// [`CORNER_TOLERANCE`] of it (or [`MAX_LEG_TIME`] has passed: a held tool).
    fn decide_returning(&mut self, q: Vec3) {
        let step = self.operator.next(&self.side_path, q);
        if !step.finished {
            self.intent_to = step.apply(q);
            return;
        }
        let start = self.path.point_at(0.0);
        let since = *self.approach_started.get_or_insert(self.decision_time);
        let left = sub(start, q);
        if norm(left) > CORNER_TOLERANCE && self.decision_time - since < MAX_LEG_TIME {
            self.intent_to = add(q, scale(left, step.length.min(norm(left)) / norm(left)));
            return;
        }
        self.approach_started = None;
        self.phase = Phase::Following;
        self.current_entry = 0;
        self.deviated.iter_mut().for_each(|d| *d = false);
        self.operator.restart_at(0.0, true);
        let step = self.operator.next(&self.path, q);
        self.intent_to = step.apply(q);
    }
}

/// Every named parameter finite and positive, or the first that is not.
fn all_positive(params: &[(&'static str, f64)]) -> Result<(), ScriptError> {
    match params.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((name, _)) => Err(ScriptError::Hand(name)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests;
