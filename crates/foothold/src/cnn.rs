//! The CNN foothold corrector's inference: a small fully convolutional network (with a
//! max-plus branch for the collisions) from a template to a safety score per cell, and
//! the heuristics' own rule to pick a cell.
//!
//! **What the network says.** For every cell of the template a logit: > `threshold`
//! means "this cell is a safe foothold" (the heuristics' `safe` mask is the training
//! target). The chosen foothold is, as in the heuristics, the cell predicted safe that is
//! nearest the nominal foothold (ties: the shorter step, then the wider stance); None when
//! no cell is predicted safe (keep the nominal foothold). Learning the 225 safety bits
//! instead of the 225-way argmin gives the network 225 labels per template instead of one,
//! and keeps the selection rule exact.
//!
//! **Margin.** The network itself predicts whether each cell passes the heuristics' own
//! criteria (roughness, collisions, reachability, known); the safety margin is then
//! applied as the heuristics define it: a cell's safety logit is the smallest "passes"
//! logit within `margin_cells` (metadata; the disk of `heuristics::HeuristicParams::
//! safety_margin`), cells beyond the template not counting. A fixed min-pooling, exact
//! where the network is right, instead of geometry the network would have to learn.
//!
//! **Legs.** The robot is left-right symmetric and so are the heuristics: a right leg's
//! template is mirrored into the left leg's frame before the network sees it, and the
//! scores are mirrored back. Front and hind legs differ (their shins lean opposite ways):
//! the first layer has a learned per-position bias map for each ([`LegKind`]), which also
//! tells the network where each cell lies relative to the lift-off point.
//!
//! **Input.** Four planes of 15 x 15: the height `clamp(h, -1, 1) * 10` (0 where unknown),
//! the known mask (1 known, 0 unknown), and the mean and standard deviation of the scaled
//! height differences to the known neighbours (0 for unknown cells); see [`input_features`].
//! With the token `g` in the arch, layer 0 also reads the two **clearance planes**
//! (`vfa::clearance`): per cell, how far the terrain rises into the nominal swing onto it
//! and into the shin standing on it, from stencils tabulated from the nominal motion
//! ([`Cnn::set_clearance`]; the FMU builds them from its URDF at instantiation). They are
//! fixed features, as the statistics are: the network learns what to make of them.
//! Weights whose layer 0 reads two planes (the first format) still load.
//!
//! **Layers.** `arch` is a comma list of hidden layers, each `C[kK][dD]` (C output
//! channels, K x K kernel, default 3, dilation D, default 1), each with "same" zero padding
//! and a ReLU, followed by a 1 x 1 head to one channel: e.g. `8,8d2,8`. One token `mK`
//! (shared weights), `rK` (each template row its own) or `lK` (every cell its own,
//! "locally connected") adds a max-plus
//! branch of K channels whose planes join the input of the next layer in the list, e.g.
//! `16k1,m8,16k1`. The token `g` adds the clearance planes to layer 0's input. The token `c` makes the head a **criteria head**: five logits per cell,
//! one per criterion ([`CRITERIA`]), trained on the heuristics' per-criterion verdicts;
//! "passes" is then minus the largest (a cell passes when no criterion fails), an exact AND.
//!
//! **Max-plus branch.** Collisions are an "any" over distant cells: the swing or the shin
//! hits the terrain if *some* cell on its path rises above the path. A sum of products
//! (convolution) models that badly; a max-plus convolution models it directly. Channel k:
//! `m_k(c) = max_o [ g(c + o) + w_k(o) - rise_k(o) max(h_c, 0) - sink_k(o) min(h_c, 0) ]`
//! over the offsets o of a fixed window ([`MP_BACK`] rows behind to [`MP_AHEAD`] ahead,
//! [`MP_SIDE`] columns either side), where g is the scaled height (unknown cells and cells
//! beyond the template: [`MP_PAD`]) and h_c the cell's own; then a leaky ReLU
//! ([`MP_LEAK`]) of `m_k + beta_k(c)` with a learned per-position bias map, one set of
//! everything per leg kind. The swing comes from the lift-off point, so the path over the
//! template depends on where the cell is: row weights (`rK`) follow the distance to the
//! lift-off, locally connected ones (`lK`) let every cell have its own stencil. Offsets whose weight is at or below [`MP_PRUNED`] are absent
//! (training keeps the most frequent winners).
//!
//! **Weights file** (safetensors, F32, row-major): `layer0.weight` [C0, 4, K, K] (or
//! [C0, 2, K, K], the first format), `layer0.bias_map` [2, C0, 15, 15] (front, hind),
//! `layer{i}.weight` [Ci, Cin_i, K, K] and `layer{i}.bias` [Ci] for the other layers (the
//! last is the head, [1 or 5, Cin, 1, 1]); with a max-plus branch also `maxplus.weight`,
//! `maxplus.rise`, `maxplus.sink` [2, K, W] (`rK`: [2, K, 15, W], `lK`: [2, K, 225, W]; W offsets, row-major
//! over the window) and `maxplus.bias_map` [2, K, 15, 15], the layer it joins reading K
//! more channels;
//! metadata `format` = [`FORMAT`], `arch`, `threshold`, `margin_cells`, and whatever training records.
//!
//! **Cost.** Loading reads and checks the file (allocates; done once at instantiation).
//! [`Cnn::scores`] and [`Cnn::best`] allocate nothing and cannot panic: the buffers live
//! in a [`CnnScratch`] of fixed size. The inner loops run 16 lanes per template row (the
//! max-plus branch keeps all 15 rows' maxima in registers while the live offsets stream
//! past); they are compiled three times (AVX-512F, AVX2 + FMA, portable) and the widest one the CPU
//! has is picked at run time (`is_x86_feature_detected!`), so the binary runs on any
//! x86-64.

use super::clearance::{ClearanceTable, CLEARANCE_PLANES};
use super::heuristics::preference;
use super::template::{Cell, Leg, Template, TEMPLATE_CELLS, TEMPLATE_SIZE};
use safetensors::tensor::{Dtype, SafeTensors};
use std::path::Path;
use std::sync::Arc;

mod pointwise;

/// The value of the weights file's `format` metadata entry.
pub const FORMAT: &str = "hyq-vfa-cnn/1";
/// Input planes: height, known mask, and the mean and standard deviation of the height
/// differences to the known neighbours (the local statistics of the roughness criterion,
/// cheap to compute and hard for a few ReLUs to form: the network learns their thresholds).
pub const INPUT_CHANNELS: usize = 4;
/// The planes of the first weights format (height and known mask only): such a layer 0
/// reads the statistics with zero weights.
pub const BASE_INPUT_CHANNELS: usize = 2;
/// The negative slope of the max-plus gate (leaky, so a closed gate still learns).
pub const MP_LEAK: f32 = 0.1;
/// Heights are clipped to +- this, m, then scaled by [`HEIGHT_SCALE`].
pub const HEIGHT_CLIP: f32 = 1.0;
pub const HEIGHT_SCALE: f32 = 10.0;
/// Limits of the architectures this inference runs.
pub const MAX_CHANNELS: usize = 32;
pub const MAX_LAYERS: usize = 10;
/// Largest "same" padding, (K - 1) / 2 * D.
pub const MAX_PAD: usize = 4;

/// Most max-plus channels.
pub const MAX_MAXPLUS: usize = 16;
/// The max-plus window: rows behind and ahead of the cell, columns either side.
pub const MP_BACK: usize = 14;
pub const MP_AHEAD: usize = 8;
pub const MP_SIDE: usize = 7;
/// Offsets in the window.
pub const MP_WINDOW: usize = (MP_BACK + 1 + MP_AHEAD) * (2 * MP_SIDE + 1);
/// The max-plus input of unknown cells and cells beyond the template (scaled height): far
/// below anything the path can meet, so such cells never decide.
pub const MP_PAD: f32 = -100.0;
/// A max-plus weight at or below this is a pruned offset.
pub const MP_PRUNED: f32 = -1.0e4;

/// The offset (rows, columns) of window index `o`.
pub fn mp_offset(o: usize) -> (i32, i32) {
    let w = 2 * MP_SIDE + 1;
    ((o / w) as i32 - MP_BACK as i32, (o % w) as i32 - MP_SIDE as i32)
}

const N: usize = TEMPLATE_SIZE;
/// Lanes per row: a template row (15) plus one unused lane.
const LANES: usize = 16;
/// A plane with MAX_PAD zeros around the 15 x 15 interior; rows long enough for 16 lanes at any shift.
const ROW: usize = 2 * MAX_PAD + LANES;
const ROWS: usize = N + 2 * MAX_PAD;
const PLANE: usize = ROWS * ROW;
/// The padded max-plus input plane (16 lanes readable at any column offset): row length,
/// rows, size.
pub const MP_ROW: usize = 2 * MP_SIDE + LANES;
const MP_ROWS: usize = MP_BACK + N + MP_AHEAD;
pub const MP_PLANE: usize = MP_ROWS * MP_ROW;

/// Where window offset `o` of cell (0, 0) reads in the padded max-plus plane; cell (r, c)
/// reads `r * MP_ROW + c` further on.
pub fn mp_at(o: usize) -> usize {
    let (dr, dc) = mp_offset(o);
    (MP_BACK as i32 + dr) as usize * MP_ROW + (MP_SIDE as i32 + dc) as usize
}

/// Fill the interior of a padded max-plus plane from a template's features: the known
/// heights, [`MP_PAD`] for unknown cells (the border keeps whatever it holds: MP_PAD).
pub fn mp_input(features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS], g: &mut [f32; MP_PLANE]) {
    for (y, (hs, known)) in features[..TEMPLATE_CELLS].chunks_exact(N).zip(features[TEMPLATE_CELLS..].chunks_exact(N)).enumerate() {
        let o = (MP_BACK + y) * MP_ROW + MP_SIDE;
        for ((d, &h), &k) in g[o..o + N].iter_mut().zip(hs).zip(known) {
            *d = if k > 0.0 { h } else { MP_PAD };
        }
    }
}

/// Front or hind leg: the bias map of the first layer.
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

/// One hidden layer of an architecture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerSpec {
    pub channels: usize,
    pub kernel: usize,
    pub dilation: usize,
}

