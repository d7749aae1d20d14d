//! The virtual fixture: a preferred direction along the active sub-task's primitive, and how
//! stiffly motion across it is resisted.
//!
//! With one preferred direction D (a 3-vector here; the fixture law allows a 3×k matrix),
//!
//! ```text
//! [D] = D (DᵀD)⁺ Dᵀ,   ⟨D⟩ = I − [D],   v = c ( [D] + c_τ ⟨D⟩ ) f
//! ```
//!
//! and D = t′ + k_e·e, where t′ is the unit tangent at the closest point (turned to the
//! side the operator pushes, so the correction never pushes away from the path when the
//! operator moves backwards) and e is the vector from the tool to the closest point.
//!
//! **Closest point.** Each sub-task's primitive is laid down as a parry3d polyline (a
//! `step` of a few millimetres). Each tick, parry projects the tool onto the polyline's
//! segments within an arc-length window around the previous closest point, so the fixture
//! follows the operator along the curve and never jumps to another branch of it; the arc
//! length found is then refined on the exact primitive of `shm_types::task` (f64), whose
//! point and tangent are used. parry3d is the f32, glam-based 0.31 (the one rapier3d 0.36
//! brings, so the workspace builds it once): f32 resolves ≈ 0.1 µm at a metre, far below
//! the millimetres that matter here, and the f64 refinement removes even that.
//!
//! **Letting go (adaptive).** Besides the recogniser's probability, the intent's age and the
//! distance from the path, two fades soften the adaptive fixture: past either end of its
//! primitive (`end_release`), and while the operator's low-passed force points across it
//! (`deviation_start` → `deviation_full`): a stiff fixture would otherwise hold back exactly
//! the motion from which the recogniser could learn that the operator has moved on.
//!
//! **Switching sub-tasks** blends the fixture of the old primitive into the new one with a
//! smoothstep weight over `switch_time`, each with its own c_τ. In adaptive mode the new
//! primitive's k_e starts at `switch_error_gain` (180 /m) and falls to `error_gain` (60 /m)
//! over `switch_capture_time` (1 s): the recogniser switches 0.3–0.7 s after the operator
//! has turned into the next sub-task, by when the operator has usually cut the corner and
//! the tool is several millimetres off the new primitive; at the path's k_e the way back
//! takes about 1/(k_e·v) ≈ 1 s, with the capture a third of it. A longer capture (2 s)
//! made one seed worse: a wrong switch then bends the motion towards the wrong primitive
//! long enough to confirm it. The stiffness that the
//! recogniser's probability asks for changes at most `c_tau_rate` per second; the fades
//! with distance and intent age are continuous functions. The command is therefore
//! continuous in time.

use crate::config::{AssistMode, FixtureConfig};
use crate::intent::Intent;
use nalgebra::{Matrix3, Vector3};
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::{Polyline, SegmentPointLocation};
use shm_types::task::{Primitive, TaskPath};

/// How much nearer (m) the tool must be to a neighbouring segment than to the current one
/// before the `hard` fixture moves over to it.
pub const HARD_SWITCH_HYSTERESIS: f64 = 0.002;

/// The orthogonal projector \[D\] = D(DᵀD)⁺Dᵀ onto the preferred direction D.
///
/// The pseudo-inverse of a (numerically) zero DᵀD is zero, so a vanishing D gives \[D\] = 0.
pub fn projector(d: &Vector3<f64>) -> Matrix3<f64> {
    let dtd = d.norm_squared();
    if dtd <= 1e-24 {
        Matrix3::zeros()
    } else {
        d * d.transpose() / dtd
    }
}

/// The fixture's compliance shape \[D\] + c_τ⟨D⟩ = c_τ·I + (1 − c_τ)\[D\].
///
/// Written this way c_τ = 1 gives exactly the identity (plain admittance).
pub fn fixture_matrix(d: &Vector3<f64>, c_tau: f64) -> Matrix3<f64> {
    Matrix3::identity() * c_tau + projector(d) * (1.0 - c_tau)
}

/// c_τ of the adaptive fixture for the recogniser's probability `p` that the operator is in
/// the fixture's sub-task: `c_tau_unsure` at or below `p_unsure`, `c_tau_sure` at or above
/// `p_sure`, linear in between (monotone non-increasing in p).
pub fn adaptive_c_tau(config: &FixtureConfig, p: f64) -> f64 {
    let x = ((p - config.p_unsure) / (config.p_sure - config.p_unsure)).clamp(0.0, 1.0);
    config.c_tau_unsure + (config.c_tau_sure - config.c_tau_unsure) * x
}

/// How much of the adaptive fixture's effect remains for an intent of this age (s): 1 up to
/// `fade_start_age`, falling linearly to 0 at `fade_end_age`. A non-finite age gives 0.
/// The fixture applies it to its configuration resolved for the tick period
/// ([`FixtureConfig::at_period`]), where both ages are at least their period counts.
pub fn age_gain(config: &FixtureConfig, age: f64) -> f64 {
    if !age.is_finite() {
        return 0.0;
    }
    1.0 - ((age - config.fade_start_age) / (config.fade_end_age - config.fade_start_age))
        .clamp(0.0, 1.0)
}

