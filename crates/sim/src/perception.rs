//! Simulated perception: the elevation map the FMU takes as input, refreshed around the
//! robot every map period, from one of two sources.
//!
//! - Exact: the terrain's height field scanned once from MuJoCo (vertical rays on the
//!   static terrain geoms) and sampled: no sensor noise, occlusion or drift; cells outside
//!   the scan are unknown.
//! - Camera: the map the robot builds itself ([`CameraMapping`]): a depth camera on the
//!   trunk ([`crate::camera`]), placed with a drifting pose estimate
//!   ([`crate::estimator`], which says why the controller keeps the true state), fused
//!   into an elevation grid ([`crate::mapping`]).
//!
//! Both send the same 80 x 64 window, heading-aligned and ahead of the trunk.

use crate::camera::{CameraParams, DepthCamera, DepthNoise, Return};
use crate::estimator::{DriftParams, PoseEstimator};
use crate::mapping::{ElevationGrid, MappingParams};
use crate::plant::{heading, Plant, PlantState};
use crate::random::{seeded, Stream};
use anyhow::Result;
use fmi2_import::{Fmu, Instance, ScalarType};
use hyq_foothold::map::ElevationMap;
use model_description::controller::{MAP_COLS, MAP_RESOLUTION, MAP_ROWS};
use nalgebra::{Rotation2, Vector2};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// The map is refreshed every 20 physics steps (50 Hz, an elevation-mapping rate). It
/// is in world coordinates (its origin and yaw are inputs), so between refreshes it stays
/// right; only its window lags the trunk by a centimetre or two. The FMU still evaluates
/// templates every 4 ms.
pub const MAP_PERIOD_STEPS: usize = 20;

/// The map's centre lies this far ahead of the trunk, m (it covers -0.54 .. +1.04 m).
pub const MAP_LOOK_AHEAD: f64 = 0.25;

/// The terrain's height on a world-aligned grid.
pub struct TerrainScan {
    origin: [f64; 2],
    resolution: f64,
    rows: usize,
    cols: usize,
    heights: Vec<f64>,
}

impl TerrainScan {
    /// Scan x in [x0, x1], y in [y0, y1] at `resolution` ([`Plant::terrain_grid`]).
    pub fn new(plant: &Plant, x: (f64, f64), y: (f64, f64), resolution: f64) -> Self {
        let rows = ((x.1 - x.0) / resolution).round() as usize + 1;
        let cols = ((y.1 - y.0) / resolution).round() as usize + 1;
        let heights = plant.terrain_grid([x.0, y.0], resolution, rows, cols);
        Self { origin: [x.0, y.0], resolution, rows, cols, heights }
    }

    /// The scan as an elevation map (bilinear sampling, NaN outside).
    pub fn map(&self) -> ElevationMap<'_, f64> {
        ElevationMap::new(self.origin, 0.0, self.resolution, self.rows, self.cols, &self.heights)
            .expect("the scan's size matches its grid by construction")
    }
}

/// Where the map comes from.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum PerceptionMode {
    /// The exact terrain.
    #[default]
    Exact,
    /// The camera and the map the robot builds.
    Camera(CameraSetup),
}

/// Everything that makes the camera's map: sensor, noise, drift, mapping, and the seed of
/// the noise and the drift.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSetup {
    pub camera: CameraParams,
    pub noise: DepthNoise,
    pub drift: DriftParams,
    pub mapping: MappingParams,
    /// Assume the ground the robot starts on where the camera cannot see it
    /// ([`CameraMapping::assume_start_ground`]); false: the map starts empty.
    pub assume_start: bool,
    pub seed: u64,
    /// The controller's safety margin for this map (`correction.safety_margin`), m.
    pub safety_margin: f64,
}

/// The safety margin the controller is given with the camera's map, m: 6 cm, against the
/// FMU's 4 cm for an exact map. The margin is how the paper meets the map's errors, and
/// this map's are larger where the hind feet step: the camera meets the ground 0.93 m
/// ahead of the trunk, so a hind foot steps on cells seen about 1.3 m of travel before,
/// placed with a pose estimate that drifted since by about 2 cm per axis (1 sigma, the
/// nominal drift; [`DriftParams`]). 6 cm is 3 sigma of that. Measured (RESULTS, "The
/// safety margin with the camera's map", 600 camera runs of the gap course at each margin):
/// runs past 10 deg 33 at 4 cm (1 fall), 16 at 5 cm (2 falls), 10 at 6 cm (none), 39 at
/// 8 cm, which leaves the 30 cm beam too few safe cells. The exact map keeps 4 cm: on the
/// gap study's family (beams down to 20 cm) 6 cm crossed fewer.
pub const CAMERA_SAFETY_MARGIN: f64 = 0.06;

