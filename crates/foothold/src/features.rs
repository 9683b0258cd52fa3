//! What the CNN and the clearance planes read of a template: four planes of 15 x 15 in
//! the left leg's frame, and which bias map (front or hind) applies.
//!
//! The robot is left-right symmetric and so are the heuristics: a right leg's template is
//! mirrored into the left leg's frame ([`canonical_cell`]) before anything reads it.

use super::template::{Cell, Leg, Template, TEMPLATE_CELLS, TEMPLATE_SIZE};

/// Input planes: height, known mask, and the mean and standard deviation of the height
/// differences to the known neighbours (the local statistics of the roughness criterion,
/// cheap to compute and hard for a few ReLUs to form: the network learns their thresholds).
pub const INPUT_CHANNELS: usize = 4;
/// Heights are clipped to +- this, m, then scaled by [`HEIGHT_SCALE`].
pub const HEIGHT_CLIP: f32 = 1.0;
pub const HEIGHT_SCALE: f32 = 10.0;

const N: usize = TEMPLATE_SIZE;
/// Lanes per row: a template row (15) plus one unused lane.
const LANES: usize = 16;

/// Front or hind leg: their shins lean opposite ways, so each has its own bias map and
/// its own shin stencils.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LegKind {
    Front = 0,
    Hind = 1,
}

impl LegKind {
    pub fn of(leg: Leg) -> LegKind {
        if leg.is_front() {
            LegKind::Front
        } else {
            LegKind::Hind
        }
    }
}

/// The cell of the left-leg frame that shows `cell` of a template of `leg`; its own inverse.
pub fn canonical_cell(leg: Leg, cell: Cell) -> Cell {
    if leg.is_left() {
        cell
    } else {
        cell.mirrored()
    }
}

/// The input planes of one template, in the left leg's frame (right legs mirrored):
/// `out[0..225]` the height `clamp(h, -1, 1) * 10` (0 where unknown), `out[225..450]` the
/// known mask (1 known, 0 unknown), `out[450..675]` and `out[675..900]` the mean and
/// standard deviation of the scaled height differences to the known neighbours (0 for
/// unknown cells); cell index `row * 15 + col`.
#[inline(always)]
pub fn input_features(t: &Template, out: &mut [f32; INPUT_CHANNELS * TEMPLATE_CELLS]) {
    // Heights and known mask with a ring of unknown cells around, rows of 16 lanes: the
    // statistics are then branch-free row operations (and vectorise).
    const W: usize = LANES + 2;
    let (mut hp, mut kp) = ([[0.0f32; W]; N + 2], [[0.0f32; W]; N + 2]);
    let mirror = !t.leg.is_left();
    for row in 0..N {
        // Mirror the whole row first: a per-cell mirrored index does not vectorise. Then
        // whole rows of 16 lanes (the 16th unknown, the ring's right side) and plain copies:
        // a 15-lane loop compiles to masked stores, which are slow on some CPUs.
        let mut heights = [f32::NAN; LANES];
        heights[..N].copy_from_slice(&t.heights[row]);
        if mirror {
            heights[..N].reverse();
        }
        let (mut h, mut k) = ([0.0f32; LANES], [0.0f32; LANES]);
        for ((h, k), &v) in h.iter_mut().zip(k.iter_mut()).zip(&heights) {
            let known = v.is_finite();
            *h = if known { v.clamp(-HEIGHT_CLIP, HEIGHT_CLIP) * HEIGHT_SCALE } else { 0.0 };
            *k = known as u8 as f32;
        }
        hp[row + 1][1..LANES + 1].copy_from_slice(&h);
        kp[row + 1][1..LANES + 1].copy_from_slice(&k);
        out[row * N..(row + 1) * N].copy_from_slice(&h[..N]);
        out[TEMPLATE_CELLS + row * N..TEMPLATE_CELLS + (row + 1) * N].copy_from_slice(&k[..N]);
    }
    let (_, stats) = out.split_at_mut(2 * TEMPLATE_CELLS);
    let (mean, std) = stats.split_at_mut(TEMPLATE_CELLS);
    for row in 0..N {
        let (mut n, mut sum, mut sum2) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
        for dr in 0..3 {
            for dc in 0..3 {
                if (dr, dc) == (1, 1) {
                    continue;
                }
                for x in 0..LANES {
                    // An unknown neighbour (or none) adds exact zeros. (d * (d * k) is (d * d) * k
                    // to the bit: k is 0 or 1.)
                    let (k, d) = (kp[row + dr][x + dc], hp[row + dr][x + dc] - hp[row + 1][x + 1]);
                    let dk = d * k;
                    n[x] += k;
                    sum[x] += dk;
                    sum2[x] += d * dk;
                }
            }
        }
        // Whole rows of 16 lanes, then plain copies (as above).
        let (mut m16, mut s16) = ([0.0f32; LANES], [0.0f32; LANES]);
        for x in 0..LANES {
            // Nothing counts for an unknown cell.
            let n = n[x] * kp[row + 1][x + 1];
            let m = if n > 0.0 { sum[x] / n } else { 0.0 };
            m16[x] = m;
            s16[x] = if n > 0.0 { (sum2[x] / n - m * m).max(0.0).sqrt() } else { 0.0 };
        }
        mean[row * N..(row + 1) * N].copy_from_slice(&m16[..N]);
        std[row * N..(row + 1) * N].copy_from_slice(&s16[..N]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbour_statistics_follow_their_definition() {
        let mut t = Template::flat(Leg::LF);
        for c in Cell::all() {
            let (f, l) = c.offset();
            t.heights[c.row][c.col] = 0.05 * (((3 * f + 5 * l) as f32 + 4.0) * 0.7).sin() + if f > 2 { 0.12 } else { 0.0 };
        }
        t.heights[2][3] = f32::NAN;
        t.heights[0][14] = 5.0;
        for leg in [Leg::LF, Leg::RH] {
            t.leg = leg;
            let mut f = [0.0f32; INPUT_CHANNELS * TEMPLATE_CELLS];
            input_features(&t, &mut f);
            for i in 0..TEMPLATE_CELLS {
                let (row, col) = ((i / N) as i32, (i % N) as i32);
                let mut d = Vec::new();
                for (r, c) in (-1..=1).flat_map(|dr| (-1..=1).map(move |dc| (row + dr, col + dc))) {
                    let j = (r * 15 + c) as usize;
                    if (r, c) != (row, col) && (0..15).contains(&r) && (0..15).contains(&c) && f[225 + i] > 0.0 && f[225 + j] > 0.0 {
                        d.push((f[j] - f[i]) as f64);
                    }
                }
                let n = d.len().max(1) as f64;
                let mean = d.iter().sum::<f64>() / n;
                let std = (d.iter().map(|x| x * x).sum::<f64>() / n - mean * mean).max(0.0).sqrt();
                assert!((f[450 + i] as f64 - mean).abs() < 1e-5, "{leg:?} cell {i}: mean {} vs {mean}", f[450 + i]);
                assert!((f[675 + i] as f64 - std).abs() < 1e-3, "{leg:?} cell {i}: std {} vs {std}", f[675 + i]);
            }
            // The unknown cell has no statistics; its known neighbours do not count it.
            let u = canonical_cell(leg, Cell { row: 2, col: 3 }).index();
            assert_eq!((f[225 + u], f[450 + u], f[675 + u]), (0.0, 0.0, 0.0));
            // The clip: 5 m reads as 1 m.
            assert_eq!(f[canonical_cell(leg, Cell { row: 0, col: 14 }).index()], HEIGHT_CLIP * HEIGHT_SCALE);
        }
    }
}
