//! The foothold choice of a pointwise network, cell by cell. When every layer is 1 x 1 (and
//! there is no max-plus branch), a cell's "passes" logit depends on that cell's inputs
//! only, so the choice need not score all 225 cells: candidates are tried in order of
//! preference, and each needs the cells of its margin disk, computed 8 at a time, nearest
//! first, and kept; a failing cell rules out at once every candidate whose disk holds it.
//! On open ground the first candidate wins after 13 cells (the 2-cell disk). The result is
//! the full pass's choice exactly: every cell's value is computed with the same operations
//! in the same order (fused or not as the full pass on that CPU), and the planes by
//! [`CellPlanes`].

use super::{canonical_cell, input_features, Cnn, LegKind, CRITERIA, INPUT_CHANNELS, MAX_CHANNELS, N, SCORE_LIMIT};
use crate::vfa::clearance::{CellPlanes, CLEARANCE_PLANES};
use crate::vfa::template::{Cell, Template, TEMPLATE_CELLS};

/// Channels per chunk: outputs are updated 8 at a time (one 256-bit vector; a fixed width
/// vectorises where a layer's own channel count would not).
const W: usize = 8;
/// Chunks of a cell's channels.
const CHUNKS: usize = MAX_CHANNELS / W;
type Chunk = [f32; W];
// A cell's layer-0 inputs fill the first chunk; channels fill whole chunks.
const _: () = assert!(INPUT_CHANNELS + CLEARANCE_PLANES <= W && MAX_CHANNELS % W == 0);

/// One 1 x 1 layer, weights input-major so a cell's outputs are contiguous updates per
/// input, output channels padded with zeros to whole chunks.
#[derive(Clone, Debug)]
struct PointLayer {
    cin: usize,
    chunks: usize,
    /// [cin][chunks]
    weight: Vec<Chunk>,
    /// [chunks]; for layer 0 the per-cell bias instead, [kind][cell][chunks].
    bias: Vec<Chunk>,
}

/// A network's layers for the cell-by-cell pass.
#[derive(Clone, Debug)]
pub(super) struct Pointwise {
    layers: Vec<PointLayer>,
}

impl Pointwise {
    /// The layers of `net` when it is pointwise (every kernel 1 x 1, no max-plus branch).
    pub(super) fn of(net: &Cnn) -> Option<Pointwise> {
        if net.maxplus.is_some() || net.layers.is_empty() || net.layers.iter().any(|l| l.kernel != 1 || l.cin > MAX_CHANNELS || l.cout > MAX_CHANNELS) {
            return None;
        }
        let layers = net.layers.iter().enumerate().map(|(i, l)| {
            let chunks = l.cout.div_ceil(W);
            // Output channel co of chunk k, lane j: co = k * W + j (zero beyond cout).
            let chunk = |f: &dyn Fn(usize) -> f32| -> Vec<Chunk> { (0..chunks).map(|k| std::array::from_fn(|j| if k * W + j < l.cout { f(k * W + j) } else { 0.0 })).collect() };
            let weight = (0..l.cin).flat_map(|ci| chunk(&|co| l.weight[co * l.cin + ci])).collect();
            let bias = if i == 0 {
                // [kind][co][cell] to [kind][cell][chunks]
                (0..2 * TEMPLATE_CELLS).flat_map(|j| chunk(&|co| net.bias_map.get(((j / TEMPLATE_CELLS) * l.cout + co) * TEMPLATE_CELLS + j % TEMPLATE_CELLS).copied().unwrap_or(0.0))).collect()
            } else {
                chunk(&|co| l.bias[co])
            };
            PointLayer { cin: l.cin, chunks, weight, bias }
        });
        Some(Pointwise { layers: layers.collect() })
    }

