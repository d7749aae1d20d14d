//! tmp
use super::{ExperimentError, Options};
/// tmp
pub fn fig_restarts(_o: &Options) -> Result<(), ExperimentError> { Ok(()) }
