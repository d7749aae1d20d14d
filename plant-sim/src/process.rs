//! The plant process of the closed loop (`plant-sim run`): the clock of the loop.
//!
//! Every tick the plant publishes its state on `state` (and right after it the state's
//! ground truth on the optional `truth` channel, for tools: nothing in the loop reads it),
//! collects the controller's command answering it (and the recogniser's intent, which it
//! records), then steps the simulation with the newest command:
//!
//! - **`lockstep`**: the plant steps only when the tick's command *and* intent have arrived
//!   (deterministic: the same seed gives the same numbers; as fast as the three can go);
//! - **`realtime`**: absolute deadlines every period (`t₀ + n·T`, no drift); the command is
//!   waited for until the tick's deadline, one period after the state was published — woken
//!   by its wake-up or by a high-resolution timer at that absolute time
//!   ([`rt::DeadlineTimer`]), never by a listener timeout, which rounds to the kernel tick;
//!   one that has not arrived by then is a *deadline miss* (lockstep has no deadlines and
//!   counts none) and the plant applies the newest command it has; when the
//!   newest command is [`WATCHDOG_TICKS`] or more ticks old the plant halts the arm (flag
//!   `WATCHDOG_HALT`; see *Faults* below).
//!
//! Per tick the plant records what the run summary needs: the sensor-to-command latency
//! (state published → command received, one `CLOCK_MONOTONIC` for all processes), the
//! controller's and recogniser's compute times, the intent, and the ground truth a real
//! plant would not know (operator phase, sub-task, hand force). The records stream to
//! `ticks.csv` as the run goes, off the tick path, in constant memory whatever
//! `--duration` ([`crate::ticks`]); after the run it writes its counters as `plant.json`.
//!
//! The module splits on the loop's seams: [`PlantLoop`] (`process/tick.rs`) holds the
//! tick's pieces as non-blocking, allocation-free methods ([`PlantLoop::publish`],
//! [`PlantLoop::collect`], [`PlantLoop::step`]) so that a test can drive them with a
//! counting allocator; [`run`] (`process/run.rs`) serves them as a
//! [`shm_types::serve::Tick`] (poll = collect the answers, work = step, publish = the next
//! state) with [`shm_types::serve::serve`], which adds the waiting (and, in lockstep, the
//! bounded spin before blocking); the records are plain data in [`crate::records`].
//!
//! ## Faults
//!
//! - **The controller gone (realtime).** The command for state *L* is applied on the step
//!   from *L*; on the step from *L + 1* the plant still applies it (one late command is a
//!   deadline miss, not a fault); on the step from *L + 2* — [`WATCHDOG_TICKS`] after the
//!   last command — it halts the arm (zero applied velocity), and keeps it halted until a
//!   fresh command comes. Every state published after a watchdog halt carries
//!   `WATCHDOG_HALT`; the halted ticks are counted (`watchdog_halts`), each episode once
//!   (`watchdog_trips`, with the worst delay in ticks from the last command to the halt),
//!   and [`run`] writes one stderr line per episode. A restarted controller's commands are
//!   applied at once.
//! - **The controller or recogniser gone (lockstep).** The plant waits
//!   [`RunOptions::peer_timeout`] for the tick's command and intent; then it halts the arm
//!   (one watchdog step), publishes a last state with `END_OF_RUN | WATCHDOG_HALT`, writes
//!   its records and ends with [`RunError::Peer`] (non-zero exit) saying which answer is
//!   missing.
//! - **Bad commands.** A command for a state not yet published (another session's
//!   leftover) is refused (`foreign_commands`); one with the sequence of the newest command
//!   already received is a duplicate (`duplicate_commands`), one older than it out of order
//!   (`out_of_order_commands`) — neither replaces the newest. A non-finite velocity or an
//!   unknown mode is refused and treated as a halt (`commands_rejected`).
//! - **SIGINT / SIGTERM** (after [`shm_types::rt::install_shutdown_handler`]): the plant
//!   publishes a last state with `END_OF_RUN` (the controller and recogniser end too),
//!   writes its records and returns normally.

mod run;
mod tick;