    /// The "passes" logits of [`GROUP`] cells at once (left-leg frame) from their layer-0
    /// inputs `[cell][channel]`. Each update runs over the output channels of one cell; the
    /// cells give independent chains. Each value's operations are the full pass's, in its order.
    #[inline(always)]
    fn passes<const FMA: bool>(&self, kind: LegKind, cells: &[usize; GROUP], input: &Lanes, criteria: bool) -> [f32; GROUP] {
        #[cfg(target_arch = "x86_64")]
        if FMA {
            // SAFETY: FMA is set only by the AVX2+FMA entry point.
            return unsafe { self.passes_fma(kind, cells, input, criteria) };
        }
        self.passes_scalar::<FMA>(kind, cells, input, criteria)
    }

    /// [`Self::passes`] with AVX2 and FMA: a chunk is one register.
    ///
    /// # Safety
    /// The CPU has AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn passes_fma(&self, kind: LegKind, cells: &[usize; GROUP], input: &Lanes, criteria: bool) -> [f32; GROUP] {
        use std::arch::x86_64::*;
        let mut x = *input;
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            let n = l.chunks.min(CHUNKS);
            let mut y = [[_mm256_setzero_ps(); CHUNKS]; GROUP];
            for (row, &c) in y.iter_mut().zip(cells) {
                let at = if i == 0 { (kind as usize * TEMPLATE_CELLS + c) * n } else { 0 };
                if let Some(bias) = l.bias.get(at..at + n) {
                    for (v, b) in row.iter_mut().zip(bias) {
                        *v = _mm256_loadu_ps(b.as_ptr());
                    }
                }
            }
            for (ci, w) in l.weight.chunks_exact(n).enumerate().take(l.cin.min(MAX_CHANNELS)) {
                for (row, xr) in y.iter_mut().zip(&x) {
                    let xv = _mm256_set1_ps(xr[ci / W][ci % W]);
                    for (v, wc) in row.iter_mut().zip(w) {
                        *v = _mm256_fmadd_ps(_mm256_loadu_ps(wc.as_ptr()), xv, *v);
                    }
                }
            }
            for (row, xr) in y.iter().zip(x.iter_mut()) {
                for (v, xc) in row.iter().zip(xr.iter_mut()).take(n) {
                    let v = if i != last { _mm256_max_ps(*v, _mm256_setzero_ps()) } else { *v };
                    _mm256_storeu_ps(xc.as_mut_ptr(), v);
                }
            }
        }
        head(&x, criteria)
    }

    /// [`Self::passes`] in plain Rust (fused multiply-adds as `f32::mul_add` where `FMA`).
    #[inline(always)]
    fn passes_scalar<const FMA: bool>(&self, kind: LegKind, cells: &[usize; GROUP], input: &Lanes, criteria: bool) -> [f32; GROUP] {
        let (mut a, mut b) = (*input, [[[0.0f32; W]; CHUNKS]; GROUP]);
        let (mut x, mut y) = (&mut a, &mut b);
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            let n = l.chunks.min(CHUNKS);
            for (row, &c) in y.iter_mut().zip(cells) {
                let at = if i == 0 { (kind as usize * TEMPLATE_CELLS + c) * n } else { 0 };
                if let Some(bias) = l.bias.get(at..at + n) {
                    row[..n].copy_from_slice(bias);
                }
            }
            for (ci, w) in l.weight.chunks_exact(n).enumerate().take(l.cin.min(MAX_CHANNELS)) {
                for (row, xr) in y.iter_mut().zip(x.iter()) {
                    let xv = xr[ci / W][ci % W];
                    for (chunk, wc) in row.iter_mut().zip(w) {
                        for (v, &w) in chunk.iter_mut().zip(wc) {
                            *v = if FMA { w.mul_add(xv, *v) } else { *v + w * xv };
                        }
                    }
                }
            }
            if i != last {
                // As the vector paths' max(a, 0) (and the portable pass's f32::max, but for the sign of a zero).
                for chunk in y.iter_mut().flat_map(|row| row[..n].iter_mut()) {
                    for v in chunk.iter_mut() {
                        *v = if *v > 0.0 { *v } else { 0.0 };
                    }
                }
            }
            std::mem::swap(&mut x, &mut y);
        }
        head(x, criteria)
    }
}

