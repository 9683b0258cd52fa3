//! The trunk pose the robot believes it has, as leg-kinematic + IMU odometry gives it:
//! exact in roll and pitch (gravity holds them) and drifting in the four directions such
//! an estimator cannot observe, x, y, z and yaw (Bloesch et al. 2013, "State estimation
//! for legged robots: consistent fusion of leg kinematics and IMU"; the paper's HyQ uses
//! Nobili et al. 2017, which fuses the same odometry with vision).
//!
//! The drift is seeded and grows with the distance travelled: the odometry's error rate
//! (m of error per m travelled in x, y, z, rad per m in yaw, in the trunk's horizontal
//! frame, so an error in yaw swings the rest of the path) wanders as a random walk that
//! forgets over a couple of metres (a first-order Gauss-Markov process in distance), and
//! the pose error is its integral: about linear in the distance over the metre or two
//! between seeing terrain and stepping on it, a random walk beyond. On top comes a small
//! kick at every touchdown (slip and impact, when leg odometry is worst).
//!
//! Who gets which state. The controller gets the true state, as before; only the map is
//! placed with the estimate. On a robot one estimate feeds both, and the map agrees with
//! the controller by construction. Handing the controller the drifting estimate here would
//! also make its heading loop steer by the yaw drift and shift its world-frame footholds by
//! the absolute position drift, so a trial would test locomotion under drift rather than
//! perception. What matters for a foothold is where terrain seen earlier lies relative to
//! where the robot is now, and that error is the same in both designs: the odometry error
//! accumulated between seeing a cell and stepping near it. So the map keeps its cells in
//! the odometry frame, placed with the estimate when seen, and the window sent to the FMU
//! is read through the current estimate: a world point x is looked up at M x, where
//! M = T_estimate T_true^-1 ([`PoseEstimator::to_odometry`]). A cell seen just now lands
//! exactly where it is, one seen a metre ago is off by a metre's drift, exactly as in a
//! robot-centric map (Fankhauser et al. 2014), and the map agrees with what the
//! controller believes about where it is. With drift 0, M is the identity.

use crate::plant::{heading, PlantState};
use crate::random::{gaussian, seeded, Stream};
use anyhow::{bail, Result};
use hyq_robot::legs::N_LEGS;
use nalgebra::{Rotation2, Vector2};
use rand_chacha::ChaCha8Rng;

/// The drift model; every term is multiplied by `scale`.
#[derive(Clone, Debug, PartialEq)]
pub struct DriftParams {
    /// Multiple of the nominal model (0: the exact pose).
    pub scale: f64,
    /// Sigma of the horizontal error rate, per axis: 0.015 m/m, 1.5 % of the distance
    /// (the 1-2 %, the order reported for leg-kinematic + IMU odometry): 1.4 cm
    /// per axis after 1 m, 4.5 cm after 4 m, 8.5 cm (0.85 %) after 10 m.
    pub position: f64,
    /// Sigma of the vertical error rate, m/m: 0.005 (the feet's contacts bound height
    /// better than position; chosen here).
    pub vertical: f64,
    /// Sigma of the yaw error rate, rad/m: 0.3 deg/m (the issue's "a fraction of a
    /// degree per metre").
    pub yaw: f64,
    /// Distance over which the error rates forget themselves, m: 2. Chosen here: slip,
    /// ground and gait change the odometry's bias over a few strides.
    pub correlation: f64,
    /// Sigma of the kick at each touchdown: horizontal (per axis) and vertical m, yaw
    /// rad: 2 mm, 1 mm, 0.05 deg. Chosen here: at 6-7 touchdowns a second of trot they add
    /// about 1.6 cm per axis and 0.4 deg over a 10 s run, less than the drifting rates.
    pub touchdown: [f64; 3],
}

impl Default for DriftParams {
    fn default() -> Self {
        Self { scale: 1.0, position: 0.015, vertical: 0.005, yaw: 0.3f64.to_radians(), correlation: 2.0, touchdown: [0.002, 0.001, 0.05f64.to_radians()] }
    }
}

