//! The foothold choice cell by cell. Every layer is 1 x 1, so a cell's "passes" logit
//! depends on that cell's inputs only, and the choice need not score all 225 cells. A
//! candidate wins when every cell of its margin disk passes and every more preferred
//! candidate has a failing cell in its disk; a failing cell rules out at once every
//! candidate whose disk holds it. Cells are computed 8 at a time and kept, in an order that
//! only changes the cost, never the result: on open ground the first candidate's disk (13
//! cells, 2 groups, with the shipped 2-cell margin); once a cell has failed, a few of the
//! first open candidate's cells and one probe for each next candidate that no queued cell
//! would rule out, so that a group of failures rules out as many candidates as it can (a
//! template with no safe cell takes about 6 groups instead of 20). The result is the full
//! pass's choice exactly: every cell's value is computed with the same operations in the
//! same order (fused or not as the full pass on that CPU), and the planes by
//! [`CellPlanes`].

use super::weights::{Weights, CRITERIA, MAX_CHANNELS};
use crate::clearance::{CellPlanes, ClearanceTable, CLEARANCE_PLANES};
use crate::features::{canonical_cell, input_features, LegKind, INPUT_CHANNELS};
use crate::template::{Cell, Leg, Template, TEMPLATE_CELLS, TEMPLATE_SIZE};

const N: usize = TEMPLATE_SIZE;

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

/// A network's layers for the cell-by-cell pass, and the margin disks it rules out
/// candidates with.
#[derive(Clone, Debug)]
pub(super) struct Pointwise {
    layers: Vec<PointLayer>,
    /// The most chunks of any layer's outputs: the width the pass is compiled for.
    chunks: usize,
    /// A criteria head (five failure logits) rather than one "passes" logit.
    criteria: bool,
    disks: Disks,
}

impl Pointwise {
    /// The layers of `w` (at most [`MAX_CHANNELS`] channels each, checked on load); no margin yet.
    pub(super) fn new(w: &Weights, criteria: bool, order: &[[Cell; TEMPLATE_CELLS]; 2]) -> Pointwise {
        let layers = w.layers.iter().enumerate().map(|(i, l)| {
            let chunks = l.cout.div_ceil(W);
            // Output channel co of chunk k, lane j: co = k * W + j (zero beyond cout).
            let chunk = |f: &dyn Fn(usize) -> f32| -> Vec<Chunk> { (0..chunks).map(|k| std::array::from_fn(|j| if k * W + j < l.cout { f(k * W + j) } else { 0.0 })).collect() };
            let weight = (0..l.cin).flat_map(|ci| chunk(&|co| l.weight[co * l.cin + ci])).collect();
            let bias = if i == 0 {
                // [kind][co][cell] to [kind][cell][chunks]
                (0..2 * TEMPLATE_CELLS).flat_map(|j| chunk(&|co| w.bias_map.get(((j / TEMPLATE_CELLS) * l.cout + co) * TEMPLATE_CELLS + j % TEMPLATE_CELLS).copied().unwrap_or(0.0))).collect()
            } else {
                chunk(&|co| l.bias[co])
            };
            PointLayer { cin: l.cin, chunks, weight, bias }
        });
        let layers: Vec<PointLayer> = layers.collect();
        let chunks = layers.iter().map(|l| l.chunks).max().unwrap_or(1);
        Pointwise { layers, chunks, criteria, disks: Disks::new(&[(0, 0)], order) }
    }

    /// The margin: `disk` the offsets within it, `order` per side every cell in order of preference.
    pub(super) fn set_margin(&mut self, disk: &[(i32, i32)], order: &[[Cell; TEMPLATE_CELLS]; 2]) {
        self.disks = Disks::new(disk, order);
    }

