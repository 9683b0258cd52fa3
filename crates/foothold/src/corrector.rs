//! The foothold corrector: for each swinging leg, every command period, the template
//! around the nominal foothold is cut from the elevation map and evaluated (CNN or
//! heuristics); the swing then aims at the chosen cell. Plugs into the locomotion
//! controller as its [`FootholdAdjuster`]. Allocation-free.
//!
//! Continuous, not indecisive: a swing keeps the world point it aims at while that cell
//! stays safe, unless another safe cell is nearer the nominal foothold by more than the
//! hysteresis; a choice within one cell of it, or a move to a safe neighbour when its own
//! cell turns unsafe, is the same foothold refined, not a switch. A switch is
//! made only if the foot, following the filtered target, would land within the landing
//! tolerance of the new cell and on a safe cell, so that late in the swing the target
//! moves no further than the foot can follow.

use super::cnn::{Cnn, CnnScratch};
use super::heuristics::{preference, Heuristic};
use super::map::ElevationMap;
use super::template::{Cell, Leg, Template, TEMPLATE_CELLS};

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
    /// Every cell's verdict, safe or not (index `row * 15 + col`): what the corrector asks
    /// when the chosen cell is not the one its swing already aims at.
    fn safe_cells(&mut self, template: &Template, safe: &mut [bool; TEMPLATE_CELLS]);
}

impl CellChooser for &Heuristic {
    fn choose(&mut self, template: &Template) -> Option<Cell> {
        self.evaluate(template).optimal
    }

    fn safe_cells(&mut self, template: &Template, safe: &mut [bool; TEMPLATE_CELLS]) {
        *safe = self.evaluate(template).safe;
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

    fn safe_cells(&mut self, template: &Template, safe: &mut [bool; TEMPLATE_CELLS]) {
        let mut scores = [0.0; TEMPLATE_CELLS];
        self.cnn.scores(template, self.scratch, &mut scores);
        for (s, v) in safe.iter_mut().zip(scores) {
            *s = v > self.cnn.threshold();
        }
    }
}

/// The correction of one leg in the current swing (part of the FMU state).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LegCorrection {
    /// Corrected minus nominal foothold at the last evaluation, horizontal frame, m.
    pub offset: [f64; 2],
    /// Height of the chosen cell above the lift-off ground, m (None: keep the nominal height).
    pub height: Option<f64>,
    pub safe: bool,
    /// Time of the next evaluation, s.
    pub next_evaluation: f64,
    /// Where the swing aims, world x, y, m: the chosen cell's centre when it was chosen,
    /// kept there while that cell stays the choice (None: the nominal foothold).
    pub target: Option<[f64; 2]>,
    /// The swing has been evaluated once: later changes of target are switches.
    pub aimed: bool,
    /// Target switches in this swing.
    pub switches: u32,
    /// Height above the lift-off ground of the highest cell of this swing's templates that
    /// had no safe cell, m: the terrain the swing's apex must clear (0: none above it).
    pub clearance: f64,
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
    /// Another safe cell replaces the one the swing aims at only when it is nearer the
    /// nominal foothold by more than this, m (hysteresis).
    pub hysteresis: f64,
    /// A switch is made only if the foot, following the filtered target, would land within
    /// this of the new target, m: late in the swing the target moves no further than the
    /// foot can follow.
    pub landing_tolerance: f64,
    /// Share of the swing after which a safe target is kept even if another cell is better
    /// by more than the hysteresis: later, only a target turned unsafe is replaced.
    pub preference_until: f64,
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

/// What an evaluation decided for a swing that already aims somewhere.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Decision {
    /// Keep aiming at the same world point: its cell of the new template (None: the
    /// point lies outside it; the height stays).
    Keep(Option<Cell>),
    /// Aim at a cell of the new template (None: the nominal foothold); `switch` when it is
    /// another foothold, not the same one refined as the nominal foothold moves.
    Aim { cell: Option<Cell>, switch: bool },
}

/// Whether two cells are the same foothold refined: at most one cell apart either way.
fn neighbours(a: Cell, b: Cell) -> bool {
    a.row.abs_diff(b.row) <= 1 && a.col.abs_diff(b.col) <= 1
}

