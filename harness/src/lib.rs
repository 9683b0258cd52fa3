//! The `hyq` command line as a library, so integration tests drive the same code the
//! command line does.

pub mod bench;
pub mod camera_frame;
pub mod demo;
pub mod map_figure;
pub mod package;
pub mod run;
pub mod study;
pub mod trial;
