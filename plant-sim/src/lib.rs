//! # plant-sim — the simulated plant of the assistive teleoperation loop
//!
//! (crate manual: see the module list; extended as the modules land)
#![warn(missing_docs)]

pub mod arm;
pub mod jr3;
pub mod operator;
pub mod plant;
pub mod scene;
pub mod synthetic;