/// How much of the fixture's effect remains at this distance (m) from its primitive: 1 up
/// to `capture_distance`, falling linearly to 0 at `release_distance`.
pub fn distance_gain(config: &FixtureConfig, distance: f64) -> f64 {
    1.0 - ((distance - config.capture_distance)
        / (config.release_distance - config.capture_distance))
        .clamp(0.0, 1.0)
}

/// 3x² − 2x³ on [0, 1]: a blend weight with zero slope at both ends; s(1 − x) = 1 − s(x).
fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The closest point of a primitive to the tool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPoint {
    /// Arc length along the primitive, m.
    pub s: f64,
    /// The point, m, base frame.
    pub point: Vector3<f64>,
    /// The unit tangent there (direction of travel).
    pub tangent: Vector3<f64>,
    /// Distance from the tool, m.
    pub distance: f64,
}

/// One sub-task's primitive, laid down for parry3d.
#[derive(Debug, Clone)]
struct SegmentShape {
    primitive: Primitive,
    polyline: Polyline,
    /// Arc length between two polyline vertices, m (vertices are evenly spaced).
    step: f64,
    length: f64,
}

fn to_parry(v: &Vector3<f64>) -> parry3d::math::Vector {
    parry3d::math::Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn from_array(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

impl SegmentShape {
    fn new(primitive: Primitive, step: f64) -> Self {
        let length = primitive.length();
        let n = ((length / step).ceil() as usize).max(1);
        let vertices = (0..=n)
            .map(|i| {
                to_parry(&from_array(
                    primitive.point_at(length * i as f64 / n as f64),
                ))
            })
            .collect();
        SegmentShape {
            primitive,
            polyline: Polyline::new(vertices, None),
            step: length / n as f64,
            length,
        }
    }

    /// The closest point to `tool` among the polyline segments whose arc length lies within
    /// `window` of `around` (all of them when `around` is `None`), refined on the primitive.
    fn closest(&self, tool: &Vector3<f64>, around: Option<f64>, window: f64) -> ClosestPoint {
        let segments = self.polyline.num_segments();
        let (first, last) = match around {
            Some(s) if s.is_finite() => {
                let lo = ((s - window) / self.step).floor().max(0.0) as usize;
                let hi = ((s + window) / self.step).ceil().max(0.0) as usize;
                (lo.min(segments - 1), hi.clamp(1, segments))
            }
            _ => (0, segments),
        };
        let pt = to_parry(tool);
        let mut best_s = 0.0;
        let mut best_d2 = f32::INFINITY;
        for i in first..last.max(first + 1) {
            let segment = self.polyline.segment(i as u32);
            let (projection, location) = segment.project_local_point_and_get_location(pt, false);
            let u = match location {
                SegmentPointLocation::OnVertex(0) => 0.0,
                SegmentPointLocation::OnVertex(_) => 1.0,
                SegmentPointLocation::OnEdge([_, u]) => u as f64,
            };
            let d2 = (projection.point - pt).length_squared();
            if d2 < best_d2 {
                best_d2 = d2;
                best_s = (i as f64 + u) * self.step;
            }
        }
        let (lo, hi) = (
            first as f64 * self.step,
            (last.max(first + 1) as f64 * self.step).min(self.length),
        );
        self.refine(tool, best_s, lo, hi)
    }

    /// Newton steps on the exact primitive from parry's arc length, solving
    /// (P(s) − p)·T(s) = 0 with the derivative 1 + (P − p)·T′ (T′ by a central difference):
    /// exact for a line in one step; for an arc it removes the chord error of the polyline.
    /// The steps stay inside the searched window `[lo, hi]`, so the search stays local.
    fn refine(&self, tool: &Vector3<f64>, s0: f64, lo: f64, hi: f64) -> ClosestPoint {
        let at = |s: f64| {
            let point = from_array(self.primitive.point_at(s));
            ClosestPoint {
                s,
                point,
                tangent: from_array(self.primitive.tangent_at(s)),
                distance: (point - tool).norm(),
            }
        };
        let h = 1e-4 * self.length.max(1e-3);
        let mut best = at(s0.clamp(lo, hi));
        for _ in 0..3 {
            let offset = best.point - tool;
            let f = offset.dot(&best.tangent);
            let curvature = (from_array(self.primitive.tangent_at(best.s + h))
                - from_array(self.primitive.tangent_at(best.s - h)))
                / (2.0 * h);
            let slope = 1.0 + offset.dot(&curvature);
            // Beyond the centre of curvature the distance has a maximum here, not a minimum:
            // fall back to a plain tangent step.
            let step = if slope > 0.1 { -f / slope } else { -f };
            let next = at((best.s + step).clamp(lo, hi));
            if next.distance <= best.distance {
                best = next;
            } else {
                break;
            }
        }
        best
    }
}

/// The primitives of the task's trained path, one per sub-task (task state).
#[derive(Debug, Clone)]
pub struct FixtureGeometry {
    segments: Vec<SegmentShape>,
}

impl FixtureGeometry {
    /// Lays down every segment of `path` (segment `i` is task state `i` for the trained path).
    pub fn new(path: &TaskPath, step: f64) -> Self {
        FixtureGeometry {
            segments: path
                .segments()
                .iter()
                .map(|seg| SegmentShape::new(seg.primitive, step))
                .collect(),
        }
    }

    /// Number of sub-tasks.
    pub fn len(&self) -> usize {
        self.segments.len()
    }

    /// Whether there are none (never, for a validated task).
    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// Length of sub-task `state`'s primitive, m.
    pub fn length(&self, state: usize) -> f64 {
        self.segments[state].length
    }

    /// Unit tangent at the start of sub-task `state`'s primitive.
    pub fn start_tangent(&self, state: usize) -> Vector3<f64> {
        from_array(self.segments[state].primitive.tangent_at(0.0))
    }

    /// Unit tangent at the end of sub-task `state`'s primitive.
    pub fn end_tangent(&self, state: usize) -> Vector3<f64> {
        let segment = &self.segments[state];
        from_array(segment.primitive.tangent_at(segment.length))
    }

    /// The closest point of sub-task `state`'s primitive to `tool`, searched within
    /// `window` of arc length `around` (the whole primitive when `None`).
    pub fn closest(
        &self,
        state: usize,
        tool: &Vector3<f64>,
        around: Option<f64>,
        window: f64,
    ) -> ClosestPoint {
        self.segments[state].closest(tool, around, window)
    }

    /// The sub-task whose primitive is nearest to `tool` (a full search of each).
    pub fn nearest(&self, tool: &Vector3<f64>) -> (usize, ClosestPoint) {
        let mut best = (0, self.closest(0, tool, None, 0.0));
        for state in 1..self.segments.len() {
            let c = self.closest(state, tool, None, 0.0);
            if c.distance < best.1.distance {
                best = (state, c);
            }
        }
        best
    }
}

/// The fixture of one sub-task as it is being tracked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixtureSlot {
    /// The sub-task (task state, = segment of the trained path).
    pub state: usize,
    /// The tracked closest point.
    pub closest: ClosestPoint,
    /// The stiffness the mode asks for (c_τ before the fades), rate-limited.
    pub stiffness: f64,
    /// The slot's effective c_τ: the stiffness faded by distance and intent age.
    pub c_tau: f64,
    /// Seconds since the fixture switched to this sub-task (∞ for the first).
    pub since_switch: f64,
    /// The slot's fade weight this tick, 0…1: how much of its fixture is applied (the
    /// product of the distance, intent-age, end and deviation fades; 0 = plain admittance).
    pub gain: f64,
}

/// What the fixture computed on one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FixtureOutput {
    /// Linear tool velocity, m/s, before speed limits and keep-out.
    pub velocity: Vector3<f64>,
    /// The fixture's sub-task (the one blended towards during a switch).
    pub state: Option<usize>,
    /// Effective c_τ of that sub-task's fixture.
    pub c_tau: f64,
    /// Blend weight of that sub-task (1 outside a switch).
    pub blend: f64,
    /// Distance from the tool to that sub-task's primitive, m (NaN in `off`: no fixture).
    pub distance: f64,
    /// Arc length of the closest point on that primitive, m (NaN in `off`).
    pub s: f64,
    /// The fixture's weight as applied, 0…1: the fade weight of the followed sub-task
    /// (blended with the previous one's over a switch). 0 is plain admittance (mode `off`,
    /// no intent, an intent aged past the fade, the tool out of capture).
    pub weight: f64,
}