pub use crate::records::{phase_name, PlantCounters, TickRecord};
pub use run::{run, RunEnd, RunOptions};
/// The watchdog's rule, from the contract (`shm_types::messages::WATCHDOG_TICKS`).
pub use shm_types::messages::WATCHDOG_TICKS;
/// The plant's pacing: the loop's one clock type.
pub use shm_types::serve::ClockMode as Clock;
pub use tick::PlantLoop;

use crate::plant::PlantError;
use shm_types::services::ChannelError;

/// What went wrong running the plant.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The plant could not be built.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// A channel could not be opened or used.
    #[error(transparent)]
    Channel(#[from] ChannelError),
    /// The peers did not connect, or stopped answering in lockstep.
    #[error("{0}")]
    Peer(String),
    /// The tick timer (a `timerfd`) could not be created.
    #[error("cannot create the tick timer (timerfd): {0}")]
    Timer(std::io::Error),
    /// Writing the MCAP recording failed.
    #[error(transparent)]
    Record(#[from] crate::recording::RecordError),
    /// Writing the tick records failed.
    #[error(transparent)]
    Ticks(#[from] crate::ticks::TickWriteError),
    /// Writing the run's records failed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// Joint positions that put the tool point at `target` with the home pose's orientation
/// (damped least squares from home, 6-D: position and orientation; at most 2000 steps).
/// Returns `None` if it does not converge to 0.1 mm and 1 mrad, or leaves the joint
/// limits.
pub fn start_at(arm: &shm_types::arm::ArmDescription, target: [f64; 3]) -> Option<[f64; 6]> {
    use nalgebra::{Matrix6, Vector3, Vector6};
    use shm_types::kinematics::{tool_jacobian, tool_pose};
    let goal_rotation = tool_pose(arm, &arm.home).rotation;
    let goal = Vector3::from(target);
    let mut q = arm.home;
    for _ in 0..2000 {
        let pose = tool_pose(arm, &q);
        let dp = goal - pose.translation.vector;
        let dr = (goal_rotation * pose.rotation.inverse()).scaled_axis();
        if dp.norm() < 1e-4 && dr.norm() < 1e-3 {
            let inside = q
                .iter()
                .zip(arm.joints.iter())
                .all(|(q, j)| *q > j.min_position && *q < j.max_position);
            return inside.then_some(q);
        }
        let e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        // Small steps: at most 2 cm and 0.1 rad of error per iteration.
        let e = e * (0.02 / dp.norm().max(0.02)).min(0.1 / dr.norm().max(0.1));
        let j = tool_jacobian(arm, &q);
        let jjt = j * j.transpose() + Matrix6::identity() * 1e-4;
        let dq = j.transpose() * jjt.try_inverse()? * e;
        for (qi, d) in q.iter_mut().zip(dq.iter()) {
            *qi += d;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::operator::Phase;
    use shm_types::arm::ArmDescription;
    use shm_types::kinematics::tool_pose;
    use shm_types::task::TaskDescription;

    #[test]
    fn the_start_pose_puts_the_tool_on_the_path_start_pointing_as_at_home() {
        let arm = ArmDescription::powercube();
        let home = tool_pose(&arm, &arm.home).rotation;
        for name in ["planar", "five_state", "object3d"] {
            let task = TaskDescription::builtin(name).unwrap();
            let target = task.trained_path().point_at(0.0);
            let q = start_at(&arm, target).unwrap_or_else(|| panic!("{name}: no start pose"));
            let pose = tool_pose(&arm, &q);
            let p = pose.translation.vector;
            let err =
                ((p.x - target[0]).powi(2) + (p.y - target[1]).powi(2) + (p.z - target[2]).powi(2))
                    .sqrt();
            assert!(err < 1e-4, "{name}: {err} m from the start");
            assert!(pose.rotation.angle_to(&home) < 1e-3, "{name}");
        }
        // Out of reach: refused, not a wrong pose.
        assert!(start_at(&arm, [5.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn phase_names_cover_every_phase() {
        assert_eq!(phase_name(Phase::Following as u8), "following");
        assert_eq!(phase_name(Phase::Deviating as u8), "deviating");
        assert_eq!(phase_name(Phase::Returning as u8), "returning");
        assert_eq!(phase_name(Phase::Done as u8), "done");
    }
}
