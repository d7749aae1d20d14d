//! tmp
use super::{ExperimentError, Options};
/// tmp
pub struct TaskTrial;
/// tmp
pub fn task_trial() {}
/// tmp
pub fn fig_five_state(_o: &Options) -> Result<(), ExperimentError> { Ok(()) }
/// tmp
pub fn fig_orders(_o: &Options) -> Result<(), ExperimentError> { Ok(()) }