/// The newest intent and its age, s: what the adaptive fixture follows.
pub type AgedIntent<'a> = (&'a Intent, f64);

/// The fixture's state across ticks: the sub-task being followed, and the one it is
/// blending away from during a switch.
#[derive(Debug, Clone)]
pub struct Fixture {
    config: FixtureConfig,
    geometry: FixtureGeometry,
    current: Option<FixtureSlot>,
    previous: Option<FixtureSlot>,
    /// Progress of the running switch, 0 → 1.
    progress: f64,
    /// A switch requested while one was running; starts when that one ends.
    pending: Option<usize>,
    /// The operator's force, low-passed (N).
    push: Vector3<f64>,
    /// Share of that force across the current fixture, |⟨D⟩f| / |f|.
    across: f64,
}

impl Fixture {
    /// A fixture over the sub-tasks of `geometry`.
    pub fn new(config: FixtureConfig, geometry: FixtureGeometry) -> Self {
        Fixture {
            config,
            geometry,
            current: None,
            previous: None,
            progress: 1.0,
            pending: None,
            push: Vector3::zeros(),
            across: 0.0,
        }
    }

    /// Replaces the parameters (for instance the fade ages resolved for a new tick period);
    /// the tracked state is kept.
    pub fn set_config(&mut self, config: FixtureConfig) {
        self.config = config;
    }

    /// The geometry.
    pub fn geometry(&self) -> &FixtureGeometry {
        &self.geometry
    }

