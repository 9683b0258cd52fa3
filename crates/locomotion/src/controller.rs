//! The locomotion controller: standing and the trot. Each tick it advances the CPG,
//! moves every leg through stance / swing / reaching (touchdown from contact),
//! predicts footholds, computes the trunk wrench and distributes it over the stance
//! feet, and tracks swing trajectories with Cartesian PD. Allocation-free.

use super::gait::{Cpg, GaitMode, GaitParams};
use hyq_robot::kinematics::{Kinematics, LegFrames};
use hyq_robot::state::RobotState;
use super::swing::{self, SwingParams, TargetFilter};
use super::trunk::{desired_wrench, distribute, TrunkGains, TrunkMeasurement, TrunkReference};
use hyq_robot::legs::{stand_angle, N_JOINTS, N_LEGS};
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::trunk::GRAVITY;

#[derive(Clone, Copy, Debug)]
pub struct LocomotionParams {
    pub trunk_height: f64,
    /// Joint PD of legs held in the nominal pose (not in contact while standing).
    pub kp: [f64; 3],
    pub kd: [f64; 3],
    pub torque_limit: f64,
    pub gait: GaitParams,
    pub swing: SwingParams,
    /// Cartesian PD of swing feet, N/m and N s/m.
    pub swing_kp: f64,
    pub swing_kd: f64,
    /// Foothold correction for velocity error, s: k in p = p_nominal + v t_remaining + v T_st / 2 + k (v - v_cmd).
    pub foothold_gain: f64,
    /// How far below its target a late foot keeps reaching, m, and how fast, m/s.
    pub reach_depth: f64,
    pub reach_speed: f64,
    /// Acceleration limit on the velocity command, m/s^2.
    pub acceleration_limit: f64,
    /// Stumble reflex: apex raise per early contact, m, its cap, and the raise's time constant, s.
    pub stumble_raise: f64,
    pub stumble_raise_max: f64,
    pub stumble_time_constant: f64,
}

/// What the foothold adjustment is asked, once per tick for every swinging leg.
#[derive(Clone, Copy, Debug)]
pub struct FootholdQuery {
    pub leg: usize,
    /// Nominal foothold (foot centre at touchdown), world frame.
    pub nominal: Vector3<f64>,
    /// World z of the ground the foot lifted off from.
    pub ground: f64,
    /// Heading of the horizontal frame, rad.
    pub yaw: f64,
    /// Swing progress 0..1.
    pub progress: f64,
    /// The swing began this tick.
    pub new_swing: bool,
    /// The swing's target filter as it stands, its natural frequency (rad/s), and the
    /// swing time left (s): where a target would take the foot ([`FootholdQuery::landing`]).
    pub filter: TargetFilter,
    pub bandwidth: f64,
    pub remaining: f64,
    /// How far behind its reference the foot falls, s: the swing PD's time constant
    /// Kd / Kp (40 / 1500 N/m: 27 ms). A foot moving at its peak speed, 3 to 4.5 m/s,
    /// overshoots a reference that turns back by about that speed times it (10 cm, seen).
    pub lag: f64,
}

impl FootholdQuery {
    /// Where the foot sets down if the swing aims at `target` from now on: where the
    /// filtered target is one lag before the end of the swing (from 90 % of the swing on
    /// the reference is the filtered target itself, and the foot follows it that late).
    pub fn landing(&self, target: &Vector3<f64>) -> Vector3<f64> {
        self.filter.position_after(target, self.bandwidth, self.remaining - self.lag)
    }
}

/// Moves nominal footholds to better ones (the vision side plugs in here); the
/// controller itself knows nothing of terrain.
pub trait FootholdAdjuster {
    /// The foothold (foot centre, world frame) the swing should aim at.
    fn adjust(&mut self, q: &FootholdQuery) -> Vector3<f64>;
    /// Height above the lift-off ground of the terrain the swing of `leg` must clear, m
    /// (0: nothing above the ground it lifted off).
    fn clearance(&self, _leg: usize) -> f64 {
        0.0
    }
}

/// No adjustment: every swing aims at its nominal foothold.
pub struct NominalFootholds;

