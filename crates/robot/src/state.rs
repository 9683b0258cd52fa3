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
        heading(&self.orientation)
    }

    /// Horizontal frame from base: the trunk's roll and pitch, without its yaw.
    pub fn tilt(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(0.0, 0.0, -self.yaw()) * self.orientation
    }
}

/// The heading of an orientation: the z-y-x Euler yaw, rad, read off the quaternion
/// (its rotation matrix's first column), without building the matrix and all three angles.
pub fn heading(q: &UnitQuaternion<f64>) -> f64 {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_heading_is_the_euler_yaw() {
        for (roll, pitch, yaw) in [(0.0, 0.0, 0.0), (0.1, -0.2, 3.0), (-0.5, 1.2, -2.9), (0.3, 0.0, std::f64::consts::PI), (1.0, -1.4, 0.7)] {
            let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            assert!((heading(&q) - q.euler_angles().2).abs() < 1e-12, "{roll} {pitch} {yaw}: {} against {}", heading(&q), q.euler_angles().2);
        }
    }
}
