//! Terrain templates: 15 x 15 heights in 2 cm cells around a leg's nominal foothold.
//!
//! **Template frame.** Origin at the nominal foothold on the reference ground, axes of
//! the horizontal frame (x forward along the trunk's heading, y left, z up against
//! gravity). The centre cell (7, 7) is the nominal foothold.
//!
//! **Cells.** `heights[row][col]`: the row runs along x (row 0 is 14 cm behind the
//! nominal foothold, row 14 is 14 cm ahead), the column along y (column 0 is 14 cm to
//! the right, column 14 is 14 cm to the left). Flat index `row * 15 + col`.
//!
//! **Heights.** Metres above the reference height: the ground the swing foot lifted off
//! from, which on terrain flat at the robot's scale is the ground under the stance feet
//! (the FMU passes that height when it extracts a template). NaN is an unknown cell
//! (never observed).
//!
//! **Legs.** A template belongs to one leg: front knees point backward, hind knees
//! forward, so the same terrain can be safe for one leg and not for another.

use hyq_robot::legs::LEGS;
use nalgebra::{Vector2, Vector3};

/// Cells per side.
pub const TEMPLATE_SIZE: usize = 15;
/// Cells per template.
pub const TEMPLATE_CELLS: usize = TEMPLATE_SIZE * TEMPLATE_SIZE;
/// Side of a cell, m.
pub const CELL_SIZE: f64 = 0.02;
/// Row and column of the centre cell.
pub const CENTRE: usize = TEMPLATE_SIZE / 2;

/// A leg, in the order used everywhere (`hyq_robot::legs::LEGS`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Leg {
    LF = 0,
    RF = 1,
    LH = 2,
    RH = 3,
}

impl Leg {
    pub const ALL: [Leg; 4] = [Leg::LF, Leg::RF, Leg::LH, Leg::RH];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn from_index(i: usize) -> Option<Leg> {
        Self::ALL.get(i).copied()
    }

    pub fn name(self) -> &'static str {
        LEGS[self.index()]
    }

    pub fn is_front(self) -> bool {
        matches!(self, Leg::LF | Leg::RF)
    }

    pub fn is_left(self) -> bool {
        matches!(self, Leg::LF | Leg::LH)
    }

    /// The leg on the other side (the robot is left-right symmetric).
    pub fn mirrored(self) -> Leg {
        match self {
            Leg::LF => Leg::RF,
            Leg::RF => Leg::LF,
            Leg::LH => Leg::RH,
            Leg::RH => Leg::LH,
        }
    }
}

/// One cell of a template.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Cell {
    pub row: usize,
    pub col: usize,
}

impl Cell {
    /// The nominal foothold.
    pub const CENTRE: Cell = Cell { row: CENTRE, col: CENTRE };

    pub fn new(row: usize, col: usize) -> Option<Cell> {
        (row < TEMPLATE_SIZE && col < TEMPLATE_SIZE).then_some(Cell { row, col })
    }

    pub fn from_index(index: usize) -> Option<Cell> {
        (index < TEMPLATE_CELLS).then_some(Cell { row: index / TEMPLATE_SIZE, col: index % TEMPLATE_SIZE })
    }

    pub fn index(self) -> usize {
        self.row * TEMPLATE_SIZE + self.col
    }

    /// Every cell, in index order.
    pub fn all() -> impl Iterator<Item = Cell> {
        (0..TEMPLATE_CELLS).map(|i| Cell { row: i / TEMPLATE_SIZE, col: i % TEMPLATE_SIZE })
    }

    /// Offset from the centre in cells: (forward, left).
    pub fn offset(self) -> (i32, i32) {
        (self.row as i32 - CENTRE as i32, self.col as i32 - CENTRE as i32)
    }

    /// Centre of the cell in the template frame (x, y), m.
    pub fn position(self) -> Vector2<f64> {
        let (dr, dc) = self.offset();
        Vector2::new(dr as f64 * CELL_SIZE, dc as f64 * CELL_SIZE)
    }

    /// The cell `dr` rows and `dc` columns away, if it is in the template.
    pub fn offset_by(self, dr: i32, dc: i32) -> Option<Cell> {
        let (r, c) = (self.row as i32 + dr, self.col as i32 + dc);
        if r < 0 || c < 0 {
            return None;
        }
        Cell::new(r as usize, c as usize)
    }

    /// The cell at the same place with left and right swapped.
    pub fn mirrored(self) -> Cell {
        Cell { row: self.row, col: TEMPLATE_SIZE - 1 - self.col }
    }

    /// The cell containing a point (x, y) of the template frame, if any.
    pub fn at(x: f64, y: f64) -> Option<Cell> {
        let row = index_of(x)?;
        let col = index_of(y)?;
        Some(Cell { row, col })
    }
}

/// Row (or column) of the cell containing coordinate `x`, m; None outside.
fn index_of(x: f64) -> Option<usize> {
    let i = (x / CELL_SIZE + CENTRE as f64 + 0.5).floor();
    (i >= 0.0 && i < TEMPLATE_SIZE as f64).then_some(i as usize)
}

/// Rows (or columns) of the cells overlapping the interval [x - reach, x + reach].
fn index_span(x: f64, reach: f64) -> Option<(usize, usize)> {
    let lo = ((x - reach) / CELL_SIZE + CENTRE as f64 + 0.5).floor().max(0.0);
    let hi = ((x + reach) / CELL_SIZE + CENTRE as f64 + 0.5).floor().min((TEMPLATE_SIZE - 1) as f64);
    (lo <= hi).then_some((lo as usize, hi as usize))
}