    /// Forgets the tracked sub-task (the next tick starts from the nearest one).
    pub fn reset(&mut self) {
        self.current = None;
        self.previous = None;
        self.progress = 1.0;
        self.pending = None;
        self.push = Vector3::zeros();
        self.across = 0.0;
    }

    /// The share of the operator's low-passed force across the current fixture (0 along
    /// it, 1 straight across), which softens the adaptive fixture when it is high.
    pub fn across(&self) -> f64 {
        self.across
    }

    /// Whether a switch between sub-tasks is being blended.
    pub fn is_switching(&self) -> bool {
        self.previous.is_some()
    }

    /// One tick: tracks the closest points, follows the sub-task the mode asks for, and
    /// returns v = c(\[D\] + c_τ⟨D⟩)f blended over a switch. `force` is the filtered,
    /// dead-banded operator force (N), `compliance` c in (m/s)/N, `intent` the newest
    /// intent with its age (s). Allocation-free; each step below is one named method.
    pub fn update(
        &mut self,
        tool: &Vector3<f64>,
        force: &Vector3<f64>,
        compliance: f64,
        intent: Option<AgedIntent<'_>>,
        dt: f64,
    ) -> FixtureOutput {
        if self.config.mode == AssistMode::Off {
            return FixtureOutput {
                velocity: force * compliance,
                state: None,
                c_tau: 1.0,
                blend: 1.0,
                distance: f64::NAN,
                s: f64::NAN,
                weight: 0.0,
            };
        }
        let current = self.track(tool, intent, dt);
        self.low_pass_push(force, dt);
        self.across = self.across_share(&current, tool);
        if let Some(state) = self.wanted_state(&current, tool, force, intent) {
            self.request(state, tool);
        }
        self.advance_blend(tool, dt);
        self.settle(tool, intent, dt);
        self.output(tool, force, compliance)
    }

    /// Tracks the closest point of the followed slot (or, on the first tick, picks the
    /// nearest sub-task) and of the one being blended away from.
    fn track(
        &mut self,
        tool: &Vector3<f64>,
        intent: Option<AgedIntent<'_>>,
        dt: f64,
    ) -> FixtureSlot {
        let window = self.config.search_window;
        let current = match self.current {
            Some(mut slot) => {
                slot.closest =
                    self.geometry
                        .closest(slot.state, tool, Some(slot.closest.s), window);
                slot.since_switch += dt.max(0.0);
                slot
            }
            None => {
                let (state, closest) = self.geometry.nearest(tool);
                let mut slot = FixtureSlot {
                    state,
                    closest,
                    stiffness: 1.0,
                    c_tau: 1.0,
                    since_switch: f64::INFINITY,
                    gain: 0.0,
                };
                slot.stiffness = self.stiffness_target(&slot, intent);
                slot
            }
        };
        if let Some(prev) = self.previous.as_mut() {
            prev.closest = self
                .geometry
                .closest(prev.state, tool, Some(prev.closest.s), window);
            prev.since_switch += dt.max(0.0);
        }
        self.current = Some(current);
        current
    }

    /// Low-passes the operator's force as a vector: a persistent push across the fixture
    /// means the operator is leaving the path (or turning into the next sub-task), which
    /// softens the adaptive fixture at once, before the recogniser can see it in the motion
    /// (which a stiff fixture would hold back); a tremor across the path (zero mean)
    /// cancels.
    fn low_pass_push(&mut self, force: &Vector3<f64>, dt: f64) {
        let tau = self.config.deviation_time_constant;
        let k = if tau > 0.0 {
            1.0 - (-dt.max(0.0) / tau).exp()
        } else {
            1.0
        };
        if force.iter().all(|v| v.is_finite()) {
            self.push += (force - self.push) * k;
        }
    }

    /// The sub-task the fixture should follow: the recogniser's most probable one while its
    /// intent is fresh enough to act (adaptive), the geometric successor (hard), none (off).
    fn wanted_state(
        &self,
        current: &FixtureSlot,
        tool: &Vector3<f64>,
        force: &Vector3<f64>,
        intent: Option<AgedIntent<'_>>,
    ) -> Option<usize> {
        match self.config.mode {
            AssistMode::Adaptive => intent
                .filter(|(_, age)| age_gain(&self.config, *age) > 0.0)
                .map(|(i, _)| i.most_probable)
                .filter(|&s| s < self.geometry.len()),
            AssistMode::Hard => self.geometric_successor(current, tool, force),
            AssistMode::Off => None,
        }
    }

    /// Advances the running blend; when it ends, starts the switch that waited for it.
    fn advance_blend(&mut self, tool: &Vector3<f64>, dt: f64) {
        if self.previous.is_none() {
            return;
        }
        self.progress = if self.config.switch_time > 0.0 {
            (self.progress + dt.max(0.0) / self.config.switch_time).min(1.0)
        } else {
            1.0
        };
        if self.progress >= 1.0 {
            self.previous = None;
            if let Some(state) = self.pending.take() {
                self.request(state, tool);
            }
        }
    }

