//! The heuristic evaluation of a template (the paper's foothold selection): every cell
//! is judged by each criterion separately, a cell is safe when no cell within the safety
//! margin fails one, and the optimal foothold is the safe cell nearest the centre.
//!
//! Allocation-free after [`Heuristic::new`]: the FMU's heuristic mode calls
//! [`Heuristic::evaluate`] per template.

pub use super::params::{HeuristicParams, JudgedSwing};

use super::nominal::{NominalMotion, Touchdown};
use super::template::{Cell, Leg, Template, CELL_SIZE, TEMPLATE_CELLS, TEMPLATE_SIZE};
use hyq_robot::kinematics::Kinematics;
use nalgebra::{Vector2, Vector3};

/// Why a cell is rejected. Each is a bit of [`Evaluation::rejected`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Criterion {
    /// The cell's height is unknown: nothing to stand on for sure.
    Unknown,
    /// 1. Roughness: mean or standard deviation of the height differences to the neighbours.
    Roughness,
    /// 2. The nominal swing from lift-off to the cell hits the terrain.
    FrontalCollision,
    /// 3. The shin at touchdown, trunk at its nominal pose, intersects the terrain.
    ShinCollision,
    /// 4. Inverse kinematics finds no pose on the cell within the joint limits.
    Reachability,
    /// 5. A cell within the safety margin fails one of the above.
    SafetyMargin,
}

impl Criterion {
    pub const ALL: [Criterion; 6] = [
        Criterion::Unknown,
        Criterion::Roughness,
        Criterion::FrontalCollision,
        Criterion::ShinCollision,
        Criterion::Reachability,
        Criterion::SafetyMargin,
    ];

    pub fn bit(self) -> u8 {
        1 << self as u8
    }

    pub fn name(self) -> &'static str {
        match self {
            Criterion::Unknown => "unknown",
            Criterion::Roughness => "roughness",
            Criterion::FrontalCollision => "frontal_collision",
            Criterion::ShinCollision => "shin_collision",
            Criterion::Reachability => "reachability",
            Criterion::SafetyMargin => "safety_margin",
        }
    }
}

/// The criteria a cell must pass itself; the safety margin asks them of its surroundings.
pub(crate) const CELL_CRITERIA: u8 = !(1 << Criterion::SafetyMargin as u8);

/// The verdict on one template.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    /// Per cell (index `row * 15 + col`), the bits of the criteria it fails.
    pub rejected: [u8; TEMPLATE_CELLS],
    /// Per cell, whether it is a safe foothold.
    pub safe: [bool; TEMPLATE_CELLS],
    /// The safe cell nearest the centre; None when no cell is safe (keep the nominal foothold).
    pub optimal: Option<Cell>,
}

impl Evaluation {
    pub fn rejects(&self, cell: Cell, criterion: Criterion) -> bool {
        self.rejected[cell.index()] & criterion.bit() != 0
    }

    pub fn is_safe(&self, cell: Cell) -> bool {
        self.safe[cell.index()]
    }

    /// The optimal cell's index, -1 when there is none (the dataset's label).
    pub fn label(&self) -> i64 {
        self.optimal.map_or(-1, |c| c.index() as i64)
    }

    /// From the nominal foothold to the optimal one in the template frame, m; zero when
    /// no cell is safe.
    pub fn correction(&self) -> Vector2<f64> {
        self.optimal.map_or(Vector2::zeros(), Cell::position)
    }
}

/// Order of preference among cells: nearest the centre first; between cells equally
/// near, the shorter step (behind), then the wider stance (outward). The lateral rule
/// follows the leg's side, so mirrored terrain gives the mirrored choice.
pub fn preference(leg: Leg, cell: Cell) -> (i32, i32, i32) {
    let (forward, left) = cell.offset();
    let outward = if leg.is_left() { left } else { -left };
    (forward * forward + left * left, forward, -outward)
}

/// The heuristics, ready to evaluate templates of any leg.
#[derive(Clone, Debug)]
pub struct Heuristic {
    params: HeuristicParams,
    motion: NominalMotion,
    /// The safety margin's offsets.
    disk: Vec<(i32, i32)>,
}

impl Heuristic {
    pub fn new(kin: &Kinematics, params: HeuristicParams) -> Result<Self, String> {
        params.validate()?;
        let motion = NominalMotion::new(kin, &params)?;
        let disk = margin_disk(params.safety_margin / CELL_SIZE);
        Ok(Self { params, motion, disk })
    }

