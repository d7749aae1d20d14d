//! Layered HMM recogniser (work in progress).
#![warn(missing_docs)]
pub mod bank;
pub mod cusum;
pub mod features;
pub mod hmm;
pub mod task;