    /// Rate-limits each slot's stiffness towards its target, then applies the (continuous)
    /// fades with distance and intent age.
    fn settle(&mut self, tool: &Vector3<f64>, intent: Option<AgedIntent<'_>>, dt: f64) {
        let max_step = self.config.c_tau_rate * dt.max(0.0);
        let settle = |slot: Option<FixtureSlot>| {
            slot.map(|mut slot| {
                let target = self.stiffness_target(&slot, intent);
                slot.stiffness += (target - slot.stiffness).clamp(-max_step, max_step);
                let across = self.across_share(&slot, tool);
                slot.gain = self.gain(&slot, intent, across);
                slot.c_tau = 1.0 - slot.gain * (1.0 - slot.stiffness);
                slot
            })
        };
        (self.current, self.previous) = (settle(self.current), settle(self.previous));
    }

    /// The velocity of the blended fixture matrices, and what the tick did.
    fn output(&self, tool: &Vector3<f64>, force: &Vector3<f64>, compliance: f64) -> FixtureOutput {
        let current = self.current.expect("tracked above");
        let w = if self.previous.is_some() {
            smoothstep(self.progress)
        } else {
            1.0
        };
        let mut shape = self.slot_matrix(&current, tool, force) * w;
        if let Some(prev) = self.previous {
            shape += self.slot_matrix(&prev, tool, force) * (1.0 - w);
        }
        FixtureOutput {
            velocity: shape * force * compliance,
            state: Some(current.state),
            c_tau: current.c_tau,
            blend: w,
            distance: current.closest.distance,
            s: current.closest.s,
            weight: w * current.gain + self.previous.map_or(0.0, |p| (1.0 - w) * p.gain),
        }
    }

    /// Asks the fixture to follow sub-task `state` (a switch starts, reverses, or waits).
    fn request(&mut self, state: usize, tool: &Vector3<f64>) {
        let current = self.current.expect("tracked before a request");
        if state == current.state {
            self.pending = None;
            return;
        }
        match self.previous {
            Some(prev) if prev.state == state => {
                // Going back to where the blend came from: swap, and mirror the progress,
                // which keeps the blend weight (smoothstep is symmetric) continuous.
                self.previous = Some(current);
                self.current = Some(prev);
                self.progress = 1.0 - self.progress;
                self.pending = None;
            }
            Some(_) => self.pending = Some(state),
            None => {
                let closest = self.geometry.closest(state, tool, None, 0.0);
                self.previous = Some(current);
                self.current = Some(FixtureSlot {
                    state,
                    closest,
                    // The new fixture starts as stiff as the old one was.
                    stiffness: current.stiffness,
                    c_tau: current.c_tau,
                    since_switch: 0.0,
                    gain: current.gain,
                });
                self.progress = 0.0;
                self.pending = None;
            }
        }
    }

    /// In `hard` mode the sub-task is the path segment the tool is on. A neighbour takes
    /// over when the tool is nearer to it than to the current primitive by
    /// [`HARD_SWITCH_HYSTERESIS`], or when the tracked closest point has reached the end
    /// of the current primitive and the operator pushes along the next one's start tangent
    /// (at the start: backwards along both this start tangent and the previous one's end
    /// tangent). The push rule turns corners instead of carrying the tool past them; the
    /// distance rule handles reversals, where the path doubles back and the operator turns
    /// before the end.
    fn geometric_successor(
        &self,
        current: &FixtureSlot,
        tool: &Vector3<f64>,
        force: &Vector3<f64>,
    ) -> Option<usize> {
        let state = current.state;
        let end_tolerance = 1e-9;
        let nearer = |other: usize| {
            self.geometry.closest(other, tool, None, 0.0).distance + HARD_SWITCH_HYSTERESIS
                < current.closest.distance
        };
        if state + 1 < self.geometry.len()
            && ((current.closest.s >= self.geometry.length(state) - end_tolerance
                && force.dot(&self.geometry.start_tangent(state + 1)) > 0.0)
                || nearer(state + 1))
        {
            Some(state + 1)
        } else if state > 0
            && ((current.closest.s <= end_tolerance
                && force.dot(&self.geometry.start_tangent(state)) < 0.0
                && force.dot(&self.geometry.end_tangent(state - 1)) < 0.0)
                || nearer(state - 1))
        {
            Some(state - 1)
        } else {
            None
        }
    }

    /// The c_τ the mode asks for before the fades: `hard_c_tau`, or the adaptive schedule
    /// of the probability of the slot's sub-task (unchanged while there is no intent:
    /// the age fade then makes the fixture `off` anyway).
    fn stiffness_target(&self, slot: &FixtureSlot, intent: Option<AgedIntent<'_>>) -> f64 {
        match self.config.mode {
            AssistMode::Off => 1.0,
            AssistMode::Hard => self.config.hard_c_tau,
            AssistMode::Adaptive => match intent {
                None => slot.stiffness,
                Some((i, _)) => {
                    let p = i
                        .state_probabilities()
                        .get(slot.state)
                        .copied()
                        .unwrap_or(0.0);
                    adaptive_c_tau(&self.config, p)
                }
            },
        }
    }

