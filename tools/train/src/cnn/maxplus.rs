//! The max-plus branch of the network in candle (`hyq_foothold::cnn`, "Max-plus branch").
//!
//! Two forward passes of the same function:
//! - **training** ([`MaxPlusVars::gathered`]): the winning offset of every channel and cell
//!   is found in plain Rust (a max needs no framework), then its term is rebuilt in candle
//!   from the trainable tensors: the gradient of a max is its winning term's, so this is
//!   the exact gradient, at the cost of one gather instead of a [B, K, W, 225] tensor;
//! - **reference** ([`MaxPlusVars::dense`]): every live offset as candle tensor
//!   operations, independent of the FMU's code, for the comparison of the two inferences.

use anyhow::{bail, Result};
use candle_core::{DType, Device, Tensor, Var};
use hyq_foothold::cnn::{mp_at, mp_input, mp_offset, Tying, INPUT_CHANNELS, MP_AHEAD, MP_BACK, MP_LEAK, MP_PAD, MP_PLANE, MP_PRUNED, MP_ROW, MP_SIDE, MP_WINDOW};
use hyq_foothold::{TEMPLATE_CELLS, TEMPLATE_SIZE};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

const N: usize = TEMPLATE_SIZE;
/// Rows of the reference pass's padded plane: MP_BACK behind, the template, MP_AHEAD ahead.
const ROWS: usize = MP_BACK + N + MP_AHEAD;

/// The branch's trainable tensors.
pub struct MaxPlusVars {
    pub channels: usize,
    /// Whose weights: every cell's, each row's or each cell's own.
    pub tying: Tying,
    /// [2, K, W] each (row: [2, K, 15, W]; locally connected: [2, K, 225, W]).
    pub weight: Var,
    pub rise: Var,
    pub sink: Var,
    /// [2, K, 15, 15]
    pub bias_map: Var,
}

/// A term's parameters, flattened like the tensors: weight, rise, sink.
type Params<'a> = (&'a [f32], &'a [f32], &'a [f32]);

/// What the host computes per batch: the winning offsets and their inputs.
pub struct Winners {
    /// [B * K * 225]: index into the flattened [2, K, W] parameters.
    pub index: Vec<u32>,
    /// [B * K * 225]: the winning cell's input value.
    pub value: Vec<f32>,
    /// [B * K * 225]: the max itself (with the current parameters).
    pub max: Vec<f32>,
}

/// The padded max-plus input of one template's features (left-leg frame), as the FMU makes it.
fn padded(features: &[f32]) -> [f32; MP_PLANE] {
    let mut g = [MP_PAD; MP_PLANE];
    if let Ok(f) = <&[f32; INPUT_CHANNELS * TEMPLATE_CELLS]>::try_from(features) {
        mp_input(f, &mut g);
    }
    g
}

/// The winning term of one cell (its index, its input value and the max) over `terms`,
/// read from `base` on in the padded plane; the first of equal terms wins.
fn cell_winner(terms: &[(u32, usize)], g: &[f32; MP_PLANE], base: usize, h: f32, (w, rise, sink): Params) -> (u32, f32, f32) {
    let (p, q) = (h.max(0.0), h.min(0.0));
    let (mut best, mut bi, mut bv) = (f32::NEG_INFINITY, 0u32, MP_PAD);
    for &(pi, at) in terms {
        let v = g[base + at];
        let i = pi as usize;
        let t = v + w[i] - rise[i] * p - sink[i] * q;
        if t > best {
            (best, bi, bv) = (t, pi, v);
        }
    }
    (bi, bv, best)
}

/// Whether [`row_winners`] can run for these shared terms: the CPU has AVX-512F and every
/// term's 16 lanes lie inside the plane for every row (the FMU's loader checks the same).
fn row_winners_fit(live: &[Vec<(u32, usize)>]) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f") && live.iter().flatten().all(|&(_, at)| at + (N - 1) * MP_ROW + 16 <= MP_PLANE)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = live;
        false
    }
}