/// The "passes" logit of each cell from the head's outputs: the logit itself, or for a
/// criteria head minus the largest failure logit.
#[inline(always)]
fn head(x: &Lanes, criteria: bool) -> [f32; GROUP] {
    x.map(|row| {
        let row = row[0];
        if !criteria {
            return row[0];
        }
        let mut worst = row[0];
        for &v in &row[1..CRITERIA] {
            worst = if v > worst { v } else { worst };
        }
        -worst
    })
}

/// Per cell of the template its margin disk's cells within the template (in the disk's
/// order: nearest first), and the same as a bit set: the choice's bookkeeping without
/// bounds arithmetic.
#[derive(Clone, Debug)]
pub(super) struct Disks {
    /// Cell c's disk is `cells[start[c]..start[c + 1]]`.
    start: Vec<usize>,
    cells: Vec<u8>,
    masks: Vec<Mask>,
}

/// A set of template cells, one bit each.
type Mask = [u64; 4];

impl Disks {
    pub(super) fn new(disk: &[(i32, i32)]) -> Disks {
        let (mut start, mut cells, mut masks) = (vec![0], Vec::new(), Vec::new());
        for c in Cell::all() {
            let mut mask = [0u64; 4];
            for &(dr, dc) in disk {
                let (r, col) = (c.row as i32 + dr, c.col as i32 + dc);
                if (0..N as i32).contains(&r) && (0..N as i32).contains(&col) {
                    let i = r as usize * N + col as usize;
                    cells.push(i as u8);
                    put(&mut mask, i);
                }
            }
            start.push(cells.len());
            masks.push(mask);
        }
        Disks { start, cells, masks }
    }

    /// Cell c's disk (empty for a cell beyond the template).
    #[inline(always)]
    fn of(&self, c: usize) -> impl Iterator<Item = usize> + '_ {
        let (a, b) = (self.start.get(c).copied().unwrap_or(0), self.start.get(c + 1).copied().unwrap_or(0));
        self.cells.get(a..b).unwrap_or(&[]).iter().map(|&i| i as usize)
    }

    #[inline(always)]
    fn mask(&self, c: usize) -> Mask {
        self.masks.get(c).copied().unwrap_or([0; 4])
    }
}

#[inline(always)]
fn has(m: &Mask, c: usize) -> bool {
    (m[(c / 64) % 4] >> (c % 64)) & 1 == 1
}

#[inline(always)]
fn put(m: &mut Mask, c: usize) {
    m[(c / 64) % 4] |= 1 << (c % 64);
}

/// Cells evaluated together.
/// (8: [`CellPlanes::at8`] reduces 8 stencils at once.)
const GROUP: usize = 8;
/// Per cell of a group, its channels.
type Lanes = [[Chunk; CHUNKS]; GROUP];

