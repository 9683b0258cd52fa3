//! Elevation maps over borrowed data, and the extraction of templates from them.
//!
//! The map is a regular grid of heights in the world frame (z up). Its cell (i, j) has
//! its centre at `origin + R(yaw) (i resolution, j resolution)`: rows run along the
//! map's x axis, columns along its y axis, and `heights[i * cols + j]` holds the height.
//! The FMU wraps its input array in an [`ElevationMap`] without copying it.

use super::template::{Cell, Leg, Template, CELL_SIZE, TEMPLATE_SIZE};
use nalgebra::{Rotation2, Vector2};

/// Why a map cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub enum MapError {
    /// `rows * cols` differs from the number of heights.
    Size { rows: usize, cols: usize, heights: usize },
    /// Resolution not finite and positive, or origin or yaw not finite.
    Geometry,
}

impl std::fmt::Display for MapError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MapError::Size { rows, cols, heights } => {
                write!(f, "elevation map of {rows} x {cols} cells needs {} heights, got {heights}", rows * cols)
            }
            MapError::Geometry => write!(f, "elevation map needs a finite positive resolution and a finite origin and yaw"),
        }
    }
}

impl std::error::Error for MapError {}

/// A grid of heights (world z, m; NaN unknown) over data it borrows.
#[derive(Clone, Copy, Debug)]
pub struct ElevationMap<'a, T = f64> {
    /// World (x, y) of the centre of cell (0, 0), m.
    origin: Vector2<f64>,
    /// From world axes to the map's: the rotation by -yaw about world z (computed once,
    /// not on every lookup: a template takes 225, a map window thousands).
    to_map: Rotation2<f64>,
    /// Cell side, m.
    resolution: f64,
    rows: usize,
    cols: usize,
    heights: &'a [T],
}

impl<'a, T: Copy + Into<f64>> ElevationMap<'a, T> {
    pub fn new(origin: [f64; 2], yaw: f64, resolution: f64, rows: usize, cols: usize, heights: &'a [T]) -> Result<Self, MapError> {
        if rows.checked_mul(cols) != Some(heights.len()) {
            return Err(MapError::Size { rows, cols, heights: heights.len() });
        }
        if !(resolution.is_finite() && resolution > 0.0 && yaw.is_finite() && origin.iter().all(|v| v.is_finite())) {
            return Err(MapError::Geometry);
        }
        Ok(Self { origin: Vector2::from(origin), to_map: Rotation2::new(-yaw), resolution, rows, cols, heights })
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Height at a world point (x, y) by bilinear interpolation between the four
    /// surrounding cell centres, m. None when a cell that contributes is unknown or
    /// outside the map: an unknown cell stays unknown rather than being guessed.
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        self.at_local(self.to_map * (Vector2::new(x, y) - self.origin) / self.resolution)
    }

    /// Fill `heights` (row-major, `cols` to a row) with the heights at the centres of
    /// another grid's cells (NaN where [`ElevationMap::height_at`] has none): cell (i, j)
    /// at `origin + R(yaw) (i resolution, j resolution)`. The points are stepped along the
    /// grid instead of transformed one by one (equal to `height_at` up to rounding).
    pub fn resample(&self, origin: [f64; 2], yaw: f64, resolution: f64, cols: usize, heights: &mut [f64]) {
        let scale = resolution / self.resolution;
        let step = self.to_map * Rotation2::new(yaw);
        let (down, across) = (step * Vector2::new(scale, 0.0), step * Vector2::new(0.0, scale));
        let start = self.to_map * (Vector2::from(origin) - self.origin) / self.resolution;
        for (i, row) in heights.chunks_mut(cols).enumerate() {
            let first = start + down * i as f64;
            for (j, h) in row.iter_mut().enumerate() {
                *h = self.at_local(first + across * j as f64).unwrap_or(f64::NAN);
            }
        }
    }