/// The columns a sphere can touch, each with the height above which its column reaches
/// more than `tolerance` into the sphere: the cells whose square lies within
/// `radius - tolerance` of the centre sideways. A sphere hits the terrain exactly when some
/// known cell rises above its height here, so this is the collision test as a threshold
/// per cell (which the CNN's clearance planes tabulate).
pub fn contact_heights(centre: &Vector3<f64>, radius: f64, tolerance: f64) -> impl Iterator<Item = (Cell, f64)> {
    let reach = radius - tolerance;
    let cz = centre.z;
    columns_within(centre, reach).map(move |(cell, side)| (cell, cz - (reach * reach - side).sqrt()))
}

/// The cells whose square lies within `reach` of `centre` sideways, each with the square
/// of that distance (none when `reach` is not positive or anything is not finite).
fn columns_within(centre: &Vector3<f64>, reach: f64) -> impl Iterator<Item = (Cell, f64)> {
    let valid = reach > 0.0 && reach.is_finite() && centre.iter().all(|v| v.is_finite());
    let span = |x: f64| if valid { index_span(x, reach) } else { None };
    let (rows, cols) = match (span(centre.x), span(centre.y)) {
        (Some((r0, r1)), Some((c0, c1))) => (r0..=r1, c0..=c1),
        _ => (1..=0, 1..=0),
    };
    let (cx, cy) = (centre.x, centre.y);
    rows.flat_map(move |row| cols.clone().map(move |col| Cell { row, col })).filter_map(move |cell| {
        let p = cell.position();
        let half = CELL_SIZE / 2.0;
        let dx = ((cx - p.x).abs() - half).max(0.0);
        let dy = ((cy - p.y).abs() - half).max(0.0);
        let side = dx * dx + dy * dy;
        (side < reach * reach).then_some((cell, side))
    })
}

/// The heights around one leg's nominal foothold (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Template {
    pub leg: Leg,
    /// `heights[row][col]`, m above the reference; NaN is unknown.
    pub heights: [[f32; TEMPLATE_SIZE]; TEMPLATE_SIZE],
}

impl Template {
    /// Flat ground at the reference height.
    pub fn flat(leg: Leg) -> Self {
        Self { leg, heights: [[0.0; TEMPLATE_SIZE]; TEMPLATE_SIZE] }
    }

    /// Height of a cell, m; None when unknown.
    pub fn height(&self, cell: Cell) -> Option<f64> {
        let h = self.heights[cell.row][cell.col];
        h.is_finite().then_some(h as f64)
    }

    /// Highest known cell, m; None when every cell is unknown.
    pub fn max_height(&self) -> Option<f64> {
        Cell::all().filter_map(|c| self.height(c)).reduce(f64::max)
    }

    /// The same terrain seen with left and right swapped, for the mirrored leg.
    pub fn mirrored(&self) -> Self {
        let mut heights = self.heights;
        for row in heights.iter_mut() {
            row.reverse();
        }
        Self { leg: self.leg.mirrored(), heights }
    }

    /// Whether a sphere (a foot, or a piece of the shin) reaches more than `tolerance`
    /// into the terrain. The terrain is each cell's square as a column up to its height;
    /// unknown cells and the world beyond the template are no obstacle: the map gives no
    /// evidence of one there.
    pub fn sphere_hits(&self, centre: &Vector3<f64>, radius: f64, tolerance: f64) -> bool {
        contact_heights(centre, radius, tolerance).any(|(cell, top)| self.height(cell).is_some_and(|h| h > top))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_index_and_position_agree() {
        for c in Cell::all() {
            assert_eq!(Cell::from_index(c.index()), Some(c));
            let p = c.position();
            assert_eq!(Cell::at(p.x, p.y), Some(c));
            assert_eq!(Cell::at(p.x + 0.0099, p.y - 0.0099), Some(c));
        }
        assert_eq!(Cell::CENTRE.position(), Vector2::zeros());
        assert_eq!(Cell::new(14, 0).unwrap().position(), Vector2::new(0.14, -0.14));
        assert_eq!(Cell::at(0.151, 0.0), None);
        assert_eq!(Cell::from_index(TEMPLATE_CELLS), None);
    }

    #[test]
    fn sphere_meets_columns_not_unknown_cells() {
        let mut t = Template::flat(Leg::LF);
        // Resting on flat ground: touching, not penetrating.
        assert!(!t.sphere_hits(&Vector3::new(0.0, 0.0, 0.02), 0.02, 1e-3));
        assert!(t.sphere_hits(&Vector3::new(0.0, 0.0, 0.015), 0.02, 1e-3));
        // A column 10 cm high one cell ahead: its face is 1 cm away.
        t.heights[8][7] = 0.1;
        assert!(t.sphere_hits(&Vector3::new(0.0, 0.0, 0.05), 0.02, 1e-3));
        assert!(!t.sphere_hits(&Vector3::new(-0.02, 0.0, 0.05), 0.02, 1e-3));
        t.heights[8][7] = f32::NAN;
        assert!(!t.sphere_hits(&Vector3::new(0.0, 0.0, 0.05), 0.02, 1e-3));
        // Beyond the template nothing is known.
        assert!(!t.sphere_hits(&Vector3::new(0.5, 0.0, -1.0), 0.02, 1e-3));
    }

    #[test]
    fn mirror_swaps_columns_and_legs() {
        let mut t = Template::flat(Leg::LH);
        t.heights[3][1] = 0.2;
        let m = t.mirrored();
        assert_eq!(m.leg, Leg::RH);
        assert_eq!(m.heights[3][13], 0.2);
        assert_eq!(Cell { row: 3, col: 1 }.mirrored(), Cell { row: 3, col: 13 });
        assert_eq!(m.mirrored(), t);
    }
}