impl CameraSetup {
    /// The default camera and map, with the nominal noise and drift scaled (0 allowed).
    pub fn nominal(noise: f64, drift: f64, seed: u64) -> Self {
        Self {
            camera: CameraParams::default(),
            noise: DepthNoise::scaled(noise),
            drift: DriftParams::scaled(drift),
            mapping: MappingParams::default(),
            assume_start: true,
            seed,
            safety_margin: CAMERA_SAFETY_MARGIN,
        }
    }
}

impl PerceptionMode {
    /// The controller's safety margin this map asks for, m (None: the FMU's own start value,
    /// made for an exact map).
    pub fn safety_margin(&self) -> Option<f64> {
        match self {
            PerceptionMode::Exact => None,
            PerceptionMode::Camera(c) => Some(c.safety_margin),
        }
    }
}

/// The robot's own view of the terrain: the camera, the pose estimate that places its
/// returns, and the grid they are fused into.
#[derive(Clone)]
pub struct CameraMapping {
    camera: DepthCamera,
    estimator: PoseEstimator,
    grid: ElevationGrid,
    rng: ChaCha8Rng,
    /// The ground at the start has been assumed ([`CameraMapping::assume_start_ground`]).
    started: bool,
    /// Wall time in the camera (rays, noise) and in the mapping (estimate, fusion), s.
    seconds: (f64, f64),
}

/// How far beyond the feet the ground the robot starts on is assumed, m: 15 cm, half a
/// template, so that a template around a foot near the assumed ground's edge is whole.
const START_MARGIN: f64 = 0.15;

impl CameraMapping {
    pub fn new(setup: &CameraSetup) -> Result<Self> {
        Ok(Self {
            camera: DepthCamera::new(setup.camera.clone(), setup.noise.clone())?,
            estimator: PoseEstimator::new(setup.drift.clone(), setup.seed)?,
            grid: ElevationGrid::new(setup.mapping.clone())?,
            rng: seeded(setup.seed, Stream::Camera),
            started: !setup.assume_start,
            seconds: (0.0, 0.0),
        })
    }

    /// Follow one physics step of the true state `s`; when a frame is due, take it and
    /// fuse it. True when a frame was taken.
    pub fn sense(&mut self, plant: &mut Plant, s: &PlantState) -> Result<bool> {
        let start = std::time::Instant::now();
        self.estimator.update(s);
        let due = self.camera.due(s.time);
        self.seconds.1 += start.elapsed().as_secs_f64();
        if due {
            self.capture(plant, s)?;
        }
        Ok(due)
    }

    /// Take a frame now and fuse it: rays first clear what they pass below, then the
    /// terrain returns are fused (the robot's own returns only clear).
    pub fn capture(&mut self, plant: &mut Plant, s: &PlantState) -> Result<()> {
        let start = std::time::Instant::now();
        self.camera.capture(plant, &mut self.rng)?;
        let taken = std::time::Instant::now();
        self.seconds.0 += (taken - start).as_secs_f64();
        let (trunk, _) = self.estimator.estimate(s);
        self.grid.begin_frame([trunk[0], trunk[1]]);
        if !self.started && s.contact.iter().filter(|c| **c).count() >= 2 {
            self.started = true;
            self.assume_start_ground(plant, s);
        }
        let origin = self.estimator.to_odometry(self.camera.origin());
        for (i, (kind, p, _)) in self.camera.returns().enumerate() {
            if kind != Return::Missing && self.grid.clears(i) {
                self.grid.clear_along(origin, self.estimator.to_odometry(p));
            }
        }
        for (kind, p, variance) in self.camera.returns() {
            if kind == Return::Terrain {
                self.grid.fuse(self.estimator.to_odometry(p), variance);
            }
        }
        self.seconds.1 += taken.elapsed().as_secs_f64();
        Ok(())
    }

