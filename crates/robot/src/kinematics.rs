//! Leg kinematics read from the URDF: forward kinematics, foot Jacobians, inverse
//! kinematics. Nothing here repeats a length or an angle of HyQ: the chain, the
//! joint limits, the foot radius and the masses all come from the URDF file.

use crate::legs::{JOINTS, LEGS, N_LEGS};
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// One revolute joint: its fixed origin in the parent link, its axis, its limits.
#[derive(Clone, Debug)]
pub struct RevoluteJoint {
    pub origin: Isometry3<f64>,
    pub axis: Unit<Vector3<f64>>,
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
}

/// A point mass of a link: mass and centre of mass in the link frame.
#[derive(Clone, Copy, Debug)]
pub struct LinkMass {
    pub mass: f64,
    pub com: Vector3<f64>,
}

/// HAA -> HFE -> KFE -> foot of one leg.
#[derive(Clone, Debug)]
pub struct LegChain {
    pub joints: [RevoluteJoint; 3],
    /// Fixed transform from the lower-leg link to the foot centre.
    pub foot: Isometry3<f64>,
    /// Masses of the links moved by each joint (hip assembly, upper leg, lower leg).
    pub links: [LinkMass; 3],
}

/// Frames of one leg at a joint configuration, in the base frame.
#[derive(Clone, Copy, Debug)]
pub struct LegFrames {
    /// Joint frames after rotation: HAA, HFE, KFE (their origins are the joint centres).
    pub joints: [Isometry3<f64>; 3],
    pub foot: Vector3<f64>,
}

/// Result of inverse kinematics.
#[derive(Clone, Copy, Debug)]
pub struct IkSolution {
    pub q: Vector3<f64>,
    /// Remaining distance between the reached foot and the target, m.
    pub error: f64,
    /// Every joint strictly within its URDF limits.
    pub within_limits: bool,
}

#[derive(Clone, Debug)]
pub struct Kinematics {
    pub legs: [LegChain; N_LEGS],
    pub foot_radius: f64,
    pub trunk: LinkMass,
    /// Trunk inertia about its centre of mass, trunk frame, kg m^2.
    pub trunk_inertia: Matrix3<f64>,
    pub total_mass: f64,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        // URDF rpy: fixed axes X, then Y, then Z; nalgebra applies roll, pitch, yaw in that order.
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

fn link_mass(link: &urdf_rs::Link) -> LinkMass {
    let o = &link.inertial.origin.xyz;
    LinkMass { mass: link.inertial.mass.value, com: Vector3::new(o[0], o[1], o[2]) }
}

impl Kinematics {
    pub fn from_urdf_file(path: &std::path::Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read URDF {}: {e}", path.display()))?;
        Self::from_urdf_str(&text)
    }