impl LayerSpec {
    /// "Same" padding.
    pub fn pad(&self) -> usize {
        (self.kernel - 1) / 2 * self.dilation
    }
}

/// An architecture: the hidden convolutions, the max-plus branch's channels (0: none),
/// and the layer whose input its planes join (`layers.len()`: the head's).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Arch {
    pub layers: Vec<LayerSpec>,
    pub maxplus: usize,
    pub join: usize,
    /// The head predicts each criterion's failure ([`CRITERIA`] logits) instead of one "passes" logit.
    pub criteria: bool,
    /// Whose max-plus weights: every cell's (`mK`), each row's (`rK`) or each cell's own (`lK`).
    pub tying: Tying,
    /// Layer 0 also reads the clearance planes (token `g`, `vfa::clearance`).
    pub clearance: bool,
}

/// How far the max-plus weights are shared over the template's cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Tying {
    /// One stencil for every cell (token `mK`).
    #[default]
    Shared,
    /// One stencil per template row, shared along the row (token `rK`): the swing's
    /// descent onto a cell is steeper the nearer the cell lies to the lift-off, which is a
    /// function of the row.
    Row,
    /// Every cell its own stencil (locally connected, token `lK`).
    Cell,
}

impl Tying {
    /// Weight groups per channel: 1, 15 or 225.
    pub fn groups(self) -> usize {
        match self {
            Tying::Shared => 1,
            Tying::Row => TEMPLATE_SIZE,
            Tying::Cell => TEMPLATE_CELLS,
        }
    }

    /// The weight group of cell `c` (`row * 15 + col`).
    pub fn group_of(self, c: usize) -> usize {
        c * self.groups() / TEMPLATE_CELLS
    }

    /// The shape of `maxplus.weight`, `.rise` and `.sink` for `k` channels.
    pub fn shape(self, k: usize) -> Vec<usize> {
        match self {
            Tying::Shared => vec![2, k, MP_WINDOW],
            t => vec![2, k, t.groups(), MP_WINDOW],
        }
    }

    fn token(self) -> char {
        match self {
            Tying::Shared => 'm',
            Tying::Row => 'r',
            Tying::Cell => 'l',
        }
    }
}

/// The criteria a criteria head predicts, in the order of `heuristics::Criterion`'s bits:
/// unknown, roughness, frontal collision, shin collision, reachability.
pub const CRITERIA: usize = 5;

impl Arch {
    /// Output channels of the head.
    pub fn head_channels(&self) -> usize {
        if self.criteria {
            CRITERIA
        } else {
            1
        }
    }

    /// Input channels of layer `i` (the head is `layers.len()`): layer 0 the input planes
    /// (then the clearance planes), the others the previous layer's; max-plus planes last.
    pub fn inputs(&self, i: usize) -> usize {
        let base = if i == 0 { INPUT_CHANNELS + if self.clearance { CLEARANCE_PLANES } else { 0 } } else { self.layers.get(i - 1).map_or(0, |l| l.channels) };
        base + if i == self.join { self.maxplus } else { 0 }
    }

    /// Channels the head reads.
    pub fn head_inputs(&self) -> usize {
        self.inputs(self.layers.len())
    }
}

/// Parse an architecture (`8,8d2,8k5`, `8,m8`): the hidden layers; the head is implicit.
pub fn parse_arch(s: &str) -> Result<Arch, String> {
    let mut layers = Vec::new();
    let (mut maxplus, mut join, mut criteria, mut tying, mut clearance) = (0, 0, false, Tying::Shared, false);
    for token in s.split(',').map(str::trim) {
        if token == "c" {
            criteria = true;
            continue;
        }
        if token == "g" {
            clearance = true;
            continue;
        }
        if let Some(t) = [Tying::Shared, Tying::Row, Tying::Cell].into_iter().find(|t| token.starts_with(t.token())) {
            tying = t;
            let k: usize = token[1..].parse().map_err(|_| format!("architecture '{s}': '{token}' is not mK, rK or lK (max-plus channels)"))?;
            if !(1..=MAX_MAXPLUS).contains(&k) || maxplus != 0 {
                return Err(format!("architecture '{s}': one max-plus branch of 1..{MAX_MAXPLUS} channels at most"));
            }
            maxplus = k;
            join = layers.len();
            continue;
        }
        let bad = || format!("architecture '{s}': layer '{token}' is not C[kK][dD] (e.g. 8, 8d2, 8k5) or mK");
        let digits_end = token.find(|c: char| !c.is_ascii_digit()).unwrap_or(token.len());
        let channels: usize = token[..digits_end].parse().map_err(|_| bad())?;
        let (mut kernel, mut dilation) = (3usize, 1usize);
        let mut rest = &token[digits_end..];
        while !rest.is_empty() {
            let key = rest.as_bytes()[0];
            let end = rest[1..].find(|c: char| !c.is_ascii_digit()).map_or(rest.len(), |e| e + 1);
            let v: usize = rest[1..end].parse().map_err(|_| bad())?;
            match key {
                b'k' => kernel = v,
                b'd' => dilation = v,
                _ => return Err(bad()),
            }
            rest = &rest[end..];
        }
        let spec = LayerSpec { channels, kernel, dilation };
        if !(1..=MAX_CHANNELS).contains(&channels) {
            return Err(format!("architecture '{s}': {channels} channels, expected 1..{MAX_CHANNELS}"));
        }
        if kernel % 2 == 0 || dilation == 0 || spec.pad() > MAX_PAD {
            return Err(format!("architecture '{s}': layer '{token}' needs an odd kernel and padding (K-1)/2*D <= {MAX_PAD}"));
        }
        layers.push(spec);
    }
    if layers.is_empty() || layers.len() + 1 > MAX_LAYERS {
        return Err(format!("architecture '{s}': 1..{} hidden convolutions", MAX_LAYERS - 1));
    }
    let arch = Arch { layers, maxplus, join, criteria, tying, clearance };
    if (0..=arch.layers.len()).any(|i| arch.inputs(i) > MAX_CHANNELS) {
        return Err(format!("architecture '{s}': a layer would read more than {MAX_CHANNELS} channels"));
    }
    Ok(arch)
}

/// The canonical form of an architecture.
pub fn arch_string(arch: &Arch) -> String {
    let mut parts: Vec<String> = arch
        .layers
        .iter()
        .map(|l| {
            let mut s = l.channels.to_string();
            if l.kernel != 3 {
                s += &format!("k{}", l.kernel);
            }
            if l.dilation != 1 {
                s += &format!("d{}", l.dilation);
            }
            s
        })
        .collect();
    if arch.maxplus > 0 {
        parts.insert(arch.join.min(parts.len()), format!("{}{}", arch.tying.token(), arch.maxplus));
    }
    if arch.criteria {
        parts.push("c".into());
    }
    if arch.clearance {
        parts.insert(0, "g".into());
    }
    parts.join(",")
}

/// Multiply-accumulates of one forward pass (+ head), at 15 x 15; a max-plus term counts
/// as two (its two slopes), with `offsets` live offsets per channel (the window before pruning).
pub fn macs_with(arch: &Arch, offsets: usize) -> usize {
    let mut total = 0;
    for (i, l) in arch.layers.iter().enumerate() {
        total += TEMPLATE_CELLS * arch.inputs(i) * l.channels * l.kernel * l.kernel;
    }
    total + TEMPLATE_CELLS * (arch.head_inputs() * arch.head_channels() + 2 * arch.maxplus * offsets)
}

/// [`macs_with`] the whole window.
pub fn macs(arch: &Arch) -> usize {
    macs_with(arch, MP_WINDOW)
}

/// The network's input for one template, in the left leg's frame (right legs mirrored):
/// `out[0..225]` heights, `out[225..450]` the known mask, `out[450..675]` and
/// `out[675..900]` the neighbour statistics; cell index `row * 15 + col`.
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

/// The cell of the network's (left-leg) frame that shows `cell` of a template of `leg`;
/// its own inverse.
pub fn canonical_cell(leg: Leg, cell: Cell) -> Cell {
    if leg.is_left() {
        cell
    } else {
        cell.mirrored()
    }
}

/// One layer's weights.
#[derive(Clone, Debug)]
struct Layer {
    cin: usize,
    cout: usize,
    kernel: usize,
    dilation: usize,
    /// [cout][cin][k][k]
    weight: Vec<f32>,
    /// The same, regrouped by [`blocked`].
    blocked: Vec<f32>,
    /// Regrouped for [`conv_avx512`]: blocks of `wide` output channels (8 or 16).
    blocked_wide: Vec<f32>,
    wide: usize,
    /// [cout] (zeros for layer 0, whose bias is the map)
    bias: Vec<f32>,
}

/// One live offset of a max-plus channel.
#[derive(Clone, Copy, Debug)]
struct Term {
    /// Index in the padded max-plus plane of the input cell for output row 0, column 0.
    at: usize,
    weight: f32,
    rise: f32,
    sink: f32,
}

/// One live offset of a locally connected max-plus channel for one template row: every
/// lane (cell) its own weights; lanes where it is pruned can never win.
#[derive(Clone, Copy, Debug)]
struct RowTerm {
    /// Index in the padded max-plus plane of the input cell for this row's column 0.
    at: usize,
    weight: [f32; LANES],
    rise: [f32; LANES],
    sink: [f32; LANES],
}

/// The max-plus branch's weights.
#[derive(Clone, Debug)]
struct MaxPlus {
    channels: usize,
    /// Shared weights, [kind * channels + k]: the live offsets.
    live: Vec<Vec<Term>>,
    /// Locally connected weights, [(kind * channels + k) * 15 + row]: the offsets live in some cell of the row.
    rows: Vec<Vec<RowTerm>>,
    /// [kind][k][225]
    bias_map: Vec<f32>,
}

