//! The variables of each FMU the project ships, defined once: value-reference layout,
//! names, units, start values, descriptions, and the resources each FMU carries.
//! `fmi2::xml` writes modelDescription.xml from them; the FMUs take their value
//! references from here; importers find variables by name.
//!
//! - [`controller`]: `hyq_vfa.fmu`, the foothold-correcting controller;
//! - [`plant`]: `hyq_plant.fmu`, MuJoCo HyQ with the terrain and the perception, whose
//!   inputs and outputs are the controller's outputs and inputs, by name;
//! - [`map`]: the map's grid;
//! - [`packed`]: the map's 5,123 values as one String (`map.packed`), the format both
//!   FMUs read and write.

pub mod controller;
pub mod map;
pub mod packed;
pub mod plant;
