//! The heuristics at their best: the reference's verdicts (`heuristics`), every cell and
//! every criterion the same, at a small fraction of its cost.
//!
//! What makes the reference slow is per cell an inverse kinematics (for reachability and
//! the shin) and some forty swing samples each testing a few columns with a square root.
//! Here:
//! - **Unknown, roughness**: the reference's own code (cheap).
//! - **Frontal collision** (the paper's arc): exact by construction, with no approximation.
//!   The arc's samples lie above fixed points of the plane whatever the cell's height (only
//!   their heights depend on it), so every sample's columns and their square-root terms
//!   are tabulated per cell; at run time a threshold is the same floating-point subtraction
//!   the reference makes. While the swing ends at the reference height (the cell is not
//!   above it) no sample depends on the cell's height at all, and each column's lowest
//!   threshold is tabulated; the descent onto a lower cell is tested at its lowest point.
//!   The flown swing (not the default) is judged by the reference's code.
//! - **Reachability and the shin**: a cell farther from the hip than the leg's links end
//!   to end fails for certain (the leg is solved by inverse kinematics for every cell at
//!   heights 1 cm apart; that the solver misses a cell there says nothing of the heights
//!   between, where it may converge). A cell is reachable for certain where it is at both
//!   ends of its centimetre of height and a step beyond them, every joint [`LIMIT_MARGIN`]
//!   inside its limits. The shin then passes for certain when every column lies below the
//!   lowest point the shin's spheres, grown by how far any sample moved between the ends
//!   or twice as far as it strays half way (plus [`DRIFT_SLACK`]), could reach; near a
//!   column, the shin at the cell's height is drawn between its ends' tabulated places and
//!   tested with its spheres shrunk and grown by how far its samples may stray from that
//!   line (twice their stray half way, plus the slack). Elsewhere the reference's own code
//!   decides: near the reach's limits (where the pose found from the nominal one can jump
//!   between branches from one height to the next), a column within the stray of the
//!   shin's surface, a height off the grid.
//! - **Margin and optimum**: the reference's own code for the full verdict; for the choice
//!   alone ([`FastHeuristic::best`]), the cells in order of preference, each with its
//!   margin disk, computing each cell's criteria once, cheapest first, and stopping at the
//!   first cell whose disk passes: the cell the full verdict would make optimal. A failure
//!   is all the choice needs, so it also rules a cell out where the leg is beyond a joint
//!   limit at every pose around its height ([`LIMIT_MARGIN`] beyond, moving less than that
//!   from one to the next), outside the shell the limits allow the foot
//!   ([`hyq_robot::kinematics::ReachShell`]), or where the shin touches a column for
//!   certain; and it tries a disk with what the tables decide before any pose of it.
//!
//! Built once from a [`Heuristic`] (allocates; about 200,000 leg poses). The evaluation
//! allocates nothing. `harness/tests/heuristics.rs` and `hyq templates check` compare
//! every cell's verdict, criterion by criterion, with the reference's.

use super::corrector::CellChooser;
use super::heuristics::{preference_order, Criterion, Evaluation, Heuristic, HeuristicParams, JudgedSwing, CELL_CRITERIA};
use super::template::{contact_heights, Cell, Leg, Template, CELL_SIZE, TEMPLATE_CELLS};
use hyq_robot::kinematics::ReachShell;
use nalgebra::Vector3;

/// Heights of the touchdown table, m: from `GRID_MIN` in steps of `GRID_STEP`, covering
/// what the generator and the maps give (beyond it the reference decides).
const GRID_MIN: f64 = -0.5;
const GRID_STEP: f64 = 0.01;
const GRID_LEVELS: usize = 111;
const INTERVALS: usize = GRID_LEVELS - 1;
/// How much farther than between the ends a shin sample may stray inside a centimetre of
/// height, m: its path there is not straight (the knee turns).
pub const DRIFT_SLACK: f64 = 5e-4;
/// Unit of the tabulated shin bounds, m (16 bits: +- 3.2 m around the cell's height).
const BOUND_UNIT: f64 = 1e-4;
/// A column without a bound in an interval (nothing of the shin comes near it).
const NO_BOUND: i16 = i16::MAX;