    /// The ground the robot stands on, assumed where the camera cannot see it from the
    /// start. The front camera meets the ground only about 0.9 m ahead of the trunk, so
    /// without it the hind feet would walk their first metre on cells never seen, where
    /// the corrector has nothing to choose from (elevation_mapping initialises its map
    /// the same way: a plane at the feet over the robot's footprint). The plane lies at
    /// the feet in contact, from [`START_MARGIN`] behind the rearmost foot to where the
    /// camera's view meets it (the trunk taken as level), [`START_MARGIN`] beyond the
    /// feet either side, with the grid's loosest variance: a return fused there replaces it.
    fn assume_start_ground(&mut self, plant: &Plant, s: &PlantState) {
        let (feet, r) = (plant.feet(), plant.foot_radius());
        let (mut sum, mut n) = (0.0, 0.0);
        for (f, _) in feet.iter().zip(s.contact).filter(|(_, c)| *c) {
            sum += f[2] - r;
            n += 1.0;
        }
        let ground = sum / n;
        let rot = Rotation2::new(heading(&s.orientation));
        let trunk = Vector2::new(s.position[0], s.position[1]);
        let local = feet.map(|f| rot.inverse() * (Vector2::new(f[0], f[1]) - trunk));
        let extent = |k: usize| local.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[k]), hi.max(p[k])));
        let ((x0, x1), (y0, y1)) = (extent(0), extent(1));
        let c = self.camera.params();
        let lens_height = s.position[2] + c.position[2] - ground;
        let near = c.position[0] + lens_height / (c.pitch + c.fov[1] / 2.0).tan();
        let (x0, x1, y0, y1) = (x0 - START_MARGIN, near.max(x1 + START_MARGIN), y0 - START_MARGIN, y1 + START_MARGIN);
        let (step, var) = (self.grid.params().resolution / 2.0, self.grid.params().variance[1]);
        if !(ground.is_finite() && x1 - x0 < 10.0 && y1 - y0 < 10.0) {
            return;
        }
        let mut x = x0;
        while x <= x1 {
            let mut y = y0;
            while y <= y1 {
                let w = trunk + rot * Vector2::new(x, y);
                let q = self.estimator.to_odometry([w.x, w.y, ground]);
                self.grid.assume(q[0], q[1], q[2], var);
                y += step;
            }
            x += step;
        }
    }

    /// Wall time so far in the camera (rays, noise) and in the mapping (estimate,
    /// fusion, clearing), s.
    pub fn seconds(&self) -> (f64, f64) {
        self.seconds
    }

    /// The height the robot believes the terrain has at world (x, y), world z: the grid
    /// read through the current estimate (NaN: never seen).
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let q = self.estimator.to_odometry([x, y, 0.0]);
        self.grid.height_at(q[0], q[1]) - self.estimator.height_offset()
    }

    pub fn camera(&self) -> &DepthCamera {
        &self.camera
    }

    pub fn grid(&self) -> &ElevationGrid {
        &self.grid
    }

    pub fn estimator(&self) -> &PoseEstimator {
        &self.estimator
    }
}

/// The FMU window's origin (centre of cell [1,1], world) and yaw for the trunk state `s`:
/// aligned with the heading, its centre `MAP_LOOK_AHEAD` ahead of the trunk.
pub fn window_pose(s: &PlantState) -> (Vector2<f64>, f64) {
    let yaw = heading(&s.orientation);
    let rot = Rotation2::new(yaw);
    let half = Vector2::new((MAP_ROWS - 1) as f64, (MAP_COLS - 1) as f64) * (MAP_RESOLUTION / 2.0);
    // The window looks ahead: footholds lie up to ~0.9 m in front of the trunk at 1 m/s.
    let centre = Vector2::new(s.position[0], s.position[1]) + rot * Vector2::new(MAP_LOOK_AHEAD, 0.0);
    (centre - rot * half, yaw)
}

/// Fill `heights` (MAP_ROWS x MAP_COLS, row-major; a shorter slice gets its first cells)
/// with `height(x, y)` at the centres of the window's cells.
pub fn fill_window(heights: &mut [f64], origin: Vector2<f64>, yaw: f64, height: impl Fn(f64, f64) -> f64) {
    let rot = Rotation2::new(yaw);
    for (i, h) in heights.iter_mut().take(MAP_ROWS * MAP_COLS).enumerate() {
        let (r, c) = (i / MAP_COLS, i % MAP_COLS);
        let p = origin + rot * Vector2::new(r as f64, c as f64) * MAP_RESOLUTION;
        *h = height(p.x, p.y);
    }
}

/// How far the farthest cell moves between two placements of the window (origin, yaw), m:
/// the motion is rigid, so the farthest is a corner.
fn window_shift(a: (Vector2<f64>, f64), b: (Vector2<f64>, f64)) -> f64 {
    let (ra, rb) = (Rotation2::new(a.1), Rotation2::new(b.1));
    let far = [(MAP_ROWS - 1) as f64 * MAP_RESOLUTION, (MAP_COLS - 1) as f64 * MAP_RESOLUTION];
    [[0.0, 0.0], [far[0], 0.0], [0.0, far[1]], far]
        .into_iter()
        .map(|c| ((a.0 + ra * Vector2::from(c)) - (b.0 + rb * Vector2::from(c))).norm())
        .fold(0.0, f64::max)
}

/// The FMU's map inputs, refreshed around the robot.
#[derive(Clone)]
pub struct Perception {
    /// The exact terrain: the map in exact mode, the truth the camera's map is judged by
    /// (shared: it is costly to scan and never changes).
    scan: Arc<TerrainScan>,
    camera: Option<Box<CameraMapping>>,
    vrs: Vec<u32>,
    values: Vec<f64>,
    /// Where the window was last placed (origin, yaw).
    placed: Option<(Vector2<f64>, f64)>,
}

