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

/// Bounds, from outside, of where a leg's foot centre can be with every joint within its
/// limits (the base frame): HFE's centre circles HAA's axis at a fixed radius and height
/// along it, and the foot lies between `min` and `max` from HFE's centre (the knee's
/// range). HFE's own limits and HAA's are not used, so a target outside this shell is out
/// of reach for certain, one inside it may or may not be reachable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReachShell {
    /// HAA's centre and axis (unit), base frame.
    pub centre: Vector3<f64>,
    pub axis: Vector3<f64>,
    /// HFE's centre: along the axis from HAA's centre, and away from the axis, m.
    pub hfe_axial: f64,
    pub hfe_radius: f64,
    /// Nearest and farthest the foot centre gets from HFE's centre, m.
    pub min: f64,
    pub max: f64,
}

impl ReachShell {
    /// Whether no configuration within the joint limits puts the foot centre within
    /// `tolerance` of `target` (base frame), for certain (a hair of rounding spared).
    pub fn excludes(&self, target: &Vector3<f64>, tolerance: f64) -> bool {
        let t = target - self.centre;
        let along = t.dot(&self.axis) - self.hfe_axial;
        let away = (t - self.axis * t.dot(&self.axis)).norm();
        // From the target to HFE's circle: nearest and farthest.
        let near = (along * along + (away - self.hfe_radius).powi(2)).sqrt();
        let far = (along * along + (away + self.hfe_radius).powi(2)).sqrt();
        const ROUNDING: f64 = 1e-9;
        near > self.max + tolerance + ROUNDING || far < self.min - tolerance - ROUNDING
    }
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
        (f.foot, self.jacobian(leg, &f))
    }

    /// The foot's Jacobian d(foot)/dq of `leg` in its frames `f` (from [`Kinematics::frames`]).
    pub fn jacobian(&self, leg: usize, f: &LegFrames) -> Matrix3<f64> {
        let mut jac = Matrix3::zeros();
        for k in 0..3 {
            let axis = f.joints[k].rotation * self.legs[leg].joints[k].axis.into_inner();
            let r = f.foot - f.joints[k].translation.vector;
            jac.set_column(k, &axis.cross(&r));
        }
        jac
    }

    /// Damped least-squares inverse kinematics from `guess`; allocation-free.
    pub fn inverse(&self, leg: usize, target: &Vector3<f64>, guess: &Vector3<f64>) -> IkSolution {
        const ITERATIONS: usize = 30;
        const TOLERANCE: f64 = 1e-9;
        // Damping keeps steps bounded near singular (fully stretched) configurations.
        const DAMPING2: f64 = 1e-6;
        const MAX_STEP: f64 = 0.5;
        let mut q = *guess;
        let mut error = f64::INFINITY;
        for i in 0..ITERATIONS {
            let (p, j) = self.foot_jacobian(leg, &q);
            let e = target - p;
            error = e.norm();
            // No step after the last error: the limits are judged on the pose it measures.
            if error < TOLERANCE || i + 1 == ITERATIONS {
                break;
            }
            let jjt = j * j.transpose() + Matrix3::identity() * DAMPING2;
            match jjt.try_inverse() {
                // A step is at most MAX_STEP per joint: near a singularity (the foot close to
                // HAA's axis) an undamped-enough step can spin a joint by whole turns, onto
                // an angle outside its limits for the same pose, or onto the other knee branch.
                Some(inv) => {
                    let step = j.transpose() * (inv * e);
                    q += step * (MAX_STEP / step.amax()).min(1.0);
                }
                None => break,
            }
        }
        let within_limits = self.legs[leg].joints.iter().enumerate().all(|(k, jm)| q[k] > jm.lower && q[k] < jm.upper);
        IkSolution { q, error, within_limits }
    }

    /// Joint torques that hold the leg's own links against gravity `g` (base frame).
    pub fn gravity_torque(&self, leg: usize, q: &Vector3<f64>, g: &Vector3<f64>) -> Vector3<f64> {
        self.gravity_torque_in(leg, &self.frames(leg, q), g)
    }

    /// [`Kinematics::gravity_torque`] with the leg's frames `f` already computed.
    pub fn gravity_torque_in(&self, leg: usize, f: &LegFrames, g: &Vector3<f64>) -> Vector3<f64> {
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
        self.centre_of_mass_in(&std::array::from_fn(|leg| self.frames(leg, &Vector3::new(q[3 * leg], q[3 * leg + 1], q[3 * leg + 2]))))
    }

    /// [`Kinematics::centre_of_mass`] with every leg's frames already computed.
    pub fn centre_of_mass_in(&self, frames: &[LegFrames; N_LEGS]) -> Vector3<f64> {
        let mut moment = self.trunk.com * self.trunk.mass;
        for (leg, f) in frames.iter().enumerate() {
            for (k, link) in self.legs[leg].links.iter().enumerate() {
                moment += (f.joints[k] * Point3::from(link.com)).coords * link.mass;
            }
        }
        moment / self.total_mass
    }

    /// The shell that holds the foot of `leg` at every configuration within its joint
    /// limits (see [`ReachShell`]).
    pub fn reach_shell(&self, leg: usize) -> ReachShell {
        let [haa, hfe, kfe] = &self.legs[leg].joints;
        let axis = haa.origin.rotation * haa.axis.into_inner();
        // HFE's centre about HAA's axis: it circles it, at a fixed height along the axis.
        let o = haa.axis.into_inner();
        let hfe_at = hfe.origin.translation.vector;
        let hfe_axial = hfe_at.dot(&o);
        let hfe_radius = (hfe_at - o * hfe_axial).norm();
        // The foot from HFE's centre is L1 + R(k, q) L2 (q the knee's angle), so its
        // distance there is a function of the knee alone: |L1|^2 + |L2|^2 + 2 (P cos q + Q sin q + S).
        let l1 = kfe.origin.rotation.inverse() * kfe.origin.translation.vector;
        let l2 = self.legs[leg].foot.translation.vector;
        let k = kfe.axis.into_inner();
        let (p, q, s) = (l1.dot(&l2) - l1.dot(&k) * k.dot(&l2), l1.dot(&k.cross(&l2)), l1.dot(&k) * k.dot(&l2));
        let d2 = |a: f64| l1.norm_squared() + l2.norm_squared() + 2.0 * (p * a.cos() + q * a.sin() + s);
        let stationary = q.atan2(p);
        let mut candidates = vec![kfe.lower, kfe.upper];
        for n in -3..=3 {
            let a = stationary + n as f64 * std::f64::consts::PI;
            if a > kfe.lower && a < kfe.upper {
                candidates.push(a);
            }
        }
        let (min2, max2) = candidates.iter().map(|&a| d2(a).max(0.0)).fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        ReachShell { centre: haa.origin.translation.vector, axis, hfe_axial, hfe_radius, min: min2.sqrt(), max: max2.sqrt() }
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
    fn the_reach_shell_holds_every_foot_within_the_limits() {
        let k = kin();
        let mut state = 7u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for leg in 0..N_LEGS {
            let shell = k.reach_shell(leg);
            let j = &k.legs[leg].joints;
            for _ in 0..20_000 {
                let q = Vector3::from_fn(|i, _| j[i].lower + (j[i].upper - j[i].lower) * next());
                assert!(!shell.excludes(&k.foot_position(leg, &q), 0.0), "leg {leg}: {q:?}");
            }
            // At the hip, and a metre away: out of reach.
            assert!(shell.excludes(&j[0].origin.translation.vector, 0.001));
            assert!(shell.excludes(&(j[0].origin.translation.vector + Vector3::new(0.0, 0.0, -1.0)), 0.001));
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