impl Cnn {
    /// [`Cnn::best`] cell by cell; None when the network is not pointwise or lacks its table.
    pub(super) fn choose_pointwise(&self, t: &Template) -> Option<Option<Cell>> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") || (std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")) {
            // SAFETY: the CPU has AVX2 and FMA (every AVX-512F CPU has both); the full
            // pass fuses its multiply-adds on these CPUs too.
            return unsafe { self.choose_fma(t) };
        }
        self.choose::<false>(t)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn choose_fma(&self, t: &Template) -> Option<Option<Cell>> {
        self.choose::<true>(t)
    }

    #[inline(always)]
    pub(super) fn choose<const FMA: bool>(&self, t: &Template) -> Option<Option<Cell>> {
        let p = self.pointwise.as_ref()?;
        let table = if self.arch.clearance { Some(self.clearance.as_deref()?) } else { None };
        let mut features = [0.0f32; INPUT_CHANNELS * TEMPLATE_CELLS];
        input_features(t, &mut features);
        let kind = LegKind::of(t.leg);
        let planes = table.map(|table| CellPlanes::new(table, kind, &features));
        let (mut done, mut passes) = ([false; TEMPLATE_CELLS], [0.0f32; TEMPLATE_CELLS]);
        // With the threshold inside the clamp, a candidate passes exactly when every cell of
        // its disk does; a failing cell then rules out every candidate around it at once.
        let (thr, exact) = (self.threshold, (-SCORE_LIMIT..SCORE_LIMIT).contains(&self.threshold));
        let mut blocked: Mask = [0; 4];
        let mut todo = [0usize; GROUP];
        let side = !t.leg.is_left() as usize;
        // The disk's cells within the template (cells beyond it do not count).
        let around = |centre: Cell| self.disks.of(centre.index());
        let order = &self.order[side];
        for (k, &cell) in order.iter().enumerate() {
            let centre = canonical_cell(t.leg, cell);
            if exact && has(&blocked, centre.index()) {
                continue;
            }
            // The disk's cells not computed yet, nearest first, a group at a time until the
            // candidate fails or its disk is complete. A short group is filled with the next
            // candidates' cells (their centres first: likely needed, and otherwise lanes
            // that cost nothing).
            loop {
                let (mut m, mut queued): (usize, Mask) = (0, [0; 4]);
                for c in around(centre) {
                    if !done[c] && m < GROUP {
                        (todo[m], m) = (c, m + 1);
                        put(&mut queued, c);
                    }
                }
                if m == 0 {
                    break;
                }
                'fill: for next in order[k + 1..].iter().map(|&c| canonical_cell(t.leg, c)) {
                    if m == GROUP {
                        break;
                    }
                    if exact && has(&blocked, next.index()) {
                        continue;
                    }
                    for c in around(next) {
                        if !done[c] && !has(&queued, c) {
                            (todo[m], m) = (c, m + 1);
                            put(&mut queued, c);
                            if m == GROUP {
                                break 'fill;
                            }
                        }
                    }
                }
                let group = &todo[..m];
                let ids: [usize; GROUP] = std::array::from_fn(|k| group[k.min(m - 1)]);
                let mut input: Lanes = [[[0.0; W]; CHUNKS]; GROUP];
                let cell_planes = planes.as_ref().map(|p| p.at8(&ids));
                for (lane, (row, &c)) in input.iter_mut().zip(&ids).enumerate() {
                    // Channels 0..4 the features, 4..8 the planes: the first chunk.
                    for (ch, v) in row[0].iter_mut().take(INPUT_CHANNELS).enumerate() {
                        *v = features[ch * TEMPLATE_CELLS + c];
                    }
                    if let Some(cp) = &cell_planes {
                        row[0][INPUT_CHANNELS..INPUT_CHANNELS + CLEARANCE_PLANES].copy_from_slice(&cp[lane]);
                    }
                }
                let out = p.passes::<FMA>(kind, &ids, &input, self.arch.criteria);
                for (&c, &v) in ids.iter().zip(&out) {
                    (done[c], passes[c]) = (true, v);
                    if exact && v <= thr {
                        // The disk is symmetric: the candidates whose disk holds c are the cells of c's.
                        for (b, m) in blocked.iter_mut().zip(self.disks.mask(c)) {
                            *b |= m;
                        }
                    }
                }
                if exact && has(&blocked, centre.index()) {
                    break;
                }
            }
            if exact && has(&blocked, centre.index()) {
                continue;
            }
            let least = around(centre).fold(f32::INFINITY, |m, c| if passes[c] < m { passes[c] } else { m });
            if least.clamp(-SCORE_LIMIT, SCORE_LIMIT) > thr {
                return Some(Some(cell));
            }
        }
        Some(None)
    }
}
