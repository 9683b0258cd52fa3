//! Open-loop inputs for FMU tests that need no plant: a trunk gliding at a constant
//! velocity and heading over a terrain profile across its path, the joints wiggling about
//! the standing pose, and the map sent every map period as the harness sends it. The
//! inputs are a function of time alone, so two instances given them must agree bit for bit.

use fmi2_import::{FmiError, Instance};
use hyq_robot::legs::{stand_angle, N_JOINTS};
use hyq_sim::perception::{fill_window, window_pose, MAP_PERIOD_STEPS};
use hyq_sim::plant::PlantState;
use model_description::controller::{boolean, real, MAP_CELLS};
use nalgebra::Vector2;

pub const DT: f64 = 0.001;

#[derive(Clone, Copy)]
pub struct Glide {
    /// Heading, rad; the trunk moves along it.
    pub heading: f64,
    /// m/s.
    pub speed: f64,
    /// Terrain height (world z) at a distance along the path from the start, m.
    pub profile: fn(f64) -> f64,
    /// The map's axes, rad from the heading (0: heading-aligned, as the harness sends it).
    pub map_yaw_offset: f64,
}

/// A 15 cm deep gap, 12 cm wide, 0.6 m ahead of the start: the front feet meet it in the
/// first swings.
pub fn gap(along: f64) -> f64 {
    if (0.6..0.72).contains(&along) { -0.15 } else { 0.0 }
}

/// A 10 cm block, 20 cm long, 0.6 m ahead: which cells are safe on it and before it
/// depends on the swing's height (the frontal collision criterion).
pub fn block(along: f64) -> f64 {
    if (0.6..0.8).contains(&along) { 0.1 } else { 0.0 }
}

pub fn flat(_: f64) -> f64 {
    0.0
}

impl Glide {
    pub fn trotting(speed: f64, profile: fn(f64) -> f64) -> Self {
        Self { heading: 0.0, speed, profile, map_yaw_offset: 0.0 }
    }

    /// The plant state the FMU is told at time t.
    pub fn state(&self, t: f64) -> PlantState {
        let (c, s) = (self.heading.cos(), self.heading.sin());
        let d = self.speed * t;
        let h = self.heading / 2.0;
        PlantState {
            time: t,
            position: [c * d, s * d, 0.6],
            orientation: [h.cos(), 0.0, 0.0, h.sin()],
            velocity: [c * self.speed, s * self.speed, 0.0],
            angular_velocity: [0.0; 3],
            q: std::array::from_fn(|j| stand_angle(j) + 0.02 * (7.0 * t + j as f64).sin()),
            qd: std::array::from_fn(|j| 0.14 * (7.0 * t + j as f64).cos()),
            contact: [true; 4],
        }
    }

    fn height(&self, x: f64, y: f64) -> f64 {
        (self.profile)(x * self.heading.cos() + y * self.heading.sin())
    }

    /// The map inputs at time t: origin, yaw, heights; the harness's window (heading-aligned,
    /// ahead of the trunk), turned by `map_yaw_offset` about its centre.
    pub fn map(&self, t: f64) -> Vec<f64> {
        let (origin, yaw) = window_pose(&self.state(t));
        let centre = origin + nalgebra::Rotation2::new(yaw) * self.half_window();
        let yaw = yaw + self.map_yaw_offset;
        let origin = centre - nalgebra::Rotation2::new(yaw) * self.half_window();
        let mut v = vec![origin.x, origin.y, yaw];
        v.resize(3 + MAP_CELLS, 0.0);
        fill_window(&mut v[3..], origin, yaw, |x, y| self.height(x, y));
        v
    }

    fn half_window(&self) -> Vector2<f64> {
        use model_description::controller::{MAP_COLS, MAP_RESOLUTION, MAP_ROWS};
        Vector2::new((MAP_ROWS - 1) as f64, (MAP_COLS - 1) as f64) * (MAP_RESOLUTION / 2.0)
    }

