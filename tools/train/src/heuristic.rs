//! The robot and the heuristics the labels are made with: the repository's URDF (the one
//! the FMU ships) and the heuristics' default parameters.

use anyhow::Result;
use hyq_foothold::{Heuristic, HeuristicParams};
use hyq_robot::kinematics::Kinematics;

/// HyQ's kinematics from the repository's URDF (the one the FMU ships).
pub fn kinematics() -> Result<Kinematics> {
    Kinematics::from_urdf_str(include_str!("../../../models/hyq/hyq.urdf")).map_err(|e| anyhow::anyhow!("{e}"))
}

/// The heuristics with their default parameters, as the labels are made.
pub fn heuristic() -> Result<Heuristic> {
    Heuristic::new(&kinematics()?, HeuristicParams::default()).map_err(|e| anyhow::anyhow!("{e}"))
}