    /// [`ElevationMap::height_at`] at a point in the map's own frame, in cells.
    fn at_local(&self, local: Vector2<f64>) -> Option<f64> {
        // Weights this small are rounding noise of a point that lies on a grid line.
        const NEGLIGIBLE: f64 = 1e-9;
        if local.x >= 0.0 && local.y >= 0.0 && local.x < self.rows.saturating_sub(1) as f64 && local.y < self.cols.saturating_sub(1) as f64 {
            // Inside: the four cells exist, and the weights are not branched on (on a
            // grid line they flip between 0 and 1 unpredictably, and the map window
            // samples the 1 cm terrain on its grid lines). The same sum, in the same
            // order, as the general case below.
            // SAFETY: both are finite, non-negative and below the grid's size (just checked).
            // (Signed: one instruction each way on x86-64, where unsigned takes several.)
            let (i0, j0): (i64, i64) = unsafe { (local.x.to_int_unchecked(), local.y.to_int_unchecked()) };
            let (ti, tj) = (local.x - i0 as f64, local.y - j0 as f64);
            let k = i0 as usize * self.cols + j0 as usize;
            let (near, far) = (&self.heights[k..k + 2], &self.heights[k + self.cols..k + self.cols + 2]);
            let weights = [(1.0 - ti) * (1.0 - tj), (1.0 - ti) * tj, ti * (1.0 - tj), ti * tj];
            let (mut sum, mut known) = (0.0, true);
            for (w, &h) in weights.into_iter().zip(near.iter().chain(far)) {
                let h: f64 = h.into();
                let used = w > NEGLIGIBLE;
                known &= !used || h.is_finite();
                sum += if used { w * h } else { 0.0 };
            }
            return known.then_some(sum);
        }
        if !(local.x.is_finite() && local.y.is_finite()) {
            return None;
        }
        let (i0, j0) = (floor(local.x), floor(local.y));
        let (ti, tj) = (local.x - i0, local.y - j0);
        let mut sum = 0.0;
        for (di, wi) in [(0.0, 1.0 - ti), (1.0, ti)] {
            for (dj, wj) in [(0.0, 1.0 - tj), (1.0, tj)] {
                let w = wi * wj;
                if w <= NEGLIGIBLE {
                    continue;
                }
                let (i, j) = (i0 + di, j0 + dj);
                if i < 0.0 || j < 0.0 || i >= self.rows as f64 || j >= self.cols as f64 {
                    return None;
                }
                let h: f64 = self.heights[i as usize * self.cols + j as usize].into();
                if !h.is_finite() {
                    return None;
                }
                sum += w * h;
            }
        }
        Some(sum)
    }
}

/// `x.floor()` for finite `x`, inline: on the baseline x86-64 target `f64::floor` is a
/// call into libm, and a map window or a template makes thousands of lookups.
#[inline]
fn floor(x: f64) -> f64 {
    // From 2^52 on every f64 is an integer.
    if x.abs() >= 4_503_599_627_370_496.0 {
        return x;
    }
    // Truncated towards zero, then one down if that went up; no branch on it (a point
    // on a grid line lands either side of it unpredictably).
    let t = x as i64 as f64;
    t - f64::from(u8::from(t > x))
}