/// Flags of one cell and height interval in [`TouchdownTable::flags`]: the cell is
/// reachable for certain; the shin's bounds hold.
const REACHABLE: u8 = 1;
const SHIN_BOUNDED: u8 = 2;
/// The reference's pose is beyond a joint limit for certain (the choice needs no more).
const BEYOND_LIMITS: u8 = 4;
/// How far inside its limits (for [`REACHABLE`]) or beyond one (for [`BEYOND_LIMITS`]), rad,
/// a joint must be at every pose around an interval, and how little any joint may move from
/// one of these poses to the next for the latter: inside, the pose found from the nominal
/// one moves as little and stays on the same side.
const LIMIT_MARGIN: f64 = 0.05;

/// The arc onto one cell, tabulated.
#[derive(Clone, Debug, Default)]
struct ArcCell {
    /// Per column, the lowest contact height over every sample when the arc ends at the
    /// reference height (the cell is not above it): then no sample depends on the cell.
    level: Vec<(u8, f64)>,
    /// The same over the first half of the arc (progress up to 1/2), which never depends on it.
    rising: Vec<(u8, f64)>,
    /// The second half's samples: their bump (the sine of the arc).
    bumps: Vec<f64>,
    /// The second half's entries: column, sample (into `bumps`), and the depth of the
    /// foot sphere's bottom at that column below its centre (the reference's square root).
    falling: Vec<(u8, u16, f64)>,
    /// The last sample's columns and depths: the descent onto a lower cell passes above them.
    last: Vec<(u8, f64)>,
}

/// The paper's arc onto every cell.
#[derive(Clone, Debug)]
struct ArcTable {
    cells: Vec<ArcCell>,
    foot_radius: f64,
    step_height: f64,
    path_step: f64,
    /// Height of the arc's end when it ends at the reference height (where a descent starts).
    top: f64,
}

impl ArcTable {
    fn new(h: &Heuristic) -> ArcTable {
        let (m, p) = (h.motion(), h.params());
        let r = m.foot_radius();
        // The depth of each column's contact below a sample's centre (the reference's `cz - depth`).
        let depths = |q: &Vector3<f64>| contact_heights(&Vector3::new(q.x, q.y, 0.0), r, p.collision_tolerance).map(|(b, t)| (b.index() as u8, -t));
        let lowest = |list: &mut Vec<(u8, f64)>, b: u8, t: f64| match list.iter_mut().find(|e| e.0 == b) {
            Some(e) => e.1 = e.1.min(t),
            None => list.push((b, t)),
        };
        let cells = Cell::all()
            .map(|cell| {
                // On a cell at the reference height the arc ends there and has no descent:
                // its samples are those of every cell not above the reference.
                let path = m.swing(&m.foot_on(cell, 0.0));
                let n = path.path_samples();
                let mut a = ArcCell::default();
                let mut last = Vector3::zeros();
                for (k, q) in path.take(n).enumerate() {
                    let s = (k + 1) as f64 / n as f64;
                    let second = s > 0.5;
                    if second {
                        a.bumps.push((std::f64::consts::PI * s).sin());
                    }
                    for (b, d) in depths(&q) {
                        lowest(&mut a.level, b, q.z - d);
                        if second {
                            a.falling.push((b, (a.bumps.len() - 1) as u16, d));
                        } else {
                            lowest(&mut a.rising, b, q.z - d);
                        }
                    }
                    last = q;
                }
                a.last = depths(&last).collect();
                a
            })
            .collect();
        let top = m.swing(&m.foot_on(Cell::CENTRE, -1.0)).arc(1.0).z;
        ArcTable { cells, foot_radius: r, step_height: p.step_height, path_step: p.path_step, top }
    }

