//! The elevation map the robot builds itself: a 2.5-D grid of 2 cm cells in the odometry
//! frame, each holding a height and its variance, fused from depth returns by the
//! Kalman-style rule of Fankhauser et al. 2014, "Robot-centric elevation mapping with
//! uncertainty estimates", with their rule for cells that hold several heights (a wall's
//! foot and top): within one frame the highest return wins, across frames a contradicting
//! return loosens the cell's variance until new returns take over.
//!
//! Cells that leave the camera's view keep their heights (the robot steps on what it saw
//! a second ago). A ray that passes well below a stored height proves that height wrong
//! (something moved, or the cell was placed with a pose estimate that has drifted since),
//! and the cell is cleared, as in the visibility cleanup of Fankhauser et al. 2018. Cells
//! never seen are NaN.
//!
//! The grid follows the robot (re-centred in whole cells after it has moved a metre, so
//! that cells keep their place); its buffers are allocated once.

use anyhow::{bail, Result};
use hyq_foothold::map::ElevationMap;

/// The nearest integer (half-way cases up), by truncation of a positive offset value:
/// `f64::round` is a library call, and the clearing rays look up many cells.
fn nearest(v: f64) -> i64 {
    const OFFSET: f64 = (1u64 << 31) as f64;
    (v + 0.5 + OFFSET) as i64 - (1i64 << 31)
}

#[derive(Clone, Debug, PartialEq)]
pub struct MappingParams {
    /// Cell side, m: 2 cm, the FMU's map resolution.
    pub resolution: f64,
    /// Cells along x and y: 400 x 400 (8 x 8 m) hold the camera's 3.5 m range ahead and
    /// to the sides and the FMU window's 0.54 m behind the trunk, with a metre to spare.
    pub size: [usize; 2],
    /// The grid re-centres on the robot once it is this far (per axis) from the centre, m.
    pub recentre: f64,
    /// Bounds of a cell's variance, m^2: (3 mm)^2 and (10 cm)^2 (elevation_mapping's
    /// defaults, the implementation of Fankhauser et al.).
    pub variance: [f64; 2],
    /// A return this many of the cell's sigmas away is not fused: 2.5 (same defaults).
    pub mahalanobis: f64,
    /// Added to a cell's variance by each return from a later frame that contradicts it,
    /// m^2: (3 mm)^2 (same implementation's default).
    pub multi_height_noise: f64,
    /// A ray clears a cell only where it passes below the cell's height by more than this
    /// margin plus `clear_sigmas` of the cell's sigma, over the whole cell: 2 cm, 3.
    /// Chosen here: a grazing ray descends less than a centimetre per cell, so a smaller
    /// margin would let the noise of the ground it skims clear that ground.
    pub clear_margin: f64,
    pub clear_sigmas: f64,
    /// Cells within this horizontal distance of a return are not cleared by its ray,
    /// m: 6 cm. Chosen here: there the ray is at the surface it hits, and a few
    /// centimetres of drift between frames would let a ray to a wall's foot clear the
    /// wall's top seen before.
    pub clear_skip: f64,
    /// Each frame, one ray in this many clears (in turn over the image), so a pixel's ray
    /// clears at 30 / 4 = 7.5 Hz: 4. Chosen here for speed; elevation_mapping cleans up
    /// at 1 Hz by default.
    pub clear_stride: usize,
}

impl Default for MappingParams {
    fn default() -> Self {
        Self {
            resolution: 0.02,
            size: [400, 400],
            recentre: 1.0,
            variance: [0.003 * 0.003, 0.1 * 0.1],
            mahalanobis: 2.5,
            multi_height_noise: 0.003 * 0.003,
            clear_margin: 0.02,
            clear_sigmas: 3.0,
            clear_skip: 0.06,
            clear_stride: 4,
        }
    }
}

/// The grid. Cell (r, c) has its centre at ((corner + (r, c)) resolution), odometry frame.
#[derive(Clone)]
pub struct ElevationGrid {
    params: MappingParams,
    rows: usize,
    cols: usize,
    corner: [i64; 2],
    height: Vec<f64>,
    variance: Vec<f64>,
    /// The frame that last fused a return into the cell (0: none yet).
    stamp: Vec<u32>,
    /// Buffers for re-centring, swapped with the three above.
    spare: (Vec<f64>, Vec<f64>, Vec<u32>),
    frame: u32,
    /// The highest height ever stored: rays above it cannot clear anything.
    top: f64,
}