    /// How much of the stiffness acts: the distance fade, and in the adaptive mode the
    /// intent-age fade (a missing intent is `off`).
    fn gain(&self, slot: &FixtureSlot, intent: Option<AgedIntent<'_>>, across: f64) -> f64 {
        let distance = distance_gain(&self.config, slot.closest.distance);
        match self.config.mode {
            AssistMode::Off => 0.0,
            AssistMode::Hard => distance,
            AssistMode::Adaptive => {
                intent.map_or(0.0, |(_, age)| age_gain(&self.config, age))
                    * distance
                    * self.end_gain(slot)
                    * self.deviation_gain(across)
            }
        }
    }

    /// Adaptive mode: 1 while the operator pushes along the fixture, falling smoothly to 0
    /// as the low-passed share of the force across it rises from `deviation_start` to
    /// `deviation_full`.
    fn deviation_gain(&self, across: f64) -> f64 {
        let (a, b) = (self.config.deviation_start, self.config.deviation_full);
        if b <= a {
            return if across >= b { 0.0 } else { 1.0 };
        }
        1.0 - smoothstep(((across - a) / (b - a)).clamp(0.0, 1.0))
    }

    /// The share |⟨D⟩f̄|/|f̄| of the low-passed force f̄ across a slot's fixture direction
    /// D (each slot its own, so that a switch blends it like everything else).
    fn across_share(&self, slot: &FixtureSlot, tool: &Vector3<f64>) -> f64 {
        let f = self.push.norm();
        if f <= 1e-9 {
            return 0.0;
        }
        let d = slot.closest.tangent + (slot.closest.point - tool) * self.error_gain(slot);
        ((self.push - projector(&d) * self.push).norm() / f).clamp(0.0, 1.0)
    }

    /// Adaptive mode: 1 along the slot's primitive, falling linearly to 0 at
    /// `end_release` past either of its ends (where the closest point is the end point).
    fn end_gain(&self, slot: &FixtureSlot) -> f64 {
        let tolerance = 1e-9;
        let s = slot.closest.s;
        let length = self.geometry.length(slot.state);
        let at_end = s <= tolerance || s >= length - tolerance;
        if !at_end {
            return 1.0;
        }
        if self.config.end_release <= 0.0 {
            return if slot.closest.distance > 0.0 {
                0.0
            } else {
                1.0
            };
        }
        1.0 - (slot.closest.distance / self.config.end_release).clamp(0.0, 1.0)
    }

    /// \[D\] + c_τ⟨D⟩ of one slot, with D = t′ + k_e·e.
    fn slot_matrix(
        &self,
        slot: &FixtureSlot,
        tool: &Vector3<f64>,
        force: &Vector3<f64>,
    ) -> Matrix3<f64> {
        let t = slot.closest.tangent;
        let t = if t.dot(force) >= 0.0 { t } else { -t };
        let e = slot.closest.point - tool;
        fixture_matrix(&(t + e * self.error_gain(slot)), slot.c_tau)
    }