    /// Criterion 2 on cell `c` at height `h`, over the heights `hs` (NaN: unknown), with
    /// the reference's arithmetic (`nominal::SwingPath`).
    #[inline]
    fn hits(&self, c: usize, h: f64, hs: &[f64; TEMPLATE_CELLS]) -> bool {
        let Some(a) = self.cells.get(c) else { return false };
        let above = |b: u8, t: f64| hs.get(b as usize).is_some_and(|&x| x > t);
        let r = self.foot_radius;
        let target = h + r;
        let end = (target - r).max(0.0);
        if end == 0.0 {
            if a.level.iter().any(|&(b, t)| above(b, t)) {
                return true;
            }
        } else {
            if a.rising.iter().any(|&(b, t)| above(b, t)) {
                return true;
            }
            let (mut at, mut z) = (usize::MAX, 0.0);
            for &(b, k, d) in &a.falling {
                if k as usize != at {
                    at = k as usize;
                    z = r + (end + (self.step_height - end) * a.bumps.get(at).copied().unwrap_or(0.0));
                }
                if above(b, z - d) {
                    return true;
                }
            }
        }
        // The descent onto a lower cell, straight down from the arc's end: its lowest sample
        // has the lowest thresholds.
        let samples = ((r - target).max(0.0) / self.path_step).ceil() as usize;
        if samples > 0 {
            let depth = self.top - target;
            let z = self.top - depth * samples as f64 / samples as f64;
            return a.last.iter().any(|&(b, d)| above(b, z - d));
        }
        false
    }
}

/// One leg's poses on every cell at the grid's heights, as certificates.
#[derive(Clone, Debug)]
struct TouchdownTable {
    /// `[cell * INTERVALS + interval]`: [`REACHABLE`], [`SHIN_BOUNDED`].
    flags: Vec<u8>,
    /// Per cell the columns the shin comes near at some height.
    columns: Vec<Vec<u8>>,
    /// Per cell `[interval * columns + k]`: the lowest the shin can reach into column k,
    /// relative to the cell's height, in [`BOUND_UNIT`] rounded down ([`NO_BOUND`]: nowhere near).
    bounds: Vec<Vec<i16>>,
    /// `[cell * GRID_LEVELS + level]`: the shin's ends (knee, and where the foot begins)
    /// relative to the cell's height, where the leg reaches it.
    shins: Vec<[Vector3<f64>; 2]>,
    /// `[cell * INTERVALS + interval]`, where [`SHIN_BOUNDED`]: how far the shin's samples
    /// may be, inside the interval, from the straight line between the ends' (m).
    stray: Vec<f64>,
    /// The shin's samples per pose, less one (the reference's `segment_samples`).
    shin_steps: usize,
    /// The hip (HAA) joint's centre, template frame, and the longest the leg gets from it
    /// (its links end to end): a target farther away is out of reach whatever the pose.
    hip: Vector3<f64>,
    longest: f64,
    /// Where the foot can be within the joint limits, and the leg's base in the template
    /// frame (the shell is in the base frame): a target outside it fails reachability.
    shell: ReachShell,
    base: Vector3<f64>,
}

/// A leg's pose at one grid height: reached, within the limits, the shin's samples relative to the height.
struct Pose {
    reached: bool,
    within: bool,
    q: Vector3<f64>,
    shin: Vec<Vector3<f64>>,
}

