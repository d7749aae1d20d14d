//! # plant-sim — the simulated plant of the assistive teleoperation loop
//!
//! The robot the loop runs against, and the paper's synthetic operator:
//!
//! - [`synthetic`]: the paper's simulated operator (§4) — target farther than ξ ahead on the
//!   path, direction averaged with the current one, noise κ·Γ, step δ·(1 + 2κΓ) — random
//!   gesteme sets, labelled sequences and the recognizer's CSV (`plant-sim synth`).
//! - [`arm`]: six PowerCube modules (velocity commands clamped to velocity and acceleration
//!   limits, halt at position limits, status bits) carrying a rapier3d multibody built from
//!   [`shm_types::arm::ArmDescription`].
//! - [`jr3`]: the JR3 force-torque sensor — 8 kHz, bias, noise, 16-bit counts, saturation
//!   bits, re-zeroable offsets, the cascaded filter bank filter0…6 (filter3 by default) —
//!   and the wrench the tool puts on it, from the tool's equations of motion.
//! - [`operator`]: the scripted operator — a spring-damper hand pulling the tool towards an
//!   intent point that moves by the synthetic operator's rule on the measured tool position;
//!   scripts of sub-tasks with deviation episodes; ground truth per tick.
//! - [`scene`]: what the tool can touch (parry3d): a table under planar tasks, the obstacle
//!   sphere of the 3D task; clearance, contacts, contact force.
//! - [`process`]: the plant process of the closed loop (`plant-sim run`): the loop's clock
//!   over iceoryx2 channels, lockstep or realtime, with per-tick records.
//! - [`records`]: the per-tick record and the run's counters (plain data).
//! - [`recording`]: `--record FILE.mcap`, the run in MCAP (teleop-record) off the tick path.
//! - [`replay`]: `plant-sim replay`, a recording played back as the plant.
//! - [`plant`]: the tick — [`plant::Plant::step`] takes a [`plant::JointCommand`] and returns
//!   the fixed-size [`plant::PlantState`], allocation-free and deterministic for a seed.
//!
//! ## The tick
//!
//! ```
//! use plant_sim::plant::{JointCommand, Plant, PlantConfig};
//! use shm_types::task::TaskDescription;
//!
//! let config = PlantConfig::new(TaskDescription::builtin("planar").unwrap());
//! let mut plant = Plant::new(config).unwrap();
//! for _ in 0..100 {
//!     // A controller would turn the sensed wrench into joint velocities here.
//!     let state = plant.step(&JointCommand::velocity([0.0, 0.0, 0.0, 0.0, 0.0, 0.05]));
//!     assert!(state.joint_positions.iter().all(|q| q.is_finite()));
//! }
//! let state = plant.state();
//! assert_eq!(state.sequence, 100);
//! assert_eq!(state.filter, 3); // JR3 filter3, 31.25 Hz
//! // The hand is pulling the (still) tool towards the path; the sensor feels it.
//! assert!(state.truth.hand_force.iter().any(|f| f.abs() > 0.1));
//! // Bad commands are refused and counted, never passed to a motor.
//! let state = plant.step(&JointCommand::velocity([f64::NAN; 6]));
//! assert_eq!(state.rejected_commands, 1);
//! assert!(state.joint_velocities.iter().all(|v| *v == 0.0));
//! ```
//!
//! ## Synthetic data
//!
//! ```
//! use plant_sim::synthetic::{gesteme_sequences, random_gestemes, GestemeKind, OperatorParams};
//! let set = random_gestemes(GestemeKind::Mixed, 2, 5, 1).unwrap();
//! let sequences = gesteme_sequences(&set, 3, OperatorParams::paper(), 7).unwrap();
//! assert_eq!(sequences.len(), 15);
//! assert_eq!(set[0].name, "g00");
//! ```
//!
//! The same from the command line: `plant-sim synth --kind mixed --dim 2 --gestemes 5
//! --samples 3 --set-seed 1 --seed 7 --out train.csv` (see `plant-sim synth --help`).
#![warn(missing_docs)]

pub mod arm;
pub mod jr3;
pub mod operator;
pub mod plant;
pub mod process;
pub mod recording;
pub mod records;
pub mod replay;
pub mod scene;
pub mod synthetic;
pub mod ticks;
