//! Layered HMM recogniser (work in progress).
#![warn(missing_docs)]
pub mod features;
pub mod hmm;