impl TouchdownTable {
    fn new(h: &Heuristic, leg: Leg) -> TouchdownTable {
        let (m, p) = (h.motion(), h.params());
        let nominal = m.touchdown(leg, &m.foot_on(Cell::CENTRE, 0.0));
        let [haa, hfe, kfe] = nominal.joints;
        let longest = (hfe - haa).norm() + (kfe - hfe).norm() + (nominal.foot - kfe).norm();
        let mut table = TouchdownTable { flags: vec![0; TEMPLATE_CELLS * INTERVALS], columns: Vec::new(), bounds: Vec::new(), shins: vec![[Vector3::repeat(f64::NAN); 2]; TEMPLATE_CELLS * GRID_LEVELS], stray: vec![f64::INFINITY; TEMPLATE_CELLS * INTERVALS], shin_steps: 0, hip: haa, longest, shell: m.reach_shell(leg), base: m.base(leg) };
        for cell in Cell::all() {
            let pose = |g: f64| {
                let td = m.touchdown(leg, &m.foot_on(cell, g));
                let reached = td.error <= p.ik_tolerance;
                let shin = if reached {
                    let (knee, end) = td.shin(m.foot_radius());
                    m.segment_samples(knee, end).map(|q| q - Vector3::new(0.0, 0.0, g)).collect()
                } else {
                    Vec::new()
                };
                Pose { reached, within: td.within_limits, q: td.q, shin }
            };
            let poses: Vec<Pose> = (0..GRID_LEVELS).map(|j| pose(grid(j))).collect();
            for (j, x) in poses.iter().enumerate() {
                if let (Some(&knee), Some(&end)) = (x.shin.first(), x.shin.last()) {
                    table.shins[cell.index() * GRID_LEVELS + j] = [knee, end];
                    table.shin_steps = x.shin.len() - 1;
                }
            }
            let mut per_interval = vec![[f64::INFINITY; TEMPLATE_CELLS]; INTERVALS];
            let limits = m.joint_limits(leg);
            let reachable = |x: &Pose| x.reached && x.within && (0..3).all(|k| x.q[k] > limits[k].0 + LIMIT_MARGIN && x.q[k] < limits[k].1 - LIMIT_MARGIN);
            // Joint k's pose is beyond its lower (-1) or upper (+1) limit by the margin.
            let beyond = |x: &Pose, k: usize, side: f64| x.reached && side * (x.q[k] - if side > 0.0 { limits[k].1 } else { limits[k].0 }) > LIMIT_MARGIN;
            for (i, pair) in poses.windows(2).enumerate() {
                let (a, b) = (&pair[0], &pair[1]);
                let around = &poses[i.saturating_sub(1)..(i + 3).min(GRID_LEVELS)];
                if i >= 1 && i + 3 <= GRID_LEVELS {
                    let steady = around.windows(2).all(|w| (w[1].q - w[0].q).amax() < LIMIT_MARGIN);
                    if steady && (0..3).any(|k| [-1.0, 1.0].iter().any(|&side| around.iter().all(|x| beyond(x, k, side)))) {
                        let mid = pose(0.5 * (grid(i) + grid(i + 1)));
                        if (0..3).any(|k| [-1.0, 1.0].iter().any(|&side| around.iter().chain([&mid]).all(|x| beyond(x, k, side)))) {
                            table.flags[cell.index() * INTERVALS + i] = BEYOND_LIMITS;
                        }
                    }
                }
                // Certain only where the leg reaches the cell within its limits at both ends
                // and a grid step beyond them: near the limits and beyond, the solution from
                // the nominal pose jumps between branches from one height to the next, so
                // there (tall obstacles) the reference's pose decides.
                if !around.iter().all(reachable) {
                    continue;
                }
                let mut flags = REACHABLE;
                // The pose half way, to see how far the samples stray from the ends inside.
                let mid = pose(0.5 * (grid(i) + grid(i + 1)));
                if a.shin.len() == b.shin.len() && mid.shin.len() == a.shin.len() && a.shin.len() == table.shin_steps + 1 {
                    // Every sample between the ends stays within `grown` of one of them, so
                    // its sphere lies inside theirs grown as much.
                    let apart = |x: &[Vector3<f64>], y: &[Vector3<f64>]| x.iter().zip(y).map(|(x, y)| (x - y).norm()).fold(0.0, f64::max);
                    let moved = apart(&a.shin, &b.shin).max(2.0 * apart(&mid.shin, &a.shin).min(apart(&mid.shin, &b.shin)));
                    let grown = p.shin_radius + moved + DRIFT_SLACK;
                    let lowest = &mut per_interval[i];
                    for q in a.shin.iter().chain(&b.shin) {
                        for (col, t) in contact_heights(q, grown, p.collision_tolerance) {
                            lowest[col.index()] = lowest[col.index()].min(t);
                        }
                    }
                    // Between the ends the shin's ends leave the straight line between theirs
                    // by about what they do half way: twice that, plus the slack, bounds it.
                    let off_line = |x: &Vector3<f64>, y: &Vector3<f64>, m: &Vector3<f64>| (m - (x + y) * 0.5).norm();
                    let (ka, kb, km) = (a.shin[0], b.shin[0], mid.shin[0]);
                    let (ea, eb, em) = (a.shin[table.shin_steps], b.shin[table.shin_steps], mid.shin[table.shin_steps]);
                    let stray = 2.0 * off_line(&ka, &kb, &km).max(off_line(&ea, &eb, &em)) + DRIFT_SLACK;
                    // Only where a sphere grown by the stray at any height between lies inside
                    // the ends' spheres the bounds grew (half the ends apart away at most): then
                    // a column the bounds clear is clear of it too, and only the others need a look.
                    if 0.5 * apart(&a.shin, &b.shin) + stray <= moved + DRIFT_SLACK {
                        table.stray[cell.index() * INTERVALS + i] = stray;
                    }
                    flags |= SHIN_BOUNDED;
                }
                table.flags[cell.index() * INTERVALS + i] = flags;
            }
            let columns: Vec<u8> = (0..TEMPLATE_CELLS).filter(|&b| per_interval.iter().any(|l| l[b].is_finite())).map(|b| b as u8).collect();
            let mut bounds = vec![NO_BOUND; INTERVALS * columns.len()];
            for (i, lowest) in per_interval.iter().enumerate() {
                for (k, &col) in columns.iter().enumerate() {
                    let t = lowest[col as usize];
                    if t.is_finite() {
                        // Rounded down and one unit lower: never above the true bound.
                        bounds[i * columns.len() + k] = ((t / BOUND_UNIT).floor() - 1.0).clamp(i16::MIN as f64, (NO_BOUND - 1) as f64) as i16;
                    }
                }
            }
            table.columns.push(columns);
            table.bounds.push(bounds);
        }
        table
    }

