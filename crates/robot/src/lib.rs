//! The robot: HyQ's legs and joints ([`legs`]), its kinematics read from the URDF
//! ([`kinematics`]), and its measured state and frames ([`state`]). Nothing here knows
//! gaits, terrain or FMI.

pub mod kinematics;
pub mod legs;
pub mod state;