    /// k_e of a slot: `switch_error_gain` just after the switch to it, falling linearly to
    /// `error_gain` over `switch_capture_time`.
    fn error_gain(&self, slot: &FixtureSlot) -> f64 {
        let c = &self.config;
        if c.mode != AssistMode::Adaptive {
            // `hard` switches at the junction itself: nothing to catch up with.
            return c.error_gain;
        }
        let left = if c.switch_capture_time > 0.0 {
            (1.0 - slot.since_switch / c.switch_capture_time).clamp(0.0, 1.0)
        } else {
            0.0
        };
        c.error_gain + (c.switch_error_gain - c.error_gain) * left
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::task::TaskDescription;

    #[test]
    fn projector_is_idempotent_symmetric_and_keeps_d() {
        let d = Vector3::new(0.3, -1.2, 0.7);
        let p = projector(&d);
        assert!((p * p - p).norm() < 1e-14);
        assert!((p - p.transpose()).norm() < 1e-15);
        assert!((p * d - d).norm() < 1e-14);
        let orth = d.cross(&Vector3::x());
        assert!((p * orth).norm() < 1e-14);
        assert_eq!(projector(&Vector3::zeros()), Matrix3::zeros());
        assert_eq!(fixture_matrix(&d, 1.0), Matrix3::identity());
        assert!((fixture_matrix(&d, 0.0) - p).norm() < 1e-15);
    }

    #[test]
    fn schedules_are_monotone_and_hit_their_ends() {
        let c = FixtureConfig::default();
        assert!((adaptive_c_tau(&c, 0.0) - c.c_tau_unsure).abs() < 1e-15);
        assert!((adaptive_c_tau(&c, 1.0) - c.c_tau_sure).abs() < 1e-15);
        let mut last = f64::INFINITY;
        for i in 0..=100 {
            let v = adaptive_c_tau(&c, i as f64 / 100.0);
            assert!(v <= last);
            last = v;
        }
        assert_eq!(age_gain(&c, 0.0), 1.0);
        assert_eq!(age_gain(&c, c.fade_start_age), 1.0);
        assert!((age_gain(&c, (c.fade_start_age + c.fade_end_age) / 2.0) - 0.5).abs() < 1e-12);
        assert_eq!(age_gain(&c, c.fade_end_age), 0.0);
        assert_eq!(age_gain(&c, f64::NAN), 0.0);
        assert_eq!(distance_gain(&c, 0.0), 1.0);
        assert_eq!(distance_gain(&c, c.release_distance + 1.0), 0.0);
    }

    #[test]
    fn closest_point_on_an_arc_matches_the_analytic_answer() {
        let task = TaskDescription::builtin("object3d").unwrap();
        let geometry = FixtureGeometry::new(&task.trained_path(), 0.005);
        // S2 is a half circle of radius 0.1 about −x; a point off the circle's plane and
        // radius projects to the circle point in the direction of its in-plane offset.
        let seg = task.trained_path().segments()[1];
        let Primitive::Arc { center, .. } = seg.primitive else {
            panic!("S2 is an arc")
        };
        let center = from_array(center);
        let dir = Vector3::new(0.0, -0.6, 0.8).normalize(); // in the y-z plane
        let tool = center + dir * 0.13 + Vector3::new(0.02, 0.0, 0.0);
        let expected = center + dir * 0.1;
        let c = geometry.closest(1, &tool, None, 0.0);
        // Refined on the exact primitive to well below a nanometre.
        assert!(
            (c.point - expected).norm() < 1e-9,
            "{}",
            (c.point - expected).norm()
        );
        assert!(c.tangent.dot(&dir).abs() < 1e-9);
        // The windowed search from a nearby previous point finds the same.
        let w = geometry.closest(1, &tool, Some(c.s + 0.03), 0.05);
        assert!((w.s - c.s).abs() < 1e-9);
        // The window keeps the search local: from far along the arc it stays there.
        let far = geometry.closest(1, &tool, Some(geometry.length(1)), 0.02);
        assert!(far.s > geometry.length(1) - 0.03);
    }

    #[test]
    fn far_from_its_primitive_the_fixture_lets_go() {
        let task = TaskDescription::builtin("planar").unwrap();
        let path = task.trained_path();
        let config = FixtureConfig {
            mode: AssistMode::Hard,
            hard_c_tau: 0.0,
            ..FixtureConfig::default()
        };
        let f = Vector3::new(3.0, -4.0, 5.0);
        let p = path.segments()[0].primitive.point_at(0.02);
        let on_path = Vector3::new(p[0], p[1], p[2]);
        let across = Vector3::z(); // the planar task lies in a horizontal plane
        let c_tau_at = |offset: f64| {
            let mut fixture = Fixture::new(config, FixtureGeometry::new(&path, 0.005));
            fixture.update(&(on_path + across * offset), &f, 0.01, None, 0.001)
        };
        assert_eq!(c_tau_at(0.0).c_tau, 0.0);
        assert_eq!(c_tau_at(config.capture_distance * 0.9).c_tau, 0.0);
        let half = c_tau_at((config.capture_distance + config.release_distance) / 2.0);
        assert!((half.c_tau - 0.5).abs() < 1e-9, "{}", half.c_tau);
        let gone = c_tau_at(config.release_distance + 0.01);
        assert_eq!(gone.c_tau, 1.0);
        assert!(
            (gone.velocity - f * 0.01).norm() < 1e-15,
            "released: plain admittance"
        );
    }

    #[test]
    fn a_new_sub_tasks_fixture_pulls_harder_at_first_in_adaptive_only() {
        let task = TaskDescription::builtin("planar").unwrap();
        let path = task.trained_path();
        let gain_at = |mode: AssistMode, since_switch: f64| {
            let config = FixtureConfig {
                mode,
                ..FixtureConfig::default()
            };
            let fixture = Fixture::new(config, FixtureGeometry::new(&path, 0.005));
            let tool = Vector3::zeros();
            let slot = FixtureSlot {
                state: 1,
                closest: fixture.geometry.closest(1, &tool, None, 0.0),
                stiffness: 0.0,
                c_tau: 0.0,
                since_switch,
                gain: 1.0,
            };
            fixture.error_gain(&slot)
        };
        let c = FixtureConfig::default();
        assert!(c.switch_error_gain > c.error_gain);
        assert_eq!(gain_at(AssistMode::Adaptive, 0.0), c.switch_error_gain);
        let half = gain_at(AssistMode::Adaptive, c.switch_capture_time / 2.0);
        assert!((half - (c.error_gain + c.switch_error_gain) / 2.0).abs() < 1e-9);
        assert_eq!(
            gain_at(AssistMode::Adaptive, c.switch_capture_time),
            c.error_gain
        );
        assert_eq!(gain_at(AssistMode::Adaptive, f64::INFINITY), c.error_gain);
        // `hard` switches at the junction itself: always the path's gain.
        assert_eq!(gain_at(AssistMode::Hard, 0.0), c.error_gain);
    }

    /// The fixture's velocity on each of 400 ticks in which the most probable state goes
    /// An intent of these probabilities (one per task state), `most_probable` first.
    fn intent_with(probabilities: &[f64], most_probable: usize) -> Intent {
        let mut intent = Intent::certain(most_probable, probabilities.len(), 0.0);
        intent.probabilities[..probabilities.len()].copy_from_slice(probabilities);
        intent
    }

    /// 0 → 1 at tick 100 and → 2 at tick 140, with the tool at the junction of S1 and S2.
    fn three_state_run(config: FixtureConfig) -> (Vec<usize>, f64) {
        let task = TaskDescription::builtin("planar").unwrap();
        let path = task.trained_path();
        let mut fixture = Fixture::new(config, FixtureGeometry::new(&path, 0.005));
        let p = path.segments()[1].primitive.start();
        let tool = Vector3::new(p[0], p[1], p[2]) + Vector3::new(0.003, -0.002, 0.001);
        let f = Vector3::new(3.0, 4.0, 0.5);
        let probabilities = [1.0; 6];
        let mut states = Vec::new();
        let mut last: Option<Vector3<f64>> = None;
        let mut largest = 0.0f64;
        for tick in 0..400 {
            let most_probable = match tick {
                0..=99 => 0,
                100..=139 => 1,
                _ => 2, // asked for while the blend 0 → 1 runs
            };
            let intent = intent_with(&probabilities, most_probable);
            let out = fixture.update(&tool, &f, 0.01, Some((&intent, 0.0)), 0.001);
            states.push(out.state.unwrap());
            if let Some(v) = last {
                largest = largest.max((out.velocity - v).norm());
            }
            last = Some(out.velocity);
        }
        (states, largest)
    }

    #[test]
    fn a_switch_requested_during_a_blend_waits_for_it_and_nothing_jumps() {
        let config = FixtureConfig::default();
        let (states, largest) = three_state_run(config);
        let blend_ticks = (config.switch_time / 0.001).round() as usize;
        assert_eq!(states[99], 0);
        assert_eq!(states[100], 1, "the switch to S2 starts at once");
        assert_eq!(states[140], 1, "S3 waits for the running blend");
        assert_eq!(states[100 + blend_ticks + 1], 2, "and starts when it ends");
        // Instant switches jump; the blended ones step far less.
        let (_, instant) = three_state_run(FixtureConfig {
            switch_time: 0.0,
            ..config
        });
        assert!(instant > 5e-3, "instant switches should jump: {instant}");
        assert!(
            largest < instant / 10.0,
            "largest step {largest} vs instant {instant}"
        );
    }

    /// An adaptive fixture on the planar task's first line, the recogniser sure of it; the
    /// tool `ahead` m along the line from its start plus `side`; the force each tick.
    fn sure_line_run(
        ahead: f64,
        side: Vector3<f64>,
        force: impl Fn(usize) -> Vector3<f64>,
        ticks: usize,
    ) -> FixtureOutput {
        let task = TaskDescription::builtin("planar").unwrap();
        let path = task.trained_path();
        let config = FixtureConfig::default();
        let mut fixture = Fixture::new(config, FixtureGeometry::new(&path, 0.005));
        let p = path.segments()[0].primitive.point_at(ahead);
        let tool = Vector3::new(p[0], p[1], p[2]) + side;
        let probabilities = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let intent = intent_with(&probabilities, 0);
        let mut out = FixtureOutput::default();
        for tick in 0..ticks {
            out = fixture.update(&tool, &force(tick), 0.01, Some((&intent, 0.0)), 0.001);
        }
        out
    }

    #[test]
    fn a_persistent_push_across_the_adaptive_fixture_softens_it_and_a_tremor_does_not() {
        // The first line runs along +y; +x is straight across it.
        let along = Vector3::new(0.0, 5.0, 0.0);
        let following = sure_line_run(0.06, Vector3::zeros(), |_| along, 2000);
        assert!(
            following.c_tau < 0.11,
            "following: c_tau {}",
            following.c_tau
        );
        let tremor = sure_line_run(
            0.06,
            Vector3::zeros(),
            |t| along + Vector3::new(if t % 20 < 10 { 4.0 } else { -4.0 }, 0.0, 0.0),
            2000,
        );
        assert!(tremor.c_tau < 0.11, "tremor: c_tau {}", tremor.c_tau);
        let across = sure_line_run(
            0.06,
            Vector3::zeros(),
            |_| Vector3::new(4.0, 1.0, 0.0),
            2000,
        );
        assert!(across.c_tau > 0.99, "deviating: c_tau {}", across.c_tau);
        // The motion across the path is then that of plain admittance.
        assert!(
            (across.velocity.x - 0.04).abs() < 1e-3,
            "{}",
            across.velocity
        );
    }

    #[test]
    fn the_adaptive_fixture_lets_go_past_the_end_of_its_primitive() {
        let along = Vector3::new(0.0, 5.0, 0.0);
        let length = 0.12;
        let inside = sure_line_run(length - 0.001, Vector3::zeros(), |_| along, 500);
        assert!(inside.c_tau < 0.11, "inside: c_tau {}", inside.c_tau);
        let past = sure_line_run(length, Vector3::new(0.0, 0.003, 0.0), |_| along, 500);
        assert!(past.c_tau > 0.99, "past the end: c_tau {}", past.c_tau);
    }
}
