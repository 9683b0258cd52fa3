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
//! nominal motion the heuristics assume (`vfa::nominal`); a cell's stencil is the linear
//! interpolation between the two levels around its height. The planes hold that max, so
//! a positive value is a collision (up to the interpolation).
//!
//! Built once (allocates; about 0.3 s and 20 MB); [`ClearanceTable::planes`] allocates
//! nothing and cannot panic.

use super::cnn::{LegKind, HEIGHT_SCALE, INPUT_CHANNELS};
use super::heuristics::Heuristic;
use super::template::{contact_heights, Cell, Leg, TEMPLATE_CELLS};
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
/// The column index of padding entries: beyond the template, where the heights read -inf.
const PAD_COLUMN: u8 = 255;
/// The stencil value of a column the sphere cannot reach at a level (scaled units).
const OUT_OF_REACH: f32 = 1.0e4;

/// One cell's stencil for one plane between two neighbouring levels: its entries in
/// [`ClearanceTable::column`], [`ClearanceTable::base`] and [`ClearanceTable::slope`].
#[derive(Clone, Copy, Debug, Default)]
struct Bin {
    first: u32,
    len: u32,
}

/// The stencils of both leg kinds (left-leg frame, as the CNN sees every template).
#[derive(Clone, Debug)]
pub struct ClearanceTable {
    /// [kind][plane][cell][level pair]
    bins: Vec<Bin>,
    /// Per entry, the column's cell index (0..225; [`PAD_COLUMN`] for padding): a byte, as
    /// the lookups are memory-bound.
    column: Vec<u8>,
    /// Per entry and half of the level pair (the cell's height nearer the lower level, or
    /// the upper), the column's contact height (scaled) as `base + slope * fraction`: the
    /// linear interpolation between the two levels, or, where the sphere cannot reach the
    /// column at one of them, the nearer level's value ([`OUT_OF_REACH`] or the other's).
    base: [Vec<f32>; 2],
    slope: [Vec<f32>; 2],
    /// [kind][cell]: where reachability changes along the cell's height.
    reach: Vec<ReachBounds>,
    /// The roughness criterion's limits on the mean and the spread of the differences to
    /// the neighbours (scaled).
    rough_mean: f32,
    rough_std: f32,
}

/// The heights (scaled, ascending) where a cell's reachability changes, and whether it is
/// reachable below the first.
#[derive(Clone, Copy, Debug)]
struct ReachBounds {
    /// Ascending, +inf after the last.
    bounds: [f32; MAX_BOUNDS],
    reachable_below: bool,
}

impl ReachBounds {
    /// Signed distance (scaled) from `h` to the nearest change: positive where unreachable.
    fn margin(&self, h: f32) -> f32 {
        // Unused bounds are +inf: never at or below h, never the nearest. Branch-free, so it vectorises.
        let (mut above, mut d) = (0u32, CLEARANCE_CLIP);
        for &b in &self.bounds {
            above += (b <= h) as u32;
            let e = (b - h).abs();
            d = if e < d { e } else { d };
        }
        let reachable = self.reachable_below ^ (above & 1 == 1);
        if reachable {
            -d
        } else {
            d
        }
    }
}

