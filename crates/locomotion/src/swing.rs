//! Swing-foot trajectories in the world frame, recomputed every tick from the
//! lift-off point, the swing progress and a target that may move during the swing.
//! The target goes through a critically damped filter, so a target that jumps (a
//! foothold correction) moves the reference with continuous position and velocity.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// How a swing shares its progress between rising, moving and setting down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingShape {
    /// Share of the swing spent rising to the apex (and, at the end, setting down), 1.
    pub lift_share: f64,
    /// Window of the swing (start, end shares, 1) in which the foot moves horizontally.
    pub horizontal_window: (f64, f64),
}

impl SwingShape {
    /// The shape the controller flies, defined once: the FMU's config lists it, and the
    /// heuristics read it when they judge the flown swing.
    pub const NOMINAL: SwingShape = SwingShape {
        // Chosen here: the middle 30 % stays at the apex; the trot tests cross the 15 cm pallet.
        lift_share: 0.35,
        // Chosen here: it starts after most of the lift, so a foot next to a step clears its edge.
        horizontal_window: (0.15, 0.9),
    };
}

#[derive(Clone, Copy, Debug)]
pub struct SwingParams {
    /// Apex above the higher of lift-off and target, m.
    pub step_height: f64,
    /// The controller flies [`SwingShape::NOMINAL`].
    pub shape: SwingShape,
    /// Natural frequency of the target filter, rad/s.
    pub target_bandwidth: f64,
}

/// The filtered target of one swing: position and velocity, world frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TargetFilter {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
}

impl TargetFilter {
    pub fn start(at: &Vector3<f64>) -> Self {
        Self { position: (*at).into(), velocity: [0.0; 3] }
    }

    /// One step of x'' = w^2 (target - x) - 2 w x' (semi-implicit Euler, stable for w dt < 1).
    pub fn track(&mut self, target: &Vector3<f64>, bandwidth: f64, dt: f64) {
        let mut x = Vector3::from(self.position);
        let mut v = Vector3::from(self.velocity);
        let w = bandwidth;
        v += (w * w * (target - x) - 2.0 * w * v) * dt;
        x += v * dt;
        self.position = x.into();
        self.velocity = v.into();
    }

    /// Where the filter will be `horizon` seconds from now if the target stays at
    /// `target`: the critically damped response, error e(t) = (e0 + (v0 + w e0) t) e^(-w t).
    /// (The 1 ms semi-implicit steps of [`Self::track`] follow it to about w dt = 6 % of
    /// the error at any time.)
    pub fn position_after(&self, target: &Vector3<f64>, bandwidth: f64, horizon: f64) -> Vector3<f64> {
        let (w, t) = (bandwidth, horizon.max(0.0));
        let e0 = Vector3::from(self.position) - target;
        let v0 = Vector3::from(self.velocity);
        target + (e0 + (v0 + e0 * w) * t) * (-w * t).exp()
    }
}

/// Minimum-jerk blend from 0 to 1 and its derivative.
fn min_jerk(s: f64) -> (f64, f64) {
    let s = s.clamp(0.0, 1.0);
    let s2 = s * s;
    (s2 * s * (10.0 - 15.0 * s + 6.0 * s2), 30.0 * s2 * (1.0 - s) * (1.0 - s))
}

/// A min-jerk blend over the window [a, b] of the progress s, and its derivative in s.
fn window(s: f64, a: f64, b: f64) -> (f64, f64) {
    let (v, d) = min_jerk((s - a) / (b - a));
    (v, if s > a && s < b { d / (b - a) } else { 0.0 })
}

/// Reference position and velocity of a swing foot, world frame. `s` is the swing
/// progress 0..1, `duration` the swing time in s, `extra_height` a raise of the apex
/// (the stumble reflex). Vertically: rise to the apex, hold, set down on the target.
pub fn reference(p: &SwingParams, lift_off: &Vector3<f64>, target: &TargetFilter, s: f64, duration: f64, extra_height: f64) -> (Vector3<f64>, Vector3<f64>) {
    let goal = Vector3::from(target.position);
    let goal_v = Vector3::from(target.velocity);
    let (bh, dbh) = window(s, p.shape.horizontal_window.0, p.shape.horizontal_window.1);
    let mut pos = lift_off + (goal - lift_off) * bh;
    let mut vel = (goal - lift_off) * (dbh / duration) + goal_v * bh;
    let top = lift_off.z.max(goal.z) + p.step_height + extra_height;
    let (up, dup) = window(s, 0.0, p.shape.lift_share);
    let (down, ddown) = window(s, 1.0 - p.shape.lift_share, 1.0);
    // z = lift_off + (top - lift_off) up - (top - goal) down
    pos.z = lift_off.z + (top - lift_off.z) * up - (top - goal.z) * down;
    vel.z = ((top - lift_off.z) * dup - (top - goal.z) * ddown) / duration + goal_v.z * down;
    (pos, vel)
}

/// The path of a swing to a target that stays put, without a stumble raise: the foot
/// centre at progress `s`, from [`reference`] itself (what the heuristics judge when they
/// judge the flown swing).
pub fn fixed_target_path(shape: SwingShape, step_height: f64, lift_off: &Vector3<f64>, target: &Vector3<f64>, s: f64) -> Vector3<f64> {
    // The bandwidth only moves a target, and this one stays put; positions do not depend on the duration.
    let p = SwingParams { step_height, shape, target_bandwidth: 0.0 };
    reference(&p, lift_off, &TargetFilter::start(target), s, 1.0, 0.0).0
}

