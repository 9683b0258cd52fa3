//! Clearance planes: for every cell of a template, how far the terrain rises into the
//! nominal swing onto that cell (frontal collision) and into the shin standing on it
//! (shin collision), the two criteria the CNN otherwise learns worst; then how far the
//! cell's height lies from where the leg can no longer reach it, and how far the neighbour
//! statistics exceed the roughness limits. Each is positive where its criterion fails.
//!
//! Both collisions are an "any" over columns: the foot sphere (or a piece of the shin)
//! touches the terrain when some cell's column rises above a height that depends only on
//! the cell the foot goes to, that cell's own height, and the column's place
//! ([`contact_heights`]). So a cell's collision is `max_b [H(b) - T(cell, b, h)] > 0`, a
//! max-plus of the heights whose stencil T depends on the cell and on its height. The table
//! holds T per leg kind and cell for heights on a grid of [`LEVELS`] levels, from the
//! nominal motion the heuristics assume (`nominal`); a cell's stencil is the linear
//! interpolation between the two levels around its height. The planes hold that max, so
//! a positive value is a collision (up to the interpolation).
//!
//! The stencils are stored per half level (the level pair and the half of it nearer the
//! cell's height) in 16-bit fixed point (0.1 mm), as windows of 8 consecutive rows of one
//! template column: the swing and the shin run forward, so a stencil is a few short column
//! runs, and each window's heights are one plain load, no gather. Built once (allocates;
//! about 0.3 s and 7 MB); [`ClearanceTable::planes`] allocates nothing and cannot panic.

use super::features::{LegKind, HEIGHT_SCALE, INPUT_CHANNELS};
use super::heuristics::{Heuristic, JudgedSwing};
use super::template::{contact_heights, Cell, Leg, TEMPLATE_CELLS, TEMPLATE_SIZE};
use nalgebra::Vector3;

/// Planes per template: frontal (swing) and shin clearance, the reach margin, the roughness excess.
pub const CLEARANCE_PLANES: usize = 4;
/// The planes from stencils (frontal, shin); the reach margin comes from height bounds.
const STENCIL_PLANES: usize = 2;
/// Most reachability boundaries along the height per cell (an interval has two).
const MAX_BOUNDS: usize = 8;
/// Height grid of the stencils, m: from `LEVEL_MIN` in steps of `LEVEL_STEP`.
pub const LEVEL_MIN: f64 = -0.5;
pub const LEVEL_STEP: f64 = 0.02;
pub const LEVELS: usize = 56;
/// Planes are clipped to +- this (scaled height units, 20 cm): beyond it the answer is plain.
pub const CLEARANCE_CLIP: f32 = 2.0;

/// Rows per window: a stencil's entries in one template column and 8 consecutive rows (the
/// swing and the shin run forward, along the columns), 8 lanes of 16 bits.
const WINDOW: usize = 8;
/// Lanes per block: two windows, one 256-bit vector.
const BLOCK: usize = 2 * WINDOW;
/// The heights by template column ([`prepare`]): its 15 rows, then nothing up to the
/// stride, so that a window starting on any row reads inside.
const COLUMN_STRIDE: usize = TEMPLATE_SIZE + WINDOW + 1;
/// The window of padding: column 0 below its last row, where nothing is.
const PAD_WINDOW: u16 = TEMPLATE_SIZE as u16;
/// The contact height of a lane without an entry: above every height (it never wins).
const FIXED_ABSENT: i16 = i16::MAX;
/// Stencil sets: the frontal swing (both leg kinds: the swing starts one stride behind for
/// every leg), the front shin and the hind shin.
const SETS: usize = 3;
/// Half levels per cell: the level pair and the half of it the cell's height is nearer.
const HALF_LEVELS: usize = 2 * (LEVELS - 1);
/// Fixed point of the stencil arithmetic: one unit is 1/1000 of a scaled height (0.1 mm).
/// Heights of +- 3.2 m fit 16 bits, twice the lanes of f32 per vector and half the table,
/// and integer maxima are the same on every path.
const FIXED: f32 = 1000.0;
/// Fixed point to scaled heights (a product, not a division: cheaper, and the same on every path).
const UNFIXED: f32 = 1.0 / FIXED;
/// The fixed-point height of padding and unknown cells: below every contact height (the
/// subtraction saturates, so nothing overflows).
const FIXED_NONE: i16 = i16::MIN;
/// [`CLEARANCE_CLIP`] in fixed point.
const FIXED_CLIP: i16 = (CLEARANCE_CLIP * FIXED) as i16;

/// Two windows of a stencil: where each starts in [`prepare`]'s heights (column * stride + row)
/// and, per lane, the contact height `base + slope * fraction` (fixed point, fraction in Q15;
/// [`FIXED_ABSENT`] where the window's row is not in the stencil).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
struct Block {
    at: [u16; 2],
    base: [i16; BLOCK],
    slope: [i16; BLOCK],
}

#[cfg(test)]
impl Block {
    /// The cells of the block's lanes (None for lanes beyond the template).
    fn cells(&self) -> [Option<usize>; BLOCK] {
        std::array::from_fn(|l| {
            let (col, row) = (self.at[l / WINDOW] as usize / COLUMN_STRIDE, self.at[l / WINDOW] as usize % COLUMN_STRIDE + l % WINDOW);
            (row < TEMPLATE_SIZE).then_some(row * TEMPLATE_SIZE + col)
        })
    }
}

/// One stencil's blocks in [`ClearanceTable::blocks`].
#[derive(Clone, Copy, Debug, Default)]
struct Stencil {
    first: u32,
    len: u32,
}

/// The stencils of both leg kinds (left-leg frame, as the CNN sees every template).
#[derive(Clone, Debug)]
pub struct ClearanceTable {
    /// [set][half level][cell] (see [`SETS`], [`HALF_LEVELS`]).
    stencils: Vec<Stencil>,
    /// Each stencil's entries, contiguous, level-major as the stencils: a template's cells
    /// at one height (most of a group, on most terrain) read neighbouring memory.
    blocks: Vec<Block>,
    /// Per leg kind: where reachability changes along each cell's height.
    reach: Vec<ReachBounds>,
    /// The roughness criterion's limits on the mean and the spread of the differences to
    /// the neighbours (scaled).
    rough_mean: f32,
    rough_std: f32,
    /// The swing the frontal stencils follow: the heuristics'.
    judged_swing: JudgedSwing,
}

