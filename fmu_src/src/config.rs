//! The controller's fixed tunables (what the FMU does not expose as variables), each
//! with its unit and the reason for its value.