/// Per level, per column: the contact height (m) at one cell for one plane, infinite out of reach.
type Levels = Vec<[f64; TEMPLATE_CELLS]>;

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
        // The swing starts one stride behind for every leg: the frontal stencils are the kinds' common ones.
        let frontal: Vec<Levels> = Cell::all().map(|c| contact(c, Leg::LF, 0).0).collect();
        let mut t = ClearanceTable { bins: Vec::new(), column: Vec::new(), base: [Vec::new(), Vec::new()], slope: [Vec::new(), Vec::new()], reach: Vec::new(), rough_mean: (p.roughness_mean_max * HEIGHT_SCALE as f64) as f32, rough_std: (p.roughness_std_max * HEIGHT_SCALE as f64) as f32 };
        let scaled = |v: f64| if v.is_finite() { (v * HEIGHT_SCALE as f64) as f32 } else { OUT_OF_REACH };
        for leg in [Leg::LF, Leg::LH] {
            for plane in 0..STENCIL_PLANES {
                for cell in Cell::all() {
                    let own;
                    let levels = if plane == 0 {
                        &frontal[cell.index()]
                    } else {
                        let (shin, reached) = contact(cell, leg, plane);
                        let mut r = ReachBounds { bounds: [f32::INFINITY; MAX_BOUNDS], reachable_below: reached[0] };
                        for (k, j) in (0..LEVELS - 1).filter(|&j| reached[j] != reached[j + 1]).take(MAX_BOUNDS).enumerate() {
                            r.bounds[k] = bound(cell, leg, j);
                        }
                        t.reach.push(r);
                        own = shin;
                        &own
                    };
                    for pair in levels.windows(2) {
                        let first = t.column.len() as u32;
                        for b in (0..TEMPLATE_CELLS).filter(|&b| pair[0][b].is_finite() || pair[1][b].is_finite()) {
                            let (lo, hi) = (scaled(pair[0][b]), scaled(pair[1][b]));
                            t.push(b as u8, lo, hi);
                        }
                        // Whole blocks of 16 for the vector path: padding reads the -inf beyond the template.
                        while (t.column.len() - first as usize) % 16 != 0 {
                            t.push(PAD_COLUMN, 0.0, 0.0);
                        }
                        t.bins.push(Bin { first, len: t.column.len() as u32 - first });
                    }
                }
            }
        }
        t
    }

    /// Multiply-accumulates of [`Self::planes`] per template: two per stencil entry of
    /// every cell (padding included).
    pub fn macs(&self) -> usize {
        (2.0 * self.mean_columns() * (STENCIL_PLANES * TEMPLATE_CELLS) as f64).round() as usize
    }

    /// One stencil entry from the contact heights at the two levels (see [`Self::base`]).
    fn push(&mut self, column: u8, lo: f32, hi: f32) {
        let [(b0, s0), (b1, s1)] = match (lo >= OUT_OF_REACH, hi >= OUT_OF_REACH) {
            (false, false) => [(lo, hi - lo), (lo, hi - lo)],
            _ => [(lo, 0.0), (hi, 0.0)],
        };
        self.column.push(column);
        self.base[0].push(b0);
        self.slope[0].push(s0);
        self.base[1].push(b1);
        self.slope[1].push(s1);
    }

    /// Columns per stencil (cell, plane and level pair), on average, padding included: the
    /// work of [`Self::planes`] per cell and plane.
    pub fn mean_columns(&self) -> f64 {
        self.column.len() as f64 / self.bins.len().max(1) as f64
    }

    /// The clearance planes of a template from its network input (left-leg frame; see
    /// `cnn::input_features`): `out[plane * 225 + cell]`, scaled heights clipped to
    /// +- [`CLEARANCE_CLIP`]; 0 where the cell is unknown.
    pub fn planes(&self, kind: LegKind, features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], out: &mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F.
            return unsafe { self.planes_avx512(kind, features, out) };
        }
        self.planes_portable(kind, features, out)
    }

    /// [`Self::planes`] without SIMD (the reference of the vector path).
    pub fn planes_portable(&self, kind: LegKind, features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], out: &mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]) {
        let (g, at) = (padded_heights(features), level_of(features));
        self.reach_plane(kind, features, &at, out);
        for plane in 0..STENCIL_PLANES {
            for c in 0..TEMPLATE_CELLS {
                let (e, half, f) = self.entries(kind, plane, c, &at);
                let mut worst = -CLEARANCE_CLIP;
                for ((&b, &base), &slope) in self.column[e.clone()].iter().zip(&self.base[half][e.clone()]).zip(&self.slope[half][e]) {
                    // Not fused: the vector path computes the same, bit for bit.
                    let v = g[b as usize] - (slope * f + base);
                    worst = if v > worst { v } else { worst };
                }
                out[plane * TEMPLATE_CELLS + c] = if at.known[c] { worst.min(CLEARANCE_CLIP) } else { 0.0 };
            }
        }
    }

    /// # Safety
    /// The CPU has AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn planes_avx512(&self, kind: LegKind, features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], out: &mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]) {
        use std::arch::x86_64::*;
        let (g, at) = (padded_heights(features), level_of(features));
        // The 256 heights in 16 registers: a lookup by permutes (gathers are far slower on
        // CPUs with the gather data sampling mitigation).
        let regs: [__m512; 16] = std::array::from_fn(|r| _mm512_loadu_ps(g.as_ptr().add(16 * r)));
        self.reach_plane(kind, features, &at, out);
        for plane in 0..STENCIL_PLANES {
            // 16 cells at a time: each cell's maximum stays a vector until one transposing
            // reduction gives the 16 maxima together.
            for first in (0..TEMPLATE_CELLS).step_by(16) {
                let mut acc = [_mm512_set1_ps(-CLEARANCE_CLIP); 16];
                for (lane, a) in acc.iter_mut().enumerate().take(TEMPLATE_CELLS - first) {
                    let (e, half, f) = self.entries(kind, plane, first + lane, &at);
                    let fv = _mm512_set1_ps(f);
                    // SAFETY: `entries` keeps the range within the entry arrays (all of one
                    // length), whose stencils are whole blocks of 16 (`new` pads them).
                    let (cols, base, slope) = (self.column.as_ptr().add(e.start), self.base[half].as_ptr().add(e.start), self.slope[half].as_ptr().add(e.start));
                    for k in (0..e.len()).step_by(16) {
                        let h = lookup256(&regs, _mm512_cvtepu8_epi32(_mm_loadu_si128(cols.add(k) as *const __m128i)));
                        let t = _mm512_add_ps(_mm512_mul_ps(_mm512_loadu_ps(slope.add(k)), fv), _mm512_loadu_ps(base.add(k)));
                        *a = _mm512_max_ps(*a, _mm512_sub_ps(h, t));
                    }
                }
                let m = _mm512_min_ps(hmax16(&acc), _mm512_set1_ps(CLEARANCE_CLIP));
                let mut v = [0.0f32; 16];
                _mm512_storeu_ps(v.as_mut_ptr(), m);
                let dst = &mut out[plane * TEMPLATE_CELLS + first..(plane + 1) * TEMPLATE_CELLS];
                for (lane, d) in dst.iter_mut().take(16).enumerate() {
                    *d = if at.known[first + lane] { v[lane] } else { 0.0 };
                }
            }
        }
    }

    /// The reach margin plane (the last): how far each cell's height lies from where the
    /// heuristics' reachability changes, positive where it fails; 0 where unknown.
    fn reach_plane(&self, kind: LegKind, features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], at: &CellLevels, out: &mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]) {
        let (reach, rough) = out[STENCIL_PLANES * TEMPLATE_CELLS..].split_at_mut(TEMPLATE_CELLS);
        for (c, d) in reach.iter_mut().enumerate() {
            let r = self.reach.get(kind as usize * TEMPLATE_CELLS + c);
            *d = match r {
                Some(r) if at.known[c] => r.margin(features[c]).clamp(-CLEARANCE_CLIP, CLEARANCE_CLIP),
                _ => 0.0,
            };
        }
        // The roughness excess: the larger of |mean| and spread over their limits (positive: rough).
        let (mean, std) = features[2 * TEMPLATE_CELLS..].split_at(TEMPLATE_CELLS);
        for (c, d) in rough.iter_mut().take(TEMPLATE_CELLS).enumerate() {
            let e = (mean[c].abs() - self.rough_mean).max(std[c] - self.rough_std);
            *d = if at.known[c] { e.clamp(-CLEARANCE_CLIP, CLEARANCE_CLIP) } else { 0.0 };
        }
    }

    /// The stencil entries of one cell and plane at its height (a whole number of blocks of
    /// 16, within the entry arrays), the half of the level pair and the fraction.
    #[inline(always)]
    fn entries(&self, kind: LegKind, plane: usize, c: usize, at: &CellLevels) -> (std::ops::Range<usize>, usize, f32) {
        let i = ((kind as usize * STENCIL_PLANES + plane) * TEMPLATE_CELLS + c) * (LEVELS - 1) + at.bin[c] as usize;
        let e = self.bins.get(i).map_or(0..0, |b| b.first as usize..(b.first + b.len) as usize);
        let f = at.frac[c];
        (if e.end <= self.column.len() && e.len() % 16 == 0 { e } else { 0..0 }, (f >= 0.5) as usize, f)
    }
}

