//! The paper's Fig. 4 for a run: a top view of the map the controller was given (the
//! robot's own map with the camera, the exact terrain without), with each foot's
//! nominal and corrected footholds and the feet's paths drawn over it.

use hyq_plot as plot;
use hyq_robot::legs::LEGS;
use hyq_sim::closed_loop::{Diagnostics, Trace};
use hyq_sim::plant::{Plant, PlantState};
use anyhow::{Context, Result};
use plotters::style::RGBColor;
use std::path::Path;

const COLORS: [RGBColor; 4] = [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];
/// The view: from behind the start to past the course, across the robot's width.
const Y_HALF: f64 = 0.7;
const RES: f64 = 0.02;
/// The robot's map is redrawn this often, s, until the trunk is past the course (it
/// keeps what left the view, so the last drawing holds the whole course).
const SNAPSHOT_PERIOD: f64 = 0.25;

/// The touchdowns and the map, collected by [`MapFigure::observe`] during a run.
pub struct MapFigure {
    x0: f64,
    nx: usize,
    ny: usize,
    /// Past this x the course has been walked: the map is no longer redrawn.
    freeze_x: f64,
    heights: Vec<f64>,
    next_snapshot: f64,
    camera: bool,
    /// Per leg: the foothold values of the last step in swing (nominal, corrected).
    swing: [Option<([f64; 2], [f64; 2])>; 4],
    contact: [bool; 4],
    nominal: Vec<(usize, [f64; 2])>,
    corrected: Vec<(usize, [f64; 2])>,
    names: Option<[[usize; 4]; 4]>,
}

impl MapFigure {
    /// For a run on `plant`'s scene; the exact terrain fills the map until (with the
    /// camera) the robot's map replaces it.
    pub fn new(plant: &Plant, camera: bool, x_end: f64) -> Self {
        let x0 = -0.8;
        let nx = ((x_end + 0.8 - x0) / RES).ceil() as usize;
        let ny = (2.0 * Y_HALF / RES).round() as usize;
        let mut heights = vec![f64::NAN; nx * ny];
        if !camera {
            for i in 0..nx {
                for j in 0..ny {
                    let (x, y) = (x0 + (i as f64 + 0.5) * RES, -Y_HALF + (j as f64 + 0.5) * RES);
                    heights[i * ny + j] = plant.terrain_height_below([x, y, 5.0]).unwrap_or(f64::NAN);
                }
            }
        }
        Self {
            x0,
            nx,
            ny,
            freeze_x: x_end,
            heights,
            next_snapshot: 0.0,
            camera,
            swing: [None; 4],
            contact: [true; 4],
            nominal: Vec::new(),
            corrected: Vec::new(),
            names: None,
        }
    }

    /// Called after every FMU step: records touchdowns, redraws the robot's map.
    pub fn observe(&mut self, s: &PlantState, d: &Diagnostics) {
        let names = *self.names.get_or_insert_with(|| {
            std::array::from_fn(|l| {
                let leg = LEGS[l];
                let at = |n: String| d.names.iter().position(|x| *x == n).unwrap_or(usize::MAX);
                [
                    at(format!("leg.{leg}.foothold.nominal.x")),
                    at(format!("leg.{leg}.foothold.nominal.y")),
                    at(format!("leg.{leg}.foothold.corrected.x")),
                    at(format!("leg.{leg}.foothold.corrected.y")),
                ]
            })
        });
        for l in 0..4 {
            let value = |k: usize| d.values.get(names[l][k]).copied().unwrap_or(f64::NAN);
            if !s.contact[l] {
                self.swing[l] = Some(([value(0), value(1)], [value(2), value(3)]));
            } else if !self.contact[l] {
                // Touchdown: the footholds the swing was flying to.
                if let Some((n, c)) = self.swing[l].take() {
                    self.nominal.push((l, n));
                    self.corrected.push((l, c));
                }
            }
            self.contact[l] = s.contact[l];
        }
        if let Some(c) = d.camera.filter(|_| self.camera && s.time >= self.next_snapshot && s.position[0] < self.freeze_x) {
            self.next_snapshot = s.time + SNAPSHOT_PERIOD;
            for i in 0..self.nx {
                for j in 0..self.ny {
                    let (x, y) = (self.x0 + (i as f64 + 0.5) * RES, -Y_HALF + (j as f64 + 0.5) * RES);
                    self.heights[i * self.ny + j] = c.height_at(x, y);
                }
            }
        }
    }

    /// Draw the figure after the run.
    pub fn draw(&self, path: &Path, title: &str, trace: &Trace) -> Result<()> {
        let raster = plot::Raster { x0: self.x0, y0: -Y_HALF, res: RES, nx: self.nx, ny: self.ny, values: self.heights.clone() };
        let x1 = self.x0 + self.nx as f64 * RES;
        let inside = |p: &(f64, f64)| p.0 >= self.x0 && p.0 <= x1 && p.1.abs() <= Y_HALF;
        let paths: Vec<plot::Series> = LEGS
            .iter()
            .enumerate()
            .map(|(l, name)| plot::Series {
                name,
                points: trace.samples.iter().step_by(5).map(|s| (s.feet[l][0], s.feet[l][1])).filter(inside).collect(),
                color: COLORS[l],
            })
            .collect();
        let marks_of = |list: &[(usize, [f64; 2])], l: usize| list.iter().filter(|(k, _)| *k == l).map(|(_, p)| (p[0], p[1])).filter(inside).collect();
        let mut marks: Vec<plot::Marks> = Vec::new();
        let labels: Vec<(String, String)> = LEGS.iter().map(|l| (format!("{l} nominal"), format!("{l} corrected"))).collect();
        for l in 0..4 {
            marks.push(plot::Marks { name: &labels[l].0, points: marks_of(&self.nominal, l), color: COLORS[l], filled: false });
            marks.push(plot::Marks { name: &labels[l].1, points: marks_of(&self.corrected, l), color: COLORS[l], filled: true });
        }
        plot::heightmap(path, title, &raster, &paths, &marks).with_context(|| format!("map figure {}", path.display()))
    }
}
