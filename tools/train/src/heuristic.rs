//! The robot and the heuristics the labels are made with: the repository's URDF (the one
//! the FMU ships) and the heuristics' default parameters, judging the arc (the shipped
//! labels) or the flown swing; the labels come from their fast exact form (`fast`).

use anyhow::Result;
use hyq_foothold::{FastHeuristic, Heuristic, HeuristicParams, JudgedSwing};
use hyq_robot::kinematics::Kinematics;

/// HyQ's kinematics from the repository's URDF (the one the FMU ships).
pub fn kinematics() -> Result<Kinematics> {
    Kinematics::from_urdf_str(include_str!("../../../models/hyq/hyq.urdf")).map_err(|e| anyhow::anyhow!("{e}"))
}

/// The heuristics with their default parameters, as the shipped labels are made.
pub fn heuristic() -> Result<Heuristic> {
    judging(JudgedSwing::Arc)
}

/// The heuristics with their default parameters, judging `swing`.
pub fn judging(swing: JudgedSwing) -> Result<Heuristic> {
    Heuristic::new(&kinematics()?, HeuristicParams { swing, ..HeuristicParams::default() }).map_err(|e| anyhow::anyhow!("{e}"))
}

/// The same heuristics in their fast exact form (`hyq_foothold::fast`): the labellers' and
/// the FMU's mode 2 (about a second to build).
pub fn fast(swing: JudgedSwing) -> Result<FastHeuristic> {
    Ok(FastHeuristic::new(judging(swing)?))
}