    pub fn params(&self) -> &HeuristicParams {
        &self.params
    }

    pub fn motion(&self) -> &NominalMotion {
        &self.motion
    }

    /// Judge every cell by every criterion, then the margin, then pick the optimum.
    pub fn evaluate(&self, template: &Template) -> Evaluation {
        // Nothing above the highest cell can touch the terrain: samples up there are skipped.
        let top = template.max_height().unwrap_or(f64::NEG_INFINITY);
        let mut rejected = [0u8; TEMPLATE_CELLS];
        for cell in Cell::all() {
            rejected[cell.index()] = self.cell_criteria(template, top, cell);
        }
        self.conclude(template.leg, rejected)
    }

    /// From every cell's criteria 1 to 4 (and unknown) to the verdict: the margin, then the optimum.
    pub(crate) fn conclude(&self, leg: Leg, mut rejected: [u8; TEMPLATE_CELLS]) -> Evaluation {
        let safe = apply_margin(&self.disk, &mut rejected);
        let optimal = Cell::all().filter(|c| safe[c.index()]).min_by_key(|&c| preference(leg, c));
        Evaluation { rejected, safe, optimal }
    }

    /// The offsets within the safety margin of a cell (see [`margin_disk`]).
    pub fn margin_offsets(&self) -> &[(i32, i32)] {
        &self.disk
    }

    /// The leg at touchdown on `cell` (None when the cell is unknown), as criteria 3 and 4 see it.
    pub fn touchdown(&self, template: &Template, cell: Cell) -> Option<Touchdown> {
        let h = template.height(cell)?;
        Some(self.motion.touchdown(template.leg, &self.motion.foot_on(cell, h)))
    }

    /// Criteria 1 to 4 (and unknown) of one cell, each judged on its own.
    fn cell_criteria(&self, t: &Template, top: f64, cell: Cell) -> u8 {
        let Some(h) = t.height(cell) else {
            return Criterion::Unknown.bit();
        };
        let mut bits = 0;
        if self.is_rough(t, cell, h) {
            bits |= Criterion::Roughness.bit();
        }
        let foot = self.motion.foot_on(cell, h);
        if self.frontal_hits(t, top, &foot) {
            bits |= Criterion::FrontalCollision.bit();
        }
        bits | self.touchdown_criteria(t, top, &foot)
    }

    /// Criterion 2: the nominal swing onto `foot` (its centre at touchdown) against the terrain.
    pub(crate) fn frontal_hits(&self, t: &Template, top: f64, foot: &Vector3<f64>) -> bool {
        let (r_foot, tolerance) = (self.motion.foot_radius(), self.params.collision_tolerance);
        self.motion.swing(foot).any(|q| q.z - r_foot < top && t.sphere_hits(&q, r_foot, tolerance))
    }

    /// Criteria 3 and 4 from the leg's pose with its foot centre on `foot`.
    pub(crate) fn touchdown_criteria(&self, t: &Template, top: f64, foot: &Vector3<f64>) -> u8 {
        let p = &self.params;
        let td = self.motion.touchdown(t.leg, foot);
        let reached = td.error <= p.ik_tolerance;
        let mut bits = 0;
        if !(reached && td.within_limits) {
            bits |= Criterion::Reachability.bit();
        }
        // Without a pose on the cell there is no shin to check.
        if reached && self.shin_hits(t, top, &td) {
            bits |= Criterion::ShinCollision.bit();
        }
        bits
    }

    /// Criterion 1 over the eight neighbours (unknown neighbours do not count).
    pub(crate) fn is_rough(&self, t: &Template, cell: Cell, h: f64) -> bool {
        let (mut n, mut sum, mut sum2) = (0usize, 0.0, 0.0);
        for dr in -1i32..=1 {
            for dc in -1i32..=1 {
                let (r, c) = (cell.row as i32 + dr, cell.col as i32 + dc);
                if (dr, dc) == (0, 0) || r < 0 || c < 0 {
                    continue;
                }
                if let Some(hn) = Cell::new(r as usize, c as usize).and_then(|nb| t.height(nb)) {
                    let d = hn - h;
                    n += 1;
                    sum += d;
                    sum2 += d * d;
                }
            }
        }
        if n == 0 {
            return false;
        }
        let mean = sum / n as f64;
        let std = (sum2 / n as f64 - mean * mean).max(0.0).sqrt();
        mean.abs() > self.params.roughness_mean_max || std > self.params.roughness_std_max
    }

