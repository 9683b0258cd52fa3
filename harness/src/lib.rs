//! The `hyq` command line as a library, so integration tests drive the same code the
//! command line does.

pub mod bench;
pub mod demo;
pub mod package;
pub mod run;
pub mod study;