impl DriftParams {
    /// The nominal model with every term scaled by `scale` (0 allowed).
    pub fn scaled(scale: f64) -> Self {
        Self { scale, ..Self::default() }
    }

    /// The stationary sigmas of the four error rates.
    fn rate_sigmas(&self) -> [f64; 4] {
        [self.position, self.position, self.vertical, self.yaw]
    }
}

/// Four independent normal draws with sigmas `s`.
fn draw(rng: &mut ChaCha8Rng, s: [f64; 4]) -> [f64; 4] {
    s.map(|s| s * gaussian(rng))
}

/// Integrates the drift along the true motion; holds M, the map from world to the
/// odometry frame (a yaw, a horizontal shift, a height offset).
#[derive(Clone)]
pub struct PoseEstimator {
    params: DriftParams,
    rng: ChaCha8Rng,
    yaw: f64,
    /// R(yaw), kept: every map lookup goes through it.
    rotation: Rotation2<f64>,
    /// The error rates (x, y, z per m, yaw rad per m; trunk horizontal frame).
    rate: [f64; 4],
    shift: Vector2<f64>,
    dz: f64,
    last: Option<Vector2<f64>>,
    contact: [bool; N_LEGS],
    distance: f64,
}

impl PoseEstimator {
    pub fn new(params: DriftParams, seed: u64) -> Result<Self> {
        let p = &params;
        if ![p.scale, p.position, p.vertical, p.yaw, p.correlation].iter().chain(&p.touchdown).all(|v| v.is_finite() && *v >= 0.0) || !(p.correlation > 0.0) {
            bail!("drift terms must be finite and non-negative, the correlation distance positive: {p:?}");
        }
        let mut rng = seeded(seed, Stream::Estimator);
        // The rates start from their stationary spread.
        let sigma = p.rate_sigmas();
        let rate = draw(&mut rng, sigma);
        Ok(Self {
            params,
            rng,
            yaw: 0.0,
            rotation: Rotation2::identity(),
            rate,
            shift: Vector2::zeros(),
            dz: 0.0,
            last: None,
            contact: [true; N_LEGS],
            distance: 0.0,
        })
    }

    /// Follow the true state of one more physics step.
    pub fn update(&mut self, s: &PlantState) {
        let p = Vector2::new(s.position[0], s.position[1]);
        let step = self.last.map_or(0.0, |l| (p - l).norm());
        self.last = Some(p);
        self.distance += step;
        let touchdowns: [bool; N_LEGS] = std::array::from_fn(|l| s.contact[l] && !self.contact[l]);
        self.contact = s.contact;
        let k = self.params.scale;
        if k == 0.0 {
            return;
        }
        // Exact discretisation of the Gauss-Markov rates over this step's distance.
        let keep = (-step / self.params.correlation).exp();
        let fresh = draw(&mut self.rng, self.params.rate_sigmas().map(|s| s * (1.0 - keep * keep).sqrt()));
        let mut noise = [0.0; 4];
        for ((r, f), n) in self.rate.iter_mut().zip(fresh).zip(noise.iter_mut()) {
            *r = *r * keep + f;
            *n = k * *r * step;
        }
        let [kick_xy, kick_z, kick_yaw] = self.params.touchdown.map(|t| k * t);
        for _ in touchdowns.iter().filter(|t| **t) {
            let kick = draw(&mut self.rng, [kick_xy, kick_xy, kick_z, kick_yaw]);
            for (n, q) in noise.iter_mut().zip(kick) {
                *n += q;
            }
        }
        self.perturb(p, heading(&s.orientation), noise);
    }

    /// Compose M with an error made in the trunk's horizontal frame at the true pose
    /// (p, yaw): the odometry's estimate moves by (x, y) in that frame, z up, and turns
    /// by the yaw error about the trunk. Seen from the world this is
    /// C x = R(e) (x - p) + p + R(yaw) (x, y), and M becomes M C.
    fn perturb(&mut self, p: Vector2<f64>, yaw: f64, [x, y, z, e]: [f64; 4]) {
        let c = p - Rotation2::new(e) * p + Rotation2::new(yaw) * Vector2::new(x, y);
        self.shift += self.rotation * c;
        self.yaw += e;
        self.rotation = Rotation2::new(self.yaw);
        self.dz += z;
    }