/// The winners of one row of cells of a shared channel, 16 lanes per term (the 16th reads
/// padding and is dropped), one zmm register per quantity: the running max, its term and
/// its input. The arithmetic of [`cell_winner`] in the same order (no fused multiply-add),
/// so the two agree exactly.
///
/// # Safety
/// [`row_winners_fit`] holds for the terms; `heights` holds 15.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn row_winners(terms: &[(u32, usize)], g: &[f32; MP_PLANE], heights: &[f32], y: usize, (w, rise, sink): Params, (idx, val, mx): (&mut [u32], &mut [f32], &mut [f32])) {
    use std::arch::x86_64::*;
    const ROW: __mmask16 = (1 << N) - 1;
    let h = _mm512_maskz_loadu_ps(ROW, heights.as_ptr());
    let (p, q) = (_mm512_max_ps(h, _mm512_setzero_ps()), _mm512_min_ps(h, _mm512_setzero_ps()));
    let (mut best, mut bi, mut bv) = (_mm512_set1_ps(f32::NEG_INFINITY), _mm512_setzero_si512(), _mm512_set1_ps(MP_PAD));
    let row = g.as_ptr().add(y * MP_ROW);
    for &(pi, at) in terms {
        let i = pi as usize;
        let v = _mm512_loadu_ps(row.add(at));
        let t = _mm512_sub_ps(_mm512_add_ps(v, _mm512_set1_ps(w[i])), _mm512_mul_ps(_mm512_set1_ps(rise[i]), p));
        let t = _mm512_sub_ps(t, _mm512_mul_ps(_mm512_set1_ps(sink[i]), q));
        let better = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(t, best);
        best = _mm512_mask_mov_ps(best, better, t);
        bv = _mm512_mask_mov_ps(bv, better, v);
        bi = _mm512_mask_mov_epi32(bi, better, _mm512_set1_epi32(pi as i32));
    }
    let (mut b, mut v, mut k) = ([0.0f32; 16], [0.0f32; 16], [0u32; 16]);
    _mm512_storeu_ps(b.as_mut_ptr(), best);
    _mm512_storeu_ps(v.as_mut_ptr(), bv);
    _mm512_storeu_si512(k.as_mut_ptr() as *mut __m512i, bi);
    for x in 0..N.min(idx.len()).min(val.len()).min(mx.len()) {
        (idx[x], val[x], mx[x]) = (k[x], v[x], b[x]);
    }
}

impl MaxPlusVars {
    /// Weights drawn low and spread (so channels start different and most offsets lose), slopes 1 (heights relative to the cell's own).
    pub fn init(channels: usize, tying: Tying, rng: &mut ChaCha8Rng, dev: &Device) -> Result<Self> {
        let shape = tying.shape(channels);
        let n = shape.iter().product();
        let w: Vec<f32> = (0..n).map(|_| -rng.gen_range(0.0..2.0f32)).collect();
        Ok(Self {
            channels,
            tying,
            weight: Var::from_tensor(&Tensor::from_vec(w, shape.as_slice(), dev)?)?,
            rise: Var::from_tensor(&Tensor::ones(shape.as_slice(), DType::F32, dev)?)?,
            sink: Var::from_tensor(&Tensor::ones(shape.as_slice(), DType::F32, dev)?)?,
            bias_map: Var::from_tensor(&Tensor::zeros((2, channels, N, N), DType::F32, dev)?)?,
        })
    }

    /// Weight groups per channel: 1, 15 or 225.
    fn groups(&self) -> usize {
        self.tying.groups()
    }

    pub fn vars(&self) -> Vec<Var> {
        vec![self.weight.clone(), self.rise.clone(), self.sink.clone(), self.bias_map.clone()]
    }

    fn host(&self) -> Result<[Vec<f32>; 3]> {
        let v = |t: &Var| -> Result<Vec<f32>> { Ok(t.flatten_all()?.to_vec1()?) };
        Ok([v(&self.weight)?, v(&self.rise)?, v(&self.sink)?])
    }

