//! Standing: every foot in contact is a stance foot whose contact force comes from
//! the trunk controller (virtual model control, gravity compensated, tau = -J^T f);
//! a foot not in contact is held at the nominal pose by joint PD until it lands.

use super::kinematics::Kinematics;
use super::state::RobotState;
use super::trunk::{desired_wrench, distribute, TrunkGains, TrunkMeasurement, TrunkReference};
use model_description::{stand_angle, N_JOINTS, N_LEGS};
use nalgebra::{Point3, Vector3};

#[derive(Clone, Copy, Debug)]
pub struct StandParams {
    pub trunk_height: f64,
    pub kp: [f64; 3],
    pub kd: [f64; 3],
    pub torque_limit: f64,
}

#[derive(Clone, Copy, Debug, Default)]
pub struct StandOutput {
    pub torque: [f64; N_JOINTS],
    pub trunk_height: f64,
    /// Foot centres in the horizontal frame.
    pub feet: [Vector3<f64>; N_LEGS],
    pub stance: [bool; N_LEGS],
}

#[derive(Clone, Debug)]
pub struct Stand {
    gains: TrunkGains,
}

/// Whole-body centre of mass in the base frame.
pub fn centre_of_mass(kin: &Kinematics, s: &RobotState) -> Vector3<f64> {
    let mut moment = kin.trunk.com * kin.trunk.mass;
    for leg in 0..N_LEGS {
        let f = kin.frames(leg, &s.leg_q(leg));
        for (k, link) in kin.legs[leg].links.iter().enumerate() {
            moment += (f.joints[k] * Point3::from(link.com)).coords * link.mass;
        }
    }
    moment / kin.total_mass
}

impl Stand {
    pub fn new(gains: TrunkGains) -> Self {
        Self { gains }
    }

    pub fn update(&self, kin: &Kinematics, p: &StandParams, s: &RobotState) -> StandOutput {
        let tilt = s.tilt();
        let tilt_inv = tilt.inverse();
        let yaw_inv = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, -s.yaw());
        let mut out = StandOutput { stance: s.contact, ..Default::default() };
        let com = tilt * centre_of_mass(kin, s);
        let n_stance = out.stance.iter().filter(|&&c| c).count();
        let mut rel = [Vector3::zeros(); N_LEGS];
        let mut height_sum = 0.0;
        let mut support = Vector3::zeros();
        for leg in 0..N_LEGS {
            out.feet[leg] = tilt * kin.foot_position(leg, &s.leg_q(leg));
            rel[leg] = out.feet[leg] - com;
            if out.stance[leg] || n_stance == 0 {
                height_sum += -out.feet[leg].z + kin.foot_radius;
                support += out.feet[leg];
            }
        }
        let counted = n_stance.max(1).min(N_LEGS) as f64;
        let counted = if n_stance == 0 { N_LEGS as f64 } else { counted };
        out.trunk_height = height_sum / counted;
        let support = support / counted;
        let (roll, pitch, _) = tilt.euler_angles();
        let meas = TrunkMeasurement {
            height: out.trunk_height,
            roll,
            pitch,
            velocity: yaw_inv * s.velocity,
            angular_velocity: tilt * s.angular_velocity,
            support_offset: support - com,
        };
        let reference = TrunkReference { height: p.trunk_height, hold_over_support: true, ..Default::default() };
        let r = tilt.to_rotation_matrix();
        let inertia_h = r.matrix() * kin.trunk_inertia * r.matrix().transpose();
        let (force, moment) = desired_wrench(&self.gains, kin.total_mass, &inertia_h, &reference, &meas);
        let forces = distribute(&self.gains, &rel, &out.stance, &force, &moment);
        for leg in 0..N_LEGS {
            let q = s.leg_q(leg);
            let qd = s.leg_qd(leg);
            let tau = if out.stance[leg] {
                let (_, jac) = kin.foot_jacobian(leg, &q);
                // The ground pushes the foot with f; the leg pushes the ground with -f.
                -(jac.transpose() * (tilt_inv * forces[leg]))
            } else {
                Vector3::from_fn(|k, _| p.kp[k] * (stand_angle(3 * leg + k) - q[k]) - p.kd[k] * qd[k])
            };
            for k in 0..3 {
                let limit = p.torque_limit.min(kin.legs[leg].joints[k].effort);
                out.torque[3 * leg + k] = tau[k].clamp(-limit, limit);
            }
        }
        out
    }
}
