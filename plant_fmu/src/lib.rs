//! hyq_plant: HyQ's plant (MuJoCo HyQ in a scene, the terrain, the perception of
//! `hyq_sim`) as an FMI 2.0 Co-Simulation FMU, exported through `fmi2_export` with the
//! variables of `model_description::plant`. With `hyq_vfa.fmu` it makes a whole trial
//! any FMI master runs.
//!
//! - [`model`]: the only code that knows both the plant's variables and the simulation.

pub mod model;

pub use model::PlantModel;

fmi2_export::export_fmi2!(crate::model::PlantModel);
