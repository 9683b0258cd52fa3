//! FMI 2.0 definitions shared by the exporter ([`fmi2_export`]) and the importer
//! ([`fmi2_import`]), which do not depend on each other: the C types, the model
//! description as data, and the modelDescription.xml writer.
//!
//! [`fmi2_export`]: ../fmi2_export/index.html
//! [`fmi2_import`]: ../fmi2_import/index.html

pub mod description;
pub mod types;
mod writer;

pub use description::{guid_of, Causality, ModelDescription, Unit, VarType, Variability, Variable};
pub use writer::{documentation_html, escape, xml, LOG_CATEGORIES};