/// Per cell the heights (scaled, ascending; +inf after the last) where its reachability
/// changes, and whether it is reachable below the first (1) or not (0). Bound-major, so the
/// margin vectorises over the cells.
#[derive(Clone, Debug)]
struct ReachBounds {
    bounds: [[f32; TEMPLATE_CELLS]; MAX_BOUNDS],
    reachable_below: [u32; TEMPLATE_CELLS],
    /// How many of the bounds some cell uses: the rest are +inf everywhere.
    used: usize,
}

impl ReachBounds {
    /// Per cell the signed distance (scaled, clipped) from its height to the nearest change:
    /// positive where unreachable.
    fn margins(&self, heights: &[f32; TEMPLATE_CELLS], out: &mut [f32; TEMPLATE_CELLS]) {
        let mut reachable = self.reachable_below;
        out.fill(CLEARANCE_CLIP);
        // Unused bounds are +inf: never at or below h, never the nearest. Branch-free, so it vectorises.
        for bounds in self.bounds.iter().take(self.used) {
            for c in 0..TEMPLATE_CELLS {
                let (b, h) = (bounds[c], heights[c]);
                reachable[c] ^= (b <= h) as u32;
                let e = (b - h).abs();
                out[c] = if e < out[c] { e } else { out[c] };
            }
        }
        for c in 0..TEMPLATE_CELLS {
            out[c] = if reachable[c] == 1 { -out[c] } else { out[c] };
        }
    }

    /// [`Self::margins`] of one cell, the same operations in the same order.
    fn margin(&self, h: f32, c: usize) -> f32 {
        let (mut reachable, mut d) = (self.reachable_below.get(c).copied().unwrap_or(0), CLEARANCE_CLIP);
        for bounds in self.bounds.iter().take(self.used) {
            let b = bounds.get(c).copied().unwrap_or(f32::INFINITY);
            reachable ^= (b <= h) as u32;
            let e = (b - h).abs();
            d = if e < d { e } else { d };
        }
        if reachable == 1 {
            -d
        } else {
            d
        }
    }
}

/// Per level, per column: the contact height (m) at one cell for one plane, infinite out of reach.
type Levels = Vec<[f64; TEMPLATE_CELLS]>;

/// The stencil set of a plane for a leg kind.
fn set_of(kind: LegKind, plane: usize) -> usize {
    if plane == 0 {
        0
    } else {
        1 + kind as usize
    }
}

/// Where a stencil is in [`ClearanceTable::stencils`]: level-major (see [`ClearanceTable::level_major`]).
#[inline(always)]
fn stencil_index(set: usize, half_level: usize, c: usize) -> usize {
    (set * HALF_LEVELS + half_level) * TEMPLATE_CELLS + c
}

/// A scaled height in fixed point, saturated to 16 bits.
fn fixed(v: f32) -> i16 {
    // Half away from zero, by hand: `f32::round` is a library call on x86-64.
    let x = v * FIXED;
    let x = x + if x >= 0.0 { 0.5 } else { -0.5 };
    (x as i32).clamp(i16::MIN as i32, i16::MAX as i32) as i16
}

