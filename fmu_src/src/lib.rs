//! hyq_vfa: HyQ's controller (RCF gait and trunk control, vision-based foothold
//! correction) as an FMI 2.0 Co-Simulation FMU.
//!
//! - [`fmi2`]: generic FMI plumbing (C ABI, state machine, logging, FMU states);
//! - [`rcf`]: kinematics and motion control, ignorant of FMI;
//! - [`model`]: the bridge between the two.

pub mod fmi2;
pub mod model;
pub mod rcf;
pub mod vfa;

pub use model::HyqModel;

export_fmi2!(crate::model::HyqModel);