    /// Step k (from t = k DT): the plant state, the map when due, doStep.
    pub fn step(&self, i: &mut Instance, k: usize) -> Result<(), FmiError> {
        let t = k as f64 * DT;
        if k % MAP_PERIOD_STEPS == 0 {
            i.set_real(&map_vrs(), &self.map(t))?;
        }
        i.set_real(&state_vrs(), &state_vector(&self.state(t)))?;
        i.do_step(t, DT)
    }
}

/// Inputs, state block: base pose and velocities, then joint positions and velocities.
pub fn state_vrs() -> Vec<u32> {
    (real::BASE_POSITION..real::JOINT_VELOCITY + N_JOINTS as u32).collect()
}

pub fn map_vrs() -> Vec<u32> {
    (real::MAP_ORIGIN..real::MAP_HEIGHT + MAP_CELLS as u32).collect()
}

pub fn state_vector(s: &PlantState) -> Vec<f64> {
    [&s.position[..], &s.orientation, &s.velocity, &s.angular_velocity, &s.q, &s.qd].concat()
}

/// Every output but the wall-clock evaluation time, as bits (Booleans as 0/1).
pub fn outputs(i: &Instance) -> Vec<u64> {
    let reals: Vec<u32> = (real::JOINT_TORQUE..real::EVALUATION_TIME).collect();
    let mut r = vec![0.0; reals.len()];
    i.get_real(&reals, &mut r).unwrap();
    let bools: Vec<u32> = (boolean::STANCE..boolean::COUNT).collect();
    let mut b = vec![false; bools.len()];
    i.get_boolean(&bools, &mut b).unwrap();
    r.iter().map(|x| x.to_bits()).chain(b.iter().map(|&x| x as u64)).collect()
}

/// One Real variable by value reference.
pub fn real(i: &Instance, vr: u32) -> f64 {
    let mut v = [0.0];
    i.get_real(&[vr], &mut v).unwrap();
    v[0]
}

pub fn booleans(i: &Instance, first: u32) -> [bool; 4] {
    let mut v = [false; 4];
    i.get_boolean(&(first..first + 4).collect::<Vec<_>>(), &mut v).unwrap();
    v
}

/// Per leg: the corrected foothold's distance from the nominal one, m.
pub fn corrections(i: &Instance) -> [f64; 4] {
    std::array::from_fn(|l| {
        let c = real::CORRECTION + 2 * l as u32;
        real(i, c).hypot(real(i, c + 1))
    })
}

/// Per leg: the corrected foothold, world x, y.
pub fn corrected(i: &Instance) -> [[f64; 2]; 4] {
    std::array::from_fn(|l| {
        let c = real::FOOTHOLD_CORRECTED + 3 * l as u32;
        [real(i, c), real(i, c + 1)]
    })
}

/// Instantiated, parameters set by name, initialised with the glide's inputs at t = 0
/// and trotting.
pub fn instance<'a>(fmu: &'a fmi2_import::Fmu, name: &str, glide: &Glide, parameters: &[(&str, f64)]) -> Instance<'a> {
    instance_with(fmu, name, glide, parameters, |_| {})
}

/// [`instance`], with `more` set up just before initialisation ends.
pub fn instance_with<'a>(fmu: &'a fmi2_import::Fmu, name: &str, glide: &Glide, parameters: &[(&str, f64)], more: impl FnOnce(&mut Instance)) -> Instance<'a> {
    let mut i = fmu.instantiate(name, false).unwrap();
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    for (n, v) in parameters {
        i.set_parameter(n, *v).unwrap_or_else(|e| panic!("{n}: {e}"));
    }
    i.set_boolean(&[boolean::TROT], &[true]).unwrap();
    i.set_real(&[real::COMMAND], &[glide.speed]).unwrap();
    i.set_real(&state_vrs(), &state_vector(&glide.state(0.0))).unwrap();
    i.set_real(&map_vrs(), &glide.map(0.0)).unwrap();
    more(&mut i);
    i.exit_initialization_mode().unwrap();
    i
}
