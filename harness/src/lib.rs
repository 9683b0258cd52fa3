//! The `hyq` harness as a library, so integration tests drive the same code the
//! command line does.

pub mod bench;
pub mod closed_loop;
pub mod course;
pub mod demo;
pub mod cnn;
pub mod fmu;
pub mod package;
pub mod perception;
pub mod plant;
pub mod plot;
pub mod run;
pub mod templates;