/// Where each cell's height lies on the level grid.
struct CellLevels {
    /// The lower level (0..LEVELS - 1) and the fraction to the next.
    bin: [u8; TEMPLATE_CELLS],
    frac: [f32; TEMPLATE_CELLS],
    known: [bool; TEMPLATE_CELLS],
}

fn level_of(features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS]) -> CellLevels {
    let (heights, known) = features.split_at(TEMPLATE_CELLS);
    let mut out = CellLevels { bin: [0; TEMPLATE_CELLS], frac: [0.0; TEMPLATE_CELLS], known: [false; TEMPLATE_CELLS] };
    // Scaled height to level: (h / HEIGHT_SCALE - LEVEL_MIN) / LEVEL_STEP.
    let (a, b) = ((1.0 / (HEIGHT_SCALE as f64 * LEVEL_STEP)) as f32, (-LEVEL_MIN / LEVEL_STEP) as f32);
    let top = (LEVELS - 1) as f32;
    for c in 0..TEMPLATE_CELLS {
        // Comparisons, not clamp or f32::max: no NaN handling (features are finite), so the loop vectorises.
        let x = heights[c] * a + b;
        let x = if x < 0.0 { 0.0 } else if x > top { top } else { x };
        let j = (x as usize).min(LEVELS - 2);
        out.bin[c] = j as u8;
        out.frac[c] = x - j as f32;
        out.known[c] = known[c] > 0.0;
    }
    out
}