    /// Criterion 3: the shin, a segment with its radius, against the terrain.
    fn shin_hits(&self, t: &Template, top: f64, td: &Touchdown) -> bool {
        let (knee, end) = td.shin(self.motion.foot_radius());
        let p = &self.params;
        self.motion
            .segment_samples(knee, end)
            .any(|q: Vector3<f64>| q.z - p.shin_radius < top && t.sphere_hits(&q, p.shin_radius, p.collision_tolerance))
    }
}

/// The offsets (rows, columns) whose centres lie within `cells` of a cell's: the safety
/// margin's disk (a hair more, for exact multiples).
pub fn margin_disk(cells: f64) -> Vec<(i32, i32)> {
    let radius = cells + 1e-9;
    let reach = (radius.floor() as i32).min(TEMPLATE_SIZE as i32 - 1);
    let mut out = Vec::new();
    for dr in -reach..=reach {
        for dc in -reach..=reach {
            if ((dr * dr + dc * dc) as f64) <= radius * radius {
                out.push((dr, dc));
            }
        }
    }
    out
}

/// Every cell in the leg's order of preference ([`preference`]).
pub fn preference_order(leg: Leg) -> [Cell; TEMPLATE_CELLS] {
    let mut cells: [Cell; TEMPLATE_CELLS] = std::array::from_fn(|i| Cell { row: i / TEMPLATE_SIZE, col: i % TEMPLATE_SIZE });
    cells.sort_by_key(|&c| preference(leg, c));
    cells
}

/// Criterion 5: mark cells whose surroundings within `disk` fail, and return the safe cells.
fn apply_margin(disk: &[(i32, i32)], rejected: &mut [u8; TEMPLATE_CELLS]) -> [bool; TEMPLATE_CELLS] {
    let failing = *rejected;
    let mut safe = [false; TEMPLATE_CELLS];
    for cell in Cell::all() {
        if failing[cell.index()] & CELL_CRITERIA != 0 {
            continue;
        }
        // The margin looks only at the template: beyond it nothing is known either way.
        let surroundings_pass = disk.iter().all(|&(dr, dc)| cell.offset_by(dr, dc).is_none_or(|nb| failing[nb.index()] & CELL_CRITERIA == 0));
        if surroundings_pass {
            safe[cell.index()] = true;
        } else {
            rejected[cell.index()] |= Criterion::SafetyMargin.bit();
        }
    }
    safe
}

