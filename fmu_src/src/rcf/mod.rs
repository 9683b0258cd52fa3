//! The Reactive Controller Framework side of the controller: robot state, leg
//! kinematics, and the motion controllers (standing now; the trot builds on it).

pub mod kinematics;
pub mod stand;
pub mod trunk;
pub mod state;