/// The decision on a new template, with the chooser's `best` cell, for a swing that aims
/// at `aimed` (None: the nominal foothold): the target's cell of this template (None
/// when it lies outside) and its distance from the nominal foothold, m. `landing` maps a candidate cell (None: nominal) to the cell of this template the
/// foot would set down in, and whether it gets within the tolerance of it.
fn decide(
    chooser: &mut impl CellChooser,
    params: &CorrectorParams,
    template: &Template,
    aimed: Option<(Option<Cell>, f64)>,
    best: Option<Cell>,
    progress: f64,
    landing: &dyn Fn(Option<Cell>) -> (Option<Cell>, bool),
) -> Decision {
    let (aiming, kept, kept_distance) = match aimed {
        Some((cell, distance)) => (true, cell, distance),
        None => (false, None, 0.0),
    };
    if let (Some(k), Some(b)) = (kept, best) {
        if neighbours(k, b) {
            return Decision::Aim { cell: best, switch: false };
        }
    }
    if !aiming && best.is_none() {
        return Decision::Aim { cell: None, switch: false };
    }
    let mut safe = [false; TEMPLATE_CELLS];
    chooser.safe_cells(template, &mut safe);
    // The kept point's cell, or failing that a safe neighbour: the template is cut around a
    // nominal foothold that moves, so the cell nearest the kept point samples the terrain up
    // to half a cell off it, and a cell chosen at the edge of the safe region can flicker.
    let held = kept.filter(|_| aiming).and_then(|k| {
        let safe_at = |c: &Cell| safe[c.index()];
        let around = (k.row.saturating_sub(1)..=k.row + 1).flat_map(|row| (k.col.saturating_sub(1)..=k.col + 1).filter_map(move |col| Cell::new(row, col)));
        Some(k).filter(safe_at).or_else(|| around.filter(safe_at).min_by_key(|c| (c.row.abs_diff(k.row) + c.col.abs_diff(k.col), preference(template.leg, *c))))
    });
    let better = progress <= params.preference_until && best.is_some_and(|b| b.position().norm() + params.hysteresis < kept_distance);
    if let Some(h) = held.filter(|_| !better) {
        return if Some(h) == kept { Decision::Keep(kept) } else { Decision::Aim { cell: Some(h), switch: false } };
    }
    // Switch only if the foot gets there, and (when anything is safe) lands on a safe cell.
    let (lands_in, follows) = landing(best);
    let lands_safe = best.is_none() || lands_in.is_some_and(|c| safe[c.index()]);
    if follows && lands_safe {
        Decision::Aim { cell: best, switch: true }
    } else {
        // Stay: at the point aimed at, or at the nominal foothold.
        if aiming {
            Decision::Keep(kept)
        } else {
            Decision::Aim { cell: None, switch: false }
        }
    }
}

