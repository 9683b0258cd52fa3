//! The nominal motion the heuristics judge a cell against, in the template frame.
//!
//! Assumptions (the heuristics know the terrain only, not the robot's actual motion):
//! - **Trunk at touchdown**: horizontal, its base `trunk_height` above the reference
//!   ground, placed so that the nominal foothold (the centre cell) lies at the leg's
//!   standing foot position moved forward by `touchdown_lead` (a trot puts its feet
//!   ahead of the hips by v T_stance / 2). A corrected foothold does not move the trunk.
//! - **Lift-off**: one stride behind the nominal foothold (`stride_length` along -x), on
//!   the reference ground.
//! - **Swing** (`HeuristicParams::swing`), which knows nothing of the terrain ahead:
//!   - the **arc** (the default): the nominal elliptical swing of the paper. It rises from
//!     lift-off to `step_height` above the reference at mid-swing, then comes down to the
//!     cell. A cell above the reference is met at its height, a cell taller than the apex
//!     only from below (the nominal swing cannot clear it); over a cell below the
//!     reference the swing ends at the reference and the foot descends vertically onto it
//!     (the RCF extends the leg until touchdown);
//!   - the **flown** swing: the path the controller flies to the cell as a fixed target
//!     (`hyq_locomotion::swing::fixed_target_path` with its nominal shape: rise to
//!     `step_height` above the higher of lift-off and cell, move, set down on the cell),
//!     without the target filter or the stumble reflex. It ends on the cell, so it needs
//!     no descent.
//! - **Touchdown**: the foot sphere rests on the cell's height at the cell's centre.

use super::params::{HeuristicParams, JudgedSwing};
use super::template::{Cell, Leg};
use hyq_locomotion::swing::{self, SwingShape};
use hyq_robot::kinematics::Kinematics;
use hyq_robot::legs::{stand_angle, N_LEGS};
use nalgebra::Vector3;

/// The leg at touchdown on one cell, template frame.
#[derive(Clone, Copy, Debug)]
pub struct Touchdown {
    /// Joint angles (HAA, HFE, KFE) from inverse kinematics, rad.
    pub q: Vector3<f64>,
    /// Distance left between the reached foot and the target, m.
    pub error: f64,
    /// Every joint strictly within its URDF limits.
    pub within_limits: bool,
    /// HAA, HFE and KFE joint centres, m.
    pub joints: [Vector3<f64>; 3],
    /// Foot centre, m.
    pub foot: Vector3<f64>,
}

impl Touchdown {
    pub fn knee(&self) -> Vector3<f64> {
        self.joints[2]
    }

    /// The shin as a segment: from the knee to where the foot sphere begins, like the
    /// URDF's lower-leg collision cylinder.
    pub fn shin(&self, foot_radius: f64) -> (Vector3<f64>, Vector3<f64>) {
        let knee = self.knee();
        let along = self.foot - knee;
        let length = along.norm();
        if length <= foot_radius {
            return (knee, knee);
        }
        (knee, self.foot - along * (foot_radius / length))
    }
}

/// Sample points of the nominal swing from lift-off to a cell: lift-off excluded (the
/// foot stands there), the resting point on the cell included (a foot pressed against a
/// face beside the cell has collided with it). Points of the path at progress k / n, k = 1..n,
/// then for the arc the descent onto a lower cell.
#[derive(Clone, Debug)]
pub struct SwingPath {
    lift_off: Vector3<f64>,
    target: Vector3<f64>,
    /// Height of the arc's end over the lift-off: the cell's, or zero for a lower cell.
    end: f64,
    step_height: f64,
    swing: JudgedSwing,
    path_samples: usize,
    descent_samples: usize,
    next: usize,
}

impl SwingPath {
    pub fn lift_off(&self) -> Vector3<f64> {
        self.lift_off
    }

    pub fn target(&self) -> Vector3<f64> {
        self.target
    }