impl ClearanceTable {
    /// Tabulate the heuristics' swing and touchdown (their parameters and kinematics).
    pub fn new(heuristic: &Heuristic) -> ClearanceTable {
        let (m, p) = (heuristic.motion(), heuristic.params());
        let r = m.foot_radius();
        // Per level the contact heights of one plane; for the shin also whether the heuristics reach the cell.
        let contact = |cell: Cell, leg: Leg, plane: usize| -> (Levels, Vec<bool>) {
            let mut levels = vec![[f64::INFINITY; TEMPLATE_CELLS]; LEVELS];
            let mut reached = vec![false; LEVELS];
            for (j, at) in levels.iter_mut().enumerate() {
                let foot = m.foot_on(cell, LEVEL_MIN + LEVEL_STEP * j as f64);
                let mut touch = |q: Vector3<f64>, radius: f64| {
                    for (b, t) in contact_heights(&q, radius, p.collision_tolerance) {
                        at[b.index()] = at[b.index()].min(t);
                    }
                };
                if plane == 0 {
                    for q in m.swing(&foot) {
                        touch(q, r);
                    }
                } else {
                    // As the heuristics: without a pose on the cell there is no shin.
                    let td = m.touchdown(leg, &foot);
                    reached[j] = td.error <= p.ik_tolerance && td.within_limits;
                    if td.error <= p.ik_tolerance {
                        let (knee, end) = td.shin(r);
                        for q in m.segment_samples(knee, end) {
                            touch(q, p.shin_radius);
                        }
                    }
                }
            }
            (levels, reached)
        };
        // A change of reachability between two levels, to a tenth of a millimetre.
        let bound = |cell: Cell, leg: Leg, j: usize| -> f32 {
            let reached = |h: f64| {
                let td = m.touchdown(leg, &m.foot_on(cell, h));
                td.error <= p.ik_tolerance && td.within_limits
            };
            let (mut lo, mut hi) = (LEVEL_MIN + LEVEL_STEP * j as f64, LEVEL_MIN + LEVEL_STEP * (j + 1) as f64);
            let below = reached(lo);
            while hi - lo > 1e-4 {
                let mid = 0.5 * (lo + hi);
                if reached(mid) == below {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            (0.5 * (lo + hi) * HEIGHT_SCALE as f64) as f32
        };
        let unbounded = ReachBounds { bounds: [[f32::INFINITY; TEMPLATE_CELLS]; MAX_BOUNDS], reachable_below: [0; TEMPLATE_CELLS], used: 0 };
        let mut t = ClearanceTable { stencils: Vec::new(), blocks: Vec::new(), reach: vec![unbounded.clone(), unbounded], rough_mean: (p.roughness_mean_max * HEIGHT_SCALE as f64) as f32, rough_std: (p.roughness_std_max * HEIGHT_SCALE as f64) as f32, judged_swing: p.swing };
        // Set by set, in the order of `set_of`: the frontal set once, then the shins of LF and LH.
        let sets: [(usize, Leg); SETS] = [(0, Leg::LF), (1, Leg::LF), (1, Leg::LH)];
        for (set, leg) in sets {
            for cell in Cell::all() {
                let (levels, reached) = contact(cell, leg, set);
                if let (1, Some(r)) = (set, t.reach.get_mut(LegKind::of(leg) as usize)) {
                    r.reachable_below[cell.index()] = reached[0] as u32;
                    for (k, j) in (0..LEVELS - 1).filter(|&j| reached[j] != reached[j + 1]).take(MAX_BOUNDS).enumerate() {
                        r.bounds[k][cell.index()] = bound(cell, leg, j);
                        r.used = r.used.max(k + 1);
                    }
                }
                for pair in levels.windows(2) {
                    for half in 0..2 {
                        t.push_stencil(pair, half);
                    }
                }
            }
        }
        t.level_major();
        t
    }

    /// The swing the frontal plane judges (that of the heuristics it was built from).
    pub fn judged_swing(&self) -> JudgedSwing {
        self.judged_swing
    }

    /// Reorders the stencils (built cell by cell) and their blocks level-major: fewer cache
    /// lines and pages per group of cells in a table larger than a core's caches.
    fn level_major(&mut self) {
        let mut stencils = vec![Stencil::default(); self.stencils.len()];
        let mut blocks = Vec::with_capacity(self.blocks.len());
        // A half stored once (the other points to it) is moved once.
        let mut moved = std::collections::HashMap::new();
        for set in 0..SETS {
            for half_level in 0..HALF_LEVELS {
                for c in 0..TEMPLATE_CELLS {
                    let old = self.stencils.get((set * TEMPLATE_CELLS + c) * HALF_LEVELS + half_level).copied().unwrap_or_default();
                    let first = *moved.entry((old.first, old.len)).or_insert_with(|| {
                        let first = blocks.len() as u32;
                        blocks.extend_from_slice(self.blocks.get(old.first as usize..(old.first + old.len) as usize).unwrap_or(&[]));
                        first
                    });
                    if let Some(s) = stencils.get_mut(stencil_index(set, half_level, c)) {
                        *s = Stencil { first, len: old.len };
                    }
                }
            }
        }
        (self.stencils, self.blocks) = (stencils, blocks);
    }

    /// The stencil of one half of a level pair: per column the contact height as the linear
    /// interpolation between the two levels, or, where the sphere cannot reach the column
    /// at one of them, the nearer level's value (columns out of reach there are left out).
    fn push_stencil(&mut self, pair: &[[f64; TEMPLATE_CELLS]], half: usize) {
        let scaled = |v: f64| (v * HEIGHT_SCALE as f64) as f32;
        let entries = (0..TEMPLATE_CELLS).filter_map(|b| {
            let (lo, hi) = (pair[0][b], pair[1][b]);
            match (lo.is_finite(), hi.is_finite()) {
                (true, true) => Some((b, fixed(scaled(lo)), fixed(scaled(hi) - scaled(lo)))),
                (true, false) if half == 0 => Some((b, fixed(scaled(lo)), 0)),
                (false, true) if half == 1 => Some((b, fixed(scaled(hi)), 0)),
                _ => None,
            }
        });
        // Per template column, windows over its rows: each from the first row not yet covered.
        let mut windows: Vec<(u16, [i16; WINDOW], [i16; WINDOW])> = Vec::new();
        let mut last: Option<(usize, usize)> = None;
        let mut by_column: Vec<(usize, usize, i16, i16)> = entries.map(|(b, base, slope)| (b as usize % TEMPLATE_SIZE, b as usize / TEMPLATE_SIZE, base, slope)).collect();
        by_column.sort_unstable_by_key(|&(col, row, _, _)| (col, row));
        for (col, row, base, slope) in by_column {
            if !last.is_some_and(|(c, start)| c == col && row < start + WINDOW) {
                windows.push(((col * COLUMN_STRIDE + row) as u16, [FIXED_ABSENT; WINDOW], [0; WINDOW]));
                last = Some((col, row));
            }
            if let (Some((_, start)), Some(w)) = (last, windows.last_mut()) {
                (w.1[row - start], w.2[row - start]) = (base, slope);
            }
        }
        let first = self.blocks.len() as u32;
        for pair in windows.chunks(2) {
            let pad = (PAD_WINDOW, [FIXED_ABSENT; WINDOW], [0; WINDOW]);
            let (a, b) = (pair[0], pair.get(1).copied().unwrap_or(pad));
            let mut block = Block { at: [a.0, b.0], base: [FIXED_ABSENT; BLOCK], slope: [0; BLOCK] };
            block.base[..WINDOW].copy_from_slice(&a.1);
            block.base[WINDOW..].copy_from_slice(&b.1);
            block.slope[..WINDOW].copy_from_slice(&a.2);
            block.slope[WINDOW..].copy_from_slice(&b.2);
            self.blocks.push(block);
        }
        let len = self.blocks.len() as u32 - first;
        // Both halves of a level pair are the same where no column is out of reach at either
        // level: stored once (half the table, so more of it stays in cache).
        let lower = self.stencils.last().copied().filter(|p| half == 1 && p.len == len);
        let same = lower.filter(|p| self.blocks.get(p.first as usize..(p.first + len) as usize) == self.blocks.get(first as usize..));
        match same {
            Some(p) => {
                self.blocks.truncate(first as usize);
                self.stencils.push(p);
            }
            None => self.stencils.push(Stencil { first, len }),
        }
    }

    /// Multiply-accumulates of [`Self::planes`] per template: two per stencil entry of
    /// every cell (padding included).
    pub fn macs(&self) -> usize {
        (2.0 * self.mean_columns() * (STENCIL_PLANES * TEMPLATE_CELLS) as f64).round() as usize
    }

    /// Columns per stencil (cell, plane and half level), on average, padding included: the
    /// work of [`Self::planes`] per cell and plane.
    pub fn mean_columns(&self) -> f64 {
        let lanes: usize = self.stencils.iter().map(|s| s.len as usize * BLOCK).sum();
        lanes as f64 / self.stencils.len().max(1) as f64
    }

    /// The table's size in bytes (stencils, blocks, reach bounds).
    pub fn bytes(&self) -> usize {
        self.stencils.len() * std::mem::size_of::<Stencil>() + self.blocks.len() * std::mem::size_of::<Block>() + self.reach.len() * std::mem::size_of::<ReachBounds>()
    }

    /// The clearance planes of a template from its network input (left-leg frame; see
    /// `features::input_features`): `out[plane * 225 + cell]`, scaled heights clipped to
    /// +- [`CLEARANCE_CLIP`], to 0.1 mm; 0 where the cell is unknown.
    pub fn planes(&self, kind: LegKind, features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], out: &mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { self.planes_avx2(kind, features, out) };
        }
        self.planes_portable(kind, features, out)
    }