    /// The flags and the interval of cell `c` at height `h`; None off the grid.
    #[inline]
    fn at(&self, c: usize, h: f64) -> Option<(u8, usize)> {
        let x = ((h - GRID_MIN) / GRID_STEP).floor();
        if !(x >= 0.0 && x < INTERVALS as f64) {
            return None;
        }
        let mut i = x as usize;
        // The division rounds: put h between the interval's ends as the table computed them.
        if h < grid(i) {
            i = i.checked_sub(1)?;
        } else if h > grid(i + 1) {
            i += 1;
        }
        if i >= INTERVALS || h < grid(i) || h > grid(i + 1) {
            return None;
        }
        self.flags.get(c * INTERVALS + i).map(|&f| (f, i))
    }

    /// The columns of `hs` that rise above the lowest the shin on cell `c` reaches in
    /// interval `i` (at height `h`), with their heights; None when the cell has no bounds there.
    #[inline]
    fn above_bounds<'a>(&'a self, c: usize, i: usize, h: f64, hs: &'a [f64; TEMPLATE_CELLS]) -> Option<impl Iterator<Item = (u8, f64)> + 'a> {
        let (columns, bounds) = (self.columns.get(c)?, self.bounds.get(c)?);
        let bounds = bounds.get(i * columns.len()..(i + 1) * columns.len())?;
        // NaN (unknown) compares false: no obstacle, as in the reference.
        Some(columns.iter().zip(bounds).filter_map(move |(&b, &bound)| hs.get(b as usize).filter(|&&x| x - h > bound as f64 * BOUND_UNIT).map(|&x| (b, x))))
    }

    /// Whether the shin, for certain, touches no column of `hs` on cell `c` at height `h` in
    /// interval `i` (by the bounds: cheap, and enough for most cells).
    #[inline]
    fn shin_clear(&self, c: usize, i: usize, h: f64, hs: &[f64; TEMPLATE_CELLS]) -> bool {
        self.above_bounds(c, i, h, hs).is_some_and(|mut above| above.next().is_none())
    }

    /// The shin on cell `c` at height `h` in interval `i` against the heights `hs` where the
    /// bounds do not clear it: Some(false) it touches no column for certain, Some(true) it
    /// touches one for certain, None the reference's pose must decide.
    fn shin_hits(&self, c: usize, i: usize, h: f64, heights: &Heights, p: &HeuristicParams) -> Option<bool> {
        let hs = &heights.hs;
        // The shin at this height from its ends' at the interval's, each
        // sample within `stray` of where the reference's pose puts it, so a column inside
        // the spheres shrunk by that much is touched, and one outside them grown as much is not.
        let [ka, ea] = *self.shins.get(c * GRID_LEVELS + i)?;
        let [kb, eb] = *self.shins.get(c * GRID_LEVELS + i + 1)?;
        let stray = *self.stray.get(c * INTERVALS + i)?;
        if !stray.is_finite() {
            return None;
        }
        let s = (h - grid(i)) / GRID_STEP;
        let lift = Vector3::new(0.0, 0.0, h);
        let (knee, end) = (ka + (kb - ka) * s + lift, ea + (eb - ea) * s + lift);
        let n = self.shin_steps.max(1);
        // The reaches of `contact_heights` for the spheres shrunk and grown.
        let (inner, outer) = (p.shin_radius - stray - p.collision_tolerance, p.shin_radius + stray - p.collision_tolerance);
        let half = CELL_SIZE / 2.0;
        let mut clear = true;
        // The columns above their bound, each against every sample (the rest are clear).
        for (b, x) in self.above_bounds(c, i, h, hs)? {
            let Some(square) = Cell::from_index(b as usize).map(|cell| cell.position()) else { return None };
            for j in 0..=n {
                let q = knee + (end - knee) * (j as f64 / n as f64);
                let dx = ((q.x - square.x).abs() - half).max(0.0);
                let dy = ((q.y - square.y).abs() - half).max(0.0);
                let side = dx * dx + dy * dy;
                if side < outer * outer && x > q.z - (outer * outer - side).sqrt() {
                    if inner > 0.0 && side < inner * inner && x > q.z - (inner * inner - side).sqrt() {
                        return Some(true);
                    }
                    clear = false;
                }
            }
        }
        clear.then_some(false)
    }
}

