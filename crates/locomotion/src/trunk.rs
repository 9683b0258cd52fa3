//! Trunk stabilisation by virtual model control: a desired trunk wrench from PD on
//! height, attitude and velocity plus gravity compensation, distributed over the
//! stance feet as contact forces (weighted least squares, unilateral, friction-clipped).

use nalgebra::{SMatrix, SVector, Matrix3, Vector3};
use hyq_robot::legs::N_LEGS;

pub const GRAVITY: f64 = 9.81;

/// Gains of the trunk controller, chosen by the caller (the FMU's, with their reasons, in
/// hyq_vfa's config.rs).
#[derive(Clone, Copy, Debug)]
pub struct TrunkGains {
    /// Height PD, 1/s^2 and 1/s (acceleration per metre, per m/s).
    pub height_kp: f64,
    pub height_kd: f64,
    /// Roll/pitch PD, 1/s^2 and 1/s, multiplied by the trunk inertia.
    pub attitude_kp: f64,
    pub attitude_kd: f64,
    /// Horizontal velocity tracking, 1/s, and its integral, 1/s^2 (removes the lag that
    /// friction and the gait's own dynamics leave with a proportional term alone).
    pub velocity_gain: f64,
    pub velocity_ki: f64,
    /// Bound on the integral term's acceleration, m/s^2.
    pub velocity_integral_limit: f64,
    /// Horizontal position of the trunk over its support, 1/s^2 (standing only).
    pub support_kp: f64,
    /// Yaw PD: heading error, 1/s^2, and yaw-rate tracking, 1/s.
    pub yaw_kp: f64,
    pub yaw_rate_gain: f64,
    /// Least-squares weights: force rows, moment rows, regularisation.
    pub force_weight: f64,
    pub moment_weight: f64,
    pub regularisation: f64,
    /// Smallest vertical force on a stance foot, N: keeps it loaded.
    pub min_normal_force: f64,
    /// Friction coefficient the tangential forces are clipped to (below the ground's).
    pub friction: f64,
}

/// What the trunk should do, in the horizontal frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct TrunkReference {
    pub height: f64,
    pub velocity: Vector3<f64>,
    pub yaw_rate: f64,
    /// Standing: hold the centre of mass over the support centre instead of tracking velocity.
    pub hold_over_support: bool,
}

/// The measured trunk, in the horizontal frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct TrunkMeasurement {
    pub height: f64,
    pub roll: f64,
    pub pitch: f64,
    /// Heading target minus heading, rad.
    pub yaw_error: f64,
    /// Linear velocity, horizontal frame.
    pub velocity: Vector3<f64>,
    /// Angular velocity, horizontal frame.
    pub angular_velocity: Vector3<f64>,
    /// Centre of the stance feet relative to the centre of mass (horizontal frame).
    pub support_offset: Vector3<f64>,
    /// Time integral of the horizontal velocity error (reference - measured), m.
    pub velocity_error_integral: Vector3<f64>,
}

