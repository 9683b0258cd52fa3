//! hyq_vfa: HyQ's controller (the RCF trot and trunk control of `hyq_locomotion`, the
//! vision-based foothold correction of `hyq_foothold`) as an FMI 2.0 Co-Simulation FMU,
//! exported through `fmi2_export` with the variables of `model_description`.
//!
//! - [`config`]: the controller's fixed tunables, with units and reasons;
//! - [`model`]: the only code that knows both the variables and the legs.

pub mod config;
pub mod model;

pub use model::HyqModel;

fmi2_export::export_fmi2!(crate::model::HyqModel);