    /// [`Self::planes`] without SIMD (the reference of the vector paths, bit for bit).
    pub fn planes_portable(&self, kind: LegKind, features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], out: &mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]) {
        let (g, at) = prepare(features, false);
        self.reach_plane(kind, features, &at, out);
        for (o, v) in out.iter_mut().take(STENCIL_PLANES * TEMPLATE_CELLS).enumerate() {
            *v = self.stencil_max_portable(kind, o, &at, &g) as f32 * UNFIXED;
        }
        finish(&at, out);
    }

    /// The maximum of stencil `o` (plane-major) over the column heights `g`, portable.
    fn stencil_max_portable(&self, kind: LegKind, o: usize, at: &CellLevels, g: &[i16; TEMPLATE_SIZE * COLUMN_STRIDE]) -> i16 {
        let (blocks, f) = self.stencil(kind, o / TEMPLATE_CELLS, o % TEMPLATE_CELLS, at);
        let mut worst = -FIXED_CLIP;
        for b in blocks {
            for l in 0..BLOCK {
                let t = b.base[l].saturating_add(mulhrs(b.slope[l], f));
                let h = g.get(b.at[l / WINDOW] as usize + l % WINDOW).copied().unwrap_or(FIXED_NONE);
                worst = worst.max(h.saturating_sub(t));
            }
        }
        worst
    }

    /// # Safety
    /// The CPU has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn planes_avx2(&self, kind: LegKind, features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], out: &mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]) {
        use std::arch::x86_64::*;
        let (g, at) = prepare(features, true);
        self.reach_plane(kind, features, &at, out);
        // Eight stencils at a time, so that one transposing reduction gives their maxima.
        let (n, unfix) = (STENCIL_PLANES * TEMPLATE_CELLS, _mm256_set1_ps(UNFIXED));
        let mut o = 0;
        while o + 8 <= n {
            let mut acc = [_mm256_setzero_si256(); 8];
            for (i, a) in acc.iter_mut().enumerate() {
                *a = self.stencil_max_avx2(kind, o + i, &at, &g);
            }
            _mm256_storeu_ps(out.as_mut_ptr().add(o), _mm256_mul_ps(_mm256_cvtepi32_ps(hmax8_epi16(&acc)), unfix));
            o += 8;
        }
        for o in o..n {
            out[o] = hmax_epi16(self.stencil_max_avx2(kind, o, &at, &g)) as f32 * UNFIXED;
        }
        finish(&at, out);
    }

    /// The running maxima (16 lanes) of stencil `o` (plane-major) over the column heights `g`.
    ///
    /// # Safety
    /// The CPU has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn stencil_max_avx2(&self, kind: LegKind, o: usize, at: &CellLevels, g: &[i16; TEMPLATE_SIZE * COLUMN_STRIDE]) -> std::arch::x86_64::__m256i {
        use std::arch::x86_64::*;
        let (blocks, f) = self.stencil(kind, o / TEMPLATE_CELLS, o % TEMPLATE_CELLS, at);
        let fv = _mm256_set1_epi16(f);
        let mut acc = _mm256_set1_epi16(-FIXED_CLIP);
        for b in blocks {
            // Each window's heights are 8 consecutive rows of one template column: two
            // plain loads, no gather. `new` keeps every window inside `g`; checked here.
            let (p, q) = (b.at[0] as usize, b.at[1] as usize);
            if p.max(q) + WINDOW > g.len() {
                continue;
            }
            let h = _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(_mm_loadu_si128(g.as_ptr().add(p) as *const __m128i)), _mm_loadu_si128(g.as_ptr().add(q) as *const __m128i));
            acc = clearance_step(acc, h, b, fv);
        }
        acc
    }

    /// One cell's stencil for one plane at the cell's height: its blocks and the fraction
    /// (Q15) between its two levels.
    #[inline(always)]
    fn stencil(&self, kind: LegKind, plane: usize, c: usize, at: &CellLevels) -> (&[Block], i16) {
        let i = stencil_index(set_of(kind, plane), at.half_level[c] as usize, c);
        let blocks = self.stencils.get(i).and_then(|s| self.blocks.get(s.first as usize..(s.first + s.len) as usize)).unwrap_or(&[]);
        (blocks, at.frac[c])
    }

    /// The reach margin and roughness planes (the last two): how far each cell's height lies
    /// from where the heuristics' reachability changes, and how far its neighbour statistics
    /// exceed the roughness limits; each positive where its criterion fails.
    fn reach_plane(&self, kind: LegKind, features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], at: &CellLevels, out: &mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]) {
        let (reach, rough) = out[STENCIL_PLANES * TEMPLATE_CELLS..].split_at_mut(TEMPLATE_CELLS);
        let (Ok(reach), Some(heights)) = (<&mut [f32; TEMPLATE_CELLS]>::try_from(reach), features.first_chunk::<TEMPLATE_CELLS>()) else { return };
        match self.reach.get(kind as usize) {
            Some(r) => r.margins(heights, reach),
            None => reach.fill(0.0),
        }
        for (d, &known) in reach.iter_mut().zip(&at.known) {
            *d = if known { *d } else { 0.0 };
        }
        // The roughness excess: the larger of |mean| and spread over their limits (positive: rough).
        let (mean, std) = features[2 * TEMPLATE_CELLS..].split_at(TEMPLATE_CELLS);
        for (c, d) in rough.iter_mut().take(TEMPLATE_CELLS).enumerate() {
            *d = self.rough_at(mean[c], std[c], at.known[c]);
        }
    }

    /// The roughness excess of one cell: the larger of |mean| and spread over their limits.
    #[inline(always)]
    fn rough_at(&self, mean: f32, std: f32, known: bool) -> f32 {
        let e = (mean.abs() - self.rough_mean).max(std - self.rough_std);
        if known {
            e.clamp(-CLEARANCE_CLIP, CLEARANCE_CLIP)
        } else {
            0.0
        }
    }
}