    /// The "passes" logits of [`GROUP`] cells at once (left-leg frame) from their layer-0
    /// inputs `[cell][channel]`. Each update runs over the output channels of one cell; the
    /// cells give independent chains. Each value's operations are the full pass's, in its order.
    #[inline(always)]
    fn passes<const FMA: bool, const C: usize>(&self, kind: LegKind, cells: &[usize; GROUP], input: &Lanes<C>, criteria: bool) -> [f32; GROUP] {
        #[cfg(target_arch = "x86_64")]
        if FMA {
            // SAFETY: FMA is set only by the AVX2+FMA entry point.
            return unsafe { self.passes_fma(kind, cells, input, criteria) };
        }
        self.passes_scalar::<FMA, C>(kind, cells, input, criteria)
    }

    /// [`Self::passes`] with AVX2 and FMA: a chunk is one register.
    ///
    /// # Safety
    /// The CPU has AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn passes_fma<const C: usize>(&self, kind: LegKind, cells: &[usize; GROUP], input: &Lanes<C>, criteria: bool) -> [f32; GROUP] {
        use std::arch::x86_64::*;
        let mut x = *input;
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            let n = l.chunks.min(C);
            let mut y = [[_mm256_setzero_ps(); C]; GROUP];
            for (row, &c) in y.iter_mut().zip(cells) {
                let at = if i == 0 { (kind as usize * TEMPLATE_CELLS + c) * n } else { 0 };
                if let Some(bias) = l.bias.get(at..at + n) {
                    for (v, b) in row.iter_mut().zip(bias) {
                        *v = _mm256_loadu_ps(b.as_ptr());
                    }
                }
            }
            for (ci, w) in l.weight.chunks_exact(n).enumerate().take(l.cin.min(C * W)) {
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
    fn passes_scalar<const FMA: bool, const C: usize>(&self, kind: LegKind, cells: &[usize; GROUP], input: &Lanes<C>, criteria: bool) -> [f32; GROUP] {
        let (mut a, mut b) = (*input, [[[0.0f32; W]; C]; GROUP]);
        let (mut x, mut y) = (&mut a, &mut b);
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            let n = l.chunks.min(C);
            for (row, &c) in y.iter_mut().zip(cells) {
                let at = if i == 0 { (kind as usize * TEMPLATE_CELLS + c) * n } else { 0 };
                if let Some(bias) = l.bias.get(at..at + n) {
                    row[..n].copy_from_slice(bias);
                }
            }
            for (ci, w) in l.weight.chunks_exact(n).enumerate().take(l.cin.min(C * W)) {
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
fn head<const C: usize>(x: &Lanes<C>, criteria: bool) -> [f32; GROUP] {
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

/// The margin disks in preference space: per side (left, right) the candidates by rank
/// (0 the most preferred) and, per rank, its disk's cells within the template as a bit set
/// of ranks. The choice's bookkeeping is then a few bit operations per group: the first
/// candidate not ruled out is the lowest clear bit.
#[derive(Clone, Debug)]
struct Disks {
    sides: [Ranked; 2],
}

#[derive(Clone, Debug)]
struct Ranked {
    /// Rank to cell (left-leg frame, `row * 15 + col`).
    cell: [u8; TEMPLATE_CELLS],
    /// Rank to the ranks of its disk's cells.
    disk: [Mask; TEMPLATE_CELLS],
}

/// A set of template cells by rank, one bit each.
type Mask = [u64; 4];
/// The bits beyond the last rank: set in the "done" and "ruled out" sets from the start.
const BEYOND: Mask = beyond();

const fn beyond() -> Mask {
    let mut m = [0u64; 4];
    let mut i = TEMPLATE_CELLS;
    while i < 256 {
        m[i / 64] |= 1 << (i % 64);
        i += 1;
    }
    m
}

impl Disks {
    /// `order`: per side every cell (template frame) in order of preference.
    fn new(disk: &[(i32, i32)], order: &[[Cell; TEMPLATE_CELLS]; 2]) -> Disks {
        let sides = [0, 1].map(|side| {
            let leg = if side == 0 { Leg::LF } else { Leg::RF };
            let cell: [u8; TEMPLATE_CELLS] = std::array::from_fn(|r| canonical_cell(leg, order[side][r]).index() as u8);
            let mut rank = [0usize; TEMPLATE_CELLS];
            for (r, &c) in cell.iter().enumerate() {
                rank[c as usize] = r;
            }
            let disk = std::array::from_fn(|r| {
                let (row, col) = (cell[r] as i32 / N as i32, cell[r] as i32 % N as i32);
                let mut mask = [0u64; 4];
                for &(dr, dc) in disk {
                    let (r, c) = (row + dr, col + dc);
                    if (0..N as i32).contains(&r) && (0..N as i32).contains(&c) {
                        put(&mut mask, rank[r as usize * N + c as usize]);
                    }
                }
                mask
            });
            Ranked { cell, disk }
        });
        Disks { sides }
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

#[inline(always)]
fn or(a: &Mask, b: &Mask) -> Mask {
    std::array::from_fn(|w| a[w] | b[w])
}

#[inline(always)]
fn and_not(a: &Mask, b: &Mask) -> Mask {
    std::array::from_fn(|w| a[w] & !b[w])
}

/// The lowest clear bit at or above `from`.
#[inline(always)]
fn first_clear(m: &Mask, from: usize) -> Option<usize> {
    (from / 64..4).find_map(|w| {
        let free = !m[w] & if w == from / 64 { !0u64 << (from % 64) } else { !0 };
        (free != 0).then(|| w * 64 + free.trailing_zeros() as usize)
    })
}

#[inline(always)]
fn count(m: &Mask) -> usize {
    m.iter().map(|w| w.count_ones() as usize).sum()
}

/// Takes the lowest set bit out of `m`.
#[inline(always)]
fn pop(m: &mut Mask) -> Option<usize> {
    let w = m.iter().position(|&w| w != 0)?;
    let b = m[w].trailing_zeros() as usize;
    m[w] &= m[w] - 1;
    Some(w * 64 + b)
}

/// Cells evaluated together.
/// (8: [`CellPlanes::at8`] reduces 8 stencils at once.)
const GROUP: usize = 8;
/// Per cell of a group, its channels: C chunks, as many as the network uses (a group's
/// arrays are copied and cleared per layer; at the widest they would cost a quarter of the choice).
type Lanes<const C: usize> = [[Chunk; C]; GROUP];

impl Pointwise {
    /// The cell predicted safe nearest the nominal foothold, None when no cell is: the full
    /// pass's choice, for a threshold inside the scores' clamp (outside it the answer is
    /// plain, and the full pass gives it). `table`: the clearance planes' stencils, given
    /// exactly when the network reads them; `order`: per side every cell in order of preference.
    pub(super) fn choose(&self, t: &Template, table: Option<&ClearanceTable>, threshold: f32, order: &[[Cell; TEMPLATE_CELLS]; 2]) -> Option<Cell> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA; the full
            // pass fuses its multiply-adds on these CPUs too.
            return unsafe { self.choose_fma(t, table, threshold, order) };
        }
        self.choose_on::<false>(t, table, threshold, order)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn choose_fma(&self, t: &Template, table: Option<&ClearanceTable>, threshold: f32, order: &[[Cell; TEMPLATE_CELLS]; 2]) -> Option<Cell> {
        self.choose_on::<true>(t, table, threshold, order)
    }

    /// [`Self::choose`] on one path (fused or not), compiled for the network's width.
    #[inline(always)]
    pub(super) fn choose_on<const FMA: bool>(&self, t: &Template, table: Option<&ClearanceTable>, threshold: f32, order: &[[Cell; TEMPLATE_CELLS]; 2]) -> Option<Cell> {
        match self.chunks {
            1 => self.choose_with::<FMA, 1>(t, table, threshold, order),
            2 => self.choose_with::<FMA, 2>(t, table, threshold, order),
            _ => self.choose_with::<FMA, CHUNKS>(t, table, threshold, order),
        }
    }

    #[inline(always)]
    fn choose_with<const FMA: bool, const C: usize>(&self, t: &Template, table: Option<&ClearanceTable>, thr: f32, order: &[[Cell; TEMPLATE_CELLS]; 2]) -> Option<Cell> {
        // With the threshold inside the clamp, a candidate passes exactly when every cell of
        // its disk does, and a failing cell rules out every candidate around it at once.
        let mut features = [0.0f32; INPUT_CHANNELS * TEMPLATE_CELLS];
        input_features(t, &mut features);
        let kind = LegKind::of(t.leg);
        let planes = table.map(|table| CellPlanes::new(table, kind, &features));
        let side = !t.leg.is_left() as usize;
        let ranked = &self.disks.sides[side];
        // By rank: computed, and ruled out (a cell of its disk fails).
        let (mut done, mut out) = (BEYOND, BEYOND);
        let mut todo = [0usize; GROUP];
        loop {
            // Every candidate ruled out: no cell is safe.
            let k = first_clear(&out, 0)?;
            let mut need = and_not(&ranked.disk[k % TEMPLATE_CELLS], &done);
            if need == [0; 4] {
                // Every cell of its disk computed, none failing.
                return order[side].get(k).copied();
            }
            // A group of cells to compute. While nothing has failed (open ground), the
            // candidate's cells still needed, most preferred first. After a failure, fewer of
            // them (one more than its disk's cells that have passed: the more have, the
            // likelier it wins), its centre first, and then a probe for each next candidate
            // that no queued cell's failure would rule out, so that failures rule out as
            // many candidates as they can. Lanes left take the candidate's other cells, then
            // the most preferred cells of candidates not ruled out (likely needed, and
            // otherwise lanes that cost nothing).
            let (mut m, mut queued, mut shadow) = (0, [0u64; 4], out);
            let mut enqueue = |c: usize, m: &mut usize, queued: &mut Mask, shadow: &mut Mask| {
                if let Some(slot) = todo.get_mut(*m) {
                    *slot = c;
                    *m += 1;
                    put(queued, c);
                    *shadow = or(shadow, &ranked.disk[c % TEMPLATE_CELLS]);
                }
            };
            let open_ground = out == BEYOND;
            let own = if open_ground { GROUP } else { (1 + count(&and_not(&ranked.disk[k % TEMPLATE_CELLS], &need))).min(GROUP) };
            if !open_ground && has(&need, k) {
                need[k / 64 % 4] &= !(1 << (k % 64));
                enqueue(k, &mut m, &mut queued, &mut shadow);
            }
            while m < own {
                let Some(c) = pop(&mut need) else { break };
                enqueue(c, &mut m, &mut queued, &mut shadow);
            }
            let mut from = k + 1;
            while !open_ground && m < GROUP {
                let Some(j) = first_clear(&shadow, from) else { break };
                from = j + 1;
                let mut open = and_not(&and_not(&ranked.disk[j % TEMPLATE_CELLS], &done), &queued);
                match if has(&open, j) { Some(j) } else { pop(&mut open) } {
                    Some(c) => enqueue(c, &mut m, &mut queued, &mut shadow),
                    // Every cell of j's disk computed, none failing (it is clear of the
                    // queued cells' disks): j wins unless a candidate before it does.
                    None => break,
                }
            }
            let mut spare = [need, and_not(&and_not(&[!0u64; 4], &or(&done, &queued)), &out)];
            for set in spare.iter_mut() {
                while m < GROUP {
                    let Some(c) = pop(set) else { break };
                    if !has(&queued, c) {
                        enqueue(c, &mut m, &mut queued, &mut shadow);
                    }
                }
            }
            let ids: [usize; GROUP] = std::array::from_fn(|i| ranked.cell[todo[i.min(m - 1)] % TEMPLATE_CELLS] as usize);
            let mut input: Lanes<C> = [[[0.0; W]; C]; GROUP];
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
            let passes = self.passes::<FMA, C>(kind, &ids, &input, self.criteria);
            done = or(&done, &queued);
            for (&r, &v) in todo.iter().zip(&passes).take(m) {
                if v <= thr {
                    // The disk is symmetric: the candidates whose disk holds r are the cells of r's.
                    out = or(&out, &ranked.disk[r % TEMPLATE_CELLS]);
                }
            }
        }
    }
}