    pub fn from_urdf_str(text: &str) -> Result<Self, String> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| format!("invalid URDF: {e}"))?;
        let link = |name: &str| {
            robot.links.iter().find(|l| l.name == name).ok_or_else(|| format!("URDF has no link {name}"))
        };
        let joint = |name: &str| {
            robot.joints.iter().find(|j| j.name == name).ok_or_else(|| format!("URDF has no joint {name}"))
        };
        let mut legs = Vec::with_capacity(N_LEGS);
        let mut foot_radius = None;
        for leg in LEGS {
            let mut joints = Vec::with_capacity(3);
            let mut links = Vec::with_capacity(3);
            let mut child = String::new();
            for j in JOINTS {
                let uj = joint(&format!("{leg}_{j}"))?;
                if !matches!(uj.joint_type, urdf_rs::JointType::Revolute) {
                    return Err(format!("joint {leg}_{j} is not revolute"));
                }
                let a = &uj.axis.xyz;
                joints.push(RevoluteJoint {
                    origin: pose(&uj.origin),
                    axis: Unit::new_normalize(Vector3::new(a[0], a[1], a[2])),
                    lower: uj.limit.lower,
                    upper: uj.limit.upper,
                    effort: uj.limit.effort,
                });
                child = uj.child.link.clone();
                links.push(link_mass(link(&child)?));
            }
            let foot_joint = robot
                .joints
                .iter()
                .find(|j| j.parent.link == child && matches!(j.joint_type, urdf_rs::JointType::Fixed))
                .ok_or_else(|| format!("URDF has no fixed foot joint below {child}"))?;
            let foot_link = link(&foot_joint.child.link)?;
            for c in &foot_link.collision {
                if let urdf_rs::Geometry::Sphere { radius } = c.geometry {
                    foot_radius = Some(radius);
                }
            }
            legs.push(LegChain {
                joints: [joints[0].clone(), joints[1].clone(), joints[2].clone()],
                foot: pose(&foot_joint.origin),
                links: [links[0], links[1], links[2]],
            });
        }
        let trunk_link = link("trunk")?;
        let trunk = link_mass(trunk_link);
        let i = &trunk_link.inertial.inertia;
        let trunk_inertia = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
        let total_mass = robot.links.iter().map(|l| l.inertial.mass.value).sum();
        let legs: [LegChain; N_LEGS] = legs.try_into().map_err(|_| "leg count".to_string())?;
        Ok(Self {
            legs,
            foot_radius: foot_radius.ok_or("URDF foot links have no sphere collision")?,
            trunk,
            trunk_inertia,
            total_mass,
        })
    }

    /// Joint frames and foot centre of `leg` in the base frame.
    pub fn frames(&self, leg: usize, q: &Vector3<f64>) -> LegFrames {
        let chain = &self.legs[leg];
        let mut t = Isometry3::identity();
        let mut joints = [Isometry3::identity(); 3];
        for (k, j) in chain.joints.iter().enumerate() {
            t = t * j.origin * UnitQuaternion::from_axis_angle(&j.axis, q[k]);
            joints[k] = t;
        }
        let foot = (t * chain.foot).translation.vector;
        LegFrames { joints, foot }
    }

    /// Foot centre of `leg` in the base frame.
    pub fn foot_position(&self, leg: usize, q: &Vector3<f64>) -> Vector3<f64> {
        self.frames(leg, q).foot
    }

    /// Foot centre and its Jacobian d(foot)/dq in the base frame.
    pub fn foot_jacobian(&self, leg: usize, q: &Vector3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
        let f = self.frames(leg, q);
        let mut jac = Matrix3::zeros();
        for k in 0..3 {
            let axis = f.joints[k].rotation * self.legs[leg].joints[k].axis.into_inner();
            let r = f.foot - f.joints[k].translation.vector;
            jac.set_column(k, &axis.cross(&r));
        }
        (f.foot, jac)
    }

    /// Damped least-squares inverse kinematics from `guess`; allocation-free.
    pub fn inverse(&self, leg: usize, target: &Vector3<f64>, guess: &Vector3<f64>) -> IkSolution {
        const ITERATIONS: usize = 30;
        const TOLERANCE: f64 = 1e-9;
        // Damping keeps steps bounded near singular (fully stretched) configurations.
        const DAMPING2: f64 = 1e-6;
        let mut q = *guess;
        let mut error = f64::INFINITY;
        for _ in 0..ITERATIONS {
            let (p, j) = self.foot_jacobian(leg, &q);
            let e = target - p;
            error = e.norm();
            if error < TOLERANCE {
                break;
            }
            let jjt = j * j.transpose() + Matrix3::identity() * DAMPING2;
            match jjt.try_inverse() {
                Some(inv) => q += j.transpose() * (inv * e),
                None => break,
            }
        }
        let within_limits = self.legs[leg].joints.iter().enumerate().all(|(k, jm)| q[k] > jm.lower && q[k] < jm.upper);
        IkSolution { q, error, within_limits }
    }

    /// Joint torques that hold the leg's own links against gravity `g` (base frame).
    pub fn gravity_torque(&self, leg: usize, q: &Vector3<f64>, g: &Vector3<f64>) -> Vector3<f64> {
        let f = self.frames(leg, q);
        let chain = &self.legs[leg];
        let mut tau = Vector3::zeros();
        for (k, link) in chain.links.iter().enumerate() {
            let c = (f.joints[k] * Point3::from(link.com)).coords;
            let weight = g * link.mass;
            for j in 0..=k {
                let axis = f.joints[j].rotation * chain.joints[j].axis.into_inner();
                tau[j] -= axis.dot(&(c - f.joints[j].translation.vector).cross(&weight));
            }
        }
        tau
    }

    /// Whole-body centre of mass in the base frame at joint angles `q` (leg-major).
    pub fn centre_of_mass(&self, q: &[f64; 12]) -> Vector3<f64> {
        let mut moment = self.trunk.com * self.trunk.mass;
        for leg in 0..N_LEGS {
            let ql = Vector3::new(q[3 * leg], q[3 * leg + 1], q[3 * leg + 2]);
            let f = self.frames(leg, &ql);
            for (k, link) in self.legs[leg].links.iter().enumerate() {
                moment += (f.joints[k] * Point3::from(link.com)).coords * link.mass;
            }
        }
        moment / self.total_mass
    }

    /// Clamp a joint configuration of `leg` into its URDF limits.
    pub fn clamp_to_limits(&self, leg: usize, q: &Vector3<f64>) -> Vector3<f64> {
        let j = &self.legs[leg].joints;
        Vector3::new(q[0].clamp(j[0].lower, j[0].upper), q[1].clamp(j[1].lower, j[1].upper), q[2].clamp(j[2].lower, j[2].upper))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::legs::stand_angle;

    fn kin() -> Kinematics {
        Kinematics::from_urdf_str(include_str!("../../../models/hyq/hyq.urdf")).unwrap()
    }

    fn stand(leg: usize) -> Vector3<f64> {
        Vector3::new(stand_angle(3 * leg), stand_angle(3 * leg + 1), stand_angle(3 * leg + 2))
    }

    #[test]
    fn stand_pose_puts_feet_below_hips_mirrored() {
        let k = kin();
        let lf = k.foot_position(0, &stand(0));
        let rh = k.foot_position(3, &stand(3));
        assert!((lf.z + 0.574).abs() < 2e-3, "{lf}");
        assert!((lf.x - 0.367).abs() < 2e-3 && (lf.y - 0.323).abs() < 2e-3, "{lf}");
        assert!((rh + Vector3::new(lf.x, lf.y, -lf.z)).norm() < 1e-9, "{rh} vs {lf}");
        assert!((k.total_mass - 86.756).abs() < 1e-6);
        assert!((k.foot_radius - 0.02175).abs() < 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let k = kin();
        for leg in 0..4 {
            let q = stand(leg) + Vector3::new(0.1, -0.2, 0.15);
            let (_, j) = k.foot_jacobian(leg, &q);
            for c in 0..3 {
                let mut dq = Vector3::zeros();
                dq[c] = 1e-6;
                let num = (k.foot_position(leg, &(q + dq)) - k.foot_position(leg, &(q - dq))) / 2e-6;
                assert!((num - j.column(c)).norm() < 1e-6, "leg {leg} col {c}");
            }
        }
    }

    #[test]
    fn gravity_torque_matches_virtual_work() {
        // Holding the links against gravity takes tau = +dV/dq (V the potential energy).
        let k = kin();
        let g = Vector3::new(0.0, 0.0, -9.81);
        let potential = |leg: usize, q: &Vector3<f64>| {
            let f = k.frames(leg, q);
            k.legs[leg].links.iter().enumerate().map(|(i, l)| -l.mass * g.dot(&(f.joints[i] * Point3::from(l.com)).coords)).sum::<f64>()
        };
        for leg in 0..4 {
            let q = stand(leg) + Vector3::new(0.05, 0.1, -0.1);
            let tau = k.gravity_torque(leg, &q, &g);
            for c in 0..3 {
                let mut dq = Vector3::zeros();
                dq[c] = 1e-6;
                let dv = (potential(leg, &(q + dq)) - potential(leg, &(q - dq))) / 2e-6;
                assert!((tau[c] - dv).abs() < 1e-5, "leg {leg} joint {c}: {} vs {dv}", tau[c]);
            }
        }
    }

    #[test]
    fn inverse_recovers_a_reachable_foot() {
        let k = kin();
        for leg in 0..4 {
            let q_true = stand(leg) + Vector3::new(-0.1, 0.2, if leg < 2 { -0.3 } else { 0.3 });
            let target = k.foot_position(leg, &q_true);
            let s = k.inverse(leg, &target, &stand(leg));
            assert!(s.error < 1e-8 && s.within_limits, "leg {leg}: {s:?}");
            assert!((k.foot_position(leg, &s.q) - target).norm() < 1e-8);
        }
        // Two metres away: unreachable, and the solver says so.
        let s = k.inverse(0, &Vector3::new(2.0, 0.0, -2.0), &stand(0));
        assert!(s.error > 0.5);
    }
}