/// Height `j` of the grid, m.
#[inline]
fn grid(j: usize) -> f64 {
    GRID_MIN + GRID_STEP * j as f64
}

/// A template's heights as the criteria read them: f64, NaN where unknown, and the highest.
struct Heights {
    hs: [f64; TEMPLATE_CELLS],
    top: f64,
}

impl Heights {
    fn of(t: &Template) -> Heights {
        let mut hs = [f64::NAN; TEMPLATE_CELLS];
        for c in Cell::all() {
            if let Some(h) = t.height(c) {
                hs[c.index()] = h;
            }
        }
        Heights { hs, top: t.max_height().unwrap_or(f64::NEG_INFINITY) }
    }
}

/// The heuristics with their verdicts tabulated where that is exact (see the module documentation).
#[derive(Clone, Debug)]
pub struct FastHeuristic {
    reference: Heuristic,
    /// The arc's tables; None when the frontal criterion judges the flown swing.
    arc: Option<ArcTable>,
    /// Per leg (`Leg::index`).
    touchdowns: Vec<TouchdownTable>,
    /// Per side (left, right), every cell in order of preference.
    order: [[Cell; TEMPLATE_CELLS]; 2],
    /// The margin's offsets, the cell itself first, then nearest first (a failure ends the scan).
    disk: Vec<(i32, i32)>,
}

impl FastHeuristic {
    pub fn new(reference: Heuristic) -> FastHeuristic {
        let arc = (reference.params().swing == JudgedSwing::Arc).then(|| ArcTable::new(&reference));
        let touchdowns = Leg::ALL.iter().map(|&leg| TouchdownTable::new(&reference, leg)).collect();
        let mut disk = reference.margin_offsets().to_vec();
        disk.sort_by_key(|&(dr, dc)| dr * dr + dc * dc);
        FastHeuristic { reference, arc, touchdowns, order: [preference_order(Leg::LF), preference_order(Leg::RF)], disk }
    }

    /// The reference these verdicts equal.
    pub fn reference(&self) -> &Heuristic {
        &self.reference
    }

    pub fn params(&self) -> &HeuristicParams {
        self.reference.params()
    }

    /// Every cell's criteria, the margin and the optimum: equal to [`Heuristic::evaluate`].
    pub fn evaluate(&self, t: &Template) -> Evaluation {
        let heights = Heights::of(t);
        let mut rejected = [0u8; TEMPLATE_CELLS];
        for cell in Cell::all() {
            rejected[cell.index()] = self.criteria(t, &heights, cell);
        }
        self.reference.conclude(t.leg, rejected)
    }

