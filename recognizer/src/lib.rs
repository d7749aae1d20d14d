//! Layered HMM recogniser (work in progress).