    /// The winners for a batch: `features` [B * 2 * 225] (left-leg frame), `kinds` [B].
    pub fn winners(&self, features: &[f32], kinds: &[u32]) -> Result<Winners> {
        let [w, rise, sink] = self.host()?;
        let k = self.channels;
        let groups = self.groups();
        // The live offsets and where they read in the padded plane, per channel of both kinds (and group).
        let live: Vec<Vec<(u32, usize)>> = (0..2 * k * groups)
            .map(|group| {
                (0..MP_WINDOW)
                    .filter(|&o| w[group * MP_WINDOW + o] > MP_PRUNED)
                    .map(|o| ((group * MP_WINDOW + o) as u32, mp_at(o)))
                    .collect()
            })
            .collect();
        // Weights shared along rows: a row of cells at a time where the CPU can.
        let rows = self.tying != Tying::Cell && row_winners_fit(&live);
        let per = k * TEMPLATE_CELLS;
        let mut out = Winners { index: vec![0; kinds.len() * per], value: vec![0.0; kinds.len() * per], max: vec![0.0; kinds.len() * per] };
        out.index
            .par_chunks_mut(per)
            .zip(out.value.par_chunks_mut(per))
            .zip(out.max.par_chunks_mut(per))
            .zip(features.par_chunks(INPUT_CHANNELS * TEMPLATE_CELLS).zip(kinds.par_iter()))
            .for_each(|(((idx, val), mx), (f, &kind))| {
                let g = padded(f);
                for kk in 0..k {
                    if rows {
                        for y in 0..N {
                            let terms = &live[(kind as usize * k + kk) * groups + self.tying.group_of(y * N)];
                            let o = kk * TEMPLATE_CELLS + y * N;
                            let (i, v, m) = (&mut idx[o..o + N], &mut val[o..o + N], &mut mx[o..o + N]);
                            #[cfg(target_arch = "x86_64")]
                            // SAFETY: `rows` says the CPU and the terms fit (`row_winners_fit`).
                            unsafe {
                                row_winners(terms, &g, &f[y * N..(y + 1) * N], y, (&w, &rise, &sink), (i, v, m))
                            };
                        }
                        continue;
                    }
                    for c in 0..TEMPLATE_CELLS {
                        let terms = &live[(kind as usize * k + kk) * groups + self.tying.group_of(c)];
                        let o = kk * TEMPLATE_CELLS + c;
                        (idx[o], val[o], mx[o]) = cell_winner(terms, &g, (c / N) * MP_ROW + c % N, f[c], (&w, &rise, &sink));
                    }
                }
            });
        Ok(out)
    }

    /// Training forward: gates [B, K, 15, 15] from the host's winners (see the module documentation).
    pub fn gathered(&self, features: &[f32], kinds: &[u32], kind: &Tensor) -> Result<Tensor> {
        let b = kinds.len();
        let k = self.channels;
        let win = self.winners(features, kinds)?;
        let dev = self.weight.device();
        let idx = Tensor::from_vec(win.index, b * k * TEMPLATE_CELLS, dev)?;
        let pick = |v: &Var| -> Result<Tensor> { Ok(v.flatten_all()?.index_select(&idx, 0)?.reshape((b, k, TEMPLATE_CELLS))?) };
        let (pos, neg) = self.slopes_inputs(features, b, dev)?;
        let m = (Tensor::from_vec(win.value, (b, k, TEMPLATE_CELLS), dev)? + pick(&self.weight)?)?
            .sub(&pick(&self.rise)?.broadcast_mul(&pos)?)?
            .sub(&pick(&self.sink)?.broadcast_mul(&neg)?)?;
        self.gate(&m.reshape((b, k, N, N))?, kind)
    }

    /// max(h, 0) and min(h, 0) of each cell, [B, 1, 225].
    fn slopes_inputs(&self, features: &[f32], b: usize, dev: &Device) -> Result<(Tensor, Tensor)> {
        let h: Vec<f32> = features.chunks(INPUT_CHANNELS * TEMPLATE_CELLS).flat_map(|f| f[..TEMPLATE_CELLS].to_vec()).collect();
        let h = Tensor::from_vec(h, (b, 1, TEMPLATE_CELLS), dev)?;
        let pos = h.relu()?;
        Ok((pos.clone(), (h - pos)?))
    }

    fn gate(&self, m: &Tensor, kind: &Tensor) -> Result<Tensor> {
        let v = m.add(&self.bias_map.as_tensor().index_select(kind, 0)?)?;
        Ok(v.maximum(&v.affine(MP_LEAK as f64, 0.0)?)?)
    }

