//! Measured robot state and the frames the controllers work in.

use crate::legs::{N_JOINTS, N_LEGS};
use nalgebra::{UnitQuaternion, Vector3};

/// What the plant reports, in SI units (see the FMU interface).
#[derive(Clone, Copy, Debug)]
pub struct RobotState {
    pub position: Vector3<f64>,
    /// World from base.
    pub orientation: UnitQuaternion<f64>,
    /// World frame.
    pub velocity: Vector3<f64>,
    /// Base frame.
    pub angular_velocity: Vector3<f64>,
    pub q: [f64; N_JOINTS],
    pub qd: [f64; N_JOINTS],
    pub contact: [bool; N_LEGS],
}

impl RobotState {
    pub fn leg_q(&self, leg: usize) -> Vector3<f64> {
        Vector3::new(self.q[3 * leg], self.q[3 * leg + 1], self.q[3 * leg + 2])
    }

    pub fn leg_qd(&self, leg: usize) -> Vector3<f64> {
        Vector3::new(self.qd[3 * leg], self.qd[3 * leg + 1], self.qd[3 * leg + 2])
    }

    /// Yaw of the trunk (rotation of the horizontal frame about world z).
    pub fn yaw(&self) -> f64 {
        self.orientation.euler_angles().2
    }

    /// Horizontal frame from base: the trunk's roll and pitch, without its yaw.
    pub fn tilt(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(0.0, 0.0, -self.yaw()) * self.orientation
    }
}
