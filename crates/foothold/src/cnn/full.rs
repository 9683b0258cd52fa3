//! The pass over all 225 cells: every layer on every cell, the head's "passes" logits,
//! the margin's min-pooling. The cell-by-cell choice is tested against it, and it answers
//! where that choice does not apply.
//!
//! Planes are 15 rows of 16 lanes (the 16th never written, so zero): a row is one zmm
//! register or two ymm ones.

use super::weights::{Layer, Weights, CRITERIA, MAX_CHANNELS};
use crate::clearance::{ClearanceTable, CLEARANCE_PLANES};
use crate::features::{input_features, LegKind, INPUT_CHANNELS};
use crate::template::{Template, TEMPLATE_CELLS, TEMPLATE_SIZE};

const N: usize = TEMPLATE_SIZE;
/// Lanes per row: a template row (15) plus one unused lane.
const LANES: usize = 16;
const PLANE: usize = N * LANES;

/// Scores are logits clamped to +- this: the choice only asks which side of the
/// threshold a cell is, and far from it f32 rounding of large activations is all that differs.
pub const SCORE_LIMIT: f32 = 16.0;

/// Largest safety margin, cells.
pub const MAX_MARGIN: usize = 5;

/// The offsets within `cells` of a cell, as the heuristics count them.
pub fn margin_disk(cells: f32) -> Vec<(i32, i32)> {
    crate::heuristics::margin_disk(cells as f64)
}

/// Per-instance buffers of the full pass (fixed size, any network fits).
#[derive(Clone)]
pub struct CnnScratch {
    a: Box<[f32; MAX_CHANNELS * PLANE]>,
    b: Box<[f32; MAX_CHANNELS * PLANE]>,
}

impl Default for CnnScratch {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for CnnScratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("CnnScratch")
    }
}

impl CnnScratch {
    /// Allocates once (about 60 kB); the 16th lane of every row stays zero for its whole life.
    pub fn new() -> Self {
        let zeros = || -> Box<[f32; MAX_CHANNELS * PLANE]> {
            vec![0.0f32; MAX_CHANNELS * PLANE].into_boxed_slice().try_into().unwrap_or_else(|_| unreachable!())
        };
        Self { a: zeros(), b: zeros() }
    }
}

/// One layer regrouped for the kernels.
#[derive(Clone, Debug)]
struct Blocked {
    cin: usize,
    cout: usize,
    /// [cout / BLOCK][cin][BLOCK] for [`conv`] and [`conv_avx2`] (see [`blocked`]).
    narrow: Vec<f32>,
    bias: Vec<f32>,
}

/// A network's weights laid out for the full pass.
#[derive(Clone, Debug)]
pub(super) struct FullPass {
    layers: Vec<Blocked>,
    /// [kind][c0][225]
    bias_map: Vec<f32>,
    clearance: bool,
    criteria: bool,
}

/// Output channels computed together: each input load feeds this many accumulators.
const BLOCK: usize = 4;

/// The weights of a layer regrouped: [cout / block][cin][block], the output channels
/// padded with zeros to a multiple of the block.
fn blocked(l: &Layer, block: usize) -> Vec<f32> {
    let mut out = vec![0.0; l.cout.div_ceil(block) * l.cin * block];
    for co in 0..l.cout {
        for ci in 0..l.cin {
            out[((co / block) * l.cin + ci) * block + co % block] = l.weight[co * l.cin + ci];
        }
    }
    out
}

impl FullPass {
    pub(super) fn new(w: &Weights, clearance: bool, criteria: bool) -> FullPass {
        let layers = w
            .layers
            .iter()
            .map(|l| Blocked { cin: l.cin, cout: l.cout, narrow: blocked(l, BLOCK), bias: l.bias.clone() })
            .collect();
        FullPass { layers, bias_map: w.bias_map.clone(), clearance, criteria }
    }