    /// Reference forward: gates [B, K, 15, 15] from features [B, 2, 15, 15], all in candle.
    pub fn dense(&self, x: &Tensor, kind: &Tensor) -> Result<Tensor> {
        let b = x.dim(0)?;
        let k = self.channels;
        let dev = x.device();
        let h = x.narrow(1, 0, 1)?;
        let known = x.narrow(1, 1, 1)?;
        let g = (h.mul(&known)? + known.affine(-(MP_PAD as f64), MP_PAD as f64)?)?;
        let below = ROWS - MP_BACK - N;
        let g = Tensor::cat(&[&Tensor::full(MP_PAD, (b, 1, MP_BACK, N), dev)?, &g, &Tensor::full(MP_PAD, (b, 1, below, N), dev)?], 2)?;
        let side = Tensor::full(MP_PAD, (b, 1, ROWS, MP_SIDE), dev)?;
        let g = Tensor::cat(&[&side, &g, &side], 3)?;
        let pos = h.relu()?;
        let neg = (&h - &pos)?;
        let last = if self.tying == Tying::Shared { 2 } else { 3 };
        let shape = match self.tying {
            Tying::Shared => (b, k, 1, 1),
            Tying::Row => (b, k, N, 1),
            Tying::Cell => (b, k, N, N),
        };
        // Offset first, then kind: never a [B, K, 225, W] tensor.
        let at = |v: &Var, o: usize| v.as_tensor().narrow(last, o, 1)?.contiguous()?.index_select(kind, 0)?.reshape(shape);
        let host_w: Vec<f32> = self.weight.flatten_all()?.to_vec1()?;
        let mut acc: Option<Tensor> = None;
        let groups = 2 * k * self.groups();
        for o in 0..MP_WINDOW {
            // An offset pruned in every channel of both kinds (and every cell) is absent.
            if (0..groups).all(|gr| host_w[gr * MP_WINDOW + o] <= MP_PRUNED) {
                continue;
            }
            let (dr, dc) = mp_offset(o);
            let s = g.narrow(2, (MP_BACK as i32 + dr) as usize, N)?.narrow(3, (MP_SIDE as i32 + dc) as usize, N)?;
            let t = s.broadcast_add(&at(&self.weight, o)?)?.broadcast_sub(&at(&self.rise, o)?.broadcast_mul(&pos)?)?.broadcast_sub(&at(&self.sink, o)?.broadcast_mul(&neg)?)?;
            acc = Some(match acc {
                None => t,
                Some(a) => a.maximum(&t)?,
            });
        }
        let m = match acc {
            Some(a) => a,
            None => Tensor::full(f32::MIN, (b, k, N, N), dev)?,
        };
        self.gate(&m, kind)
    }

    /// The same function with each row's or cell's own copy of shared weights: shared
    /// weights learn the common stencil fast, untied ones then learn each group's.
    pub fn untie(&self, to: Tying) -> Result<MaxPlusVars> {
        if self.tying != Tying::Shared {
            bail!("only shared max-plus weights can be untied");
        }
        let shape = to.shape(self.channels);
        let spread = |v: &Var| -> Result<Var> { Ok(Var::from_tensor(&v.as_tensor().unsqueeze(2)?.broadcast_as(shape.as_slice())?.contiguous()?)?) };
        Ok(MaxPlusVars {
            channels: self.channels,
            tying: to,
            weight: spread(&self.weight)?,
            rise: spread(&self.rise)?,
            sink: spread(&self.sink)?,
            bias_map: Var::from_tensor(&self.bias_map.as_tensor().copy()?)?,
        })
    }

