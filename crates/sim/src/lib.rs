//! The simulation side of a trial: MuJoCo HyQ in a scene ([`plant`]), generated terrain
//! courses ([`course`]), what the robot perceives of the terrain ([`perception`]), and
//! the closed loop that runs an FMU against them ([`closed_loop`]), through the generic
//! importer of `fmi2_import`.

pub mod closed_loop;
pub mod course;
pub mod paths;
pub mod perception;
pub mod plant;
