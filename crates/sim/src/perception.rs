//! Simulated perception: the terrain's height field scanned once from MuJoCo (rays on
//! the static terrain geoms), then, every map period, the robot-centred,
//! gravity-aligned elevation map the FMU takes as input. The map is the exact terrain
//! height: no sensor noise or occlusion model yet; cells outside the scan are unknown.

use fmi2_import::{Fmu, Instance, ScalarType};
use crate::plant::{heading, Plant, PlantState};
use anyhow::Result;
use hyq_foothold::map::ElevationMap;
use model_description::controller::{MAP_COLS, MAP_RESOLUTION, MAP_ROWS};
use nalgebra::{Rotation2, Vector2};

/// The map is refreshed every 20 physics steps (50 Hz, an elevation-mapping rate). It
/// is in world coordinates (its origin and yaw are inputs), so between refreshes it stays
/// right; only its window lags the trunk by a centimetre. The FMU still evaluates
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
    /// Scan x in [x0, x1], y in [y0, y1] at `resolution` with vertical rays.
    pub fn new(plant: &Plant, x: (f64, f64), y: (f64, f64), resolution: f64) -> Self {
        let rows = ((x.1 - x.0) / resolution).round() as usize + 1;
        let cols = ((y.1 - y.0) / resolution).round() as usize + 1;
        let mut heights = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                let p = [x.0 + i as f64 * resolution, y.0 + j as f64 * resolution, 5.0];
                heights.push(plant.terrain_height_below(p).unwrap_or(f64::NAN));
            }
        }
        Self { origin: [x.0, y.0], resolution, rows, cols, heights }
    }

    /// The scan as an elevation map (bilinear sampling, NaN outside).
    pub fn map(&self) -> ElevationMap<'_, f64> {
        ElevationMap::new(self.origin, 0.0, self.resolution, self.rows, self.cols, &self.heights)
            .expect("the scan's size matches its grid by construction")
    }
}

/// The FMU's map inputs, refreshed around the robot.
pub struct Perception {
    scan: TerrainScan,
    vrs: Vec<u32>,
    values: Vec<f64>,
}

impl Perception {
    pub fn new(fmu: &Fmu, plant: &Plant) -> Result<Self> {
        let d = &fmu.description;
        let mut names = vec!["map.origin.x".to_string(), "map.origin.y".to_string(), "map.yaw".to_string()];
        for r in 1..=MAP_ROWS {
            for c in 1..=MAP_COLS {
                names.push(format!("map.height[{r},{c}]"));
            }
        }
        let vrs = d.vrs(&names, ScalarType::Real)?;
        // The courses run along +x from the origin: scan past their last obstacle. 1 cm
        // keeps edges sharp.
        let end = plant.obstacle_end_x().unwrap_or(0.0).max(8.0) + 4.0;
        let scan = TerrainScan::new(plant, (-3.0, end), (-3.0, 3.0), 0.01);
        Ok(Self { scan, values: vec![0.0; vrs.len()], vrs })
    }

    /// The map the FMU was sent last (the same values), for templates cut outside it.
    pub fn map(&self) -> ElevationMap<'_, f64> {
        ElevationMap::new([self.values[0], self.values[1]], self.values[2], MAP_RESOLUTION, MAP_ROWS, MAP_COLS, &self.values[3..])
            .expect("the map's size matches its grid by construction")
    }

    /// Centre the map on the trunk, aligned with its heading, and send it.
    pub fn update(&mut self, inst: &mut Instance, s: &PlantState) -> Result<()> {
        let yaw = heading(&s.orientation);
        let rot = Rotation2::new(yaw);
        let half = Vector2::new((MAP_ROWS - 1) as f64, (MAP_COLS - 1) as f64) * (MAP_RESOLUTION / 2.0);
        // The window looks ahead: footholds lie up to ~0.9 m in front of the trunk at 1 m/s.
        let centre = Vector2::new(s.position[0], s.position[1]) + rot * Vector2::new(MAP_LOOK_AHEAD, 0.0);
        let origin = centre - rot * half;
        self.values[0] = origin.x;
        self.values[1] = origin.y;
        self.values[2] = yaw;
        let terrain = self.scan.map();
        for r in 0..MAP_ROWS {
            for c in 0..MAP_COLS {
                let p = origin + rot * Vector2::new(r as f64, c as f64) * MAP_RESOLUTION;
                self.values[3 + r * MAP_COLS + c] = terrain.height_at(p.x, p.y).unwrap_or(f64::NAN);
            }
        }
        inst.set_real(&self.vrs, &self.values)?;
        Ok(())
    }
}