impl<C: CellChooser> FootholdAdjuster for Correcting<'_, C> {
    fn adjust(&mut self, q: &FootholdQuery) -> Vector3<f64> {
        if q.new_swing {
            self.state.legs[q.leg] = LegCorrection { next_evaluation: self.time, ..Default::default() };
        }
        let lc = self.state.legs[q.leg];
        let rotation = Rotation2::new(q.yaw);
        let nominal = Vector2::new(q.nominal.x, q.nominal.y);
        let to_world = |c: Cell| nominal + rotation * c.position();
        let to_cell = |p: Vector2<f64>| {
            let d = rotation.inverse() * (p - nominal);
            Cell::at(d.x, d.y)
        };
        let params = self.params;
        let height_z = |h: Option<f64>| h.map_or(q.nominal.z, |h| q.ground + h + params.foot_radius);
        let mut lc = lc;
        if let (Some(map), Some(leg)) = (self.map.as_ref(), Leg::from_index(q.leg)) {
            // A microsecond of slack: the FMU's clock is a sum of steps, not exact.
            if self.time + 1e-6 >= lc.next_evaluation && q.progress <= params.last_progress {
                lc.next_evaluation = self.time + params.period;
                let template = Template::extract(map, leg, [q.nominal.x, q.nominal.y], q.yaw, q.ground);
                let started = std::time::Instant::now();
                let best = self.chooser.choose(&template);
                let decision = if !lc.aimed {
                    Decision::Aim { cell: best, switch: false }
                } else {
                    let aimed = lc.target.map(Vector2::from).map(|t| (to_cell(t), (t - nominal).norm()));
                    let landing = |cell: Option<Cell>| {
                        let goal = match cell {
                            Some(c) => {
                                let p = to_world(c);
                                Vector3::new(p.x, p.y, height_z(template.height(c)))
                            }
                            None => q.nominal,
                        };
                        let at = q.landing(&goal);
                        (to_cell(Vector2::new(at.x, at.y)), (at.xy() - goal.xy()).norm() <= params.landing_tolerance)
                    };
                    decide(&mut self.chooser, &params, &template, aimed, best, q.progress, &landing)
                };
                self.evaluation_seconds += started.elapsed().as_secs_f64();
                lc.aimed = true;
                lc.safe = best.is_some();
                match decision {
                    Decision::Keep(Some(k)) => lc.height = template.height(k),
                    Decision::Keep(None) => {}
                    Decision::Aim { cell, switch } => {
                        lc.switches += switch as u32;
                        lc.target = cell.map(|c| to_world(c).into());
                        // No safe cell: keep the nominal foothold, height included (the paper's fallback).
                        lc.height = cell.and_then(|c| template.height(c));
                        if cell.is_none() {
                            // The nominal foothold, blind: its apex must at least clear what
                            // the template holds (a step too tall for every cell to pass).
                            let top = Cell::all().filter_map(|c| template.height(c)).fold(0.0, f64::max);
                            lc.clearance = lc.clearance.max(top);
                        }
                    }
                }
                lc.offset = lc.target.map_or([0.0; 2], |t| (rotation.inverse() * (Vector2::from(t) - nominal)).into());
            }
        }
        self.state.legs[q.leg] = lc;
        let z = height_z(lc.height);
        match lc.target {
            Some(t) => Vector3::new(t[0], t[1], z),
            None => Vector3::new(q.nominal.x, q.nominal.y, z),
        }
    }

    fn clearance(&self, leg: usize) -> f64 {
        self.state.legs.get(leg).map_or(0.0, |lc| lc.clearance)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::heuristics::tests::heuristic;
    use hyq_locomotion::swing::TargetFilter;

    /// Map cells of 1 cm, x 0..1 m, y -0.3..0.3 m; ground at 0 with a 10 cm trench across
    /// the path, 30 cm deep, centred on x = 0.5 m (cells 45..=55), unless `filled`.
    fn trench(filled: bool) -> Vec<f64> {
        holes(if filled { &[] } else { &[(45, 55)] })
    }

    /// The same map with 30 cm deep holes across the path at the given rows (x in cm).
    fn holes(rows_cm: &[(usize, usize)]) -> Vec<f64> {
        let (rows, cols) = (101, 61);
        (0..rows * cols).map(|k| if rows_cm.iter().any(|&(a, b)| (a..=b).contains(&(k / cols))) { -0.3 } else { 0.0 }).collect()
    }

    fn map(heights: &[f64]) -> ElevationMap<'_, f64> {
        ElevationMap::new([0.0, -0.3], 0.0, 0.01, 101, 61, heights).unwrap()
    }

    const PARAMS: CorrectorParams = CorrectorParams {
        period: 0.004,
        last_progress: 0.85,
        foot_radius: 0.02,
        hysteresis: 0.04,
        landing_tolerance: 0.01,
        preference_until: 0.5,
    };
    const SWING: f64 = 0.24;
    const BANDWIDTH: f64 = 60.0;

    /// One swing of LF at 1 ms ticks, the nominal foothold at `nominal_x(progress)`: the
    /// targets the corrector returned, and its state after. `heights(progress)` is the map.
    fn swing(heuristic: &Heuristic, nominal_x: &dyn Fn(f64) -> f64, heights: &dyn Fn(f64) -> &'static [f64]) -> (Vec<Vector3<f64>>, LegCorrection) {
        let mut state = CorrectorState::default();
        let mut filter = TargetFilter::start(&Vector3::new(nominal_x(0.0) - 0.3, 0.0, 0.02));
        let mut targets = Vec::new();
        let ticks = (SWING / 0.001) as usize;
        for k in 0..ticks {
            let progress = k as f64 / ticks as f64;
            let q = FootholdQuery {
                leg: Leg::LF.index(),
                nominal: Vector3::new(nominal_x(progress), 0.0, 0.02),
                ground: 0.0,
                yaw: 0.0,
                progress,
                new_swing: k == 0,
                filter,
                bandwidth: BANDWIDTH,
                remaining: (1.0 - progress) * SWING,
                lag: 40.0 / 1500.0,
            };
            let mut c = Correcting { params: PARAMS, map: Some(map(heights(progress))), chooser: heuristic, state: &mut state, time: k as f64 * 0.001, evaluation_seconds: 0.0 };
            let target = c.adjust(&q);
            filter.track(&target, BANDWIDTH, 0.001);
            targets.push(target);
        }
        (targets, state.legs[Leg::LF.index()])
    }

    fn leaked(v: Vec<f64>) -> &'static [f64] {
        Box::leak(v.into_boxed_slice())
    }

    #[test]
    fn two_equal_cells_across_a_gap_give_one_switch_at_most() {
        let h = heuristic();
        let gap = leaked(trench(false));
        // The nominal foothold wanders across the trench's middle, 16 crossings in the swing.
        let nominal = |s: f64| 0.5 + 0.006 * (s * 8.0 * std::f64::consts::TAU).sin();
        // Choosing afresh every 4 ms (the corrector before the hysteresis) flips sides.
        let mut sides = Vec::new();
        for k in (0..60).map(|k| k as f64 / 60.0 * PARAMS.last_progress) {
            let t = Template::extract(&map(gap), Leg::LF, [nominal(k), 0.0], 0.0, 0.0);
            let cell = (&h).choose(&t).expect("cells on both sides of the trench are safe");
            sides.push(nominal(k) + cell.position().x > 0.5);
        }
        let flips = sides.windows(2).filter(|w| w[0] != w[1]).count();
        assert!(flips >= 4, "the fresh choice should flip between the sides, flipped {flips} times");
        let (targets, lc) = swing(&h, &nominal, &|_| gap);
        assert!(lc.switches <= 1, "{} switches", lc.switches);
        let jumps = targets.windows(2).filter(|w| (w[1].xy() - w[0].xy()).norm() > 0.04).count();
        assert!(jumps <= 1, "{jumps} jumps of the target");
        // It aims off the trench, at a cell whose centre the foot reaches.
        let last = targets.last().unwrap();
        assert!((last.x - 0.5).abs() > 0.05 + 0.02, "aims at x = {}", last.x);
    }

    /// The swing at a fixed nominal foothold over the trench, the map turning into `after` at
    /// progress `at`: whether it switched (once) for each `(at, switched)`, and where it aims:
    /// at the nominal cell after a switch, still beside the trench without.
    fn map_change(after: Vec<f64>, cases: [(f64, bool); 2]) {
        let h = heuristic();
        let (gap, after) = (leaked(trench(false)), leaked(after));
        for (at, switched) in cases {
            let (targets, lc) = swing(&h, &|_| 0.5, &|s| if s < at { gap } else { after });
            assert_eq!(lc.switches == 1, switched, "map changed at {at}: {} switches", lc.switches);
            let off = (targets.last().unwrap().x - 0.5).abs();
            if switched {
                assert!(off < 0.011, "map changed at {at}: aims {off} m off the nominal foothold");
            } else {
                assert!(off > 0.07, "map changed at {at}: aims {off} m off the nominal foothold");
            }
        }
    }

    #[test]
    fn a_better_cell_late_in_the_swing_does_not_replace_a_safe_target() {
        // The trench turns out filled (a map update): the nominal cell is now the best, far
        // nearer than the target, which stays safe. Before mid-swing the swing takes it;
        // after, it keeps its target (the foot could still get there at 60 %).
        map_change(trench(true), [(0.3, true), (0.6, false)]);
    }

    #[test]
    fn a_late_switch_that_the_foot_cannot_follow_is_not_made() {
        // The map moves the holes onto both sides of the nominal cell: the target (beside the
        // trench) turns unsafe and the nominal cell is the nearest safe one, about 9 cm away.
        // Early the swing goes there; late the foot could not follow.
        map_change(holes(&[(35, 45), (55, 65)]), [(0.3, true), (0.8, false)]);
    }

    #[test]
    fn a_swing_with_no_safe_cell_asks_its_apex_to_clear_the_template() {
        let h = heuristic();
        // A block 25 cm high from x = 0.36 m on: every cell of the template around the
        // nominal foothold (0.5 m) is on it, too tall for the judged swing to reach.
        let block = leaked((0..101 * 61).map(|k| if k / 61 >= 36 { 0.25 } else { 0.0 }).collect());
        let (targets, lc) = swing(&h, &|_| 0.5, &|_| block);
        assert!(lc.target.is_none(), "aims at {:?}", lc.target);
        // The nominal foothold, at its own height; the apex is to clear the block.
        assert!((targets.last().unwrap().z - 0.02).abs() < 1e-9);
        assert!((lc.clearance - 0.25).abs() < 0.01, "clearance {}", lc.clearance);
        // Where a cell is safe the swing's own apex does.
        let (_, lc) = swing(&h, &|_| 0.5, &|_| leaked(trench(false)));
        assert!(lc.target.is_some());
        assert_eq!(lc.clearance, 0.0);
    }
}