impl Template {
    /// The template of `leg` around the nominal foothold `foothold` (world x, y), with
    /// the horizontal frame at `yaw` (rad about world z) and heights measured from
    /// `reference` (world z of the reference ground, see [`crate::template`]).
    pub fn extract<T: Copy + Into<f64>>(map: &ElevationMap<T>, leg: Leg, foothold: [f64; 2], yaw: f64, reference: f64) -> Template {
        // The template is itself a grid: its corner cell, then the map resampled on it.
        let corner = Vector2::from(foothold) + Rotation2::new(yaw) * Cell { row: 0, col: 0 }.position();
        let mut sampled = [f64::NAN; TEMPLATE_SIZE * TEMPLATE_SIZE];
        map.resample([corner.x, corner.y], yaw, CELL_SIZE, TEMPLATE_SIZE, &mut sampled);
        let mut heights = [[f32::NAN; TEMPLATE_SIZE]; TEMPLATE_SIZE];
        for (row, values) in heights.iter_mut().zip(sampled.chunks(TEMPLATE_SIZE)) {
            for (h, &v) in row.iter_mut().zip(values) {
                *h = (v - reference) as f32;
            }
        }
        Template { leg, heights }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inline_floor_is_floor() {
        let special = [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 1.0 - f64::EPSILON, -1e-300, 4_503_599_627_370_495.5, -4_503_599_627_370_495.5, 9.3e18, -9.3e18, 1e300, -1e300];
        let mut x = 0.123_f64;
        let spread = (0..10_000).map(|_| {
            x = (x * 7919.0 + 0.618).fract();
            (x - 0.5) * 2e4
        });
        for v in special.into_iter().chain(spread) {
            assert_eq!(floor(v).to_bits() & !(1 << 63), v.floor().to_bits() & !(1 << 63), "{v}");
            assert_eq!(floor(v), v.floor(), "{v}");
        }
    }

    /// A map of `n x n` cells holding `f(x, y)` at each cell centre (world frame).
    fn sampled(origin: [f64; 2], yaw: f64, res: f64, n: usize, f: impl Fn(f64, f64) -> f64) -> Vec<f64> {
        let r = Rotation2::new(yaw);
        let mut h = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                let p = Vector2::from(origin) + r * Vector2::new(i as f64 * res, j as f64 * res);
                h.push(f(p.x, p.y));
            }
        }
        h
    }

    #[test]
    fn bilinear_is_exact_on_a_plane_at_any_yaw() {
        let plane = |x: f64, y: f64| 0.3 + 0.2 * x - 0.15 * y;
        let (origin, map_yaw) = ([-0.37, -0.41], 0.3);
        let h = sampled(origin, map_yaw, 0.03, 40, plane);
        let map = ElevationMap::new(origin, map_yaw, 0.03, 40, 40, &h).unwrap();
        for yaw in [0.0, 0.7, -2.2, std::f64::consts::PI] {
            let foothold = [0.21, 0.17];
            let t = Template::extract(&map, Leg::RF, foothold, yaw, 0.1);
            for cell in Cell::all() {
                let p = Vector2::from(foothold) + Rotation2::new(yaw) * cell.position();
                let got = t.height(cell).expect("inside the map");
                assert!((got - (plane(p.x, p.y) - 0.1)).abs() < 1e-6, "yaw {yaw} {cell:?}");
            }
        }
    }

    #[test]
    fn a_resampled_grid_holds_the_heights_at_its_cell_centres() {
        // A step (so cells on and off its edge differ), an unknown patch, a rotated grid
        // that runs off the map: every cell as `height_at` gives it, NaN where it gives none.
        let terrain = |x: f64, y: f64| if x > 0.2 { 0.15 } else { 0.02 * y };
        let mut h = sampled([-0.5, -0.5], 0.0, 0.01, 120, terrain);
        h[60 * 120 + 40..60 * 120 + 50].fill(f64::NAN);
        let map = ElevationMap::new([-0.5, -0.5], 0.0, 0.01, 120, 120, &h).unwrap();
        for (origin, yaw) in [([-0.45, -0.4], 0.0), ([-0.2, -0.6], 0.37), ([0.3, 0.1], -2.9)] {
            let (rows, cols) = (30, 25);
            let mut out = vec![0.0; rows * cols];
            map.resample(origin, yaw, 0.02, cols, &mut out);
            let (mut known, mut unknown) = (0, 0);
            for (k, got) in out.iter().enumerate() {
                let p = Vector2::from(origin) + Rotation2::new(yaw) * Vector2::new((k / cols) as f64, (k % cols) as f64) * 0.02;
                match map.height_at(p.x, p.y) {
                    Some(want) => {
                        assert!((got - want).abs() < 1e-9, "cell {k}: {got} against {want}");
                        known += 1;
                    }
                    None => {
                        assert!(got.is_nan(), "cell {k}: {got} where the map has no height");
                        unknown += 1;
                    }
                }
            }
            assert!(known > 0 && (yaw == 0.0 || unknown > 0), "yaw {yaw}: {known} known, {unknown} unknown");
        }
    }

    #[test]
    fn yaw_rotates_the_template_with_the_trunk() {
        // A step up for world x > 0.05; a trunk facing +y sees it on its right (-y).
        let step = |x: f64, _y: f64| if x > 0.05 { 0.2 } else { 0.0 };
        let h = sampled([-0.3, -0.3], 0.0, CELL_SIZE, 31, step);
        let map = ElevationMap::new([-0.3, -0.3], 0.0, CELL_SIZE, 31, 31, &h).unwrap();
        let facing_x = Template::extract(&map, Leg::LF, [0.0, 0.0], 0.0, 0.0);
        let facing_y = Template::extract(&map, Leg::LF, [0.0, 0.0], std::f64::consts::FRAC_PI_2, 0.0);
        assert_eq!(facing_x.heights[14][7], 0.2);
        assert_eq!(facing_x.heights[0][7], 0.0);
        assert_eq!(facing_y.heights[7][0], 0.2, "right of a trunk facing +y is +x");
        assert_eq!(facing_y.heights[7][14], 0.0);
        assert_eq!(facing_y.heights[14][7], 0.0);
    }

    #[test]
    fn unknown_cells_stay_unknown() {
        let mut h = vec![0.05f32; 31 * 31];
        h[15 * 31 + 15] = f32::NAN;
        let map = ElevationMap::new([-0.3, -0.3], 0.0, CELL_SIZE, 31, 31, &h[..]).unwrap();
        // Aligned with the grid: only the unknown cell is unknown.
        let t = Template::extract(&map, Leg::LH, [0.0, 0.0], 0.0, 0.0);
        let unknown: Vec<Cell> = Cell::all().filter(|&c| t.height(c).is_none()).collect();
        assert_eq!(unknown, vec![Cell::CENTRE]);
        // Half a cell off: the four samples that lean on it are unknown.
        let t = Template::extract(&map, Leg::LH, [0.01, 0.01], 0.0, 0.0);
        assert_eq!(Cell::all().filter(|&c| t.height(c).is_none()).count(), 4);
        // Past the map's edge: unknown, not extrapolated.
        let t = Template::extract(&map, Leg::LH, [0.25, 0.0], 0.0, 0.0);
        assert!(t.height(Cell::new(14, 7).unwrap()).is_none());
        assert!((t.height(Cell::new(0, 7).unwrap()).unwrap() - 0.05).abs() < 1e-7);
    }

    #[test]
    fn inconsistent_maps_are_refused() {
        let h = [0.0; 6];
        assert!(matches!(ElevationMap::new([0.0; 2], 0.0, 0.02, 2, 4, &h), Err(MapError::Size { .. })));
        assert_eq!(ElevationMap::new([0.0; 2], 0.0, 0.0, 2, 3, &h).unwrap_err(), MapError::Geometry);
        assert_eq!(ElevationMap::new([f64::NAN, 0.0], 0.0, 0.02, 2, 3, &h).unwrap_err(), MapError::Geometry);
        assert!(ElevationMap::new([0.0; 2], 0.0, 0.02, usize::MAX, 2, &h).is_err());
    }
}