impl Perception {
    /// The exact terrain's map.
    pub fn new(fmu: &Fmu, plant: &Plant) -> Result<Self> {
        Self::with_mode(fmu, plant, &PerceptionMode::Exact)
    }

    pub fn with_mode(fmu: &Fmu, plant: &Plant, mode: &PerceptionMode) -> Result<Self> {
        let mut p = Self::standalone(Arc::new(exact_scan(plant)), mode)?;
        p.vrs = fmu.description.vrs(&map_names(), ScalarType::Real)?;
        Ok(p)
    }

    /// The map without an FMU to send it to (the plant FMU outputs [`Perception::values`]).
    pub fn standalone(scan: Arc<TerrainScan>, mode: &PerceptionMode) -> Result<Self> {
        let camera = match mode {
            PerceptionMode::Exact => None,
            PerceptionMode::Camera(setup) => Some(Box::new(CameraMapping::new(setup)?)),
        };
        Ok(Self { scan, camera, values: vec![0.0; 3 + MAP_ROWS * MAP_COLS], vrs: Vec::new(), placed: None })
    }

    /// The map's values in the order of [`map_names`]: origin x, y, yaw, the heights.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The map the FMU was sent last (the same values), for templates cut outside it.
    pub fn map(&self) -> ElevationMap<'_, f64> {
        ElevationMap::new([self.values[0], self.values[1]], self.values[2], MAP_RESOLUTION, MAP_ROWS, MAP_COLS, &self.values[3..])
            .expect("the map's size matches its grid by construction")
    }

    /// The exact terrain.
    pub fn terrain(&self) -> ElevationMap<'_, f64> {
        self.scan.map()
    }

    /// The camera's mapping, when the camera makes the map.
    pub fn camera(&self) -> Option<&CameraMapping> {
        self.camera.as_deref()
    }

    /// Follow one physics step: the camera's estimate and frames (nothing in exact mode).
    pub fn sense(&mut self, plant: &mut Plant, s: &PlantState) -> Result<()> {
        if let Some(c) = self.camera.as_mut() {
            c.sense(plant, s)?;
        }
        Ok(())
    }

    /// Centre the map on the trunk, aligned with its heading, and send it if it changed.
    pub fn update(&mut self, inst: &mut Instance, s: &PlantState) -> Result<()> {
        if self.refresh(s) {
            inst.set_real(&self.vrs, &self.values)?;
        }
        Ok(())
    }

    /// Centre the map on the trunk, aligned with its heading (into [`Perception::values`]);
    /// false if it stayed as it was. The camera's map changes with every frame fused, so
    /// it is filled anew every time. The exact terrain never changes, and the window is
    /// in world coordinates: it is placed anew only once a cell of it would move by a
    /// cell (2 cm) or more, which saves half the fills at 0.5 m/s, and until then the
    /// window sent is still exact everywhere it reaches.
    pub fn refresh(&mut self, s: &PlantState) -> bool {
        let (origin, yaw) = window_pose(s);
        if self.camera.is_none() && self.placed.is_some_and(|placed| window_shift(placed, (origin, yaw)) < MAP_RESOLUTION) {
            return false;
        }
        self.place(origin, yaw);
        true
    }

    /// Fill the window placed at `origin` (its cell [1,1], world) and `yaw`.
    pub fn place(&mut self, origin: Vector2<f64>, yaw: f64) {
        self.values[0] = origin.x;
        self.values[1] = origin.y;
        self.values[2] = yaw;
        match self.camera.as_deref() {
            Some(c) => fill_window(&mut self.values[3..], origin, yaw, |x, y| c.height_at(x, y)),
            None => self.scan.map().resample([origin.x, origin.y], yaw, MAP_RESOLUTION, MAP_COLS, &mut self.values[3..]),
        }
        self.placed = Some((origin, yaw));
    }

    /// Where the window was last placed (origin, yaw): with [`Perception::place`], a
    /// restored plant continues as the original did.
    pub fn placement(&self) -> Option<(Vector2<f64>, f64)> {
        self.placed
    }
}

/// The controller's map inputs by name, in the order of [`Perception::values`].
pub fn map_names() -> Vec<String> {
    let mut names = vec!["map.origin.x".to_string(), "map.origin.y".to_string(), "map.yaw".to_string()];
    for r in 1..=MAP_ROWS {
        for c in 1..=MAP_COLS {
            names.push(format!("map.height[{r},{c}]"));
        }
    }
    names
}

/// The exact terrain of a scene. The courses run along +x from the origin: the scan goes
/// past their last obstacle; 1 cm keeps edges sharp.
pub fn exact_scan(plant: &Plant) -> TerrainScan {
    let end = plant.obstacle_end_x().unwrap_or(0.0).max(8.0) + 4.0;
    TerrainScan::new(plant, (-3.0, end), (-3.0, 3.0), 0.01)
}