/// Evaluate one template (builds the [`Heuristic`]; to evaluate many, build it once).
pub fn evaluate(template: &Template, kin: &Kinematics, params: &HeuristicParams) -> Result<Evaluation, String> {
    Ok(Heuristic::new(kin, *params)?.evaluate(template))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::template::CENTRE;

    /// The heuristics with the shipped URDF and default parameters (other modules' tests use it too).
    pub(crate) fn heuristic() -> Heuristic {
        heuristic_judging(JudgedSwing::Arc)
    }

    /// The same, judging the given swing.
    pub(crate) fn heuristic_judging(swing: JudgedSwing) -> Heuristic {
        let kin = Kinematics::from_urdf_str(include_str!("../../../models/hyq/hyq.urdf")).unwrap();
        Heuristic::new(&kin, HeuristicParams { swing, ..Default::default() }).unwrap()
    }

    fn margin_cells() -> f64 {
        HeuristicParams::default().safety_margin / CELL_SIZE
    }

    /// Set every cell whose (row, col) satisfies `inside` to `h`.
    fn with(mut t: Template, h: f32, inside: impl Fn(usize, usize) -> bool) -> Template {
        for c in Cell::all() {
            if inside(c.row, c.col) {
                t.heights[c.row][c.col] = h;
            }
        }
        t
    }

    fn distance(a: Cell, b: Cell) -> f64 {
        let (da, db) = (a.offset(), b.offset());
        (((da.0 - db.0).pow(2) + (da.1 - db.1).pow(2)) as f64).sqrt()
    }

    #[test]
    fn flat_ground_gives_the_centre_for_every_leg() {
        let h = heuristic();
        for leg in Leg::ALL {
            let e = h.evaluate(&Template::flat(leg));
            assert_eq!(e.optimal, Some(Cell::CENTRE), "{leg:?}");
            assert_eq!(e.rejected[Cell::CENTRE.index()], 0);
            assert_eq!(e.label(), Cell::CENTRE.index() as i64);
            assert_eq!(e.correction(), Vector2::zeros());
            // Nothing in the middle of the template objects to flat ground.
            for c in Cell::all().filter(|c| distance(*c, Cell::CENTRE) <= 4.0) {
                assert!(e.is_safe(c), "{leg:?} {c:?}: {:b}", e.rejected[c.index()]);
            }
        }
    }

    #[test]
    fn a_gap_under_the_centre_moves_the_foot_out_of_it_beyond_the_margin() {
        let h = heuristic();
        // A trench 10 cm wide and 30 cm deep across the path, under the nominal foothold.
        let in_gap = |r: usize, _c: usize| (5..=9).contains(&r);
        for leg in Leg::ALL {
            let t = with(Template::flat(leg), -0.3, in_gap);
            let e = h.evaluate(&t);
            let best = e.optimal.unwrap_or_else(|| panic!("{leg:?}: no safe cell"));
            assert!(!in_gap(best.row, best.col), "{leg:?}: {best:?} in the gap");
            let nearest_gap_cell = Cell::all().filter(|c| in_gap(c.row, c.col)).map(|c| distance(c, best)).fold(f64::MAX, f64::min);
            assert!(nearest_gap_cell > margin_cells(), "{leg:?}: {best:?} within the margin of the edge");
            for c in Cell::all().filter(|c| in_gap(c.row, c.col)) {
                assert!(!e.is_safe(c));
            }
            // The centre is rejected for its own sake, not just for its surroundings.
            assert_ne!(e.rejected[Cell::CENTRE.index()] & CELL_CRITERIA, 0, "{leg:?}");
        }
    }

    #[test]
    fn a_wall_ahead_marks_frontal_collisions() {
        let h = heuristic();
        // A wall 25 cm high from 5 cm ahead of the nominal foothold on.
        let wall = |r: usize, _c: usize| r >= CENTRE + 3;
        for leg in Leg::ALL {
            let e = h.evaluate(&with(Template::flat(leg), 0.25, wall));
            let frontal = |r, c| e.rejects(Cell::new(r, c).unwrap(), Criterion::FrontalCollision);
            // Right at the foot of the wall the foot meets its face; on top, its edge.
            assert!(frontal(CENTRE + 2, CENTRE), "{leg:?}");
            assert!(frontal(CENTRE + 3, CENTRE), "{leg:?}");
            assert!(frontal(CENTRE + 5, CENTRE), "{leg:?}");
            // Well before the wall the swing is clear.
            for r in 0..=CENTRE {
                assert!(!frontal(r, CENTRE), "{leg:?} row {r}");
            }
            // Front legs find a foothold before it; hind shins, leaning forward, may not.
            if leg.is_front() {
                let best = e.optimal.expect("cells before the wall are safe");
                assert!(!wall(best.row, best.col) && !e.rejects(best, Criterion::FrontalCollision));
            }
        }
    }

    #[test]
    fn the_flown_swing_clears_what_it_flies_over_at_its_apex_where_the_arc_hits() {
        use hyq_locomotion::swing::SwingShape;
        let (arc, flown) = (heuristic(), heuristic_judging(JudgedSwing::Flown));
        let p = HeuristicParams::default();
        let r = arc.motion().foot_radius();
        // The flown swing to a fixed target (its nominal shape) is at its apex, step_height
        // above the higher of lift-off and target, from progress lift_share to 1 - lift_share;
        // its horizontal progress is a min-jerk blend over the horizontal window.
        let shape = SwingShape::NOMINAL;
        let blend = |u: f64| {
            let u = u.clamp(0.0, 1.0);
            u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
        };
        let (a, b) = shape.horizontal_window;
        let at_apex = (blend((shape.lift_share - a) / (b - a)), blend((1.0 - shape.lift_share - a) / (b - a)));
        // To the centre cell, from one stride behind: at the apex over x in [x0, x1].
        let (x0, x1) = (-p.stride_length * (1.0 - at_apex.0), -p.stride_length * (1.0 - at_apex.1));
        // A bar across the path in the two rows nearest the cell whose columns the foot
        // sphere can touch only from within that stretch, a little lower than the apex.
        let rows: Vec<usize> = (0..CENTRE).rev().filter(|&row| {
            let x = (row as f64 - CENTRE as f64) * CELL_SIZE;
            x - CELL_SIZE / 2.0 - r >= x0 && x + CELL_SIZE / 2.0 + r <= x1
        }).take(2).collect();
        assert_eq!(rows.len(), 2);
        let bar = p.step_height - p.collision_tolerance / 2.0;
        let t = with(Template::flat(Leg::LF), bar as f32, |row, _| rows.contains(&row));
        // The arc, linear in x from lift-off, is over the middle of the bar's front row at
        // progress 1 - |x| / stride: its foot bottom there is deeper in the bar than the tolerance.
        let x_front = (rows[0] as f64 - CENTRE as f64) * CELL_SIZE;
        let arc_bottom = p.step_height * (std::f64::consts::PI * (1.0 + x_front / p.stride_length)).sin();
        assert!(bar - arc_bottom > p.collision_tolerance);
        assert!(arc.evaluate(&t).rejects(Cell::CENTRE, Criterion::FrontalCollision));
        // The flown foot's bottom is at step_height over the bar: above it, no contact.
        assert!(!flown.evaluate(&t).rejects(Cell::CENTRE, Criterion::FrontalCollision));

        // Onto the top of a wall: the flown foot is below the top only while it rises, at
        // most at_apex.0 of the way from lift-off, far behind the wall; it sets down onto the
        // top from above. The arc meets the wall's edge (a_wall_ahead_marks_frontal_collisions).
        let wall = with(Template::flat(Leg::LF), 0.25, |row, _| row >= CENTRE + 3);
        let on_top = Cell::new(CENTRE + 5, CENTRE).unwrap();
        let rising_until = -p.stride_length + at_apex.0 * (on_top.position().x + p.stride_length);
        assert!(rising_until + r < 3.0 * CELL_SIZE - CELL_SIZE / 2.0);
        assert!(arc.evaluate(&wall).rejects(on_top, Criterion::FrontalCollision));
        assert!(!flown.evaluate(&wall).rejects(on_top, Criterion::FrontalCollision));
        // Pressed against the wall's face the foot collides whichever swing brought it there.
        assert!(flown.evaluate(&wall).rejects(Cell::new(CENTRE + 2, CENTRE).unwrap(), Criterion::FrontalCollision));
    }

    #[test]
    fn a_tall_block_marks_unreachable_cells() {
        let h = heuristic();
        // A block 40 cm high on the inner side, under the hip: too high for the knee to fold.
        for leg in Leg::ALL {
            let inner = |c: Cell| if leg.is_left() { c.offset().1 <= -2 } else { c.offset().1 >= 2 };
            let outer = |c: Cell| if leg.is_left() { c.offset().1 >= 4 } else { c.offset().1 <= -4 };
            let mut t = Template::flat(leg);
            for c in Cell::all().filter(|&c| inner(c)) {
                t.heights[c.row][c.col] = 0.4;
            }
            let e = h.evaluate(&t);
            // Not the front row of a front leg: 14 cm ahead of the nominal foothold it is
            // under the hip, where the knee folded almost to its limit reaches the block's top.
            let under_hip = |c: Cell| leg.is_front() && c.offset().0 == 7;
            for c in Cell::all().filter(|&c| inner(c) && !under_hip(c)) {
                assert!(e.rejects(c, Criterion::Reachability), "{leg:?} {c:?}");
            }
            for c in Cell::all().filter(|&c| outer(c) && c.offset().0.abs() <= 4) {
                assert!(!e.rejects(c, Criterion::Reachability), "{leg:?} {c:?}");
            }
            let best = e.optimal.expect("the outer side is flat");
            assert!(outer(best) || !inner(best));
        }
    }

    #[test]
    fn a_block_just_behind_hits_the_front_shin_and_just_ahead_the_hind_shin() {
        let h = heuristic();
        // Front shins lean back from the foot, hind shins lean forward.
        let behind = |r: usize, _c: usize| r + 3 <= CENTRE;
        let ahead = |r: usize, _c: usize| r >= CENTRE + 3;
        let e = h.evaluate(&with(Template::flat(Leg::LF), 0.2, behind));
        assert!(e.rejects(Cell::CENTRE, Criterion::ShinCollision));
        let e = h.evaluate(&with(Template::flat(Leg::LH), 0.2, ahead));
        assert!(e.rejects(Cell::CENTRE, Criterion::ShinCollision));
        assert!(!e.rejects(Cell::CENTRE, Criterion::FrontalCollision) || e.rejects(Cell::CENTRE, Criterion::ShinCollision));
        // The other way round the shin is clear of the block.
        let e = h.evaluate(&with(Template::flat(Leg::LH), 0.2, behind));
        assert!(!e.rejects(Cell::CENTRE, Criterion::ShinCollision));
    }

    #[test]
    fn roughness_rejects_edges_and_spikes_not_gentle_slopes() {
        let h = heuristic();
        let slope = {
            let mut t = Template::flat(Leg::RF);
            for c in Cell::all() {
                t.heights[c.row][c.col] = (0.1 * c.position().y) as f32;
            }
            t
        };
        let e = h.evaluate(&slope);
        assert!(Cell::all().all(|c| !e.rejects(c, Criterion::Roughness)));
        // A 5 cm spike four cells left of the centre.
        let mut spiky = Template::flat(Leg::RF);
        spiky.heights[7][11] = 0.05;
        let e = h.evaluate(&spiky);
        let at = |c| Cell::new(7, c).unwrap();
        assert!(e.rejects(at(11), Criterion::Roughness));
        assert!(!e.rejects(at(13), Criterion::Roughness));
        // A foot beside it would press against it; the cells next to that fail by the margin.
        assert!(e.rejects(at(10), Criterion::FrontalCollision));
        assert_eq!(e.rejected[at(9).index()], Criterion::SafetyMargin.bit());
        assert_eq!(e.optimal, Some(Cell::CENTRE));
    }

    #[test]
    fn unknown_cells_are_never_safe_nor_near_safe_cells() {
        let h = heuristic();
        let mut t = Template::flat(Leg::RH);
        t.heights[7][7] = f32::NAN;
        let e = h.evaluate(&t);
        assert_eq!(e.rejected[Cell::CENTRE.index()], Criterion::Unknown.bit());
        let best = e.optimal.unwrap();
        assert!(distance(best, Cell::CENTRE) > margin_cells());
        let all_unknown = Template { leg: Leg::RH, heights: [[f32::NAN; TEMPLATE_SIZE]; TEMPLATE_SIZE] };
        let e = h.evaluate(&all_unknown);
        assert_eq!(e.optimal, None);
        assert_eq!(e.label(), -1);
        assert_eq!(e.correction(), Vector2::zeros());
    }

    #[test]
    fn mirrored_terrain_gives_the_mirrored_answer_for_the_mirrored_leg() {
        let h = heuristic();
        // Asymmetric terrain with a tie to break: a block on the right, a bar behind on the left.
        let mut t = Template::flat(Leg::LF);
        for c in Cell::all() {
            let (f, l) = c.offset();
            let bump = 0.004 * ((3 * f + 5 * l) as f64).sin();
            let block = if l <= -1 && f >= -2 { 0.17 } else { 0.0 };
            let bar = if l >= 3 && (-6..=-4).contains(&f) { 0.08 } else { 0.0 };
            t.heights[c.row][c.col] = (bump + block + bar) as f32;
        }
        for leg in Leg::ALL {
            t.leg = leg;
            let e = h.evaluate(&t);
            let m = h.evaluate(&t.mirrored());
            assert!(e.optimal.is_some(), "{leg:?}");
            assert_eq!(m.optimal, e.optimal.map(Cell::mirrored), "{leg:?}");
            for c in Cell::all() {
                assert_eq!(m.rejected[c.mirrored().index()], e.rejected[c.index()], "{leg:?} {c:?}");
            }
        }
        // Flat ground with the centre unknown: four cells tie, each leg picks its own side.
        let mut t = Template::flat(Leg::LF);
        for c in Cell::all().filter(|c| distance(*c, Cell::CENTRE) <= 2.5) {
            t.heights[c.row][c.col] = f32::NAN;
        }
        let left = h.evaluate(&t).optimal.unwrap();
        let right = h.evaluate(&t.mirrored()).optimal.unwrap();
        assert_eq!(right, left.mirrored());
    }

    #[test]
    fn evaluation_does_not_depend_on_earlier_templates() {
        let h = heuristic();
        let wall = with(Template::flat(Leg::RF), 0.25, |r, _| r >= 10);
        let first = h.evaluate(&wall);
        h.evaluate(&with(Template::flat(Leg::RF), -0.3, |r, _| r < 9));
        assert_eq!(h.evaluate(&wall), first);
    }

    #[test]
    fn bad_parameters_are_refused() {
        let kin = Kinematics::from_urdf_str(include_str!("../../../models/hyq/hyq.urdf")).unwrap();
        let p = HeuristicParams { path_step: 0.0, ..Default::default() };
        assert!(Heuristic::new(&kin, p).is_err());
        let p = HeuristicParams { trunk_height: 2.0, ..Default::default() };
        assert!(Heuristic::new(&kin, p).unwrap_err().contains("out of reach"));
        let p = HeuristicParams { safety_margin: f64::NAN, ..Default::default() };
        assert!(evaluate(&Template::flat(Leg::LF), &kin, &p).is_err());
    }
}