    /// Prune the offsets that never win on `features`/`kinds`, and beyond the `budget` most
    /// frequent winners of each channel (locally connected: of each row of cells; 0: no
    /// budget); each keeps at least its most frequent one. Returns the live offsets per
    /// channel and cell after pruning (mean).
    pub fn prune(&self, features: &[f32], kinds: &[u32], budget: usize) -> Result<f64> {
        let k = self.channels;
        let mut wins = vec![0usize; 2 * k * self.groups() * MP_WINDOW];
        let step = 2048;
        for (f, kd) in features.chunks(step * INPUT_CHANNELS * TEMPLATE_CELLS).zip(kinds.chunks(step)) {
            let win = self.winners(f, kd)?;
            for &i in &win.index {
                wins[i as usize] += 1;
            }
        }
        // The FMU runs a row of cells together, so the budget is per row where the weights
        // differ between rows (the offsets that win most often over its cells); shared: per
        // channel. (budget groups per channel, weight groups per budget group)
        let (rows, span) = match self.tying {
            Tying::Shared => (1, 1),
            Tying::Row => (N, 1),
            Tying::Cell => (N, N),
        };
        let mut used = vec![false; wins.len()];
        for group in 0..2 * k * rows {
            let cell0 = group * span;
            let score = |o: usize| (0..span).map(|x| wins[(cell0 + x) * MP_WINDOW + o]).sum::<usize>();
            let mut r: Vec<(usize, usize)> = (0..MP_WINDOW).map(|o| (score(o), o)).collect();
            // Most wins first; ties by offset, so the pruning is deterministic.
            r.sort_by_key(|&(n, o)| (std::cmp::Reverse(n), o));
            let keep = if budget == 0 { MP_WINDOW } else { budget };
            for (rank, &(n, o)) in r.iter().enumerate() {
                for x in 0..span {
                    used[(cell0 + x) * MP_WINDOW + o] = rank == 0 || (rank < keep && n > 0);
                }
            }
        }
        let shape = self.tying.shape(k);
        // Pruned entries get constant values (they never win): the weights file compresses.
        for (v, fill) in [(&self.weight, MP_PRUNED * 2.0), (&self.rise, 0.0), (&self.sink, 0.0)] {
            let mut x: Vec<f32> = v.flatten_all()?.to_vec1()?;
            for (xi, &u) in x.iter_mut().zip(&used) {
                if !u {
                    *xi = fill;
                }
            }
            v.set(&Tensor::from_vec(x, shape.as_slice(), v.device())?)?;
        }
        Ok(used.iter().filter(|&&u| u).count() as f64 / (2 * k * self.groups()) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cnn::model::batch_inputs;
    use rand_chacha::rand_core::SeedableRng;

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap()
    }

    /// Generated templates of every leg: features [B, 4, 15, 15] (and on the host) and kinds.
    fn batch() -> (Tensor, Vec<f32>, Vec<u32>, Tensor) {
        let set = crate::cnn::data::artificial(48, 11).unwrap();
        let templates: Vec<_> = set.templates.iter().collect();
        let (x, k) = batch_inputs(&templates, &Device::Cpu).unwrap();
        let (f, kd) = (x.flatten_all().unwrap().to_vec1::<f32>().unwrap(), k.to_vec1::<u32>().unwrap());
        (x, f, kd, k)
    }

    #[test]
    fn the_training_pass_is_the_reference_pass() {
        let (x, f, kd, k) = batch();
        for tying in [Tying::Shared, Tying::Row, Tying::Cell] {
            let mp = MaxPlusVars::init(3, tying, &mut ChaCha8Rng::seed_from_u64(2), &Device::Cpu).unwrap();
            for budget in [0, 5] {
                mp.prune(&f, &kd, budget).unwrap();
                let d = max_diff(&mp.gathered(&f, &kd, &k).unwrap(), &mp.dense(&x, &k).unwrap());
                assert!(d < 1e-4, "{tying:?}, budget {budget}: {d}");
            }
        }
    }

    #[test]
    fn untied_weights_start_as_the_same_function() {
        let (x, f, kd, k) = batch();
        let shared = MaxPlusVars::init(2, Tying::Shared, &mut ChaCha8Rng::seed_from_u64(3), &Device::Cpu).unwrap();
        shared.prune(&f, &kd, 7).unwrap();
        let ws = shared.winners(&f, &kd).unwrap();
        for to in [Tying::Row, Tying::Cell] {
            let untied = shared.untie(to).unwrap();
            assert!(untied.tying == to && untied.weight.dims() == to.shape(2).as_slice());
            assert!(max_diff(&shared.dense(&x, &k).unwrap(), &untied.dense(&x, &k).unwrap()) < 1e-6);
            assert!(max_diff(&shared.gathered(&f, &kd, &k).unwrap(), &untied.gathered(&f, &kd, &k).unwrap()) < 1e-6);
            // Row-at-a-time winners (shared, row) are the cell-at-a-time ones (cell), exactly.
            let wu = untied.winners(&f, &kd).unwrap();
            assert_eq!(ws.max, wu.max);
            assert_eq!(ws.value, wu.value);
            let offset = |i: &u32| *i as usize % MP_WINDOW;
            assert_eq!(ws.index.iter().map(offset).collect::<Vec<_>>(), wu.index.iter().map(offset).collect::<Vec<_>>());
        }
        assert!(shared.untie(Tying::Row).unwrap().untie(Tying::Cell).is_err());
    }
}