    /// The per-cell safety logits of a template in its own frame, clamped to
    /// +- [`SCORE_LIMIT`], on the widest SIMD path the CPU has. `table`: the clearance
    /// planes' stencils (a network that reads them scores every cell -SCORE_LIMIT without).
    pub(super) fn scores(&self, t: &Template, table: Option<&ClearanceTable>, disk: &[(i32, i32)], scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU has AVX2 and FMA.
                return unsafe { self.forward_avx2(t, table, disk, scratch, out) };
            }
        }
        self.forward::<false>(t, table, disk, scratch, out)
    }

    /// [`Self::scores`] on the portable path (no SIMD beyond the baseline target's), for tests.
    pub(super) fn scores_portable(&self, t: &Template, table: Option<&ClearanceTable>, disk: &[(i32, i32)], scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        self.forward::<false>(t, table, disk, scratch, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2(&self, t: &Template, table: Option<&ClearanceTable>, disk: &[(i32, i32)], scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        self.forward::<true>(t, table, disk, scratch, out)
    }

    /// The pass; `FMA`: fused multiply-add and AVX2 (only where the CPU has them).
    #[inline(always)]
    fn forward<const FMA: bool>(&self, t: &Template, table: Option<&ClearanceTable>, disk: &[(i32, i32)], scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        let mut features = [0.0f32; INPUT_CHANNELS * TEMPLATE_CELLS];
        input_features(t, &mut features);
        let (a, b) = (&mut scratch.a[..], &mut scratch.b[..]);
        into_planes(&features, a, 0);
        let kind = LegKind::of(t.leg) as usize;
        if self.clearance {
            let Some(table) = table else {
                out.fill(-SCORE_LIMIT);
                return;
            };
            let mut planes = [0.0f32; CLEARANCE_PLANES * TEMPLATE_CELLS];
            table.planes(LegKind::of(t.leg), &features, &mut planes);
            into_planes(&planes, a, INPUT_CHANNELS);
        }
        let last = self.layers.len() - 1;
        let (mut src, mut dst) = (a, b);
        for (i, layer) in self.layers.iter().enumerate() {
            let map = if i == 0 { self.bias_map.get(kind * layer.cout * TEMPLATE_CELLS..(kind + 1) * layer.cout * TEMPLATE_CELLS) } else { None };
            #[cfg(target_arch = "x86_64")]
            if FMA {
                // SAFETY: FMA is set only by the AVX2+FMA entry point.
                unsafe { conv_avx2(layer, map, src, dst, i != last) };
            } else {
                conv(layer, map, src, dst, i != last);
            }
            #[cfg(not(target_arch = "x86_64"))]
            conv(layer, map, src, dst, i != last);
            std::mem::swap(&mut src, &mut dst);
        }
        // The head's planes are in `src` now, in the left-leg frame. A criteria head's
        // "passes" is that no criterion fails: minus the largest failure logit. Then the
        // margin's min-pooling (symmetric, so in either frame) makes "passes" logits safety
        // logits: rows of 16 lanes over a copy whose border never wins a min.
        let mut pp = [[f32::INFINITY; PP_ROW]; PP_ROWS];
        let criteria = if self.criteria { CRITERIA } else { 1 };
        let sign = if self.criteria { -1.0 } else { 1.0 };
        for (y, row) in pp[MAX_MARGIN..MAX_MARGIN + N].iter_mut().enumerate() {
            // Whole rows of 16 lanes (the 16th is padding): the loops vectorise.
            let lanes = |j: usize| src.get(j * PLANE + y * LANES..).and_then(|s| s.first_chunk::<LANES>()).copied().unwrap_or([0.0; LANES]);
            let mut worst = lanes(0);
            for j in 1..criteria {
                let v = lanes(j);
                for (w, &x) in worst.iter_mut().zip(&v) {
                    *w = if x > *w { x } else { *w };
                }
            }
            for (d, &w) in row[MAX_MARGIN..MAX_MARGIN + N].iter_mut().zip(&worst) {
                *d = sign * w;
            }
        }
        // No margin set: the cell alone.
        let disk = if disk.is_empty() { &[(0, 0)][..] } else { disk };
        let mut safe = [[f32::INFINITY; LANES]; N];
        erode(&pp, disk, &mut safe);
        let mirror = !t.leg.is_left();
        for (v, dst) in safe.iter().zip(out.chunks_exact_mut(N)) {
            // Clamp the row, then mirror it whole (a per-cell mirrored index does not vectorise).
            let mut row = [0.0f32; N];
            for (r, &a) in row.iter_mut().zip(v) {
                *r = a.clamp(-SCORE_LIMIT, SCORE_LIMIT);
            }
            if mirror {
                row.reverse();
            }
            dst.copy_from_slice(&row);
        }
    }
}

/// The "passes" plane with a border of [`MAX_MARGIN`] cells that never win a min.
const PP_ROW: usize = 2 * MAX_MARGIN + LANES;
const PP_ROWS: usize = N + 2 * MAX_MARGIN;
type Passes = [[f32; PP_ROW]; PP_ROWS];
type Rows = [[f32; LANES]; N];

/// The margin's min-pooling, portable: every offset of the disk (|dr|, |dc| <= MAX_MARGIN).
fn erode(pp: &Passes, disk: &[(i32, i32)], safe: &mut Rows) {
    for (y, v) in safe.iter_mut().enumerate() {
        // A local row: LLVM otherwise turns the selects into slow masked stores.
        let mut m = *v;
        for &(dr, dc) in disk {
            let (r, c) = ((MAX_MARGIN as i32 + y as i32 + dr) as usize, (MAX_MARGIN as i32 + dc) as usize);
            let Some(row) = pp.get(r).and_then(|row| row.get(c..c + LANES)) else { continue };
            for (a, &b) in m.iter_mut().zip(row) {
                *a = if b < *a { b } else { *a };
            }
        }
        *v = m;
    }
}

/// Planes of 15 x 15 into the planes `first..` of `dst` (the 16th lanes untouched).
fn into_planes(planes: &[f32], dst: &mut [f32], first: usize) {
    for (c, plane) in planes.chunks_exact(TEMPLATE_CELLS).enumerate() {
        let Some(d) = dst.get_mut((first + c) * PLANE..(first + c + 1) * PLANE) else { return };
        for (row, src) in d.chunks_exact_mut(LANES).zip(plane.chunks_exact(N)) {
            row[..N].copy_from_slice(src);
        }
    }
}

/// [`conv`] for AVX2 and FMA: [`BLOCK`] output channels of one row in two ymm registers
/// each, every input row loaded once for all of them. (The portable loop's 15-lane rows do
/// not vectorise well.)
///
/// # Safety
/// The CPU has AVX2 and FMA. (Sizes are checked here: a layer that does not fit returns.)
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn conv_avx2(l: &Blocked, map: Option<&[f32]>, input: &[f32], output: &mut [f32], relu: bool) {
    use std::arch::x86_64::*;
    let blocks = l.cout.div_ceil(BLOCK);
    // Every load below stays inside these bounds.
    if input.len() < l.cin * PLANE || output.len() < l.cout * PLANE || l.narrow.len() < blocks * l.cin * BLOCK || l.bias.len() < l.cout {
        return;
    }
    if map.is_some_and(|m| m.len() < l.cout * TEMPLATE_CELLS) {
        return;
    }
    // The row's last 7 lanes (8..15) in the upper register: lane 15 is padding, never written.
    let tail = _mm256_setr_epi32(-1, -1, -1, -1, -1, -1, -1, 0);
    for blk in 0..blocks {
        let channels = (l.cout - blk * BLOCK).min(BLOCK);
        for y in 0..N {
            let mut acc = [[_mm256_setzero_ps(); 2]; BLOCK];
            for (b, a) in acc.iter_mut().enumerate().take(channels) {
                let co = blk * BLOCK + b;
                *a = match map {
                    Some(m) => {
                        let row = m.as_ptr().add(co * TEMPLATE_CELLS + y * N);
                        [_mm256_loadu_ps(row), _mm256_maskload_ps(row.add(8), tail)]
                    }
                    None => [_mm256_set1_ps(*l.bias.get_unchecked(co)); 2],
                };
            }
            let mut wp = l.narrow.as_ptr().add(blk * l.cin * BLOCK);
            for ci in 0..l.cin {
                let row = input.as_ptr().add(ci * PLANE + y * LANES);
                let src = [_mm256_loadu_ps(row), _mm256_loadu_ps(row.add(8))];
                for (b, a) in acc.iter_mut().enumerate() {
                    let w = _mm256_broadcast_ss(&*wp.add(b));
                    a[0] = _mm256_fmadd_ps(w, src[0], a[0]);
                    a[1] = _mm256_fmadd_ps(w, src[1], a[1]);
                }
                wp = wp.add(BLOCK);
            }
            for (b, a) in acc.iter().enumerate().take(channels) {
                let v = if relu { [_mm256_max_ps(a[0], _mm256_setzero_ps()), _mm256_max_ps(a[1], _mm256_setzero_ps())] } else { *a };
                let dst = output.as_mut_ptr().add((blk * BLOCK + b) * PLANE + y * LANES);
                _mm256_storeu_ps(dst, v[0]);
                _mm256_maskstore_ps(dst.add(8), tail, v[1]);
            }
        }
    }
}

/// One 1 x 1 layer over the planes, 16 lanes per row and BLOCK output channels at a time,
/// ReLU if asked. `map`: a per-position bias [cout][225] instead of the layer's scalar bias.
fn conv(l: &Blocked, map: Option<&[f32]>, input: &[f32], output: &mut [f32], relu: bool) {
    for blk in 0..l.cout.div_ceil(BLOCK) {
        let Some(w) = l.narrow.get(blk * l.cin * BLOCK..(blk + 1) * l.cin * BLOCK) else { return };
        let channels = (l.cout - blk * BLOCK).min(BLOCK);
        for y in 0..N {
            let mut acc = [[0.0f32; LANES]; BLOCK];
            for (b, a) in acc.iter_mut().enumerate().take(channels) {
                let co = blk * BLOCK + b;
                match map.and_then(|m| m.get(co * TEMPLATE_CELLS + y * N..co * TEMPLATE_CELLS + (y + 1) * N)) {
                    Some(m) => a[..N].copy_from_slice(m),
                    None => *a = [l.bias.get(co).copied().unwrap_or(0.0); LANES],
                }
            }
            for (ci, wv) in w.chunks_exact(BLOCK).enumerate() {
                let Some(src) = input.get(ci * PLANE + y * LANES..).and_then(|s| s.first_chunk::<LANES>()) else { return };
                for (a, &wb) in acc.iter_mut().zip(wv) {
                    for lane in 0..LANES {
                        a[lane] += wb * src[lane];
                    }
                }
            }
            for (b, a) in acc.iter().enumerate().take(channels) {
                let o = (blk * BLOCK + b) * PLANE + y * LANES;
                if let Some(dst) = output.get_mut(o..o + N) {
                    for (dv, &av) in dst.iter_mut().zip(a) {
                        *dv = if relu { av.max(0.0) } else { av };
                    }
                }
            }
        }
    }
}
