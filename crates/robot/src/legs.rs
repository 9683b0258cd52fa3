//! HyQ's legs and joints: names, order and the nominal standing pose, the one order
//! every crate, variable and log uses.

/// Leg order everywhere: left front, right front, left hind, right hind.
pub const LEGS: [&str; 4] = ["LF", "RF", "LH", "RH"];
/// Joint order within a leg.
pub const JOINTS: [&str; 3] = ["HAA", "HFE", "KFE"];
pub const N_LEGS: usize = 4;
pub const N_JOINTS: usize = 12;

/// Nominal standing pose per leg (HAA, HFE, KFE) in rad, front and hind (FACTS.md).
pub const STAND_FRONT: [f64; 3] = [-0.2, 0.75, -1.5];
pub const STAND_HIND: [f64; 3] = [-0.2, -0.75, 1.5];

/// Joint name in leg-major order, `index` in 0..12.
pub fn joint_name(index: usize) -> String {
    format!("{}_{}", LEGS[index / 3], JOINTS[index % 3])
}

/// Nominal standing angle of joint `index` (leg-major order).
pub fn stand_angle(index: usize) -> f64 {
    let leg = index / 3;
    if leg < 2 {
        STAND_FRONT[index % 3]
    } else {
        STAND_HIND[index % 3]
    }
}