/// One template's clearance planes cell by cell (for a choice that looks at a few cells
/// only): the per-template preparation once, then [`CellPlanes::at`] per cell, equal to
/// [`ClearanceTable::planes`] there bit for bit. Allocation-free.
pub struct CellPlanes<'a> {
    table: &'a ClearanceTable,
    kind: LegKind,
    features: &'a [f32; INPUT_CHANNELS * TEMPLATE_CELLS],
    g: [i16; TEMPLATE_SIZE * COLUMN_STRIDE],
    at: CellLevels,
    avx2: bool,
}

impl<'a> CellPlanes<'a> {
    // Inlined: in a caller compiled for AVX2 the preparation vectorises and the stencils' calls disappear.
    #[inline(always)]
    pub fn new(table: &'a ClearanceTable, kind: LegKind, features: &'a [f32; INPUT_CHANNELS * TEMPLATE_CELLS]) -> Self {
        #[cfg(target_arch = "x86_64")]
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let avx2 = false;
        let (g, at) = prepare(features, avx2);
        CellPlanes { table, kind, features, g, at, avx2 }
    }

    /// The four planes' values at cell `c` (left-leg frame, `row * 15 + col`; 0 beyond).
    #[inline(always)]
    pub fn at(&self, c: usize) -> [f32; CLEARANCE_PLANES] {
        let (t, at) = (self.table, &self.at);
        if c >= TEMPLATE_CELLS || !at.known[c] {
            return [0.0; CLEARANCE_PLANES];
        }
        let stencil = |plane: usize| -> f32 {
            let o = plane * TEMPLATE_CELLS + c;
            #[cfg(target_arch = "x86_64")]
            if self.avx2 {
                // SAFETY: the CPU has AVX2 (detected in `new`).
                return unsafe { hmax_epi16(t.stencil_max_avx2(self.kind, o, at, &self.g)) } as f32 * UNFIXED;
            }
            t.stencil_max_portable(self.kind, o, at, &self.g) as f32 * UNFIXED
        };
        let [reach, rough] = self.reach_and_roughness(c);
        [stencil(0).min(CLEARANCE_CLIP), stencil(1).min(CLEARANCE_CLIP), reach, rough]
    }

    /// The last two planes at a known cell `c`.
    #[inline(always)]
    fn reach_and_roughness(&self, c: usize) -> [f32; 2] {
        let t = self.table;
        let reach = t.reach.get(self.kind as usize).map_or(0.0, |r| r.margin(self.features[c], c));
        let (mean, std) = (self.features[2 * TEMPLATE_CELLS + c], self.features[3 * TEMPLATE_CELLS + c]);
        [reach, t.rough_at(mean, std, true)]
    }

    /// [`Self::at`] for 8 cells at once (one transposing reduction per plane on the AVX2 path).
    #[inline(always)]
    pub fn at8(&self, cells: &[usize; 8]) -> [[f32; CLEARANCE_PLANES]; 8] {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: the CPU has AVX2 (detected in `new`).
            return unsafe { self.at8_avx2(cells) };
        }
        cells.map(|c| self.at(c))
    }

    /// # Safety
    /// The CPU has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn at8_avx2(&self, cells: &[usize; 8]) -> [[f32; CLEARANCE_PLANES]; 8] {
        use std::arch::x86_64::*;
        let (t, at) = (self.table, &self.at);
        let mut out = [[0.0f32; CLEARANCE_PLANES]; 8];
        for plane in 0..STENCIL_PLANES {
            let mut acc = [_mm256_setzero_si256(); 8];
            for (a, &c) in acc.iter_mut().zip(cells) {
                *a = t.stencil_max_avx2(self.kind, plane * TEMPLATE_CELLS + c.min(TEMPLATE_CELLS - 1), at, &self.g);
            }
            // As `at`: the maximum scaled, then clipped above.
            let v = _mm256_min_ps(_mm256_mul_ps(_mm256_cvtepi32_ps(hmax8_epi16(&acc)), _mm256_set1_ps(UNFIXED)), _mm256_set1_ps(CLEARANCE_CLIP));
            let mut lanes = [0.0f32; 8];
            _mm256_storeu_ps(lanes.as_mut_ptr(), v);
            for (o, &x) in out.iter_mut().zip(&lanes) {
                o[plane] = x;
            }
        }
        for (o, &c) in out.iter_mut().zip(cells) {
            if c >= TEMPLATE_CELLS || !at.known[c] {
                *o = [0.0; CLEARANCE_PLANES];
            } else {
                [o[2], o[3]] = self.reach_and_roughness(c);
            }
        }
        out
    }
}

/// The stencil planes' last step: clipped above (the maxima start at the lower clip), 0 where unknown.
fn finish(at: &CellLevels, out: &mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]) {
    for plane in out[..STENCIL_PLANES * TEMPLATE_CELLS].chunks_exact_mut(TEMPLATE_CELLS) {
        for (v, &known) in plane.iter_mut().zip(&at.known) {
            *v = if known { v.min(CLEARANCE_CLIP) } else { 0.0 };
        }
    }
}

/// `_mm_mulhrs_epi16` of one lane: the rounded high half of a Q15 product.
fn mulhrs(a: i16, b: i16) -> i16 {
    ((a as i32 * b as i32 + (1 << 14)) >> 15) as i16
}

/// One block of a stencil: the heights `h` of its columns less their contact heights,
/// into the running maxima (saturating, as the portable path).
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn clearance_step(acc: std::arch::x86_64::__m256i, h: std::arch::x86_64::__m256i, b: &Block, f: std::arch::x86_64::__m256i) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    let base = _mm256_loadu_si256(b.base.as_ptr() as *const __m256i);
    let slope = _mm256_loadu_si256(b.slope.as_ptr() as *const __m256i);
    let t = _mm256_adds_epi16(base, _mm256_mulhrs_epi16(slope, f));
    _mm256_max_epi16(acc, _mm256_subs_epi16(h, t))
}

