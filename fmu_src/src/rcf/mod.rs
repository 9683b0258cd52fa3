//! The Reactive Controller Framework side of the controller, ignorant of FMI: robot
//! state and frames, leg kinematics from the URDF, the CPG gait, swing trajectories,
//! trunk stabilisation, and the locomotion controller that joins them.

pub mod gait;
pub mod kinematics;
pub mod locomotion;
pub mod state;
pub mod swing;
pub mod trunk;