    /// Foot centre on the arc at `s` in [0, 1] (lift-off to above the cell): two
    /// quarter-ellipses meeting at the apex, the second ending at the arc's end height.
    pub fn arc(&self, s: f64) -> Vector3<f64> {
        let mut p = self.lift_off + (self.target - self.lift_off) * s;
        let bump = (std::f64::consts::PI * s).sin();
        let rise = if s <= 0.5 { self.step_height * bump } else { self.end + (self.step_height - self.end) * bump };
        p.z = self.lift_off.z + rise;
        p
    }

    /// Foot centre on the judged path at progress `s` in [0, 1] (before any descent).
    pub fn at(&self, s: f64) -> Vector3<f64> {
        match self.swing {
            JudgedSwing::Arc => self.arc(s),
            JudgedSwing::Flown => swing::fixed_target_path(SwingShape::NOMINAL, self.step_height, &self.lift_off, &self.target, s),
        }
    }

    /// n: the path's sample points lie at progress k / n, k = 1..n (any descent follows them).
    pub fn path_samples(&self) -> usize {
        self.path_samples
    }

    /// The whole nominal path, lift-off included (for drawing).
    pub fn polyline(&self) -> impl Iterator<Item = Vector3<f64>> {
        std::iter::once(self.lift_off).chain(self.clone())
    }
}

impl Iterator for SwingPath {
    type Item = Vector3<f64>;

    fn next(&mut self) -> Option<Vector3<f64>> {
        let k = self.next;
        self.next += 1;
        if k < self.path_samples {
            return Some(self.at((k + 1) as f64 / self.path_samples as f64));
        }
        // Straight down from the end of the arc onto a cell below the reference.
        let j = k + 1 - self.path_samples;
        if j <= self.descent_samples {
            let top = self.arc(1.0);
            let depth = top.z - self.target.z;
            return Some(Vector3::new(top.x, top.y, top.z - depth * j as f64 / self.descent_samples as f64));
        }
        None
    }
}

/// The nominal motion of every leg, fixed once from the kinematics and the parameters.
#[derive(Clone, Debug)]
pub struct NominalMotion {
    kin: Kinematics,
    foot_radius: f64,
    stride_length: f64,
    step_height: f64,
    path_step: f64,
    swing: JudgedSwing,
    /// Per leg, the base origin in the template frame at touchdown.
    base: [Vector3<f64>; N_LEGS],
    /// Per leg, the joint angles on the nominal foothold: the warm start of every cell's
    /// inverse kinematics, so each cell's answer is independent of the others.
    q_nominal: [Vector3<f64>; N_LEGS],
}

impl NominalMotion {
    pub fn new(kin: &Kinematics, p: &HeuristicParams) -> Result<Self, String> {
        let foot_radius = kin.foot_radius;
        let mut base = [Vector3::zeros(); N_LEGS];
        let mut q_nominal = [Vector3::zeros(); N_LEGS];
        for leg in Leg::ALL {
            let l = leg.index();
            let stand = Vector3::new(stand_angle(3 * l), stand_angle(3 * l + 1), stand_angle(3 * l + 2));
            let standing = kin.foot_position(l, &stand);
            let nominal = Vector3::new(standing.x + p.touchdown_lead, standing.y, foot_radius - p.trunk_height);
            let ik = kin.inverse(l, &nominal, &stand);
            if ik.error > p.ik_tolerance || !ik.within_limits {
                return Err(format!(
                    "{}: the nominal foothold ({:.3}, {:.3}, {:.3}) m in the base frame is out of reach; check trunk_height and touchdown_lead",
                    leg.name(),
                    nominal.x,
                    nominal.y,
                    nominal.z
                ));
            }
            // The foot centre on the nominal foothold is one foot radius above the reference.
            base[l] = Vector3::new(0.0, 0.0, foot_radius) - nominal;
            q_nominal[l] = ik.q;
        }
        Ok(Self {
            kin: kin.clone(),
            foot_radius,
            stride_length: p.stride_length,
            step_height: p.step_height,
            path_step: p.path_step,
            swing: p.swing,
            base,
            q_nominal,
        })
    }