/// The largest of 16 signed 16-bit lanes: `minpos` finds the smallest unsigned lane, and
/// `x ^ 0x7fff` reverses the signed order into the unsigned one.
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn hmax_epi16(v: std::arch::x86_64::__m256i) -> i16 {
    use std::arch::x86_64::*;
    let m = _mm_max_epi16(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
    let flip = _mm_set1_epi16(0x7fff);
    let r = _mm_minpos_epu16(_mm_xor_si128(m, flip));
    (_mm_extract_epi16::<0>(r) as u16 as i16) ^ 0x7fff
}

/// The largest lane of each of 8 vectors of 16 signed 16-bit lanes, as 32-bit lanes in
/// order: halves, quarters, then pairs and single lanes folded together, 8 vectors at once.
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn hmax8_epi16(a: &[std::arch::x86_64::__m256i; 8]) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    // 128-bit half j of m[k]: 8 partial maxima of a[2k + j].
    let m: [__m256i; 4] = std::array::from_fn(|k| _mm256_max_epi16(_mm256_permute2x128_si256::<0x20>(a[2 * k], a[2 * k + 1]), _mm256_permute2x128_si256::<0x31>(a[2 * k], a[2 * k + 1])));
    // 64-bit groups of n[j]: 4 partials each of a[4j], a[4j + 2] (low half), a[4j + 1], a[4j + 3] (high half).
    let n: [__m256i; 2] = std::array::from_fn(|j| _mm256_max_epi16(_mm256_unpacklo_epi64(m[2 * j], m[2 * j + 1]), _mm256_unpackhi_epi64(m[2 * j], m[2 * j + 1])));
    // Every lane of a group: the group's maximum (swap dwords, then words, within each group).
    let t: [__m256i; 2] = std::array::from_fn(|j| {
        let x = _mm256_max_epi16(n[j], _mm256_shuffle_epi32::<0b10_11_00_01>(n[j]));
        _mm256_max_epi16(x, _mm256_shufflehi_epi16::<0b10_11_00_01>(_mm256_shufflelo_epi16::<0b10_11_00_01>(x)))
    });
    // Dwords [a0, a4, a2, a6 | a1, a5, a3, a7], each the maximum twice: sign-extend one copy, then reorder.
    let v = _mm256_srai_epi32::<16>(_mm256_blend_epi32::<0b1010_1010>(t[0], t[1]));
    _mm256_permutevar8x32_epi32(v, _mm256_setr_epi32(0, 4, 2, 6, 1, 5, 3, 7))
}

/// Where each cell's height lies on the level grid.
struct CellLevels {
    /// The level pair (0..LEVELS - 1) and its half: `2 * pair + (fraction >= 0.5)`.
    half_level: [u8; TEMPLATE_CELLS],
    /// The fraction from the lower level to the upper, Q15.
    frac: [i16; TEMPLATE_CELLS],
    known: [bool; TEMPLATE_CELLS],
}

/// Scaled height to level: `h * LEVEL_A + LEVEL_B` is `(h / HEIGHT_SCALE - LEVEL_MIN) / LEVEL_STEP`.
const LEVEL_A: f32 = (1.0 / (HEIGHT_SCALE as f64 * LEVEL_STEP)) as f32;
const LEVEL_B: f32 = (-LEVEL_MIN / LEVEL_STEP) as f32;
const LEVEL_TOP: f32 = (LEVELS - 1) as f32;

/// One cell's half level, fraction (Q15) and whether it is known, from its scaled height
/// and known mask (the reference of [`prepare_avx2`]).
#[inline(always)]
fn level_at(h: f32, known: f32) -> (u8, i16, bool) {
    // Comparisons, not clamp or f32::max: no NaN handling (features are finite).
    let x = h * LEVEL_A + LEVEL_B;
    let x = if x < 0.0 { 0.0 } else if x > LEVEL_TOP { LEVEL_TOP } else { x };
    let j = (x as i32).min(LEVELS as i32 - 2);
    let f = x - j as f32;
    ((2 * j + (f >= 0.5) as i32) as u8, ((f * 32768.0) as i32).min(i16::MAX as i32) as i16, known > 0.0)
}

/// One cell's height in fixed point, [`FIXED_NONE`] where unknown.
#[inline(always)]
fn fixed_at(h: f32, known: f32) -> i16 {
    if known > 0.0 {
        fixed(h)
    } else {
        FIXED_NONE
    }
}

/// The per-template preparation: the known heights in fixed point by template column
/// (`column * COLUMN_STRIDE + row`, [`FIXED_NONE`] for unknown cells and below the last
/// row), and where each cell's height lies on the level grid.
#[inline(always)]
fn prepare(features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], avx2: bool) -> ([i16; TEMPLATE_SIZE * COLUMN_STRIDE], CellLevels) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller has detected AVX2.
        return unsafe { prepare_avx2(features) };
    }
    let _ = avx2;
    let (heights, known) = features.split_at(TEMPLATE_CELLS);
    let mut at = CellLevels { half_level: [0; TEMPLATE_CELLS], frac: [0; TEMPLATE_CELLS], known: [false; TEMPLATE_CELLS] };
    let mut q = [FIXED_NONE; TEMPLATE_CELLS];
    for c in 0..TEMPLATE_CELLS {
        (at.half_level[c], at.frac[c], at.known[c]) = level_at(heights[c], known[c]);
        q[c] = fixed_at(heights[c], known[c]);
    }
    (by_column(&q), at)
}

/// Heights in template order to [`prepare`]'s column order.
#[inline(always)]
fn by_column(q: &[i16; TEMPLATE_CELLS]) -> [i16; TEMPLATE_SIZE * COLUMN_STRIDE] {
    let mut g = [FIXED_NONE; TEMPLATE_SIZE * COLUMN_STRIDE];
    for (col, g) in g.chunks_exact_mut(COLUMN_STRIDE).enumerate() {
        for (row, v) in g.iter_mut().take(TEMPLATE_SIZE).enumerate() {
            *v = q[row * TEMPLATE_SIZE + col];
        }
    }
    g
}

