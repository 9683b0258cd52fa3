//! The controller's fixed tunables (what the FMU does not expose as variables), each
//! with its unit and the reason for its value.
//!
//! The tunables the FMU does expose (trunk height, joint and swing gains, torque limit,
//! gait, foothold gain, correction mode) are variables, with their start values in
//! `model_description`.
//! "Chosen here" marks a value this project picked; where its git history records no
//! measurement, the reason given is the design argument alone.

use hyq_locomotion::swing::SwingShape;
use hyq_locomotion::trunk::TrunkGains;

// Timing.

/// Longest controller tick, s: a longer communication step is cut into ticks this short.
/// Chosen here: the 1 ms torque period the FMU is designed for (FACTS.md's 1 ms
/// simulation step), the tick its filters are run and tested at.
pub const MAX_TICK: f64 = 0.001;

// Foothold correction.

/// Re-evaluation period of a swinging leg's foothold, s: the paper's 4 ms command period
/// (FACTS.md: HyQ receives high-level commands every 4 ms).
pub const CORRECTION_PERIOD: f64 = 0.004;
/// Share of the swing after which no new correction starts, 1. Chosen here: in the last
/// 15 % the foot is about to land, and a new target would move it while it sets down.
pub const CORRECTION_LAST_PROGRESS: f64 = 0.85;
/// Hysteresis of the choice, m: a swing leaves the safe cell it aims at for another only if
/// that one is nearer the nominal foothold by more than this. Chosen here: two 2 cm cells.
/// As the nominal foothold drifts (a few mm per 4 ms evaluation), cells on both sides of an
/// obstacle trade places in the preference order by a cell at a time; two cells is the
/// smallest margin such a tie never crosses from one evaluation to the next, and small
/// against the 14 cm reach of a template, so a clearly better cell still wins.
pub const CORRECTION_HYSTERESIS: f64 = 0.04;
/// Late-swing limit, m: a switch is made only if the foot, following the filtered target
/// with the swing PD's lag, would set down within this of the new cell's centre (and on a
/// safe cell). Chosen here: half a 2 cm cell, so the foot lands in the cell it was sent
/// to. With the filter's 60 rad/s and the 27 ms lag, a 24 cm switch (across the 10 cm
/// gap) is refused after 54 % of the 0.24 s swing, a 4 cm one after 70 %.
pub const CORRECTION_LANDING_TOLERANCE: f64 = 0.01;
/// Share of the swing after which a safe target is kept even if another cell is nearer the
/// nominal foothold by more than the hysteresis, 1 (a target turned unsafe is still
/// replaced). Chosen here: mid-swing. By then the foot has covered half its horizontal travel
/// and moves at its peak speed, up to 3.5 m/s; a switch back across an obstacle reverses it,
/// and the leg lags the reversed reference by centimetres even where the filtered target
/// converges in time (gap course, camera map: a 21 cm switch at 65 % left the foot 6 cm
/// short of its cell, over the gap).
pub const CORRECTION_PREFERENCE_UNTIL: f64 = 0.5;

// Swing.

/// The swing's shape (share of the swing rising to the apex and setting down, 1; window
/// of the horizontal motion, 1): its values and reasons are in `hyq_locomotion::swing`,
/// defined there once so that heuristics judging the flown swing read the same shape.
pub const SWING_SHAPE: SwingShape = SwingShape::NOMINAL;
/// Natural frequency of the critically damped swing-target filter, rad/s. Chosen here: a
/// jumped target settles in about 0.1 s of the default 0.24 s swing; w dt = 0.06 at the
/// 1 ms tick (the filter is stable for w dt < 1).
pub const TARGET_BANDWIDTH: f64 = 60.0;

// Late feet and stumbles.

/// How far below its target a foot that found no ground keeps reaching, m. Chosen here:
/// stepping off the 15 cm pallet (the nominal target stays at lift-off height) with 10 cm
/// to spare; raised from 0.15 m with the pallet tests.
pub const REACH_DEPTH: f64 = 0.25;
/// How fast it reaches down, m/s. Chosen here, with the depth: 15 cm in 0.15 s.
pub const REACH_SPEED: f64 = 1.0;
/// Apex raise of the stumble reflex per contact early in a swing, m. Chosen here: a foot
/// that hits an edge on the way lifts higher over it.
pub const STUMBLE_RAISE: f64 = 0.06;
/// Cap on the apex raise, m: two raises at most per swing (0.12 m).
pub const STUMBLE_RAISE_MAX: f64 = 2.0 * STUMBLE_RAISE;
/// Time constant of the raise, s. Chosen here: in place within a few hundredths of a
/// second of the default 0.24 s swing, without a jump in the reference.
pub const STUMBLE_TIME_CONSTANT: f64 = 0.02;

// Command.

/// Rate limit on the velocity command, m/s^2 (rad/s^2 on the yaw rate). Chosen here: a
/// 0.5 m/s command is reached in 0.5 s, within one default 0.6 s gait cycle.
pub const ACCELERATION_LIMIT: f64 = 1.0;

// Trunk.

/// The trunk controller's gains: FACTS.md's measured trot recipe where it gives one.
pub const TRUNK_GAINS: TrunkGains = TrunkGains {
    // FACTS.md: height kp 200 1/s^2, kd 20 1/s.
    height_kp: 200.0,
    height_kd: 20.0,
    // 1/s^2, 1/s. Chosen here: FACTS.md's 300/30 doubled halves the trot's roll (3.0 to
    // 1.8 deg at 0.5 m/s).
    attitude_kp: 600.0,
    attitude_kd: 50.0,
    // FACTS.md's forward velocity gain, 1/s.
    velocity_gain: 3.0,
    // 1/s^2, its term bounded to 1.5 m/s^2. Chosen here: removes the 14 % velocity lag
    // FACTS.md reports for the proportional gain alone.
    velocity_ki: 4.0,
    velocity_integral_limit: 1.5,
    // 1/s^2, standing only: the centre of mass over the support. Chosen here with the
    // stand by virtual model control.
    support_kp: 20.0,
    // Heading 1/s^2, yaw rate 1/s. Chosen here: a 7.1 rad/s heading loop damped at 0.71
    // (10 / (2 sqrt 50)).
    yaw_kp: 50.0,
    yaw_rate_gain: 10.0,
    // FACTS.md's least-squares weights (force 1, moment 10) and regularisation 1e-3.
    force_weight: 1.0,
    moment_weight: 10.0,
    regularisation: 1e-3,
    // FACTS.md: vertical force >= 5 N, friction clipped at 0.6 (below the plant's 0.9).
    min_normal_force: 5.0,
    friction: 0.6,
};
