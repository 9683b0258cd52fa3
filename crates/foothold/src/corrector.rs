//! The foothold corrector: for each swinging leg, every command period, the template
//! around the nominal foothold is cut from the elevation map and evaluated (CNN or
//! heuristics); the swing then aims at the chosen cell. Plugs into the locomotion
//! controller as its [`FootholdAdjuster`]. Allocation-free.

use super::cnn::{Cnn, CnnScratch};
use super::heuristics::Heuristic;
use super::map::ElevationMap;
use super::template::{Cell, Leg, Template};

use hyq_locomotion::controller::{FootholdAdjuster, FootholdQuery};
use hyq_robot::legs::N_LEGS;
use nalgebra::{Rotation2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Which evaluator chooses the foothold (the FMU's correction.mode).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Off,
    Cnn,
    Heuristic,
}

impl Mode {
    pub fn from_parameter(v: i32) -> Result<Self, String> {
        match v {
            0 => Ok(Mode::Off),
            1 => Ok(Mode::Cnn),
            2 => Ok(Mode::Heuristic),
            _ => Err(format!("correction.mode must be 0 (off), 1 (CNN) or 2 (heuristics), got {v}")),
        }
    }
}

/// Evaluates a template to a cell: the CNN and the heuristics both implement it.
pub trait CellChooser {
    /// The chosen cell, or None if the template has no safe cell.
    fn choose(&mut self, template: &Template) -> Option<Cell>;
}

impl CellChooser for &Heuristic {
    fn choose(&mut self, template: &Template) -> Option<Cell> {
        self.evaluate(template).optimal
    }
}

/// The CNN with the instance's own buffers.
pub struct CnnChooser<'a> {
    pub cnn: &'a Cnn,
    pub scratch: &'a mut CnnScratch,
}

impl CellChooser for CnnChooser<'_> {
    fn choose(&mut self, template: &Template) -> Option<Cell> {
        self.cnn.best(template, self.scratch)
    }
}

/// The last correction of one leg (part of the FMU state).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LegCorrection {
    /// Corrected minus nominal foothold, horizontal frame, m.
    pub offset: [f64; 2],
    /// Height of the chosen cell above the lift-off ground, m (None: keep the nominal height).
    pub height: Option<f64>,
    pub safe: bool,
    /// Time of the next evaluation, s.
    pub next_evaluation: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CorrectorState {
    pub legs: [LegCorrection; N_LEGS],
}

#[derive(Clone, Copy, Debug)]
pub struct CorrectorParams {
    /// Re-evaluation period during a swing, s (the paper's 4 ms command period).
    pub period: f64,
    /// No new correction after this share of the swing: the foot is about to land.
    pub last_progress: f64,
    pub foot_radius: f64,
}

/// One tick of correction: the map, the evaluator and the state it updates.
pub struct Correcting<'a, C: CellChooser> {
    pub params: CorrectorParams,
    pub map: Option<ElevationMap<'a, f64>>,
    pub chooser: C,
    pub state: &'a mut CorrectorState,
    pub time: f64,
    /// Wall-clock seconds spent in the evaluator this tick.
    pub evaluation_seconds: f64,
}

impl<C: CellChooser> FootholdAdjuster for Correcting<'_, C> {
    fn adjust(&mut self, q: &FootholdQuery) -> Vector3<f64> {
        let lc = &mut self.state.legs[q.leg];
        if q.new_swing {
            *lc = LegCorrection { next_evaluation: self.time, ..Default::default() };
        }
        if let (Some(map), Some(leg)) = (self.map.as_ref(), Leg::from_index(q.leg)) {
            // A microsecond of slack: the FMU's clock is a sum of steps, not exact.
            if self.time + 1e-6 >= lc.next_evaluation && q.progress <= self.params.last_progress {
                lc.next_evaluation = self.time + self.params.period;
                let template = Template::extract(map, leg, [q.nominal.x, q.nominal.y], q.yaw, q.ground);
                let started = std::time::Instant::now();
                let choice = self.chooser.choose(&template);
                self.evaluation_seconds += started.elapsed().as_secs_f64();
                lc.safe = choice.is_some();
                // No safe cell: keep the nominal foothold, height included (the paper's fallback).
                lc.offset = choice.map_or([0.0; 2], |c| c.position().into());
                lc.height = choice.and_then(|c| template.height(c));
            }
        }
        let shift = Rotation2::new(q.yaw) * Vector2::from(lc.offset);
        let z = lc.height.map_or(q.nominal.z, |h| q.ground + h + self.params.foot_radius);
        Vector3::new(q.nominal.x + shift.x, q.nominal.y + shift.y, z)
    }
}