impl MaxPlus {
    fn from_tensors(k: usize, tying: Tying, get: &dyn Fn(&str, &[usize]) -> Result<Vec<f32>, String>) -> Result<MaxPlus, String> {
        if tying != Tying::Shared {
            return Self::local_from_tensors(k, tying, get);
        }
        let shape = [2, k, MP_WINDOW];
        let (weight, rise, sink) = (get("maxplus.weight", &shape)?, get("maxplus.rise", &shape)?, get("maxplus.sink", &shape)?);
        let bias_map = get("maxplus.bias_map", &[2, k, N, N])?;
        let live = (0..2 * k)
            .map(|ch| {
                (0..MP_WINDOW)
                    .filter(|&o| weight[ch * MP_WINDOW + o] > MP_PRUNED)
                    .map(|o| {
                        let i = ch * MP_WINDOW + o;
                        // Every row's 16 lanes lie inside the plane: the SIMD kernels rely on it.
                        let at = mp_at(o);
                        debug_assert!(at + (N - 1) * MP_ROW + LANES <= MP_PLANE);
                        Term { at, weight: weight[i], rise: rise[i], sink: sink[i] }
                    })
                    .collect()
            })
            .collect::<Vec<Vec<Term>>>();
        if let Some(ch) = live.iter().position(Vec::is_empty) {
            return Err(format!("max-plus channel {} of the {} legs has no live offset", ch % k, ["front", "hind"][ch / k]));
        }
        Ok(MaxPlus { channels: k, live, rows: Vec::new(), bias_map })
    }

    /// Row or cell weights as per-row terms with a weight per lane (row weights: the same in every lane).
    fn local_from_tensors(k: usize, tying: Tying, get: &dyn Fn(&str, &[usize]) -> Result<Vec<f32>, String>) -> Result<MaxPlus, String> {
        let shape = tying.shape(k);
        let groups = tying.groups();
        let (weight, rise, sink) = (get("maxplus.weight", &shape)?, get("maxplus.rise", &shape)?, get("maxplus.sink", &shape)?);
        let bias_map = get("maxplus.bias_map", &[2, k, N, N])?;
        let mut rows = Vec::with_capacity(2 * k * N);
        for ch in 0..2 * k {
            for y in 0..N {
                let mut terms = Vec::new();
                for o in 0..MP_WINDOW {
                    let at_cell = |x: usize| (ch * groups + tying.group_of(y * N + x)) * MP_WINDOW + o;
                    if (0..N).all(|x| weight[at_cell(x)] <= MP_PRUNED) {
                        continue;
                    }
                    // The SIMD kernel reads 16 lanes from `at`: inside the plane for every row.
                    debug_assert!(mp_at(o) + y * MP_ROW + LANES <= MP_PLANE);
                    let mut t = RowTerm {
                        at: mp_at(o) + y * MP_ROW,
                        weight: [2.0 * MP_PRUNED; LANES],
                        rise: [0.0; LANES],
                        sink: [0.0; LANES],
                    };
                    for x in (0..N).filter(|&x| weight[at_cell(x)] > MP_PRUNED) {
                        (t.weight[x], t.rise[x], t.sink[x]) = (weight[at_cell(x)], rise[at_cell(x)], sink[at_cell(x)]);
                    }
                    terms.push(t);
                }
                rows.push(terms);
            }
        }
        for ch in 0..2 * k {
            for c in 0..TEMPLATE_CELLS {
                if (0..MP_WINDOW).all(|o| weight[(ch * groups + tying.group_of(c)) * MP_WINDOW + o] <= MP_PRUNED) {
                    return Err(format!("max-plus channel {} of the {} legs has no live offset at cell {c}", ch % k, ["front", "hind"][ch / k]));
                }
            }
        }
        Ok(MaxPlus { channels: k, live: Vec::new(), rows, bias_map })
    }

    /// Live offsets per channel, on average over both kinds (locally connected: per row).
    fn mean_live(&self) -> usize {
        if self.rows.is_empty() {
            self.live.iter().map(Vec::len).sum::<usize>().div_ceil(self.live.len().max(1))
        } else {
            // Every cell of a row runs all the row's terms.
            self.rows.iter().map(Vec::len).sum::<usize>().div_ceil(self.rows.len().max(1))
        }
    }
}

/// A loaded network, ready for allocation-free inference.
#[derive(Clone, Debug)]
pub struct Cnn {
    arch: Arch,
    layers: Vec<Layer>,
    maxplus: Option<MaxPlus>,
    /// [kind][c0][225]
    bias_map: Vec<f32>,
    threshold: f32,
    /// Per side (left, right), every cell in order of preference.
    order: [[Cell; TEMPLATE_CELLS]; 2],
    /// Radius of the margin, cells; its offsets (row, col).
    margin: f32,
    disk: Vec<(i32, i32)>,
    metadata: Vec<(String, String)>,
    /// The clearance planes' stencils (an arch with `g`: set by [`Cnn::set_clearance`]).
    clearance: Option<Arc<ClearanceTable>>,
    /// The layers again for the cell-by-cell choice, when the network is pointwise.
    pointwise: Option<pointwise::Pointwise>,
    /// Every cell's margin disk, for the cell-by-cell choice.
    disks: pointwise::Disks,
}

/// Scores are logits clamped to +- this: the choice only asks which side of the
/// threshold a cell is, and far from it f32 rounding of large activations is all that differs.
pub const SCORE_LIMIT: f32 = 16.0;

/// Largest safety margin, cells.
pub const MAX_MARGIN: usize = 5;

/// The offsets within `cells` of a cell, as the heuristics count them (a hair more, for exact multiples).
pub fn margin_disk(cells: f32) -> Vec<(i32, i32)> {
    let r = cells as f64 + 1e-9;
    let reach = r.floor() as i32;
    let mut out = Vec::new();
    for dr in -reach..=reach {
        for dc in -reach..=reach {
            if ((dr * dr + dc * dc) as f64) <= r * r {
                out.push((dr, dc));
            }
        }
    }
    out
}

/// Per-instance buffers of the forward pass (fixed size, any network fits).
#[derive(Clone)]
pub struct CnnScratch {
    a: Box<[f32; MAX_CHANNELS * PLANE]>,
    b: Box<[f32; MAX_CHANNELS * PLANE]>,
    /// The max-plus input, padded with [`MP_PAD`].
    mp: Box<[f32; MP_PLANE]>,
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
    /// Allocates once (about 140 kB); the padding stays zero (or [`MP_PAD`]) for its whole life.
    pub fn new() -> Self {
        let zeros = || -> Box<[f32; MAX_CHANNELS * PLANE]> {
            vec![0.0f32; MAX_CHANNELS * PLANE].into_boxed_slice().try_into().unwrap_or_else(|_| unreachable!())
        };
        let mp = vec![MP_PAD; MP_PLANE].into_boxed_slice().try_into().unwrap_or_else(|_| unreachable!());
        Self { a: zeros(), b: zeros(), mp }
    }
}

/// The tensors of a network, as the trainer hands them over (name, shape, values).
pub type NamedTensor = (String, Vec<usize>, Vec<f32>);