/// `table[idx & 255]` per lane from 256 values in 16 registers: 8 two-register permutes
/// on the low 5 bits, then blends on bits 5, 6 and 7.
///
/// # Safety
/// The CPU has AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn lookup256(table: &[std::arch::x86_64::__m512; 16], idx: std::arch::x86_64::__m512i) -> std::arch::x86_64::__m512 {
    use std::arch::x86_64::*;
    let p: [__m512; 8] = std::array::from_fn(|k| _mm512_permutex2var_ps(table[2 * k], idx, table[2 * k + 1]));
    let bit = |b: i32| _mm512_test_epi32_mask(idx, _mm512_set1_epi32(b));
    let (b5, b6, b7) = (bit(32), bit(64), bit(128));
    let q: [__m512; 4] = std::array::from_fn(|k| _mm512_mask_blend_ps(b5, p[2 * k], p[2 * k + 1]));
    let s = [_mm512_mask_blend_ps(b6, q[0], q[1]), _mm512_mask_blend_ps(b6, q[2], q[3])];
    _mm512_mask_blend_ps(b7, s[0], s[1])
}

/// The 16 horizontal maxima of 16 vectors (lane i: the largest of `v[i]`), by a
/// butterfly of shuffles: 15 maxima in all instead of 4 per vector.
///
/// # Safety
/// The CPU has AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn hmax16(v: &[std::arch::x86_64::__m512; 16]) -> std::arch::x86_64::__m512 {
    use std::arch::x86_64::*;
    // Halves: vector k holds 8 partial maxima of v[2k], then 8 of v[2k + 1].
    let m: [__m512; 8] = std::array::from_fn(|k| _mm512_max_ps(_mm512_shuffle_f32x4::<0x44>(v[2 * k], v[2 * k + 1]), _mm512_shuffle_f32x4::<0xEE>(v[2 * k], v[2 * k + 1])));
    // Quarters: 128-bit lane j of vector k holds 4 partial maxima of v[4k + j].
    let n: [__m512; 4] = std::array::from_fn(|k| _mm512_max_ps(_mm512_shuffle_f32x4::<0x88>(m[2 * k], m[2 * k + 1]), _mm512_shuffle_f32x4::<0xDD>(m[2 * k], m[2 * k + 1])));
    // Pairs: lane j of vector k holds 2 of v[8k + j], then 2 of v[8k + 4 + j].
    let p: [__m512; 2] = std::array::from_fn(|k| {
        let (a, b) = (_mm512_castps_pd(n[2 * k]), _mm512_castps_pd(n[2 * k + 1]));
        _mm512_max_ps(_mm512_castpd_ps(_mm512_unpacklo_pd(a, b)), _mm512_castpd_ps(_mm512_unpackhi_pd(a, b)))
    });
    // Element e of 128-bit lane j: the maximum of v[j + 4e]; then back into order.
    let r = _mm512_max_ps(_mm512_shuffle_ps::<0x88>(p[0], p[1]), _mm512_shuffle_ps::<0xDD>(p[0], p[1]));
    _mm512_permutexvar_ps(_mm512_setr_epi32(0, 4, 8, 12, 1, 5, 9, 13, 2, 6, 10, 14, 3, 7, 11, 15), r)
}