/// [`prepare`] 8 cells at a time (the scalar conversions saturate, one instruction each
/// here, with the same results for the finite, clamped features).
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn prepare_avx2(features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS]) -> ([i16; TEMPLATE_SIZE * COLUMN_STRIDE], CellLevels) {
    use std::arch::x86_64::*;
    let (heights, known) = features.split_at(TEMPLATE_CELLS);
    let mut at = CellLevels { half_level: [0; TEMPLATE_CELLS], frac: [0; TEMPLATE_CELLS], known: [false; TEMPLATE_CELLS] };
    let mut q = [FIXED_NONE; TEMPLATE_CELLS];
    let zero = _mm256_setzero_ps();
    let whole = TEMPLATE_CELLS / 8 * 8;
    for c in (0..whole).step_by(8) {
        let (h, k) = (_mm256_loadu_ps(heights.as_ptr().add(c)), _mm256_loadu_ps(known.as_ptr().add(c)));
        // As `level_at`: the max and min give its comparisons' results on finite values.
        let x = _mm256_min_ps(_mm256_max_ps(_mm256_add_ps(_mm256_mul_ps(h, _mm256_set1_ps(LEVEL_A)), _mm256_set1_ps(LEVEL_B)), zero), _mm256_set1_ps(LEVEL_TOP));
        let j = _mm256_min_epi32(_mm256_cvttps_epi32(x), _mm256_set1_epi32(LEVELS as i32 - 2));
        let f = _mm256_sub_ps(x, _mm256_cvtepi32_ps(j));
        let upper = _mm256_and_si256(_mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(f, _mm256_set1_ps(0.5))), _mm256_set1_epi32(1));
        let half = _mm256_add_epi32(_mm256_add_epi32(j, j), upper);
        let frac = _mm256_min_epi32(_mm256_cvttps_epi32(_mm256_mul_ps(f, _mm256_set1_ps(32768.0))), _mm256_set1_epi32(i16::MAX as i32));
        // As `fixed`: half away from zero, then truncation (|heights| <= 10 scaled fit 16 bits).
        let xf = _mm256_mul_ps(h, _mm256_set1_ps(FIXED));
        let away = _mm256_blendv_ps(_mm256_set1_ps(-0.5), _mm256_set1_ps(0.5), _mm256_cmp_ps::<_CMP_GE_OQ>(xf, zero));
        let fx = _mm256_cvttps_epi32(_mm256_add_ps(xf, away));
        let is_known = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GT_OQ>(k, zero));
        let fx = _mm256_blendv_epi8(_mm256_set1_epi32(FIXED_NONE as i32), fx, is_known);
        // Narrowed 8 at a time: a signed pack saturates as the scalar clamp (and the level,
        // fraction and known flag are in range), a 64-bit permute puts the lanes in order.
        let narrow16 = |v: __m256i| _mm256_castsi256_si128(_mm256_permute4x64_epi64::<0b1000>(_mm256_packs_epi32(v, v)));
        let narrow8 = |v: __m256i| {
            let w = narrow16(v);
            _mm_packus_epi16(w, w)
        };
        _mm_storeu_si128(q.as_mut_ptr().add(c) as *mut __m128i, narrow16(fx));
        _mm_storeu_si128(at.frac.as_mut_ptr().add(c) as *mut __m128i, narrow16(frac));
        _mm_storel_epi64(at.half_level.as_mut_ptr().add(c) as *mut __m128i, narrow8(half));
        // bool is one byte, 0 or 1.
        _mm_storel_epi64(at.known.as_mut_ptr().add(c) as *mut __m128i, narrow8(_mm256_and_si256(is_known, _mm256_set1_epi32(1))));
    }
    for c in whole..TEMPLATE_CELLS {
        (at.half_level[c], at.frac[c], at.known[c]) = level_at(heights[c], known[c]);
        q[c] = fixed_at(heights[c], known[c]);
    }
    (by_column(&q), at)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::{canonical_cell, input_features};
    use crate::heuristics::{tests::heuristic, tests::heuristic_judging, Criterion};
    use crate::template::Template;

    /// Bars, blocks and a trench of several heights in front of and beside the centre, every leg.
    fn terrains() -> Vec<Template> {
        let mut out = Vec::new();
        for leg in Leg::ALL {
            for (k, h) in [0.04f32, 0.09, 0.14, 0.22, -0.2].into_iter().enumerate() {
                let mut t = Template::flat(leg);
                for c in Cell::all() {
                    let (f, l) = c.offset();
                    let bar = (f - 2 + k as i32 % 3).abs() <= 1;
                    let block = l >= 3 && f <= -1;
                    if bar || block {
                        t.heights[c.row][c.col] = if block { h * 0.7 } else { h };
                    }
                }
                out.push(t);
            }
        }
        out
    }

    #[test]
    fn positive_clearance_is_the_heuristics_collision() {
        for swing in JudgedSwing::ALL {
            clearance_agrees_with_the_heuristics(&heuristic_judging(swing));
        }
    }

    fn clearance_agrees_with_the_heuristics(heur: &Heuristic) {
        let table = ClearanceTable::new(heur);
        assert_eq!(table.judged_swing(), heur.params().swing);
        let (mut cells, mut wrong) = (0, 0);
        for t in terrains() {
            let e = heur.evaluate(&t);
            let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
            input_features(&t, &mut f);
            let mut planes = [0.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
            table.planes(LegKind::of(t.leg), &f, &mut planes);
            for cell in Cell::all() {
                let canon = canonical_cell(t.leg, cell).index();
                // Reachability: every cell (the bounds are bisected to 0.1 mm).
                cells += 1;
                wrong += ((planes[2 * TEMPLATE_CELLS + canon] > 0.0) != e.rejects(cell, Criterion::Reachability)) as usize;
                cells += 1;
                wrong += ((planes[3 * TEMPLATE_CELLS + canon] > 0.0) != e.rejects(cell, Criterion::Roughness)) as usize;
                // The collisions: where the heuristics check them.
                if e.rejects(cell, Criterion::Reachability) {
                    continue;
                }
                for (plane, criterion) in [(0, Criterion::FrontalCollision), (1, Criterion::ShinCollision)] {
                    cells += 1;
                    wrong += ((planes[plane * TEMPLATE_CELLS + canon] > 0.0) != e.rejects(cell, criterion)) as usize;
                }
            }
        }
        // Heights between the table's levels are interpolated: a few cells at the edge may differ.
        assert!(wrong * 500 <= cells, "{:?}: {wrong} of {cells} verdicts differ", heur.params().swing);
    }

    #[test]
    fn every_vector_path_is_the_portable_one() {
        let table = ClearanceTable::new(&heuristic());
        for t in terrains() {
            let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
            input_features(&t, &mut f);
            let kind = LegKind::of(t.leg);
            let mut want = [1.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
            table.planes_portable(kind, &f, &mut want);
            let mut got = [0.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
            table.planes(kind, &f, &mut got);
            assert_eq!(got, want);
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    let mut got = [0.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
                    // SAFETY: the CPU has AVX2 (checked above).
                    unsafe { table.planes_avx2(kind, &f, &mut got) };
                    assert_eq!(got, want, "avx2");
                }
            }
        }
    }

    #[test]
    fn the_planes_cell_by_cell_are_the_planes() {
        let table = ClearanceTable::new(&heuristic());
        for t in terrains() {
            let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
            input_features(&t, &mut f);
            let kind = LegKind::of(t.leg);
            let mut want = [0.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
            table.planes(kind, &f, &mut want);
            let cells = CellPlanes::new(&table, kind, &f);
            for c in 0..TEMPLATE_CELLS {
                let got = cells.at(c);
                for p in 0..CLEARANCE_PLANES {
                    assert_eq!(got[p].to_bits(), want[p * TEMPLATE_CELLS + c].to_bits(), "plane {p} cell {c}");
                }
            }
            for first in (0..TEMPLATE_CELLS).step_by(5) {
                let ids: [usize; 8] = std::array::from_fn(|k| (first + 3 * k) % TEMPLATE_CELLS);
                assert_eq!(cells.at8(&ids), ids.map(|c| cells.at(c)), "cells {ids:?}");
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_vector_preparation_is_the_scalar_one() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        // Heights on and between levels and half levels, at the clip and beyond the grid, -0.0, unknown cells.
        let mut f = [0.0f32; INPUT_CHANNELS * TEMPLATE_CELLS];
        for c in 0..TEMPLATE_CELLS {
            let level = LEVEL_MIN as f32 + LEVEL_STEP as f32 * (c % 70) as f32 * 0.25;
            f[c] = match c % 9 {
                0 => -10.0,
                1 => 10.0,
                2 => -0.0,
                3 => 0.00049 * (c as f32 - 112.0),
                _ => level * HEIGHT_SCALE + (c % 4) as f32 * 1e-4,
            };
            f[TEMPLATE_CELLS + c] = if c % 11 == 5 { 0.0 } else { 1.0 };
        }
        let (g, at) = prepare(&f, false);
        // SAFETY: the CPU has AVX2 (checked above).
        let (gv, atv) = unsafe { prepare_avx2(&f) };
        assert_eq!(g, gv);
        assert_eq!(at.half_level, atv.half_level);
        assert_eq!(at.frac, atv.frac);
        assert_eq!(at.known, atv.known);
    }

    #[test]
    fn the_fixed_point_planes_are_the_f64_maxima() {
        // The definition, in f64 from the blocks: max over entries of height - contact height.
        let table = ClearanceTable::new(&heuristic());
        for t in terrains() {
            let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
            input_features(&t, &mut f);
            let kind = LegKind::of(t.leg);
            let mut got = [0.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
            table.planes(kind, &f, &mut got);
            let (_, at) = prepare(&f, false);
            for o in 0..STENCIL_PLANES * TEMPLATE_CELLS {
                let c = o % TEMPLATE_CELLS;
                let (blocks, q) = table.stencil(kind, o / TEMPLATE_CELLS, c, &at);
                let mut worst = -CLEARANCE_CLIP as f64;
                for b in blocks {
                    for (l, cell) in b.cells().into_iter().enumerate() {
                        let Some(cell) = cell.filter(|&cell| f[TEMPLATE_CELLS + cell] > 0.0 && b.base[l] != FIXED_ABSENT) else { continue };
                        let contact = (b.base[l] as f64 + b.slope[l] as f64 * q as f64 / 32768.0) / FIXED as f64;
                        worst = worst.max(f[cell] as f64 - contact);
                    }
                }
                let want = if at.known[c] { worst.min(CLEARANCE_CLIP as f64) } else { 0.0 };
                // Heights and rounding to 0.1 mm (1e-3 scaled): a few units at most.
                assert!((got[o] as f64 - want).abs() <= 2.5e-3, "{o}: {} vs {want}", got[o]);
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_transposing_reduction_gives_each_vectors_maximum() {
        use std::arch::x86_64::*;
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        for k in 0..20i32 {
            let x: [[i16; 16]; 8] = std::array::from_fn(|i| std::array::from_fn(|j| ((((i * 16 + j) as i32 * 7919 + k * 104_729) % 65_536) - 32_768) as i16));
            let mut got = [0i32; 8];
            // SAFETY: the CPU has AVX2 (checked above).
            unsafe {
                let v: [__m256i; 8] = std::array::from_fn(|i| _mm256_loadu_si256(x[i].as_ptr() as *const __m256i));
                _mm256_storeu_si256(got.as_mut_ptr() as *mut __m256i, hmax8_epi16(&v));
            }
            for i in 0..8 {
                assert_eq!(got[i], *x[i].iter().max().unwrap() as i32, "vector {i}");
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_horizontal_maximum_is_the_largest_lane() {
        use std::arch::x86_64::*;
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        for k in 0..40i32 {
            let x: [i16; 16] = std::array::from_fn(|j| (((j as i32 * 7919 + k * 104_729) % 65_536) - 32_768) as i16);
            // SAFETY: the CPU has AVX2 (checked above).
            let got = unsafe { hmax_epi16(_mm256_loadu_si256(x.as_ptr() as *const __m256i)) };
            assert_eq!(got, *x.iter().max().unwrap(), "{x:?}");
        }
    }

    #[test]
    fn unknown_cells_read_zero_and_nothing_collides_on_flat_ground() {
        let table = ClearanceTable::new(&heuristic());
        let mut t = Template::flat(Leg::RH);
        t.heights[3][4] = f32::NAN;
        let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
        input_features(&t, &mut f);
        let mut planes = [1.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
        table.planes(LegKind::Hind, &f, &mut planes);
        let unknown = canonical_cell(Leg::RH, Cell::new(3, 4).unwrap()).index();
        for (i, &v) in planes.iter().enumerate() {
            if i % TEMPLATE_CELLS == unknown {
                assert_eq!(v, 0.0);
            } else {
                assert!((-CLEARANCE_CLIP..0.0).contains(&v), "{i}: {v}");
            }
        }
        assert!(table.mean_columns() > 1.0);
    }
}
