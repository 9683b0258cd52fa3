//! The simulation side of a trial: MuJoCo HyQ in a scene ([`plant`]), generated terrain
//! courses ([`course`]), what the robot perceives of the terrain ([`perception`]: the
//! exact terrain, or a depth [`camera`] whose returns, placed with a drifting pose
//! [`estimator`], build an elevation map by [`mapping`]), and the closed loop that runs
//! an FMU against them ([`closed_loop`]), with what each swing did ([`landing`]), through the
//! generic importer of `fmi2_import`; or the same loop against the plant FMU ([`fmu_plant`]);
//! Monte-Carlo studies over generated courses, robots and sensors ([`study`]).

pub mod camera;
pub mod closed_loop;
pub mod course;
pub mod estimator;
pub mod fmu_plant;
pub mod landing;
pub mod mapping;
pub mod paths;
pub mod perception;
pub mod plant;
pub mod random;
pub mod study;