impl FootholdAdjuster for NominalFootholds {
    fn adjust(&mut self, q: &FootholdQuery) -> Vector3<f64> {
        q.nominal
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// Forward and lateral velocity (horizontal frame), m/s, and yaw rate, rad/s.
    pub velocity: [f64; 2],
    pub yaw_rate: f64,
    pub trot: bool,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum LegPhase {
    #[default]
    Stance,
    Swing,
    /// Swing time is over but no ground was found: keep reaching down.
    Reaching,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LegState {
    pub phase: LegPhase,
    /// Foot centre at lift-off, world frame.
    pub lift_off: [f64; 3],
    pub target: TargetFilter,
    /// Contact was lost during this swing: a new contact is a touchdown.
    pub airborne: bool,
    /// Extra depth below the target while reaching, m.
    pub reach: f64,
    /// Apex raise of the stumble reflex (a swing foot that hits something early), m,
    /// and the filtered value the trajectory uses.
    pub raise_target: f64,
    pub raise: f64,
    /// The gait scheduled this leg in swing at the last tick: lift-off happens on the
    /// schedule's edge, so a foot that touched down early stays down until its next swing.
    pub scheduled_swing: bool,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LocomotionState {
    pub cpg: Cpg,
    pub legs: [LegState; N_LEGS],
    pub initialized: bool,
    pub yaw_target: f64,
    /// Rate-limited velocity command: vx, vy (horizontal frame), yaw rate.
    pub command: [f64; 3],
    /// Integral of the horizontal velocity error while trotting, m (bounded).
    pub velocity_error_integral: [f64; 2],
}

#[derive(Clone, Copy, Debug, Default)]
pub struct LocomotionOutput {
    pub torque: [f64; N_JOINTS],
    pub trunk_height: f64,
    /// Foot centres, horizontal frame.
    pub feet: [Vector3<f64>; N_LEGS],
    pub stance: [bool; N_LEGS],
    pub phase: [f64; N_LEGS],
    /// Nominal footholds (foot centre at touchdown), world frame; the current foot in stance.
    pub foothold: [Vector3<f64>; N_LEGS],
    /// Where the swing aims: the adjusted foothold; the nominal one in stance.
    pub target: [Vector3<f64>; N_LEGS],
}

#[derive(Clone, Debug)]
pub struct Locomotion {
    gains: TrunkGains,
    /// Foot centres at the nominal pose, base frame: where footholds sit relative to the trunk.
    nominal_feet: [Vector3<f64>; N_LEGS],
}

impl Locomotion {
    pub fn new(kin: &Kinematics, gains: TrunkGains) -> Self {
        let nominal_feet = std::array::from_fn(|leg| {
            kin.foot_position(leg, &Vector3::new(stand_angle(3 * leg), stand_angle(3 * leg + 1), stand_angle(3 * leg + 2)))
        });
        Self { gains, nominal_feet }
    }

    /// Where a swinging foot should land, world frame (the RCF heuristic).
    fn predict_foothold(&self, p: &LocomotionParams, st: &LocomotionState, s: &RobotState, leg: usize, remaining: f64, lift_off_z: f64) -> Vector3<f64> {
        let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, s.yaw());
        let v = yaw.inverse() * s.velocity;
        let v_cmd = Vector3::new(st.command[0], st.command[1], 0.0);
        let v_h = Vector3::new(v.x, v.y, 0.0);
        let stance_time = p.gait.period * p.gait.duty_factor;
        let nominal = Vector3::new(self.nominal_feet[leg].x, self.nominal_feet[leg].y, 0.0);
        let offset = nominal + v_h * remaining + v_h * (stance_time / 2.0) + (v_h - v_cmd) * p.foothold_gain;
        let mut w = s.position + yaw * offset;
        w.z = lift_off_z;
        w
    }

    #[allow(clippy::too_many_arguments)]
    pub fn update(&self, kin: &Kinematics, p: &LocomotionParams, st: &mut LocomotionState, s: &RobotState, cmd: &Command, dt: f64, adjuster: &mut dyn FootholdAdjuster) -> LocomotionOutput {
        if !st.initialized {
            st.yaw_target = s.yaw();
            st.initialized = true;
        }
        // Smooth the command, then advance heading and gait.
        let wanted = [cmd.velocity[0], cmd.velocity[1], cmd.yaw_rate];
        for (c, w) in st.command.iter_mut().zip(wanted) {
            let step = p.acceleration_limit * dt;
            *c += (w - *c).clamp(-step, step);
        }
        st.yaw_target += st.command[2] * dt;
        st.cpg.advance(&p.gait, dt, cmd.trot);

        let orientation = s.orientation;
        let tilt = s.tilt();
        let tilt_inv = tilt.inverse();
        let yaw_q = UnitQuaternion::from_euler_angles(0.0, 0.0, s.yaw());
        let swing_time = p.gait.period * (1.0 - p.gait.duty_factor);
        let mut out = LocomotionOutput::default();
        // Each leg's frames once per step: the feet, the centre of mass, the Jacobians and
        // the legs' gravity torques all start from them.
        let frames: [LegFrames; N_LEGS] = std::array::from_fn(|leg| kin.frames(leg, &s.leg_q(leg)));
        let mut feet_b = [Vector3::zeros(); N_LEGS];
        for leg in 0..N_LEGS {
            feet_b[leg] = frames[leg].foot;
            out.feet[leg] = tilt * feet_b[leg];
            out.phase[leg] = st.cpg.phase[leg];
        }

        // Leg phases: lift-off from the schedule, touchdown from contact.
        let mut new_swing = [false; N_LEGS];
        for leg in 0..N_LEGS {
            let scheduled = st.cpg.scheduled_stance(&p.gait, leg);
            let progress = st.cpg.swing_progress(&p.gait, leg).unwrap_or(1.0);
            let foot_w = s.position + orientation * feet_b[leg];
            let l = &mut st.legs[leg];
            let contact = s.contact[leg];
            let lift_off = !scheduled && !l.scheduled_swing;
            l.scheduled_swing = !scheduled;
            if lift_off && l.phase != LegPhase::Swing {
                // From stance, or from reaching for ground that never came: a fresh swing.
                new_swing[leg] = true;
                *l = LegState {
                    phase: LegPhase::Swing,
                    lift_off: foot_w.into(),
                    target: TargetFilter::start(&foot_w),
                    airborne: !contact,
                    scheduled_swing: true,
                    ..Default::default()
                };
                continue;
            }
            match l.phase {
                LegPhase::Swing => {
                    let touching = contact && l.airborne;
                    l.airborne |= !contact;
                    if touching && progress > 0.6 {
                        l.phase = LegPhase::Stance;
                    } else if touching && l.raise_target < p.stumble_raise_max {
                        // Hit something on the way: lift higher over it.
                        l.raise_target = (l.raise_target + p.stumble_raise).min(p.stumble_raise_max);
                        l.airborne = false;
                    }
                    l.raise += (l.raise_target - l.raise) * (dt / p.stumble_time_constant).min(1.0);
                    if l.phase == LegPhase::Swing && scheduled {
                        l.phase = if contact { LegPhase::Stance } else { LegPhase::Reaching };
                    }
                }
                LegPhase::Reaching => {
                    l.reach = (l.reach + p.reach_speed * dt).min(p.reach_depth);
                    if contact {
                        l.phase = LegPhase::Stance;
                    }
                }
                _ => {}
            }
        }
        for leg in 0..N_LEGS {
            let l = st.legs[leg];
            out.stance[leg] = l.phase == LegPhase::Stance;
            match l.phase {
                LegPhase::Stance => {
                    out.foothold[leg] = s.position + orientation * feet_b[leg];
                    out.target[leg] = out.foothold[leg];
                }
                LegPhase::Swing => {
                    let progress = st.cpg.swing_progress(&p.gait, leg).unwrap_or(1.0);
                    out.foothold[leg] = self.predict_foothold(p, st, s, leg, (1.0 - progress) * swing_time, l.lift_off[2]);
                    let query = FootholdQuery {
                        leg,
                        nominal: out.foothold[leg],
                        ground: l.lift_off[2] - kin.foot_radius,
                        yaw: s.yaw(),
                        progress,
                        new_swing: new_swing[leg],
                        filter: l.target,
                        bandwidth: p.swing.target_bandwidth,
                        remaining: (1.0 - progress) * swing_time,
                        lag: p.swing_kd / p.swing_kp,
                    };
                    out.target[leg] = adjuster.adjust(&query);
                    // Raise the apex (through the stumble reflex's smoothed raise, which never
                    // falls within a swing) so that it clears the terrain by the step height.
                    let above = out.target[leg].z.max(l.lift_off[2]) - query.ground - kin.foot_radius;
                    let raise = &mut st.legs[leg].raise_target;
                    *raise = raise.max(adjuster.clearance(leg) - above);
                }
                LegPhase::Reaching => {
                    out.foothold[leg] = Vector3::from(l.target.position);
                    out.target[leg] = out.foothold[leg];
                }
            }
        }

        // Trunk: height over the stance feet, attitude level, velocity or support hold.
        let standing = st.cpg.mode == GaitMode::Standing;
        let com = tilt * kin.centre_of_mass_in(&frames);
        let mut rel = [Vector3::zeros(); N_LEGS];
        let (mut height_sum, mut support, mut count) = (0.0, Vector3::zeros(), 0usize);
        let mut loaded = out.stance;
        if standing {
            // A standing leg pushes only once it touches.
            for leg in 0..N_LEGS {
                loaded[leg] &= s.contact[leg];
            }
        }
        for leg in 0..N_LEGS {
            rel[leg] = out.feet[leg] - com;
            if loaded[leg] {
                height_sum += -out.feet[leg].z + kin.foot_radius;
                support += out.feet[leg];
                count += 1;
            }
        }
        if count == 0 {
            for leg in 0..N_LEGS {
                height_sum += -out.feet[leg].z + kin.foot_radius;
                support += out.feet[leg];
            }
            count = N_LEGS;
        }
        out.trunk_height = height_sum / count as f64;
        let support = support / count as f64;
        let (roll, pitch, _) = tilt.euler_angles();
        let yaw_error = (st.yaw_target - s.yaw() + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        let v_h = yaw_q.inverse() * s.velocity;
        if standing {
            st.velocity_error_integral = [0.0; 2];
        } else {
            // Anti-windup: the integral stops where its term reaches the trunk's bound.
            let limit = self.gains.velocity_integral_limit / self.gains.velocity_ki.max(1e-9);
            for (k, e) in st.velocity_error_integral.iter_mut().enumerate() {
                *e = (*e + (st.command[k] - v_h[k]) * dt).clamp(-limit, limit);
            }
        }
        let meas = TrunkMeasurement {
            height: out.trunk_height,
            roll,
            pitch,
            yaw_error,
            velocity: v_h,
            angular_velocity: tilt * s.angular_velocity,
            support_offset: support - com,
            velocity_error_integral: Vector3::new(st.velocity_error_integral[0], st.velocity_error_integral[1], 0.0),
        };
        let reference = TrunkReference {
            height: p.trunk_height,
            velocity: Vector3::new(st.command[0], st.command[1], 0.0),
            yaw_rate: st.command[2],
            hold_over_support: standing,
        };
        let r = tilt.to_rotation_matrix();
        let inertia_h = r.matrix() * kin.trunk_inertia * r.matrix().transpose();
        let (force, moment) = desired_wrench(&self.gains, kin.total_mass, &inertia_h, &reference, &meas);
        let forces = distribute(&self.gains, &rel, &loaded, &force, &moment);

        let gravity_b = orientation.inverse() * Vector3::new(0.0, 0.0, -GRAVITY);
        for leg in 0..N_LEGS {
            let q = s.leg_q(leg);
            let qd = s.leg_qd(leg);
            let jac = kin.jacobian(leg, &frames[leg]);
            let l = &mut st.legs[leg];
            let tau = if loaded[leg] {
                // The ground pushes the foot with f; the leg pushes the ground with -f.
                -(jac.transpose() * (tilt_inv * forces[leg]))
            } else if l.phase == LegPhase::Stance {
                Vector3::from_fn(|k, _| p.kp[k] * (stand_angle(3 * leg + k) - q[k]) - p.kd[k] * qd[k])
            } else {
                let progress = if l.phase == LegPhase::Reaching { 1.0 } else { st.cpg.swing_progress(&p.gait, leg).unwrap_or(1.0) };
                if l.phase == LegPhase::Swing {
                    l.target.track(&out.target[leg], p.swing.target_bandwidth, dt);
                }
                let (mut pos_w, mut vel_w) = swing::reference(&p.swing, &Vector3::from(l.lift_off), &l.target, progress, swing_time, l.raise);
                if l.phase == LegPhase::Reaching {
                    pos_w.z -= l.reach;
                    vel_w = Vector3::new(0.0, 0.0, -p.reach_speed);
                }
                // Cartesian PD in the base frame, relative to the moving trunk.
                let inv = orientation.inverse();
                let p_des = inv * (pos_w - s.position);
                let v_des = inv * (vel_w - s.velocity) - s.angular_velocity.cross(&feet_b[leg]);
                let v_foot = jac * qd;
                let f = (p_des - feet_b[leg]) * p.swing_kp + (v_des - v_foot) * p.swing_kd;
                jac.transpose() * f + kin.gravity_torque_in(leg, &frames[leg], &gravity_b)
            };
            for k in 0..3 {
                let limit = p.torque_limit.min(kin.legs[leg].joints[k].effort);
                out.torque[3 * leg + k] = tau[k].clamp(-limit, limit);
            }
        }
        out
    }
}