    /// The optimal cell alone (None when no cell is safe): [`Heuristic::evaluate`]'s
    /// `optimal`, computing only the cells the choice needs.
    pub fn best(&self, t: &Template) -> Option<Cell> {
        let heights = Heights::of(t);
        let mut state = [Quick::NotYet; TEMPLATE_CELLS];
        let order = &self.order[!t.leg.is_left() as usize];
        'candidates: for &c in order {
            // A cell of the disk already known to fail rules the candidate out before any
            // cell of it is computed (nearest first, most neighbours have been).
            for &(dr, dc) in &self.disk {
                if c.offset_by(dr, dc).is_some_and(|nb| state[nb.index()] == Quick::Fails) {
                    continue 'candidates;
                }
            }
            // A candidate's disk is tried with what the tables decide first, so that the
            // reference's pose is computed only for cells of disks that nothing else rules out.
            let mut pending = false;
            for &(dr, dc) in &self.disk {
                let Some(nb) = c.offset_by(dr, dc) else { continue };
                let s = &mut state[nb.index()];
                if *s == Quick::NotYet {
                    *s = match self.decided(t, &heights, nb, true) {
                        Ok(bits) if bits & CELL_CRITERIA != 0 => Quick::Fails,
                        Ok(_) => Quick::Passes,
                        Err(_) => match self.touchdown_table(t.leg, nb, heights.hs[nb.index()]) {
                            Some(_) => Quick::NeedsShin,
                            None => Quick::NeedsPose,
                        },
                    };
                }
                match *s {
                    Quick::Fails => continue 'candidates,
                    Quick::NeedsShin | Quick::NeedsPose => pending = true,
                    _ => {}
                }
            }
            if pending {
                // The shins the tabulated poses decide first (cheap), then the reference's poses.
                for needs in [Quick::NeedsShin, Quick::NeedsPose] {
                    for &(dr, dc) in &self.disk {
                        let Some(nb) = c.offset_by(dr, dc) else { continue };
                        let s = &mut state[nb.index()];
                        if *s == needs {
                            *s = match self.touchdown(t, &heights, nb, true, needs == Quick::NeedsPose) {
                                Some(bits) if bits & CELL_CRITERIA != 0 => Quick::Fails,
                                Some(_) => Quick::Passes,
                                None => Quick::NeedsPose,
                            };
                        }
                        if *s == Quick::Fails {
                            continue 'candidates;
                        }
                    }
                }
            }
            return Some(c);
        }
        None
    }

    /// Criteria 1 to 4 (and unknown) of one cell.
    #[inline]
    fn criteria(&self, t: &Template, heights: &Heights, cell: Cell) -> u8 {
        match self.decided(t, heights, cell, false) {
            Ok(bits) => bits,
            Err(bits) => bits | self.touchdown(t, heights, cell, false, true).unwrap_or_default(),
        }
    }

    /// Criteria 1 to 4 (and unknown) of one cell as far as the tables decide them: Ok with
    /// every criterion's bit, or Err with those of the others when reachability and the
    /// shin need the reference's pose. With `any`, only whether one fails (the first
    /// failing found, cheapest first).
    #[inline]
    fn decided(&self, t: &Template, heights: &Heights, cell: Cell, any: bool) -> Result<u8, u8> {
        let c = cell.index();
        let h = heights.hs[c];
        if h.is_nan() {
            return Ok(Criterion::Unknown.bit());
        }
        let r = &self.reference;
        let mut bits = 0;
        if r.is_rough(t, cell, h) {
            bits |= Criterion::Roughness.bit();
            if any {
                return Ok(bits);
            }
        }
        let foot = || r.motion().foot_on(cell, h);
        let table = self.touchdowns.get(t.leg.index());
        let at = table.and_then(|table| table.at(c, h));
        let flags = at.map_or(0, |(f, _)| f);
        // Beyond the leg's length from the hip: the reference's foot falls short by more than its tolerance.
        let far = |table: &TouchdownTable| (foot() - table.hip).norm() > table.longest + 2.0 * r.params().ik_tolerance;
        // For the choice, a failure is enough, and these tests are cheaper than the arc's:
        // too far, beyond the limits, or outside the shell, the reference's pose is short of
        // the cell or beyond a joint limit (which of the two, and the shin of a pose beyond
        // the limits, only the full verdict needs).
        if any
            && table.is_some_and(|table| {
                far(table) || flags & BEYOND_LIMITS != 0 || (flags & REACHABLE == 0 && table.shell.excludes(&(foot() - table.base), r.params().ik_tolerance))
            })
        {
            return Ok(Criterion::Reachability.bit());
        }
        let frontal = match &self.arc {
            Some(arc) => arc.hits(c, h, &heights.hs),
            None => r.frontal_hits(t, heights.top, &foot()),
        };
        if frontal {
            bits |= Criterion::FrontalCollision.bit();
            if any {
                return Ok(bits);
            }
        }
        let Some(table) = table else { return Err(bits) };
        if far(table) {
            return Ok(bits | Criterion::Reachability.bit());
        }
        match at {
            Some((flags, i)) if flags & REACHABLE != 0 && flags & SHIN_BOUNDED != 0 && table.shin_clear(c, i, h, &heights.hs) => Ok(bits),
            // Near a column, or near the reach's limits: [`Self::touchdown`] decides.
            _ => Err(bits),
        }
    }

    /// Reachability and the shin of a cell [`Self::decided`] left open: the shin from the
    /// tabulated poses where they decide it, elsewhere (with `pose`; None without) the
    /// reference's pose. With `any`, only whether one fails: a shin that touches for
    /// certain fails the cell whatever its reach, while the full verdict takes the
    /// reference's pose there (near its limits the leg may fail to reach too).
    fn touchdown(&self, t: &Template, heights: &Heights, cell: Cell, any: bool, pose: bool) -> Option<u8> {
        let (c, h, r) = (cell.index(), heights.hs[cell.index()], &self.reference);
        if let Some((table, i)) = self.touchdown_table(t.leg, cell, h) {
            match table.shin_hits(c, i, h, heights, r.params()) {
                Some(true) if any => return Some(Criterion::ShinCollision.bit()),
                Some(false) => return Some(0),
                _ => {}
            }
        }
        pose.then(|| r.touchdown_criteria(t, heights.top, &r.motion().foot_on(cell, h)))
    }

    /// The leg's table and the interval of cell `cell` at height `h` where the tables hold
    /// its poses: reachable, the shin bounded.
    #[inline]
    fn touchdown_table(&self, leg: Leg, cell: Cell, h: f64) -> Option<(&TouchdownTable, usize)> {
        let table = self.touchdowns.get(leg.index())?;
        let (flags, i) = table.at(cell.index(), h)?;
        (flags & REACHABLE != 0 && flags & SHIN_BOUNDED != 0).then_some((table, i))
    }
}