    pub fn foot_radius(&self) -> f64 {
        self.foot_radius
    }

    /// Base origin at touchdown in the template frame, m (the trunk is horizontal).
    /// The joint limits of `leg` (HAA, HFE, KFE: lower, upper), rad.
    pub fn joint_limits(&self, leg: Leg) -> [(f64, f64); 3] {
        self.kin.legs[leg.index()].joints.each_ref().map(|j| (j.lower, j.upper))
    }

    /// Where the foot of `leg` can be within its joint limits (base frame).
    pub fn reach_shell(&self, leg: Leg) -> hyq_robot::kinematics::ReachShell {
        self.kin.reach_shell(leg.index())
    }

    pub fn base(&self, leg: Leg) -> Vector3<f64> {
        self.base[leg.index()]
    }

    /// Foot centre resting on `cell` at height `height`, template frame.
    pub fn foot_on(&self, cell: Cell, height: f64) -> Vector3<f64> {
        let p = cell.position();
        Vector3::new(p.x, p.y, height + self.foot_radius)
    }

    /// The nominal swing to a foot centre `target` (see the module documentation).
    pub fn swing(&self, target: &Vector3<f64>) -> SwingPath {
        let lift_off = Vector3::new(-self.stride_length, 0.0, self.foot_radius);
        let end = (target.z - lift_off.z).max(0.0);
        // Samples no farther apart than the step: the arc's horizontally (its points are
        // even in x, y), the flown path's in space (its blends are even in nothing, so n
        // comes from the bound of its speed in progress).
        let (path_length, depth) = match self.swing {
            JudgedSwing::Arc => ((target.xy() - lift_off.xy()).norm(), (lift_off.z - target.z).max(0.0)),
            JudgedSwing::Flown => (swing::fixed_target_speed_bound(SwingShape::NOMINAL, self.step_height, &lift_off, target), 0.0),
        };
        SwingPath {
            lift_off,
            target: *target,
            end,
            step_height: self.step_height,
            swing: self.swing,
            path_samples: ((path_length / self.path_step).ceil() as usize).max(1),
            descent_samples: (depth / self.path_step).ceil() as usize,
            next: 0,
        }
    }

    /// The leg with its foot centre on `foot` and the trunk at its nominal pose.
    pub fn touchdown(&self, leg: Leg, foot: &Vector3<f64>) -> Touchdown {
        let l = leg.index();
        let base = self.base[l];
        let ik = self.kin.inverse(l, &(foot - base), &self.q_nominal[l]);
        let frames = self.kin.frames(l, &ik.q);
        Touchdown {
            q: ik.q,
            error: ik.error,
            within_limits: ik.within_limits,
            joints: std::array::from_fn(|k| frames.joints[k].translation.vector + base),
            foot: frames.foot + base,
        }
    }