/// The known heights (scaled) of the network input, -inf for unknown cells and for the
/// padding up to 256 (any byte index reads inside).
fn padded_heights(features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS]) -> [f32; 256] {
    let mut g = [f32::NEG_INFINITY; 256];
    let (heights, known) = features.split_at(TEMPLATE_CELLS);
    for ((g, &h), &k) in g.iter_mut().zip(heights).zip(known) {
        if k > 0.0 {
            *g = h;
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vfa::cnn::{canonical_cell, input_features};
    use crate::vfa::heuristics::tests::heuristic;
    use crate::vfa::{Criterion, Template};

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
        let heur = heuristic();
        let table = ClearanceTable::new(&heur);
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
        assert!(wrong * 500 <= cells, "{wrong} of {cells} verdicts differ");
    }

    #[test]
    fn the_vector_path_is_the_portable_one() {
        let table = ClearanceTable::new(&heuristic());
        for t in terrains() {
            let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
            input_features(&t, &mut f);
            let (mut a, mut b) = ([0.0; CLEARANCE_PLANES * TEMPLATE_CELLS], [1.0; CLEARANCE_PLANES * TEMPLATE_CELLS]);
            table.planes(LegKind::of(t.leg), &f, &mut a);
            table.planes_portable(LegKind::of(t.leg), &f, &mut b);
            assert_eq!(a, b);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_transposing_reduction_gives_each_vectors_maximum() {
        use std::arch::x86_64::*;
        if !std::arch::is_x86_feature_detected!("avx512f") {
            return;
        }
        let x: [[f32; 16]; 16] = std::array::from_fn(|i| std::array::from_fn(|j| ((i * 7 + j * 13) % 29) as f32 - 0.5 * i as f32));
        let mut got = [0.0f32; 16];
        // SAFETY: the CPU has AVX-512F (checked above).
        unsafe {
            let v: [__m512; 16] = std::array::from_fn(|i| _mm512_loadu_ps(x[i].as_ptr()));
            _mm512_storeu_ps(got.as_mut_ptr(), hmax16(&v));
        }
        for i in 0..16 {
            assert_eq!(got[i], x[i].iter().copied().fold(f32::NEG_INFINITY, f32::max), "vector {i}");
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_register_lookup_reads_the_table() {
        use std::arch::x86_64::*;
        if !std::arch::is_x86_feature_detected!("avx512f") {
            return;
        }
        let table: [f32; 256] = std::array::from_fn(|i| i as f32 * 0.5 - 3.0);
        for start in (0..256).step_by(7) {
            let idx: [i32; 16] = std::array::from_fn(|l| ((start + l * 37) % 256) as i32);
            let mut got = [0.0f32; 16];
            // SAFETY: the CPU has AVX-512F (checked above).
            unsafe {
                let regs: [__m512; 16] = std::array::from_fn(|r| _mm512_loadu_ps(table.as_ptr().add(16 * r)));
                _mm512_storeu_ps(got.as_mut_ptr(), lookup256(&regs, _mm512_loadu_si512(idx.as_ptr() as *const __m512i)));
            }
            for l in 0..16 {
                assert_eq!(got[l], table[idx[l] as usize]);
            }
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
