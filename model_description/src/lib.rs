//! The variables of each FMU the project ships, defined once: value-reference layout,
//! names, units, start values, descriptions, and the resources each FMU carries.
//! `fmi2::xml` writes modelDescription.xml from them; the FMUs take their value
//! references from here; importers find variables by name.
//!
//! - [`controller`]: `hyq_vfa.fmu`, the foothold-correcting controller.

pub mod controller;