    /// A world point in the odometry frame (where the estimate puts what is at `p`).
    pub fn to_odometry(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.rotation * Vector2::new(p[0], p[1]) + self.shift;
        [q.x, q.y, p[2] + self.dz]
    }

    /// The estimated trunk position and heading, odometry frame.
    pub fn estimate(&self, s: &PlantState) -> ([f64; 3], f64) {
        (self.to_odometry(s.position), heading(&s.orientation) + self.yaw)
    }

    /// The odometry frame's height offset, m (estimate minus truth).
    pub fn height_offset(&self) -> f64 {
        self.dz
    }

    /// Distance travelled (horizontal), m.
    pub fn distance(&self) -> f64 {
        self.distance
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walk(params: DriftParams, seed: u64, metres: f64) -> (PoseEstimator, PlantState) {
        let mut e = PoseEstimator::new(params, seed).unwrap();
        let mut s = PlantState { orientation: [1.0, 0.0, 0.0, 0.0], ..Default::default() };
        let steps = (metres / 0.0005) as usize;
        for k in 0..=steps {
            s.position = [k as f64 * 0.0005, 0.0, 0.6];
            // A trot: each leg touches down every 0.6 s (1200 steps at 0.5 m/s).
            s.contact = std::array::from_fn(|l| (k + l * 300) % 1200 < 720);
            e.update(&s);
        }
        (e, s)
    }

    #[test]
    fn zero_drift_is_the_exact_pose() {
        let (e, s) = walk(DriftParams::scaled(0.0), 1, 2.0);
        let (p, yaw) = e.estimate(&s);
        assert_eq!(p.map(f64::to_bits), s.position.map(f64::to_bits));
        assert_eq!(yaw, 0.0);
        assert!((e.distance() - 2.0).abs() < 1e-9);
    }

    #[test]
    fn drift_grows_with_distance_at_the_nominal_rate() {
        // Over many seeds, the horizontal error after 4 m has the integrated rate's sigma
        // 0.015 m/m * 2 m * sqrt(2 (2 - 1 + e^-2)) = 4.5 cm per axis (plus the kicks and,
        // across the path, the yaw's swing); the yaw's is 0.3 deg * 3 = 0.9 deg.
        let n = 40;
        let mut sq = 0.0;
        let mut yaw_sq = 0.0;
        for seed in 0..n {
            let (e, s) = walk(DriftParams::default(), seed, 4.0);
            let (p, yaw) = e.estimate(&s);
            sq += (p[0] - s.position[0]).powi(2) + (p[1] - s.position[1]).powi(2);
            yaw_sq += yaw * yaw;
        }
        let per_axis = (sq / (2.0 * n as f64)).sqrt();
        let yaw_rms = (yaw_sq / n as f64).sqrt().to_degrees();
        assert!((0.035..0.07).contains(&per_axis), "position drift {per_axis} m per axis after 4 m");
        assert!((0.6..1.3).contains(&yaw_rms), "yaw drift {yaw_rms} deg after 4 m");
    }

    #[test]
    fn a_seed_repeats_and_points_move_with_the_estimate() {
        let (a, s) = walk(DriftParams::scaled(2.0), 7, 1.0);
        let (b, _) = walk(DriftParams::scaled(2.0), 7, 1.0);
        assert_eq!(a.estimate(&s).0.map(f64::to_bits), b.estimate(&s).0.map(f64::to_bits));
        // M is rigid: distances between points are kept, heights shift by the offset.
        let (p, q) = ([1.0, 2.0, 0.1], [1.5, 1.0, 0.3]);
        let (mp, mq) = (a.to_odometry(p), a.to_odometry(q));
        let d = |u: [f64; 3], v: [f64; 3]| ((u[0] - v[0]).powi(2) + (u[1] - v[1]).powi(2)).sqrt();
        assert!((d(p, q) - d(mp, mq)).abs() < 1e-12);
        assert!((mp[2] - p[2] - a.height_offset()).abs() < 1e-15);
        assert!(PoseEstimator::new(DriftParams::scaled(f64::NAN), 0).is_err());
    }
}