    /// Points along a segment no farther apart than the sampling step, ends included.
    pub fn segment_samples(&self, a: Vector3<f64>, b: Vector3<f64>) -> impl Iterator<Item = Vector3<f64>> {
        let n = (((b - a).norm() / self.path_step).ceil() as usize).max(1);
        (0..=n).map(move |j| a + (b - a) * (j as f64 / n as f64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motion() -> NominalMotion {
        motion_judging(JudgedSwing::Arc)
    }

    fn motion_judging(swing: JudgedSwing) -> NominalMotion {
        let kin = Kinematics::from_urdf_str(include_str!("../../../models/hyq/hyq.urdf")).unwrap();
        NominalMotion::new(&kin, &HeuristicParams { swing, ..Default::default() }).unwrap()
    }

    #[test]
    fn the_flown_path_is_the_controllers_reference_at_the_same_progress() {
        use hyq_locomotion::swing::{reference, SwingParams, TargetFilter};
        let m = motion_judging(JudgedSwing::Flown);
        let p = HeuristicParams::default();
        // The controller's own parameters: its filter and the swing's duration do not move a fixed target's path.
        let flown = SwingParams { step_height: p.step_height, shape: SwingShape::NOMINAL, target_bandwidth: 60.0 };
        let cells = [(Cell::CENTRE, 0.0), (Cell::new(3, 11).unwrap(), 0.12), (Cell::new(12, 2).unwrap(), -0.2), (Cell::new(9, 7).unwrap(), 0.3)];
        for (cell, h) in cells {
            let target = m.foot_on(cell, h);
            let path = m.swing(&target);
            let lift_off = path.lift_off();
            assert_eq!(lift_off, Vector3::new(-p.stride_length, 0.0, m.foot_radius()));
            let n = path.path_samples();
            let points: Vec<_> = path.collect();
            // The flown path ends on the cell: no descent after it.
            assert_eq!(points.len(), n, "{cell:?}");
            for (k, q) in points.iter().enumerate() {
                let (want, _) = reference(&flown, &lift_off, &TargetFilter::start(&target), (k + 1) as f64 / n as f64, 0.24, 0.0);
                assert_eq!(*q, want, "{cell:?} sample {k}");
            }
            assert!((points[n - 1] - target).norm() < 1e-12);
            let mut last = lift_off;
            for q in &points {
                assert!((q - last).norm() <= p.path_step, "{cell:?}: samples {} apart", (q - last).norm());
                last = *q;
            }
        }
    }

    #[test]
    fn nominal_touchdown_puts_the_foot_on_the_centre() {
        let m = motion();
        for leg in Leg::ALL {
            let foot = m.foot_on(Cell::CENTRE, 0.0);
            let td = m.touchdown(leg, &foot);
            assert!(td.error < 1e-9 && td.within_limits, "{leg:?} {td:?}");
            assert!((td.foot - foot).norm() < 1e-9);
            assert!((m.base(leg).z - HeuristicParams::default().trunk_height).abs() < 1e-12);
            // Front knees behind the foot, hind knees ahead of it.
            assert_eq!(td.knee().x < td.foot.x, leg.is_front(), "{leg:?}");
        }
    }

    #[test]
    fn swing_clears_flat_ground_and_descends_into_lower_cells() {
        let m = motion();
        let p = HeuristicParams::default();
        let to_centre = m.swing(&m.foot_on(Cell::CENTRE, 0.0));
        assert!((to_centre.arc(0.5).z - (p.step_height + m.foot_radius())).abs() < 1e-12);
        assert!(to_centre.clone().all(|q| q.z > m.foot_radius()));
        assert!(to_centre.clone().count() >= (p.stride_length / p.path_step) as usize - 1);
        // Into a hole 10 cm deep: arc at the reference, then straight down.
        let target = m.foot_on(Cell::CENTRE, -0.1);
        let down: Vec<_> = m.swing(&target).collect();
        assert!((down[down.len() - 1] - target).norm() < 1e-12);
        let before = down[down.len() - 2];
        assert!((before.xy() - target.xy()).norm() < 1e-12 && before.z > target.z && before.z - target.z <= p.path_step + 1e-12);
        // Onto a block: down from the apex, ending on the cell.
        let target = m.foot_on(Cell::CENTRE, 0.05);
        let up: Vec<_> = m.swing(&target).collect();
        assert!((up[up.len() - 1] - target).norm() < 1e-12);
        assert!(up[up.len() - 2].z > target.z);
        // Onto a block taller than the apex: from below, as the nominal swing cannot clear it.
        let target = m.foot_on(Cell::CENTRE, p.step_height + 0.05);
        let up: Vec<_> = m.swing(&target).collect();
        assert!(up[up.len() - 2].z < target.z);
    }
}