impl ElevationGrid {
    pub fn new(params: MappingParams) -> Result<Self> {
        let p = &params;
        let scalars = [p.resolution, p.recentre, p.variance[0], p.variance[1], p.mahalanobis, p.multi_height_noise, p.clear_margin, p.clear_sigmas, p.clear_skip];
        if !scalars.iter().all(|v| v.is_finite() && *v >= 0.0) || !(p.resolution > 0.0) || !(p.variance[0] > 0.0 && p.variance[1] >= p.variance[0]) {
            bail!("mapping parameters must be finite and non-negative, with a positive resolution and variance bounds: {p:?}");
        }
        if p.clear_stride == 0 {
            bail!("mapping clear_stride must be at least 1");
        }
        let [rows, cols] = p.size;
        if rows < 2 || cols < 2 || rows.checked_mul(cols).is_none_or(|n| n > 1 << 26) {
            bail!("an elevation grid of {rows} x {cols} cells is too small or too large");
        }
        let n = rows * cols;
        Ok(Self {
            rows,
            cols,
            corner: [-(rows as i64) / 2, -(cols as i64) / 2],
            height: vec![f64::NAN; n],
            variance: vec![f64::NAN; n],
            stamp: vec![0; n],
            spare: (vec![f64::NAN; n], vec![f64::NAN; n], vec![0; n]),
            frame: 0,
            top: f64::NEG_INFINITY,
            params,
        })
    }

    pub fn params(&self) -> &MappingParams {
        &self.params
    }