/// What [`FastHeuristic::best`] knows of a cell's own criteria.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Quick {
    NotYet,
    Passes,
    Fails,
    /// Passes what the bounds decide; the tabulated poses decide the shin.
    NeedsShin,
    /// Passes what the tables decide; the reference's pose decides the rest.
    NeedsPose,
}

impl CellChooser for &FastHeuristic {
    fn choose(&mut self, template: &Template) -> Option<Cell> {
        self.best(template)
    }

    fn safe_cells(&mut self, template: &Template, safe: &mut [bool; TEMPLATE_CELLS]) {
        *safe = self.evaluate(template).safe;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::heuristics::tests::heuristic_judging;

    /// Bars, blocks, steps, trenches, spikes and unknown cells of many heights, every leg:
    /// terrain on both sides of every criterion's threshold.
    fn terrains() -> Vec<Template> {
        let mut out = Vec::new();
        let mut state = 12345u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for k in 0..120 {
            let leg = Leg::ALL[k % 4];
            let mut t = Template::flat(leg);
            let (height, at, width) = (next() * 0.7 - 0.3, (next() * 15.0) as i32 - 7, 1 + (next() * 6.0) as i32);
            let (kind, angle, noise) = (k / 4 % 5, next() * std::f64::consts::TAU, next() * 0.01);
            for c in Cell::all() {
                let (f, l) = c.offset();
                let along = f as f64 * angle.cos() + l as f64 * angle.sin();
                let inside = along >= at as f64 && along < (at + width) as f64;
                let v = match kind {
                    0 => inside as i32 as f64 * height,
                    1 => (along >= at as f64) as i32 as f64 * height,
                    2 => 0.02 * (f as f64 * 0.7 + l as f64 * 1.3 + next()).sin() + noise * next(),
                    3 => if next() < 0.05 { f64::NAN } else { inside as i32 as f64 * height + noise * next() },
                    _ => (along.max(at as f64) - at as f64) * height * 0.1,
                };
                t.heights[c.row][c.col] = v as f32;
            }
            out.push(t);
        }
        out
    }

    #[test]
    fn every_cell_and_criterion_is_the_references_for_both_swings() {
        for swing in JudgedSwing::ALL {
            let reference = heuristic_judging(swing);
            let fast = FastHeuristic::new(reference.clone());
            for (i, t) in terrains().iter().enumerate() {
                let want = reference.evaluate(t);
                assert_eq!(fast.evaluate(t), want, "{swing}: template {i}");
                assert_eq!(fast.best(t), want.optimal, "{swing}: template {i}");
            }
        }
    }
}