/// An upper bound of |d position / d s| along [`fixed_target_path`]: a min-jerk blend peaks
/// at 15/8 of its mean rate, the horizontal and the vertical motion each at its own. Points
/// 1/n apart in progress are at most this / n apart.
pub fn fixed_target_speed_bound(shape: SwingShape, step_height: f64, lift_off: &Vector3<f64>, target: &Vector3<f64>) -> f64 {
    const PEAK: f64 = 15.0 / 8.0;
    let (a, b) = shape.horizontal_window;
    let horizontal = PEAK * (target.xy() - lift_off.xy()).norm() / (b - a);
    let top = lift_off.z.max(target.z) + step_height;
    let (rise, fall) = (PEAK * (top - lift_off.z) / shape.lift_share, PEAK * (top - target.z) / shape.lift_share);
    // Rise and set-down overlap only when each takes more than half the swing.
    let vertical = if shape.lift_share <= 0.5 { rise.max(fall) } else { rise + fall };
    horizontal.hypot(vertical)
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: SwingParams = SwingParams { step_height: 0.1, shape: SwingShape::NOMINAL, target_bandwidth: 40.0 };

    #[test]
    fn starts_at_lift_off_ends_at_target_and_clears_the_apex() {
        let a = Vector3::new(0.0, 0.0, 0.02);
        let t = TargetFilter::start(&Vector3::new(0.2, 0.0, 0.02));
        let (p0, v0) = reference(&P, &a, &t, 0.0, 0.24, 0.0);
        let (p1, v1) = reference(&P, &a, &t, 1.0, 0.24, 0.0);
        let (pm, _) = reference(&P, &a, &t, 0.5, 0.24, 0.0);
        assert!((p0 - a).norm() < 1e-12 && v0.norm() < 1e-12);
        assert!((p1 - Vector3::from(t.position)).norm() < 1e-12 && v1.norm() < 1e-12);
        assert!((pm.z - 0.12).abs() < 1e-9);
    }

    #[test]
    fn velocity_is_the_derivative_of_position() {
        let a = Vector3::new(0.0, 0.1, 0.0);
        let t = TargetFilter::start(&Vector3::new(0.25, 0.12, 0.15));
        for k in 1..99 {
            let s = k as f64 / 100.0;
            let ds = 1e-6;
            let (pa, _) = reference(&P, &a, &t, s - ds, 0.3, 0.0);
            let (pb, _) = reference(&P, &a, &t, s + ds, 0.3, 0.0);
            let (_, v) = reference(&P, &a, &t, s, 0.3, 0.0);
            let num = (pb - pa) / (2.0 * ds) / 0.3;
            assert!((num - v).norm() < 1e-4, "s {s}: {num} vs {v}");
        }
    }

    #[test]
    fn a_jumping_target_moves_the_reference_smoothly() {
        let a = Vector3::zeros();
        let mut f = TargetFilter::start(&Vector3::new(0.2, 0.0, 0.0));
        let jumped = Vector3::new(0.26, 0.04, 0.0);
        let dt = 0.001;
        let (mut last_p, mut last_v) = reference(&P, &a, &f, 0.3, 0.24, 0.0);
        for k in 1..100 {
            f.track(&jumped, P.target_bandwidth, dt);
            let s = 0.3 + k as f64 * dt / 0.24;
            let (p, v) = reference(&P, &a, &f, s, 0.24, 0.0);
            assert!((p - last_p).norm() < 0.01, "position step {}", (p - last_p).norm());
            assert!((v - last_v).norm() < 0.2, "velocity step {}", (v - last_v).norm());
            last_p = p;
            last_v = v;
        }
        assert!((Vector3::from(f.position) - jumped).norm() < 0.01);
    }

    #[test]
    fn the_predicted_position_is_where_the_filter_gets() {
        let mut f = TargetFilter::start(&Vector3::new(0.2, 0.0, 0.0));
        let target = Vector3::new(0.44, -0.03, 0.15);
        f.track(&Vector3::new(0.1, 0.1, 0.0), 60.0, 0.01);
        for horizon in [0.0, 0.02, 0.036, 0.08, 0.2] {
            let predicted = f.position_after(&target, 60.0, horizon);
            let mut g = f;
            for _ in 0..(horizon / 0.001).round() as usize {
                g.track(&target, 60.0, 0.001);
            }
            let error = (Vector3::from(g.position) - target).norm().max(1e-3);
            assert!((predicted - Vector3::from(g.position)).norm() < 0.1 * error, "horizon {horizon}: {predicted} vs {:?}", g.position);
        }
    }

    #[test]
    fn the_fixed_target_path_is_the_reference_and_its_speed_bound_holds() {
        for (shape, a, t) in [
            (SwingShape::NOMINAL, Vector3::new(-0.3, 0.0, 0.022), Vector3::new(0.0, 0.02, 0.022)),
            (SwingShape::NOMINAL, Vector3::new(-0.3, 0.0, 0.022), Vector3::new(0.05, -0.1, 0.2)),
            (SwingShape::NOMINAL, Vector3::new(-0.3, 0.0, 0.022), Vector3::new(-0.1, 0.0, -0.3)),
            (SwingShape { lift_share: 0.6, horizontal_window: (0.3, 0.5) }, Vector3::zeros(), Vector3::new(0.2, 0.1, 0.1)),
        ] {
            let bound = fixed_target_speed_bound(shape, 0.15, &a, &t);
            let p = SwingParams { step_height: 0.15, shape, target_bandwidth: 40.0 };
            for k in 0..=1000 {
                let s = k as f64 / 1000.0;
                let (pos, vel) = reference(&p, &a, &TargetFilter::start(&t), s, 1.0, 0.0);
                assert_eq!(fixed_target_path(shape, 0.15, &a, &t, s), pos, "s {s}");
                assert!(vel.norm() <= bound * (1.0 + 1e-9), "s {s}: |v| {} above the bound {bound}", vel.norm());
            }
        }
    }
}