    /// The cell holding odometry point (x, y), if inside the grid.
    fn index(&self, x: f64, y: f64) -> Option<usize> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let r = nearest(x / self.params.resolution) - self.corner[0];
        let c = nearest(y / self.params.resolution) - self.corner[1];
        (r >= 0 && c >= 0 && r < self.rows as i64 && c < self.cols as i64).then(|| r as usize * self.cols + c as usize)
    }

    /// Start a frame seen from around odometry point `centre` (the trunk): re-centre the
    /// grid if the robot has moved far enough.
    pub fn begin_frame(&mut self, centre: [f64; 2]) {
        self.frame = self.frame.wrapping_add(1).max(1);
        if !(centre[0].is_finite() && centre[1].is_finite()) {
            return;
        }
        let res = self.params.resolution;
        let target = [nearest(centre[0] / res) - self.rows as i64 / 2, nearest(centre[1] / res) - self.cols as i64 / 2];
        let limit = (self.params.recentre / res).round() as i64;
        if (target[0] - self.corner[0]).abs() <= limit && (target[1] - self.corner[1]).abs() <= limit {
            return;
        }
        let (dr, dc) = (target[0] - self.corner[0], target[1] - self.corner[1]);
        let (h, v, s) = &mut self.spare;
        h.fill(f64::NAN);
        v.fill(f64::NAN);
        s.fill(0);
        for r in 0..self.rows as i64 {
            let old_r = r + dr;
            if old_r < 0 || old_r >= self.rows as i64 {
                continue;
            }
            // The columns of new row r that the old grid holds.
            let c0 = (-dc).clamp(0, self.cols as i64);
            let c1 = (self.cols as i64 - dc).clamp(0, self.cols as i64);
            if c0 >= c1 {
                continue;
            }
            let new = r as usize * self.cols + c0 as usize;
            let old = old_r as usize * self.cols + (c0 + dc) as usize;
            let len = (c1 - c0) as usize;
            h[new..new + len].copy_from_slice(&self.height[old..old + len]);
            v[new..new + len].copy_from_slice(&self.variance[old..old + len]);
            s[new..new + len].copy_from_slice(&self.stamp[old..old + len]);
        }
        std::mem::swap(h, &mut self.height);
        std::mem::swap(v, &mut self.variance);
        std::mem::swap(s, &mut self.stamp);
        self.corner = target;
    }

    /// Fuse one return at odometry point `p` with height variance `var` (m^2).
    pub fn fuse(&mut self, p: [f64; 3], var: f64) {
        let Some(i) = self.index(p[0], p[1]) else { return };
        let [min, max] = self.params.variance;
        if !(p[2].is_finite() && var.is_finite()) {
            return;
        }
        let (z, var) = (p[2], var.clamp(min, max));
        let (h, v) = (self.height[i], self.variance[i]);
        if h.is_nan() {
            self.store(i, z, var);
            return;
        }
        if (z - h).abs() > self.params.mahalanobis * v.sqrt() {
            if self.stamp[i] == self.frame {
                // Several heights in one frame: keep the top of an edge, not its foot.
                if z > h {
                    self.store(i, z, var);
                }
            } else {
                self.variance[i] = (v + self.params.multi_height_noise).min(max);
            }
            return;
        }
        self.store(i, (v * z + var * h) / (v + var), (v * var / (v + var)).clamp(min, max));
    }

    /// Assume height `z` with variance `var` (m^2) at odometry point (x, y) if the cell
    /// holds nothing yet: a prior the first return there replaces (fused by the variances).
    pub fn assume(&mut self, x: f64, y: f64, z: f64, var: f64) {
        let Some(i) = self.index(x, y) else { return };
        if self.height[i].is_nan() && z.is_finite() && var.is_finite() {
            let [min, max] = self.params.variance;
            self.store(i, z, var.clamp(min, max));
        }
    }

    fn store(&mut self, i: usize, z: f64, var: f64) {
        self.height[i] = z;
        self.variance[i] = var;
        self.stamp[i] = self.frame;
        self.top = self.top.max(z);
    }

    /// True when ray `ray` of a frame is one that clears this frame (see `clear_stride`).
    pub fn clears(&self, ray: usize) -> bool {
        ray % self.params.clear_stride == self.frame as usize % self.params.clear_stride
    }

    /// Clear the cells that the ray from `origin` to the return at `end` (odometry frame)
    /// passes well below.
    pub fn clear_along(&mut self, origin: [f64; 3], end: [f64; 3]) {
        let p = &self.params;
        let (dx, dy, dz) = (end[0] - origin[0], end[1] - origin[1], end[2] - origin[2]);
        let length = (dx * dx + dy * dy).sqrt();
        let last = length - p.clear_skip;
        if !(last > 0.0) || !dz.is_finite() {
            return;
        }
        // Only where the ray is below the highest stored height less the margin can it
        // pass below a cell; for a ray that slopes, that is one stretch of it.
        let below = self.top - p.clear_margin - p.clear_sigmas * p.variance[0].sqrt();
        let slope = dz / length;
        let z = |s: f64| origin[2] + slope * s;
        let (mut from, mut to) = (0.0, last);
        if slope < 0.0 {
            from = ((below - origin[2]) / slope).max(0.0);
        } else if slope > 0.0 {
            to = to.min((below - origin[2]) / slope);
        } else if origin[2] >= below {
            return;
        }
        let res = p.resolution;
        let mut s = (from / res).floor() * res;
        while s < to {
            s += res;
            // The ray's highest point within the cell around this sample (a cell spans up
            // to 1.5 cells of ray either side, diagonally).
            let top = z(s - 1.5 * res).max(z(s + 1.5 * res));
            let (x, y) = (origin[0] + dx * s / length, origin[1] + dy * s / length);
            let Some(i) = self.index(x, y) else { continue };
            let (h, v) = (self.height[i], self.variance[i]);
            if h - (p.clear_margin + p.clear_sigmas * v.sqrt()) > top {
                self.height[i] = f64::NAN;
                self.variance[i] = f64::NAN;
                self.stamp[i] = 0;
            }
        }
    }

    /// The height of the cell holding odometry point (x, y): NaN if never seen or outside.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        self.index(x, y).map_or(f64::NAN, |i| self.height[i])
    }

    /// The variance of the cell holding odometry point (x, y), m^2 (NaN as the height).
    pub fn variance_at(&self, x: f64, y: f64) -> f64 {
        self.index(x, y).map_or(f64::NAN, |i| self.variance[i])
    }

    /// The whole grid as an elevation map (odometry frame, axis-aligned).
    pub fn map(&self) -> ElevationMap<'_, f64> {
        let res = self.params.resolution;
        ElevationMap::new([self.corner[0] as f64 * res, self.corner[1] as f64 * res], 0.0, res, self.rows, self.cols, &self.height)
            .expect("the grid's size matches its buffers by construction")
    }

    /// Every cell's height, row-major (NaN: unknown).
    pub fn heights(&self) -> &[f64] {
        &self.height
    }

    /// Cells holding a height.
    pub fn known(&self) -> usize {
        self.height.iter().filter(|h| !h.is_nan()).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> ElevationGrid {
        ElevationGrid::new(MappingParams { size: [100, 100], recentre: 0.2, ..Default::default() }).unwrap()
    }

    #[test]
    fn returns_fuse_by_their_variances() {
        let mut g = grid();
        g.begin_frame([0.0, 0.0]);
        for (z, var) in [(0.010, 4e-5), (0.012, 1e-5)] {
            g.fuse([0.1, 0.2, z], var);
        }
        // (4e-5 * 0.012 + 1e-5 * 0.010) / 5e-5, variance 4e-5 * 1e-5 / 5e-5.
        assert!((g.height_at(0.1, 0.2) - 0.0116).abs() < 1e-12);
        assert!((g.variance_at(0.1, 0.2) - 9e-6).abs() < 1e-12);
        assert!(g.height_at(0.3, 0.2).is_nan());
    }

    #[test]
    fn within_a_frame_the_top_of_an_edge_wins_and_later_frames_loosen_it() {
        let mut g = grid();
        g.begin_frame([0.0, 0.0]);
        g.fuse([0.5, 0.0, 0.0], 1e-5);
        g.fuse([0.5, 0.0, 0.15], 1e-5);
        g.fuse([0.5, 0.0, 0.0], 1e-5);
        assert_eq!(g.height_at(0.5, 0.0), 0.15);
        g.begin_frame([0.0, 0.0]);
        let v = g.variance_at(0.5, 0.0);
        g.fuse([0.5, 0.0, 0.0], 1e-5);
        assert_eq!(g.height_at(0.5, 0.0), 0.15);
        assert!((g.variance_at(0.5, 0.0) - (v + 9e-6)).abs() < 1e-15);
        // Contradicted often enough, the cell takes the new height.
        for _ in 0..3000 {
            g.fuse([0.5, 0.0, 0.0], 1e-5);
        }
        assert!(g.height_at(0.5, 0.0).abs() < 0.01, "{}", g.height_at(0.5, 0.0));
    }

    #[test]
    fn a_ray_clears_what_it_passes_well_below_but_not_the_ground_it_skims() {
        let mut g = grid();
        g.begin_frame([0.0, 0.0]);
        for k in 0..50 {
            g.fuse([k as f64 * 0.02, 0.0, 0.0], 1e-5);
        }
        g.fuse([0.4, 0.0, 0.3], 1e-5);
        g.begin_frame([0.0, 0.0]);
        // A ray from 0.6 m down to the ground at 0.9 m passes just above the 0.3 m cell at
        // 0.4 m; a flat one at 5 cm passes under it, and skims the ground without clearing it.
        g.clear_along([0.0, 0.0, 0.6], [0.9, 0.0, 0.0]);
        assert_eq!(g.height_at(0.4, 0.0), 0.3);
        g.clear_along([0.0, 0.0, 0.05], [0.9, 0.0, 0.04]);
        assert!(g.height_at(0.4, 0.0).is_nan());
        for k in 0..50 {
            assert!(k == 20 || g.height_at(k as f64 * 0.02, 0.0) == 0.0, "cell {k} cleared");
        }
    }

    #[test]
    fn recentring_keeps_cells_in_place() {
        let mut g = grid();
        g.begin_frame([0.0, 0.0]);
        g.fuse([0.3, -0.2, 0.07], 1e-5);
        g.fuse([-0.9, 0.0, 0.01], 1e-5);
        g.begin_frame([0.6, 0.1]);
        assert_eq!(g.height_at(0.3, -0.2), 0.07);
        // The grid spans 2 m: after moving 0.6 m, x = -0.9 fell off its back.
        assert!(g.height_at(-0.9, 0.0).is_nan());
        let map = g.map();
        assert_eq!(map.height_at(0.3, -0.2), Some(0.07));
    }

    #[test]
    fn bad_parameters_are_refused() {
        assert!(ElevationGrid::new(MappingParams { resolution: 0.0, ..Default::default() }).is_err());
        assert!(ElevationGrid::new(MappingParams { size: [1, 100], ..Default::default() }).is_err());
        assert!(ElevationGrid::new(MappingParams { variance: [1e-4, 1e-5], ..Default::default() }).is_err());
        assert!(ElevationGrid::new(MappingParams { clear_stride: 0, ..Default::default() }).is_err());
        let mut g = grid();
        g.fuse([f64::NAN, 0.0, 0.1], 1e-5);
        g.fuse([0.0, 0.0, 0.1], f64::NAN);
        g.begin_frame([f64::INFINITY, 0.0]);
        assert_eq!(g.known(), 0);
        assert!(g.height_at(f64::NAN, 0.0).is_nan());
    }
}