impl Cnn {
    /// Read a weights file (see the module documentation).
    pub fn load(path: &Path) -> Result<Cnn, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read CNN weights {}: {e}", path.display()))?;
        Self::from_bytes(&bytes).map_err(|e| format!("CNN weights {}: {e}", path.display()))
    }

    /// Parse the bytes of a weights file.
    pub fn from_bytes(bytes: &[u8]) -> Result<Cnn, String> {
        let st = SafeTensors::deserialize(bytes).map_err(|e| format!("not a safetensors file ({e})"))?;
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| format!("not a safetensors file ({e})"))?;
        let mut metadata: Vec<(String, String)> = header.metadata().clone().unwrap_or_default().into_iter().collect();
        metadata.sort();
        let meta = |k: &str| metadata.iter().find(|(key, _)| key == k).map(|(_, v)| v.as_str());
        match meta("format") {
            Some(FORMAT) => {}
            Some(f) => return Err(format!("its format is '{f}', expected {FORMAT}")),
            None => return Err(format!("it has no 'format' metadata (expected {FORMAT})")),
        }
        let arch = parse_arch(meta("arch").ok_or("it has no 'arch' metadata")?)?;
        let threshold: f32 = match meta("threshold") {
            Some(t) => t.parse().map_err(|_| format!("threshold '{t}' is not a number"))?,
            None => 0.0,
        };
        let margin: f32 = match meta("margin_cells") {
            Some(t) => t.parse().map_err(|_| format!("margin_cells '{t}' is not a number"))?,
            None => 0.0,
        };
        let mut tensors = Vec::new();
        for (name, view) in st.tensors() {
            if view.dtype() != Dtype::F32 {
                return Err(format!("tensor '{name}' is {:?}, expected F32", view.dtype()));
            }
            let values = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
            tensors.push((name, view.shape().to_vec(), values));
        }
        let mut cnn = Self::from_tensors(&arch, &tensors, threshold, metadata)?;
        cnn.set_margin(margin)?;
        Ok(cnn)
    }

    /// Build from named tensors (the trainer's export); checks every shape and value.
    pub fn from_tensors(
        arch: &Arch,
        tensors: &[NamedTensor],
        threshold: f32,
        metadata: Vec<(String, String)>,
    ) -> Result<Cnn, String> {
        let get = |name: &str, shape: &[usize]| -> Result<Vec<f32>, String> {
            let (_, s, v) = tensors.iter().find(|(n, _, _)| n == name).ok_or_else(|| format!("it has no tensor '{name}'"))?;
            if s.as_slice() != shape {
                return Err(format!("tensor '{name}' has shape {s:?}, expected {shape:?}"));
            }
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(format!("tensor '{name}' holds {x}"));
            }
            Ok(v.clone())
        };
        if arch.layers.is_empty() || arch.layers.len() + 1 > MAX_LAYERS {
            return Err(format!("{} hidden layers, expected 1..{}", arch.layers.len(), MAX_LAYERS - 1));
        }
        if arch.maxplus > MAX_MAXPLUS || arch.join > arch.layers.len() || (0..=arch.layers.len()).any(|i| arch.inputs(i) > MAX_CHANNELS) {
            return Err(format!("{} max-plus channels joining layer {} is outside the limits of this inference", arch.maxplus, arch.join));
        }
        let head = LayerSpec { channels: arch.head_channels(), kernel: 1, dilation: 1 };
        let mut layers = Vec::new();
        let mut bias_map = Vec::new();
        for (i, spec) in arch.layers.iter().chain(std::iter::once(&head)).enumerate() {
            let cin = arch.inputs(i);
            if spec.channels > MAX_CHANNELS || spec.pad() > MAX_PAD || spec.kernel % 2 == 0 {
                return Err(format!("layer {i} ({spec:?}) is outside the limits of this inference"));
            }
            let k = spec.kernel;
            let name = format!("layer{i}.weight");
            let legacy = i == 0 && tensors.iter().any(|(n, s, _)| *n == name && s.get(1) == Some(&(cin - INPUT_CHANNELS + BASE_INPUT_CHANNELS)));
            let weight = if legacy {
                // The first format: the statistics planes get zero weights.
                let base = cin - INPUT_CHANNELS + BASE_INPUT_CHANNELS;
                let w = get(&name, &[spec.channels, base, k, k])?;
                let mut full = vec![0.0; spec.channels * cin * k * k];
                for co in 0..spec.channels {
                    for ci in 0..base {
                        let (src, dst) = ((co * base + ci) * k * k, (co * cin + ci) * k * k);
                        full[dst..dst + k * k].copy_from_slice(&w[src..src + k * k]);
                    }
                }
                full
            } else {
                get(&name, &[spec.channels, cin, k, k])?
            };
            let bias = if i == 0 {
                bias_map = get("layer0.bias_map", &[2, spec.channels, N, N])?;
                vec![0.0; spec.channels]
            } else {
                get(&format!("layer{i}.bias"), &[spec.channels])?
            };
            let blocked_narrow = blocked(&weight, spec.channels, cin, k, BLOCK);
            let wide = if spec.channels <= 8 { 8 } else { 16 };
            let blocked_wide = blocked(&weight, spec.channels, cin, k, wide);
            layers.push(Layer { cin, cout: spec.channels, kernel: k, dilation: spec.dilation, weight, blocked: blocked_narrow, blocked_wide, wide, bias });
        }
        if !threshold.is_finite() {
            return Err(format!("threshold {threshold} is not finite"));
        }
        let ordered = |leg: Leg| {
            let mut cells: [Cell; TEMPLATE_CELLS] = std::array::from_fn(|i| Cell { row: i / N, col: i % N });
            cells.sort_by_key(|&c| preference(leg, c));
            cells
        };
        let order = [ordered(Leg::LF), ordered(Leg::RF)];
        let maxplus = if arch.maxplus > 0 { Some(MaxPlus::from_tensors(arch.maxplus, arch.tying, &get)?) } else { None };
        let mut net = Cnn {
            arch: arch.clone(),
            layers,
            maxplus,
            bias_map,
            threshold,
            order,
            margin: 0.0,
            disk: Vec::new(),
            metadata,
            clearance: None,
            pointwise: None,
            disks: pointwise::Disks::new(&[(0, 0)], &order),
        };
        net.pointwise = pointwise::Pointwise::of(&net);
        Ok(net)
    }

    /// The stencils of the clearance planes: built from the heuristics the network was
    /// trained on (their defaults), once per process or instance. Without them a network
    /// that reads the planes predicts no safe cell.
    pub fn set_clearance(&mut self, table: Arc<ClearanceTable>) {
        self.clearance = Some(table);
    }

    pub fn clearance(&self) -> Option<&Arc<ClearanceTable>> {
        self.clearance.as_ref()
    }

    /// The safety margin, in cells: a cell's safety logit is the least "passes" logit
    /// within this radius (the heuristics' criterion 5 as a fixed min-pooling).
    pub fn set_margin(&mut self, cells: f32) -> Result<(), String> {
        if !(cells.is_finite() && (0.0..=MAX_MARGIN as f32).contains(&cells)) {
            return Err(format!("margin_cells {cells} must be within 0..{MAX_MARGIN}"));
        }
        self.margin = cells;
        self.disk = margin_disk(cells);
        self.disks = pointwise::Disks::new(&self.disk, &self.order);
        Ok(())
    }

    pub fn margin(&self) -> f32 {
        self.margin
    }

    pub fn arch(&self) -> &Arch {
        &self.arch
    }

    pub fn threshold(&self) -> f32 {
        self.threshold
    }

    /// Change the logit above which a cell counts as safe.
    pub fn set_threshold(&mut self, threshold: f32) -> Result<(), String> {
        if !threshold.is_finite() {
            return Err(format!("threshold {threshold} is not finite"));
        }
        self.threshold = threshold;
        Ok(())
    }

    /// Layer `i`'s weights as the forward pass uses them (a first-format layer 0 already
    /// upgraded) and their shape [cout, cin, k, k]; the head is the last layer.
    pub fn layer_weights(&self, i: usize) -> Option<(&[f32], [usize; 4])> {
        self.layers.get(i).map(|l| (&l.weight[..], [l.cout, l.cin, l.kernel, l.kernel]))
    }

    /// Multiply-accumulates per template (max-plus: the live offsets; clearance planes: a
    /// stencil entry counts as two, its interpolation and its comparison).
    pub fn macs(&self) -> usize {
        let clearance = if self.arch.clearance { self.clearance.as_ref().map_or(0, |t| t.macs()) } else { 0 };
        macs_with(&self.arch, self.maxplus.as_ref().map_or(0, MaxPlus::mean_live)) + clearance
    }

    /// A metadata entry of the weights file.
    pub fn metadata(&self, key: &str) -> Option<&str> {
        self.metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// The per-cell safety logits of a template, in the template's frame (index
    /// `row * 15 + col`), clamped to +- [`SCORE_LIMIT`]. Allocation-free.
    pub fn scores(&self, t: &Template, scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F.
                return unsafe { self.forward_avx512(t, scratch, out) };
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU has AVX2 and FMA.
                return unsafe { self.forward_avx2(t, scratch, out) };
            }
        }
        self.forward::<false, false>(t, scratch, out)
    }

    /// The portable forward pass (no SIMD beyond what the baseline target has), for tests.
    pub fn scores_portable(&self, t: &Template, scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        self.forward::<false, false>(t, scratch, out)
    }

    /// The foothold the network picks: the cell predicted safe nearest the nominal one;
    /// None when it predicts no safe cell. Allocation-free. A pointwise network (every
    /// layer 1 x 1) looks at the cells the choice needs only (`cnn/pointwise.rs`,
    /// [`Cnn::chooses_cell_by_cell`]), with the same result as [`Cnn::best_of_all`].
    pub fn best(&self, t: &Template, scratch: &mut CnnScratch) -> Option<Cell> {
        match self.choose_pointwise(t) {
            Some(choice) => choice,
            None => self.best_of_all(t, scratch),
        }
    }

    /// [`Cnn::best`] from the scores of all 225 cells.
    pub fn best_of_all(&self, t: &Template, scratch: &mut CnnScratch) -> Option<Cell> {
        let mut s = [0.0; TEMPLATE_CELLS];
        self.scores(t, scratch, &mut s);
        self.select(t.leg, &s)
    }

    /// The selection rule on given scores (template frame).
    pub fn select(&self, leg: Leg, scores: &[f32; TEMPLATE_CELLS]) -> Option<Cell> {
        let side = !leg.is_left() as usize;
        self.order[side].iter().copied().find(|c| scores[c.index()] > self.threshold)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn forward_avx512(&self, t: &Template, scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        self.forward::<true, true>(t, scratch, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2(&self, t: &Template, scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        self.forward::<true, false>(t, scratch, out)
    }

    /// The forward pass; `FMA`: fused multiply-add and AVX2 (only where the CPU has them);
    /// `WIDE`: AVX-512F.
    #[inline(always)]
    fn forward<const FMA: bool, const WIDE: bool>(&self, t: &Template, scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        let mut features = [0.0f32; INPUT_CHANNELS * TEMPLATE_CELLS];
        input_features(t, &mut features);
        let (a, b) = (&mut scratch.a[..], &mut scratch.b[..]);
        into_padded(&features, a, 0);
        let kind = LegKind::of(t.leg) as usize;
        if self.arch.clearance {
            let Some(table) = &self.clearance else {
                out.fill(-SCORE_LIMIT);
                return;
            };
            let mut planes = [0.0f32; CLEARANCE_PLANES * TEMPLATE_CELLS];
            table.planes(LegKind::of(t.leg), &features, &mut planes);
            into_padded(&planes, a, INPUT_CHANNELS);
        }
        let last = self.layers.len() - 1;
        let (mut src, mut dst) = (a, b);
        for (i, layer) in self.layers.iter().enumerate() {
            if i == self.arch.join {
                if let Some(mp) = &self.maxplus {
                    mp_input(&features, &mut scratch.mp);
                    maxplus::<FMA, WIDE>(mp, kind, &scratch.mp, &features, src, self.arch.inputs(i) - mp.channels);
                }
            }
            let map = if i == 0 { self.bias_map.get(kind * layer.cout * TEMPLATE_CELLS..(kind + 1) * layer.cout * TEMPLATE_CELLS) } else { None };
            #[cfg(target_arch = "x86_64")]
            if WIDE {
                // SAFETY: WIDE is set only by the AVX-512F entry point.
                unsafe {
                    match layer.wide {
                        8 => conv_avx512::<8>(layer, map, src, dst, i != last),
                        _ => conv_avx512::<16>(layer, map, src, dst, i != last),
                    }
                }
            } else if FMA {
                // SAFETY: FMA is set only by the AVX2+FMA and AVX-512F entry points.
                unsafe { conv_avx2(layer, map, src, dst, i != last) };
            } else {
                conv::<FMA>(layer, map, src, dst, i != last);
            }
            #[cfg(not(target_arch = "x86_64"))]
            conv::<FMA>(layer, map, src, dst, i != last);
            std::mem::swap(&mut src, &mut dst);
        }
        // The head's planes are in `src` now, in the left-leg frame. A criteria head's
        // "passes" is that no criterion fails: minus the largest failure logit. Then the
        // margin's min-pooling (symmetric, so in either frame) makes "passes" logits safety
        // logits: rows of 16 lanes over a copy whose border never wins a min.
        let mut pp = [[f32::INFINITY; PP_ROW]; PP_ROWS];
        let criteria = if self.arch.criteria { CRITERIA } else { 1 };
        let sign = if self.arch.criteria { -1.0 } else { 1.0 };
        for (y, row) in pp[MAX_MARGIN..MAX_MARGIN + N].iter_mut().enumerate() {
            // Whole rows of 16 lanes (the 16th is padding): the loops vectorise.
            let o = (MAX_PAD + y) * ROW + MAX_PAD;
            let lanes = |j: usize| src.get(j * PLANE + o..).and_then(|s| s.first_chunk::<LANES>()).copied().unwrap_or([0.0; LANES]);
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
        let disk = if self.disk.is_empty() { &[(0, 0)][..] } else { &self.disk[..] };
        let mut safe = [[f32::INFINITY; LANES]; N];
        #[cfg(target_arch = "x86_64")]
        if WIDE {
            // SAFETY: WIDE is set only by the AVX-512F entry point.
            unsafe { erode_avx512(&pp, disk, &mut safe) };
        } else {
            erode(&pp, disk, &mut safe);
        }
        #[cfg(not(target_arch = "x86_64"))]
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

/// [`erode`] with one zmm register per row.
///
/// # Safety
/// The CPU has AVX-512F. (Offsets beyond MAX_MARGIN are skipped, so every load is inside `pp`.)
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn erode_avx512(pp: &Passes, disk: &[(i32, i32)], safe: &mut Rows) {
    use std::arch::x86_64::*;
    let reach = MAX_MARGIN as i32;
    if disk.iter().any(|(dr, dc)| dr.abs() > reach || dc.abs() > reach) {
        return erode(pp, disk, safe);
    }
    for (y, v) in safe.iter_mut().enumerate() {
        let mut m = _mm512_set1_ps(f32::INFINITY);
        for &(dr, dc) in disk {
            let row = pp.as_ptr().add((reach + y as i32 + dr) as usize) as *const f32;
            m = _mm512_min_ps(m, _mm512_loadu_ps(row.add((reach + dc) as usize)));
        }
        _mm512_storeu_ps(v.as_mut_ptr(), m);
    }
}

/// The max-plus branch (module documentation) into planes `first..first + K` of `out`.
#[inline(always)]
fn maxplus<const FMA: bool, const WIDE: bool>(
    mp: &MaxPlus,
    kind: usize,
    g: &[f32; MP_PLANE],
    features: &[f32; INPUT_CHANNELS * TEMPLATE_CELLS],
    out: &mut [f32],
    first: usize,
) {
    let (mut pos, mut neg) = ([[0.0f32; LANES]; N], [[0.0f32; LANES]; N]);
    for (y, hs) in features[..TEMPLATE_CELLS].chunks_exact(N).enumerate() {
        for (x, &h) in hs.iter().enumerate() {
            pos[y][x] = h.max(0.0);
            neg[y][x] = h.min(0.0);
        }
    }
    for k in 0..mp.channels {
        let ch = kind * mp.channels + k;
        let mut acc = [[f32::NEG_INFINITY; LANES]; N];
        if let Some(rows) = mp.rows.get(ch * N..(ch + 1) * N) {
            #[cfg(target_arch = "x86_64")]
            if WIDE {
                // SAFETY: WIDE is set only by the AVX-512F entry point; every row term reads
                // within the plane (checked at load, `RowTerm::at`).
                unsafe { local_terms_avx512(rows, g, &pos, &neg, &mut acc) };
            } else {
                local_terms::<FMA>(rows, g, &pos, &neg, &mut acc);
            }
            #[cfg(not(target_arch = "x86_64"))]
            local_terms::<FMA>(rows, g, &pos, &neg, &mut acc);
        }
        let terms = mp.live.get(ch).map_or(&[][..], Vec::as_slice);
        #[cfg(target_arch = "x86_64")]
        if WIDE {
            // SAFETY: WIDE is set only by the AVX-512F entry point; every term reads within
            // the plane (checked at load, `Term::at`).
            unsafe { shared_terms_avx512(terms, g, &pos, &neg, &mut acc) };
        } else if FMA {
            // SAFETY: FMA is set only by the AVX2 + FMA (and AVX-512F) entry points; as above.
            unsafe { shared_terms_avx2(terms, g, &pos, &neg, &mut acc) };
        } else {
            shared_terms(terms, g, &pos, &neg, &mut acc);
        }
        #[cfg(not(target_arch = "x86_64"))]
        shared_terms(terms, g, &pos, &neg, &mut acc);
        let Some(bias) = mp.bias_map.get(ch * TEMPLATE_CELLS..(ch + 1) * TEMPLATE_CELLS) else { return };
        let plane = (first + k) * PLANE;
        let Some(dst) = out.get_mut(plane..plane + PLANE) else { return };
        #[cfg(target_arch = "x86_64")]
        if WIDE {
            // SAFETY: WIDE is set only by the AVX-512F entry point (sizes checked inside).
            unsafe { gate_avx512(&acc, bias, dst) };
            continue;
        }
        gate(&acc, bias, dst);
    }
}

/// Planes of 15 x 15 into the padded planes `first..` of `dst` (the padding untouched).
fn into_padded(planes: &[f32], dst: &mut [f32], first: usize) {
    for (c, plane) in planes.chunks_exact(TEMPLATE_CELLS).enumerate() {
        let Some(d) = dst.get_mut((first + c) * PLANE..(first + c + 1) * PLANE) else { return };
        for (y, row) in plane.chunks_exact(N).enumerate() {
            let o = (MAX_PAD + y) * ROW + MAX_PAD;
            d[o..o + N].copy_from_slice(row);
        }
    }
}

/// A max-plus channel's per-position bias and leaky gate into its padded output plane.
fn gate(acc: &Rows, bias: &[f32], dst: &mut [f32]) {
    for (y, (a, b)) in acc.iter().zip(bias.chunks_exact(N)).enumerate() {
        let o = (MAX_PAD + y) * ROW + MAX_PAD;
        let Some(d) = dst.get_mut(o..o + N) else { return };
        for ((d, &av), &bv) in d.iter_mut().zip(a).zip(b) {
            let v = av + bv;
            *d = if v > 0.0 { v } else { MP_LEAK * v };
        }
    }
}

/// [`gate`] one row per zmm register (the scalar loop does not vectorise over 15 lanes):
/// max(v, leak v) is the leaky gate for a leak below 1.
///
/// # Safety
/// The CPU has AVX-512F. (Sizes are checked here.)
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn gate_avx512(acc: &Rows, bias: &[f32], dst: &mut [f32]) {
    use std::arch::x86_64::*;
    const ROW_MASK: __mmask16 = (1 << N) - 1;
    if bias.len() < TEMPLATE_CELLS || dst.len() < PLANE {
        return;
    }
    let leak = _mm512_set1_ps(MP_LEAK);
    for (y, a) in acc.iter().enumerate() {
        let v = _mm512_add_ps(_mm512_loadu_ps(a.as_ptr()), _mm512_maskz_loadu_ps(ROW_MASK, bias.as_ptr().add(y * N)));
        _mm512_mask_storeu_ps(dst.as_mut_ptr().add((MAX_PAD + y) * ROW + MAX_PAD), ROW_MASK, _mm512_max_ps(v, _mm512_mul_ps(v, leak)));
    }
}

type Rows = [[f32; LANES]; N];

/// Shared max-plus terms into `acc`, portable.
fn shared_terms(terms: &[Term], g: &[f32; MP_PLANE], pos: &Rows, neg: &Rows, acc: &mut Rows) {
    for t in terms {
        for (y, a) in acc.iter_mut().enumerate() {
            let src: &[f32; LANES] = g[(t.at + y * MP_ROW).min(MP_PLANE)..].first_chunk().unwrap_or(&[MP_PAD; LANES]);
            for lane in 0..LANES {
                let v = src[lane] - t.rise * pos[y][lane] - t.sink * neg[y][lane] + t.weight;
                a[lane] = if v > a[lane] { v } else { a[lane] };
            }
        }
    }
}

/// Locally connected max-plus terms into `acc`: every lane (cell) its own weights.
#[inline(always)]
fn local_terms<const FMA: bool>(rows: &[Vec<RowTerm>], g: &[f32; MP_PLANE], pos: &Rows, neg: &Rows, acc: &mut Rows) {
    for (y, (a, terms)) in acc.iter_mut().zip(rows).enumerate() {
        for t in terms {
            let src: &[f32; LANES] = g[t.at.min(MP_PLANE)..].first_chunk().unwrap_or(&[MP_PAD; LANES]);
            for lane in 0..LANES {
                let v = if FMA {
                    (-t.rise[lane]).mul_add(pos[y][lane], (-t.sink[lane]).mul_add(neg[y][lane], src[lane])) + t.weight[lane]
                } else {
                    src[lane] - t.rise[lane] * pos[y][lane] - t.sink[lane] * neg[y][lane] + t.weight[lane]
                };
                a[lane] = if v > a[lane] { v } else { a[lane] };
            }
        }
    }
}

/// [`local_terms`] with FMA: four running maxima per row, so the max's latency does not
/// serialise a row's terms.
///
/// # Safety
/// The CPU has AVX-512F; `t.at + 16 <= MP_PLANE` for every row term.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn local_terms_avx512(rows: &[Vec<RowTerm>], g: &[f32; MP_PLANE], pos: &Rows, neg: &Rows, acc: &mut Rows) {
    use std::arch::x86_64::*;
    for (y, (a, terms)) in acc.iter_mut().zip(rows).enumerate() {
        let (p, q) = (_mm512_loadu_ps(pos[y].as_ptr()), _mm512_loadu_ps(neg[y].as_ptr()));
        let term = |t: &RowTerm| {
            let src = _mm512_loadu_ps(g.as_ptr().add(t.at));
            let v = _mm512_fnmadd_ps(_mm512_loadu_ps(t.rise.as_ptr()), p, _mm512_fnmadd_ps(_mm512_loadu_ps(t.sink.as_ptr()), q, src));
            _mm512_add_ps(v, _mm512_loadu_ps(t.weight.as_ptr()))
        };
        let mut m = [_mm512_loadu_ps(a.as_ptr()), _mm512_set1_ps(f32::NEG_INFINITY), _mm512_set1_ps(f32::NEG_INFINITY), _mm512_set1_ps(f32::NEG_INFINITY)];
        let mut quads = terms.chunks_exact(4);
        for four in &mut quads {
            for (mi, t) in m.iter_mut().zip(four) {
                *mi = _mm512_max_ps(*mi, term(t));
            }
        }
        for t in quads.remainder() {
            m[0] = _mm512_max_ps(m[0], term(t));
        }
        _mm512_storeu_ps(a.as_mut_ptr(), _mm512_max_ps(_mm512_max_ps(m[0], m[1]), _mm512_max_ps(m[2], m[3])));
    }
}

/// Shared max-plus terms into `acc`: the 15 rows' maxima stay in 15 zmm registers while
/// the terms stream past.
///
/// # Safety
/// The CPU has AVX-512F; `t.at + 14 * MP_ROW + 16 <= MP_PLANE` for every term.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn shared_terms_avx512(terms: &[Term], g: &[f32; MP_PLANE], pos: &Rows, neg: &Rows, acc: &mut Rows) {
    use std::arch::x86_64::*;
    let mut a: [__m512; N] = std::array::from_fn(|y| _mm512_loadu_ps(acc[y].as_ptr()));
    for t in terms {
        let (w, r, s) = (_mm512_set1_ps(t.weight), _mm512_set1_ps(-t.rise), _mm512_set1_ps(-t.sink));
        let base = g.as_ptr().add(t.at);
        for (y, ay) in a.iter_mut().enumerate() {
            let src = _mm512_loadu_ps(base.add(y * MP_ROW));
            let v = _mm512_fmadd_ps(r, _mm512_loadu_ps(pos[y].as_ptr()), _mm512_fmadd_ps(s, _mm512_loadu_ps(neg[y].as_ptr()), src));
            *ay = _mm512_max_ps(*ay, _mm512_add_ps(v, w));
        }
    }
    for (y, ay) in a.iter().enumerate() {
        _mm512_storeu_ps(acc[y].as_mut_ptr(), *ay);
    }
}

/// [`shared_terms_avx512`] in two passes of 8 lanes.
///
/// # Safety
/// The CPU has AVX2 and FMA; as [`shared_terms_avx512`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn shared_terms_avx2(terms: &[Term], g: &[f32; MP_PLANE], pos: &Rows, neg: &Rows, acc: &mut Rows) {
    use std::arch::x86_64::*;
    for half in [0, 8] {
        let mut a: [__m256; N] = std::array::from_fn(|y| _mm256_loadu_ps(acc[y].as_ptr().add(half)));
        for t in terms {
            let (w, r, s) = (_mm256_set1_ps(t.weight), _mm256_set1_ps(-t.rise), _mm256_set1_ps(-t.sink));
            let base = g.as_ptr().add(t.at + half);
            for (y, ay) in a.iter_mut().enumerate() {
                let src = _mm256_loadu_ps(base.add(y * MP_ROW));
                let v = _mm256_fmadd_ps(r, _mm256_loadu_ps(pos[y].as_ptr().add(half)), _mm256_fmadd_ps(s, _mm256_loadu_ps(neg[y].as_ptr().add(half)), src));
                *ay = _mm256_max_ps(*ay, _mm256_add_ps(v, w));
            }
        }
        for (y, ay) in a.iter().enumerate() {
            _mm256_storeu_ps(acc[y].as_mut_ptr().add(half), *ay);
        }
    }
}

/// Output channels computed together: each input load feeds this many accumulators.
const BLOCK: usize = 4;

/// The weights of a layer regrouped for [`conv`]: [cout / block][cin][k][k][block], the
/// output channels padded with zeros to a multiple of the block.
fn blocked(weight: &[f32], cout: usize, cin: usize, k: usize, block: usize) -> Vec<f32> {
    let blocks = cout.div_ceil(block);
    let mut out = vec![0.0; blocks * cin * k * k * block];
    for co in 0..cout {
        for tap in 0..cin * k * k {
            out[((co / block) * cin * k * k + tap) * block + co % block] = weight[co * cin * k * k + tap];
        }
    }
    out
}

/// [`conv`] for AVX-512F: B output channels (8 or 16) of one row in B zmm registers, each
/// input row loaded once for all of them.
///
/// # Safety
/// The CPU has AVX-512F. (Sizes are checked here: a layer that does not fit returns.)
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn conv_avx512<const B: usize>(l: &Layer, map: Option<&[f32]>, input: &[f32], output: &mut [f32], relu: bool) {
    use std::arch::x86_64::*;
    let (k, d) = (l.kernel, l.dilation);
    let pad = (k - 1) / 2 * d;
    let taps = l.cin * k * k;
    let blocks = l.cout.div_ceil(B);
    // Every load below stays inside these bounds: rows and columns within the padding.
    if pad > MAX_PAD || l.wide != B || input.len() < l.cin * PLANE || output.len() < l.cout * PLANE || l.blocked_wide.len() < blocks * taps * B || l.bias.len() < l.cout {
        return;
    }
    if map.is_some_and(|m| m.len() < l.cout * TEMPLATE_CELLS) {
        return;
    }
    const ROW_MASK: __mmask16 = (1 << N) - 1;
    for blk in 0..blocks {
        let channels = (l.cout - blk * B).min(B);
        for y in 0..N {
            let mut acc = [_mm512_setzero_ps(); B];
            for (b, a) in acc.iter_mut().enumerate().take(channels) {
                let co = blk * B + b;
                *a = match map {
                    Some(m) => _mm512_maskz_loadu_ps(ROW_MASK, m.as_ptr().add(co * TEMPLATE_CELLS + y * N)),
                    None => _mm512_set1_ps(*l.bias.get_unchecked(co)),
                };
            }
            let mut wp = l.blocked_wide.as_ptr().add(blk * taps * B);
            for ci in 0..l.cin {
                for ky in 0..k {
                    let row = input.as_ptr().add(ci * PLANE + (MAX_PAD + y + ky * d - pad) * ROW + MAX_PAD - pad);
                    for kx in 0..k {
                        let src = _mm512_loadu_ps(row.add(kx * d));
                        for (b, a) in acc.iter_mut().enumerate() {
                            *a = _mm512_fmadd_ps(_mm512_set1_ps(*wp.add(b)), src, *a);
                        }
                        wp = wp.add(B);
                    }
                }
            }
            for (b, a) in acc.iter().enumerate().take(channels) {
                let v = if relu { _mm512_max_ps(*a, _mm512_setzero_ps()) } else { *a };
                _mm512_mask_storeu_ps(output.as_mut_ptr().add((blk * B + b) * PLANE + (MAX_PAD + y) * ROW + MAX_PAD), ROW_MASK, v);
            }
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
unsafe fn conv_avx2(l: &Layer, map: Option<&[f32]>, input: &[f32], output: &mut [f32], relu: bool) {
    use std::arch::x86_64::*;
    let (k, d) = (l.kernel, l.dilation);
    let pad = (k - 1) / 2 * d;
    let taps = l.cin * k * k;
    let blocks = l.cout.div_ceil(BLOCK);
    // Every load below stays inside these bounds: rows and columns within the padding.
    if pad > MAX_PAD || input.len() < l.cin * PLANE || output.len() < l.cout * PLANE || l.blocked.len() < blocks * taps * BLOCK || l.bias.len() < l.cout {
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
            let mut wp = l.blocked.as_ptr().add(blk * taps * BLOCK);
            for ci in 0..l.cin {
                for ky in 0..k {
                    let row = input.as_ptr().add(ci * PLANE + (MAX_PAD + y + ky * d - pad) * ROW + MAX_PAD - pad);
                    for kx in 0..k {
                        let src = [_mm256_loadu_ps(row.add(kx * d)), _mm256_loadu_ps(row.add(kx * d + 8))];
                        for (b, a) in acc.iter_mut().enumerate() {
                            let w = _mm256_broadcast_ss(&*wp.add(b));
                            a[0] = _mm256_fmadd_ps(w, src[0], a[0]);
                            a[1] = _mm256_fmadd_ps(w, src[1], a[1]);
                        }
                        wp = wp.add(BLOCK);
                    }
                }
            }
            for (b, a) in acc.iter().enumerate().take(channels) {
                let v = if relu { [_mm256_max_ps(a[0], _mm256_setzero_ps()), _mm256_max_ps(a[1], _mm256_setzero_ps())] } else { *a };
                let dst = output.as_mut_ptr().add((blk * BLOCK + b) * PLANE + (MAX_PAD + y) * ROW + MAX_PAD);
                _mm256_storeu_ps(dst, v[0]);
                _mm256_maskstore_ps(dst.add(8), tail, v[1]);
            }
        }
    }
}

/// One "same" convolution of padded planes, 16 lanes per output row and BLOCK output
/// channels at a time, ReLU if asked. `map`: a per-position bias [cout][225] instead of
/// the layer's scalar bias.
#[inline(always)]
fn conv<const FMA: bool>(l: &Layer, map: Option<&[f32]>, input: &[f32], output: &mut [f32], relu: bool) {
    let (k, d) = (l.kernel, l.dilation);
    let pad = (k - 1) / 2 * d;
    let taps = l.cin * k * k;
    for blk in 0..l.cout.div_ceil(BLOCK) {
        let Some(w) = l.blocked.get(blk * taps * BLOCK..(blk + 1) * taps * BLOCK) else { return };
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
            let mut wi = w.chunks_exact(BLOCK);
            for ci in 0..l.cin {
                let Some(plane) = input.get(ci * PLANE..(ci + 1) * PLANE) else { return };
                for ky in 0..k {
                    let start = (MAX_PAD + y + ky * d - pad) * ROW + MAX_PAD - pad;
                    let Some(row) = plane.get(start..start + ROW - (MAX_PAD - pad)) else { return };
                    for kx in 0..k {
                        let Some(wv) = wi.next() else { return };
                        let Some(src) = row.get(kx * d..kx * d + LANES) else { return };
                        let Ok(src) = <&[f32; LANES]>::try_from(src) else { return };
                        for b in 0..BLOCK {
                            let wb = wv[b];
                            let a = &mut acc[b];
                            for lane in 0..LANES {
                                a[lane] = if FMA { wb.mul_add(src[lane], a[lane]) } else { a[lane] + wb * src[lane] };
                            }
                        }
                    }
                }
            }
            for (b, a) in acc.iter().enumerate().take(channels) {
                let o = (blk * BLOCK + b) * PLANE + (MAX_PAD + y) * ROW + MAX_PAD;
                if let Some(dst) = output.get_mut(o..o + N) {
                    for (dv, &av) in dst.iter_mut().zip(a) {
                        *dv = if relu { av.max(0.0) } else { av };
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A network with seeded pseudo-random weights (a tiny LCG; no dependencies).
    pub(crate) fn random_net(arch: &str, seed: u64) -> Cnn {
        let parsed = parse_arch(arch).unwrap();
        let layers = parsed.layers.clone();
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        let mut tensors = Vec::new();
        let head = LayerSpec { channels: parsed.head_channels(), kernel: 1, dilation: 1 };
        for (i, l) in layers.iter().chain(std::iter::once(&head)).enumerate() {
            let cin = parsed.inputs(i);
            let n = l.channels * cin * l.kernel * l.kernel;
            tensors.push((format!("layer{i}.weight"), vec![l.channels, cin, l.kernel, l.kernel], (0..n).map(|_| next()).collect()));
            if i == 0 {
                tensors.push(("layer0.bias_map".into(), vec![2, l.channels, N, N], (0..2 * l.channels * 225).map(|_| next()).collect()));
            } else {
                tensors.push((format!("layer{i}.bias"), vec![l.channels], (0..l.channels).map(|_| next()).collect()));
            }
        }
        let k = parsed.maxplus;
        if k > 0 {
            let shape = parsed.tying.shape(k);
            let n: usize = shape.iter().product();
            // Heights around 0..1 (scaled): weights that let some offsets win, prune a third
            // (locally connected: offsets 2 and 5 of each cell stay, so every cell has some).
            let w: Vec<f32> = (0..n).map(|i| if i % 3 == 0 && i % MP_WINDOW != 2 { MP_PRUNED } else { 2.0 * next() - 0.5 }).collect();
            tensors.push(("maxplus.weight".into(), shape.clone(), w));
            tensors.push(("maxplus.rise".into(), shape.clone(), (0..n).map(|_| next() + 0.5).collect()));
            tensors.push(("maxplus.sink".into(), shape, (0..n).map(|_| next() + 0.5).collect()));
            tensors.push(("maxplus.bias_map".into(), vec![2, k, N, N], (0..2 * k * 225).map(|_| next()).collect()));
        }
        Cnn::from_tensors(&parsed, &tensors, 0.0, vec![]).unwrap()
    }

    /// The max-plus branch straight from its definition, f64: [k][225] after the gate.
    fn reference_maxplus(net: &Cnn, t: &Template, raw: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let Some(mp) = &net.maxplus else { return vec![] };
        let kind = LegKind::of(t.leg) as usize;
        let g = |r: i32, c: i32| {
            if (0..15).contains(&r) && (0..15).contains(&c) && raw[1][(r * 15 + c) as usize] > 0.0 {
                raw[0][(r * 15 + c) as usize]
            } else {
                MP_PAD as f64
            }
        };
        (0..mp.channels)
            .map(|k| {
                let ch = kind * mp.channels + k;
                (0..225)
                    .map(|i| {
                        let (r, c) = ((i / 15) as i32, (i % 15) as i32);
                        let h = raw[0][i];
                        let shared = mp.live.get(ch).into_iter().flatten().map(|t| {
                            let (dr, dc) = ((t.at / MP_ROW) as i32 - MP_BACK as i32, (t.at % MP_ROW) as i32 - MP_SIDE as i32);
                            g(r + dr, c + dc) + t.weight as f64 - t.rise as f64 * h.max(0.0) - t.sink as f64 * h.min(0.0)
                        });
                        let x = c as usize;
                        let local = mp.rows.get(ch * 15 + r as usize).into_iter().flatten().map(|t| {
                            let (pr, pc) = ((t.at / MP_ROW) as i32 - MP_BACK as i32, (t.at % MP_ROW + x) as i32 - MP_SIDE as i32);
                            g(pr, pc) + t.weight[x] as f64 - t.rise[x] as f64 * h.max(0.0) - t.sink[x] as f64 * h.min(0.0)
                        });
                        let m = shared.chain(local).fold(f64::NEG_INFINITY, f64::max);
                        let v = m + mp.bias_map[ch * 225 + i] as f64;
                        if v > 0.0 {
                            v
                        } else {
                            MP_LEAK as f64 * v
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// A direct, obviously correct convolution stack in f64, for reference.
    fn reference(net: &Cnn, t: &Template) -> [f32; TEMPLATE_CELLS] {
        let mut f = [0.0f32; INPUT_CHANNELS * TEMPLATE_CELLS];
        input_features(t, &mut f);
        let mut x: Vec<Vec<f64>> = f.chunks(TEMPLATE_CELLS).map(|p| p.iter().map(|&v| v as f64).collect()).collect();
        let raw = x.clone();
        if let Some(table) = net.clearance.as_ref().filter(|_| net.arch.clearance) {
            let mut planes = [0.0f32; CLEARANCE_PLANES * TEMPLATE_CELLS];
            table.planes_portable(LegKind::of(t.leg), &f, &mut planes);
            x.extend(planes.chunks(TEMPLATE_CELLS).map(|p| p.iter().map(|&v| v as f64).collect::<Vec<f64>>()));
        }
        let kind = LegKind::of(t.leg) as usize;
        for (i, l) in net.layers.iter().enumerate() {
            if i == net.arch.join {
                x.extend(reference_maxplus(net, t, &raw));
            }
            let (k, d) = (l.kernel as i32, l.dilation as i32);
            let pad = (k - 1) / 2 * d;
            let mut y = vec![vec![0.0f64; TEMPLATE_CELLS]; l.cout];
            for co in 0..l.cout {
                for r in 0..N as i32 {
                    for c in 0..N as i32 {
                        let mut s = if i == 0 { net.bias_map[(kind * l.cout + co) * 225 + (r * 15 + c) as usize] as f64 } else { l.bias[co] as f64 };
                        for ci in 0..l.cin {
                            for ky in 0..k {
                                for kx in 0..k {
                                    let (rr, cc) = (r + ky * d - pad, c + kx * d - pad);
                                    if (0..15).contains(&rr) && (0..15).contains(&cc) {
                                        let w = l.weight[((co * l.cin + ci) * l.kernel + ky as usize) * l.kernel + kx as usize] as f64;
                                        s += w * x[ci][(rr * 15 + cc) as usize];
                                    }
                                }
                            }
                        }
                        y[co][(r * 15 + c) as usize] = if i + 1 < net.layers.len() { s.max(0.0) } else { s };
                    }
                }
            }
            x = y;
        }
        let pass: Vec<f64> = if net.arch.criteria { (0..225).map(|i| -x.iter().map(|p| p[i]).fold(f64::NEG_INFINITY, f64::max)).collect() } else { x[0].clone() };
        let mut out = [0.0f32; TEMPLATE_CELLS];
        for c in Cell::all() {
            out[c.index()] = (pass[canonical_cell(t.leg, c).index()] as f32).clamp(-SCORE_LIMIT, SCORE_LIMIT);
        }
        out
    }

    fn bumpy(leg: Leg, seed: u32) -> Template {
        let mut t = Template::flat(leg);
        for c in Cell::all() {
            let (f, l) = c.offset();
            t.heights[c.row][c.col] = 0.05 * (((3 * f + 5 * l) as f32 + seed as f32) * 0.7).sin() + if f > 2 { 0.12 } else { 0.0 };
        }
        t.heights[2][3] = f32::NAN;
        t.heights[0][14] = 5.0;
        t
    }

    fn noise(leg: Leg, seed: u32) -> Template {
        let mut t = Template::flat(leg);
        let mut x = seed.wrapping_mul(2654435761) | 1;
        for c in Cell::all() {
            // xorshift: heights within +- 8 cm
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            t.heights[c.row][c.col] = (x % 1000) as f32 * 1.6e-4 - 0.08;
        }
        t
    }

    fn stairs(leg: Leg, seed: u32) -> Template {
        let mut t = Template::flat(leg);
        for c in Cell::all() {
            let (f, l) = c.offset();
            t.heights[c.row][c.col] = 0.06 * (f + 7).div_euclid(seed as i32 - 3) as f32 + 0.01 * (l % 3) as f32;
            if (f * 5 + l * 3 + seed as i32) % 11 == 0 {
                t.heights[c.row][c.col] = f32::NAN;
            }
        }
        t
    }

    #[test]
    fn forward_pass_matches_a_direct_convolution_on_every_path() {
        let table = Arc::new(ClearanceTable::new(&crate::heuristics::tests::heuristic()));
        for arch in ["4", "6,5d2", "8,8k5,3k1,4d4", "4,m3", "5,4d2,m6", "m3,4", "4,m5,6k1", "4,c", "4,m3,5k1,c", "4k1,l2,4k1,c", "4k1,r2,4k1,c", "g,4k1,m2,4k1,c"] {
            let mut net = random_net(arch, 3);
            net.set_clearance(table.clone());
            let mut scratch = CnnScratch::new();
            for leg in Leg::ALL {
                for seed in 0..3 {
                    let t = bumpy(leg, seed);
                    let want = reference(&net, &t);
                    let (mut fast, mut portable) = ([0.0; 225], [0.0; 225]);
                    net.scores(&t, &mut scratch, &mut fast);
                    net.scores_portable(&t, &mut scratch, &mut portable);
                    for i in 0..225 {
                        let tol = 1e-4 * (1.0 + want[i].abs());
                        assert!((fast[i] - want[i]).abs() < tol, "{arch} {leg:?} cell {i}: {} vs {}", fast[i], want[i]);
                        assert!((portable[i] - want[i]).abs() < tol, "{arch} {leg:?} cell {i}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_cell_by_cell_choice_is_the_full_passs() {
        let table = Arc::new(ClearanceTable::new(&crate::heuristics::tests::heuristic()));
        let (mut chosen, mut none) = (0, 0);
        for (k, arch) in ["g,4k1,6k1,c", "g,8k1,c", "5k1,3k1", "g,16k1,16k1,c", "g,24k1,c", "g,32k1,4k1,c"].into_iter().enumerate() {
            let mut net = random_net(arch, 11 + k as u64);
            net.set_clearance(table.clone());
            assert!(net.pointwise.is_some(), "{arch}");
            let mut scratch = CnnScratch::new();
            for (margin, threshold) in [(0.0, -0.5), (1.5, -1.0), (2.0, -3.0), (3.0, -40.0), (1.0, 0.5), (2.0, 1.5), (0.0, 3.0), (1.5, 8.0), (2.0, -16.0), (1.0, 16.0)] {
                net.set_margin(margin).unwrap();
                net.set_threshold(threshold).unwrap();
                for leg in Leg::ALL {
                    for seed in 0..24 {
                        // Bumps; stairs with narrow treads and holes; noise: few safe cells,
                        // scattered (the probes' case), in every order.
                        let t = match seed {
                            0..6 => bumpy(leg, seed),
                            6..10 => stairs(leg, seed),
                            _ => noise(leg, seed),
                        };
                        let want = net.best_of_all(&t, &mut scratch);
                        assert_eq!(net.best(&t, &mut scratch), want, "{arch} margin {margin} threshold {threshold} {leg:?} seed {seed}");
                        let mut s = [0.0; TEMPLATE_CELLS];
                        net.scores_portable(&t, &mut scratch, &mut s);
                        // Outside the clamp (-40, 16) the full pass answers.
                        let inside = (-SCORE_LIMIT..SCORE_LIMIT).contains(&threshold);
                        assert_eq!(net.chooses_cell_by_cell(), inside, "{arch} threshold {threshold}");
                        assert_eq!(net.choose::<false>(&t), inside.then(|| net.select(t.leg, &s)), "{arch} portable");
                        (chosen, none) = (chosen + want.is_some() as usize, none + want.is_none() as usize);
                    }
                }
            }
        }
        // Both outcomes occur.
        assert!(chosen > 0 && none > 0, "{chosen} chosen, {none} none");
    }

    #[test]
    fn a_network_with_a_wider_kernel_or_a_branch_is_not_pointwise() {
        for arch in ["4,c", "4k1,m2,4k1,c", "g,4k1,4k3,c"] {
            assert!(random_net(arch, 2).pointwise.is_none(), "{arch}");
        }
    }

    #[test]
    fn a_network_reading_clearance_planes_without_their_table_picks_nothing() {
        let net = random_net("g,4k1,c", 5);
        let mut scratch = CnnScratch::new();
        let mut s = [0.0; TEMPLATE_CELLS];
        net.scores(&Template::flat(Leg::LF), &mut scratch, &mut s);
        assert!(s.iter().all(|&v| v == -SCORE_LIMIT));
        assert_eq!(net.best(&Template::flat(Leg::LF), &mut scratch), None);
    }

    #[test]
    fn neighbour_statistics_follow_their_definition() {
        for leg in [Leg::LF, Leg::RH] {
            let t = bumpy(leg, 4);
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
        }
    }

    #[test]
    fn mirrored_templates_give_mirrored_scores_and_choices() {
        let net = random_net("6,6", 9);
        let mut s = CnnScratch::new();
        for leg in [Leg::LF, Leg::LH] {
            let t = bumpy(leg, 1);
            let (mut a, mut b) = ([0.0; 225], [0.0; 225]);
            net.scores(&t, &mut s, &mut a);
            net.scores(&t.mirrored(), &mut s, &mut b);
            for c in Cell::all() {
                assert_eq!(a[c.index()], b[c.mirrored().index()]);
            }
            assert_eq!(net.best(&t, &mut s).map(Cell::mirrored), net.best(&t.mirrored(), &mut s));
        }
    }

    #[test]
    fn selection_follows_the_heuristics_preference() {
        let net = random_net("2", 1);
        let mut scores = [-1.0f32; 225];
        assert_eq!(net.select(Leg::LF, &scores), None);
        scores[Cell::CENTRE.index()] = 0.5;
        scores[0] = 3.0;
        assert_eq!(net.select(Leg::RH, &scores), Some(Cell::CENTRE));
        // Four cells one step away: behind wins; between left and right, outward.
        scores = [-1.0; 225];
        for (r, c) in [(7, 6), (7, 8), (8, 7)] {
            scores[r * 15 + c] = 1.0;
        }
        assert_eq!(net.select(Leg::LF, &scores), Some(Cell { row: 7, col: 8 }));
        assert_eq!(net.select(Leg::RF, &scores), Some(Cell { row: 7, col: 6 }));
        scores[6 * 15 + 7] = 1.0;
        assert_eq!(net.select(Leg::RF, &scores), Some(Cell { row: 6, col: 7 }));
    }

    #[test]
    fn architectures_parse_and_refuse_nonsense() {
        assert_eq!(parse_arch("8, 8d2,4k5").unwrap().layers, vec![
            LayerSpec { channels: 8, kernel: 3, dilation: 1 },
            LayerSpec { channels: 8, kernel: 3, dilation: 2 },
            LayerSpec { channels: 4, kernel: 5, dilation: 1 },
        ]);
        assert_eq!(arch_string(&parse_arch("8,8d2,4k5").unwrap()), "8,8d2,4k5");
        assert_eq!(arch_string(&parse_arch("8,m6").unwrap()), "8,m6");
        assert_eq!(parse_arch("m6,8").unwrap().maxplus, 6);
        assert_eq!(arch_string(&parse_arch("8,m6,8k1").unwrap()), "8,m6,8k1");
        assert_eq!(parse_arch("8,m6,8k1").unwrap().join, 1);
        assert!(parse_arch("8,m6,c").unwrap().criteria);
        assert_eq!(parse_arch("8,l3,c").unwrap().tying, Tying::Cell);
        assert_eq!(parse_arch("8,r3,c").unwrap().tying, Tying::Row);
        assert_eq!(parse_arch("8,m3").unwrap().tying, Tying::Shared);
        assert_eq!(arch_string(&parse_arch("8k1,r3,8k1,c").unwrap()), "8k1,r3,8k1,c");
        assert_eq!(arch_string(&parse_arch("8k1,l3,8k1,c").unwrap()), "8k1,l3,8k1,c");
        assert_eq!(arch_string(&parse_arch("8,c,m6").unwrap()), "8,m6,c");
        for bad in ["", "x", "8,", "0", "33", "8k4", "8d5", "8q2", "8d", "m4", "8,m0", "8,m4,m4", "8,mx", "30,m8"] {
            assert!(parse_arch(bad).is_err(), "{bad}");
        }
        assert_eq!(macs(&parse_arch("8").unwrap()), 225 * (4 * 8 * 9 + 8));
        assert_eq!(macs_with(&parse_arch("8,m2").unwrap(), 10), 225 * (4 * 8 * 9 + 10 + 2 * 2 * 10));
    }

    #[test]
    fn bad_weights_are_errors_that_say_why() {
        let err = |b: &[u8]| Cnn::from_bytes(b).unwrap_err();
        assert!(err(b"nonsense").contains("not a safetensors"));
        assert!(Cnn::load(Path::new("/nonexistent/cnn.safetensors")).unwrap_err().contains("cannot read"));
        let layers = parse_arch("4").unwrap();
        let w = |name: &str, shape: Vec<usize>| {
            let n = shape.iter().product();
            (name.to_string(), shape, vec![0.1f32; n])
        };
        let good = vec![
            w("layer0.weight", vec![4, 2, 3, 3]),
            w("layer0.bias_map", vec![2, 4, 15, 15]),
            w("layer1.weight", vec![1, 4, 1, 1]),
            w("layer1.bias", vec![1]),
        ];
        assert!(Cnn::from_tensors(&layers, &good, 0.0, vec![]).is_ok());
        let mut wrong = good.clone();
        wrong[2] = w("layer1.weight", vec![1, 3, 1, 1]);
        assert!(Cnn::from_tensors(&layers, &wrong, 0.0, vec![]).unwrap_err().contains("shape"));
        let missing = good[..3].to_vec();
        assert!(Cnn::from_tensors(&layers, &missing, 0.0, vec![]).unwrap_err().contains("layer1.bias"));
        let mut nan = good.clone();
        nan[3].2[0] = f32::NAN;
        assert!(Cnn::from_tensors(&layers, &nan, 0.0, vec![]).unwrap_err().contains("NaN"));
        // A safetensors file without the format.
        let data = vec![0u8; 4];
        let view = safetensors::tensor::TensorView::new(Dtype::F32, vec![1], &data).unwrap();
        let bytes = safetensors::serialize(vec![("x".to_string(), view)], &None).unwrap();
        assert!(err(&bytes).contains("format"));
    }

    #[test]
    fn the_margin_is_a_min_over_the_heuristics_disk() {
        assert_eq!(margin_disk(2.0).len(), 13);
        assert_eq!(margin_disk(0.0), vec![(0, 0)]);
        let mut net = random_net("5,5", 4);
        let mut s = CnnScratch::new();
        for leg in Leg::ALL {
            let t = bumpy(leg, 2);
            let mut pass = [0.0; 225];
            net.set_margin(0.0).unwrap();
            net.scores(&t, &mut s, &mut pass);
            net.set_margin(2.0).unwrap();
            let mut safe = [0.0; 225];
            net.scores(&t, &mut s, &mut safe);
            for c in Cell::all() {
                let (r, col) = (c.row as i32, c.col as i32);
                let want = margin_disk(2.0)
                    .iter()
                    .filter_map(|&(dr, dc)| Cell::new((r + dr).try_into().ok()?, (col + dc).try_into().ok()?))
                    .map(|n| pass[n.index()])
                    .fold(f32::INFINITY, f32::min);
                assert_eq!(safe[c.index()], want, "{leg:?} {c:?}");
            }
        }
        assert!(net.set_margin(-1.0).is_err() && net.set_margin(f32::NAN).is_err());
    }

    #[test]
    fn odd_templates_do_not_break_the_forward_pass() {
        let net = random_net("8,8d2", 5);
        let mut s = CnnScratch::new();
        let mut out = [0.0; 225];
        let all_nan = Template { leg: Leg::RH, heights: [[f32::NAN; 15]; 15] };
        let huge = Template { leg: Leg::LF, heights: [[f32::INFINITY; 15]; 15] };
        for t in [all_nan, huge] {
            net.scores(&t, &mut s, &mut out);
            assert!(out.iter().all(|v| v.is_finite()));
        }
    }
}