/// Desired net force and moment on the trunk about the centre of mass, horizontal frame.
pub fn desired_wrench(g: &TrunkGains, mass: f64, inertia_h: &Matrix3<f64>, r: &TrunkReference, m: &TrunkMeasurement) -> (Vector3<f64>, Vector3<f64>) {
    let mut acc = Vector3::zeros();
    let horizontal = if r.hold_over_support {
        Vector3::new(m.support_offset.x, m.support_offset.y, 0.0) * g.support_kp - m.velocity * g.velocity_gain
    } else {
        let integral = m.velocity_error_integral * g.velocity_ki;
        (r.velocity - m.velocity) * g.velocity_gain + integral.map(|a| a.clamp(-g.velocity_integral_limit, g.velocity_integral_limit))
    };
    acc.x = horizontal.x;
    acc.y = horizontal.y;
    acc.z = g.height_kp * (r.height - m.height) - g.height_kd * m.velocity.z;
    let alpha = Vector3::new(
        -g.attitude_kp * m.roll - g.attitude_kd * m.angular_velocity.x,
        -g.attitude_kp * m.pitch - g.attitude_kd * m.angular_velocity.y,
        g.yaw_kp * m.yaw_error + g.yaw_rate_gain * (r.yaw_rate - m.angular_velocity.z),
    );
    let force = mass * (acc + Vector3::new(0.0, 0.0, GRAVITY));
    (force, inertia_h * alpha)
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Contact forces (horizontal frame) on the stance feet that best produce the wrench;
/// `feet` are positions relative to the centre of mass. Swing feet get zero.
pub fn distribute(g: &TrunkGains, feet: &[Vector3<f64>; N_LEGS], stance: &[bool; N_LEGS], force: &Vector3<f64>, moment: &Vector3<f64>) -> [Vector3<f64>; N_LEGS] {
    let mut a = SMatrix::<f64, 6, 12>::zeros();
    for leg in 0..N_LEGS {
        if stance[leg] {
            a.fixed_view_mut::<3, 3>(0, 3 * leg).copy_from(&Matrix3::identity());
            a.fixed_view_mut::<3, 3>(3, 3 * leg).copy_from(&skew(&feet[leg]));
        }
    }
    let mut w = SVector::<f64, 6>::zeros();
    w.fixed_rows_mut::<3>(0).copy_from(force);
    w.fixed_rows_mut::<3>(3).copy_from(moment);
    let weights = SVector::<f64, 6>::from_column_slice(&[g.force_weight, g.force_weight, g.force_weight, g.moment_weight, g.moment_weight, g.moment_weight]);
    let aw = a.transpose() * SMatrix::<f64, 6, 6>::from_diagonal(&weights);
    let h = aw * a + SMatrix::<f64, 12, 12>::identity() * g.regularisation;
    let rhs = aw * w;
    let f = match h.cholesky() {
        Some(c) => c.solve(&rhs),
        None => SVector::<f64, 12>::zeros(),
    };
    let mut out = [Vector3::zeros(); N_LEGS];
    for leg in 0..N_LEGS {
        if !stance[leg] {
            continue;
        }
        let mut fl = Vector3::new(f[3 * leg], f[3 * leg + 1], f[3 * leg + 2]);
        fl.z = fl.z.max(g.min_normal_force);
        let tangential = (fl.x * fl.x + fl.y * fl.y).sqrt();
        let cap = g.friction * fl.z;
        if tangential > cap {
            fl.x *= cap / tangential;
            fl.y *= cap / tangential;
        }
        out[leg] = fl;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FACTS.md's distribution settings; the PD gains do not enter `distribute`.
    const G: TrunkGains = TrunkGains {
        height_kp: 0.0, height_kd: 0.0, attitude_kp: 0.0, attitude_kd: 0.0, velocity_gain: 0.0, velocity_ki: 0.0,
        velocity_integral_limit: 0.0, support_kp: 0.0, yaw_kp: 0.0, yaw_rate_gain: 0.0,
        force_weight: 1.0, moment_weight: 10.0, regularisation: 1e-3, min_normal_force: 5.0, friction: 0.6,
    };

    #[test]
    fn four_feet_carry_the_weight_without_moment() {
        let g = G;
        let feet = [Vector3::new(0.37, 0.32, -0.57), Vector3::new(0.37, -0.32, -0.57), Vector3::new(-0.37, 0.32, -0.57), Vector3::new(-0.37, -0.32, -0.57)];
        let f = distribute(&g, &feet, &[true; 4], &Vector3::new(0.0, 0.0, 850.0), &Vector3::zeros());
        let total: Vector3<f64> = f.iter().sum();
        assert!((total - Vector3::new(0.0, 0.0, 850.0)).norm() < 1.0, "{total}");
        for fl in &f {
            assert!((fl.z - 212.5).abs() < 1.0, "{fl}");
        }
    }

    #[test]
    fn swing_feet_get_nothing_and_normal_forces_stay_positive() {
        let g = G;
        let feet = [Vector3::new(0.37, 0.32, -0.57), Vector3::new(0.37, -0.32, -0.57), Vector3::new(-0.37, 0.32, -0.57), Vector3::new(-0.37, -0.32, -0.57)];
        let stance = [true, false, false, true];
        let f = distribute(&g, &feet, &stance, &Vector3::new(0.0, 0.0, 850.0), &Vector3::new(0.0, -300.0, 0.0));
        assert_eq!(f[1], Vector3::zeros());
        assert!(f[0].z >= g.min_normal_force && f[3].z >= g.min_normal_force);
        for fl in &f {
            assert!((fl.x * fl.x + fl.y * fl.y).sqrt() <= g.friction * fl.z + 1e-9);
        }
    }
}
