//! Standing: feet held at their nominal places under the hips in the horizontal frame
//! at the target trunk height (inverse kinematics), joint PD towards that pose, and
//! gravity compensation through the stance-leg Jacobians.

use super::kinematics::Kinematics;
use super::state::RobotState;
use model_description::{stand_angle, N_JOINTS, N_LEGS};
use nalgebra::{Matrix3, Matrix3x4, Vector3, Vector4};
use serde::{Deserialize, Serialize};

const GRAVITY: f64 = 9.81;

#[derive(Clone, Copy, Debug)]
pub struct StandParams {
    pub trunk_height: f64,
    pub kp: [f64; 3],
    pub kd: [f64; 3],
    pub torque_limit: f64,
}

/// The controller's dynamic state (serialized with the FMU state).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct StandState {
    /// Last joint targets: the warm start of the next inverse kinematics.
    pub q_target: [f64; N_JOINTS],
}

impl Default for StandState {
    fn default() -> Self {
        Self { q_target: std::array::from_fn(stand_angle) }
    }
}

#[derive(Clone, Copy, Debug, Default)]
pub struct StandOutput {
    pub torque: [f64; N_JOINTS],
    pub trunk_height: f64,
    /// Foot centres in the horizontal frame.
    pub feet: [Vector3<f64>; N_LEGS],
    pub stance: [bool; N_LEGS],
}

/// Fixed data the stand controller derives once from the kinematics.
#[derive(Clone, Debug)]
pub struct Stand {
    /// Foot centres at the nominal pose, base frame: where the feet stand in x and y.
    nominal_feet: [Vector3<f64>; N_LEGS],
}

fn leg_vector(a: &[f64; N_JOINTS], leg: usize) -> Vector3<f64> {
    Vector3::new(a[3 * leg], a[3 * leg + 1], a[3 * leg + 2])
}

impl Stand {
    pub fn new(kin: &Kinematics) -> Self {
        let q0: [f64; N_JOINTS] = std::array::from_fn(stand_angle);
        Self { nominal_feet: std::array::from_fn(|leg| kin.foot_position(leg, &leg_vector(&q0, leg))) }
    }

    /// Whole-body centre of mass in the base frame.
    fn centre_of_mass(kin: &Kinematics, s: &RobotState) -> Vector3<f64> {
        let mut moment = kin.trunk.com * kin.trunk.mass;
        for leg in 0..N_LEGS {
            let f = kin.frames(leg, &s.leg_q(leg));
            for (k, link) in kin.legs[leg].links.iter().enumerate() {
                moment += (f.joints[k] * nalgebra::Point3::from(link.com)).coords * link.mass;
            }
        }
        moment / kin.total_mass
    }

    /// Vertical contact forces that carry the robot's weight with no moment about
    /// the centre of mass (minimum norm over the stance feet).
    fn weight_distribution(feet_rel_com: &[Vector3<f64>; N_LEGS], stance: &[bool; N_LEGS], weight: f64) -> Vector4<f64> {
        let mut a = Matrix3x4::zeros();
        for leg in 0..N_LEGS {
            if stance[leg] {
                a.set_column(leg, &Vector3::new(1.0, feet_rel_com[leg].x, feet_rel_com[leg].y));
            }
        }
        // Small regularisation: with two stance feet the moment rows are dependent.
        let aat = a * a.transpose() + Matrix3::identity() * 1e-6;
        match aat.try_inverse() {
            Some(inv) => a.transpose() * (inv * Vector3::new(weight, 0.0, 0.0)),
            None => Vector4::zeros(),
        }
    }

    pub fn update(&self, kin: &Kinematics, p: &StandParams, st: &mut StandState, s: &RobotState) -> StandOutput {
        let tilt = s.tilt();
        let tilt_inv = tilt.inverse();
        let mut out = StandOutput { stance: [true; N_LEGS], ..Default::default() };
        let com_h = tilt * Self::centre_of_mass(kin, s);
        let mut height_sum = 0.0;
        let mut rel = [Vector3::zeros(); N_LEGS];
        for leg in 0..N_LEGS {
            out.feet[leg] = tilt * kin.foot_position(leg, &s.leg_q(leg));
            height_sum += -out.feet[leg].z + kin.foot_radius;
            rel[leg] = out.feet[leg] - com_h;
        }
        out.trunk_height = height_sum / N_LEGS as f64;
        let fz = Self::weight_distribution(&rel, &out.stance, kin.total_mass * GRAVITY);
        for leg in 0..N_LEGS {
            let nominal = self.nominal_feet[leg];
            let target_h = Vector3::new(nominal.x, nominal.y, -(p.trunk_height - kin.foot_radius));
            let target_b = tilt_inv * target_h;
            let ik = kin.inverse(leg, &target_b, &leg_vector(&st.q_target, leg));
            let q_target = kin.clamp_to_limits(leg, &ik.q);
            let q = s.leg_q(leg);
            let qd = s.leg_qd(leg);
            let (_, jac) = kin.foot_jacobian(leg, &q);
            // Ground reaction on the foot, base frame; the leg pushes with its opposite.
            let force_b = tilt_inv * Vector3::new(0.0, 0.0, fz[leg]);
            let feedforward = -(jac.transpose() * force_b);
            for k in 0..3 {
                let j = 3 * leg + k;
                st.q_target[j] = q_target[k];
                let limit = p.torque_limit.min(kin.legs[leg].joints[k].effort);
                let tau = p.kp[k] * (q_target[k] - q[k]) - p.kd[k] * qd[k] + feedforward[k];
                out.torque[j] = tau.clamp(-limit, limit);
            }
        }
        out
    }
}
