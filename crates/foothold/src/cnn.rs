//! The CNN foothold corrector's inference: a small pointwise network (every layer 1 x 1)
//! from a template to a safety score per cell, and the heuristics' own rule to pick a cell.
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
//! logit within `margin_cells` (metadata; the disk of `HeuristicParams::safety_margin`),
//! cells beyond the template not counting. A fixed min-pooling, exact where the network is
//! right, instead of geometry the network would have to learn.
//!
//! **Legs.** A right leg's template is mirrored into the left leg's frame before the
//! network sees it, and the scores are mirrored back (`features`). Front and hind legs
//! differ (their shins lean opposite ways): layer 0 has a learned per-position bias map
//! for each (`LegKind`), which also tells the network where each cell lies relative to
//! the lift-off point.
//!
//! **Input.** The four planes of `features::input_features` (height, known mask, the
//! neighbour differences' mean and standard deviation); with the token `g`, layer 0 also
//! reads the four **clearance planes** (`clearance`: frontal, shin, reach, roughness),
//! computed from stencils tabulated from the nominal motion ([`Cnn::set_clearance`]; the
//! FMU builds them from its URDF at instantiation). They are fixed features, as the
//! statistics are: the network learns what to make of them.
//!
//! **Layers.** `arch` is a comma list: `Ck1` a hidden 1 x 1 layer of C output channels
//! with a ReLU, `g` the clearance planes in layer 0's input, `c` a **criteria head**; e.g.
//! `g,8k1,8k1,c`. The head is a 1 x 1 layer to one logit per cell, or with `c` to five, one
//! per criterion ([`CRITERIA`]), trained on the heuristics' per-criterion verdicts: "passes"
//! is then minus the largest (a cell passes when no criterion fails), an exact AND. Other
//! kinds of layer that earlier networks had (K x K and dilated convolutions, max-plus
//! branches `mK`, `rK`, `lK`, a layer 0 of two input planes) are refused by name.
//!
//! **Weights file** (safetensors, F32, row-major): `layer0.weight` [C0, 4 or 8 with g, 1,
//! 1], `layer0.bias_map` [2, C0, 15, 15] (front, hind), `layer{i}.weight` [Ci, Ci-1, 1, 1]
//! and `layer{i}.bias` [Ci] for the other layers (the last is the head, [1 or 5, Cin, 1,
//! 1]); metadata `format` = [`FORMAT`], `arch`, `threshold`, `margin_cells`,
//! [`JUDGED_SWING`] (the swing its labels' heuristics judged, `arc` or `flown`; absent
//! means arc), and whatever training records.
//!
//! **Two ways to the choice.** The full pass (`cnn/full.rs`) scores all 225 cells: the
//! reference, and the answer for a threshold outside the scores' clamp. The cell-by-cell
//! choice (`cnn/pointwise.rs`) computes only the cells the choice needs, with the same
//! result; [`Cnn::best`] takes it whenever it applies.
//!
//! **Cost.** Loading reads and checks the file (allocates; done once at instantiation).
//! [`Cnn::scores`] and [`Cnn::best`] allocate nothing and cannot panic: the buffers live
//! in a [`CnnScratch`] of fixed size. The inner loops run 16 lanes per template row or 8
//! channels per cell; they are compiled twice (AVX2 + FMA, portable) and the AVX2 path is
//! picked at run time where the CPU has it (`is_x86_feature_detected!`), so the binary runs
//! on any x86-64. There is no AVX-512 path: none of our machines could test one.

mod full;
mod pointwise;
mod weights;

pub use full::{margin_disk, CnnScratch, MAX_MARGIN, SCORE_LIMIT};
pub use weights::{arch_string, macs, parse_arch, Arch, NamedTensor, CRITERIA, FORMAT, MAX_CHANNELS, MAX_LAYERS};

use crate::clearance::ClearanceTable;
use crate::heuristics::{preference_order, JudgedSwing};
use crate::template::{Cell, Leg, Template, TEMPLATE_CELLS};
use full::FullPass;
use pointwise::Pointwise;
use std::path::Path;
use std::sync::Arc;
use weights::Weights;

/// The metadata key of the swing the network's labels judged.
pub const JUDGED_SWING: &str = "judged_swing";

/// A loaded network, ready for allocation-free inference.
#[derive(Clone, Debug)]
pub struct Cnn {
    arch: Arch,
    full: FullPass,
    pointwise: Pointwise,
    threshold: f32,
    /// Per side (left, right), every cell in order of preference.
    order: [[Cell; TEMPLATE_CELLS]; 2],
    /// Radius of the margin, cells; its offsets (row, col).
    margin: f32,
    disk: Vec<(i32, i32)>,
    metadata: Vec<(String, String)>,
    /// The clearance planes' stencils (an arch with `g`: set by [`Cnn::set_clearance`]).
    clearance: Option<Arc<ClearanceTable>>,
}

impl Cnn {
    /// Read a weights file (see the module documentation).
    pub fn load(path: &Path) -> Result<Cnn, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read CNN weights {}: {e}", path.display()))?;
        Self::from_bytes(&bytes).map_err(|e| format!("CNN weights {}: {e}", path.display()))
    }

    /// Parse the bytes of a weights file.
    pub fn from_bytes(bytes: &[u8]) -> Result<Cnn, String> {
        let file = weights::read(bytes)?;
        let mut cnn = Self::from_tensors(&file.arch, &file.tensors, file.threshold, file.metadata)?;
        cnn.set_margin(file.margin)?;
        Ok(cnn)
    }

    /// Build from named tensors (the trainer's export); checks every shape and value.
    pub fn from_tensors(arch: &Arch, tensors: &[NamedTensor], threshold: f32, metadata: Vec<(String, String)>) -> Result<Cnn, String> {
        let w = Weights::new(arch, tensors)?;
        if !threshold.is_finite() {
            return Err(format!("threshold {threshold} is not finite"));
        }
        let order = [preference_order(Leg::LF), preference_order(Leg::RF)];
        Ok(Cnn {
            arch: arch.clone(),
            full: FullPass::new(&w, arch.clearance, arch.criteria),
            pointwise: Pointwise::new(&w, arch.criteria, &order),
            threshold,
            order,
            margin: 0.0,
            disk: Vec::new(),
            metadata,
            clearance: None,
        })
    }

    /// The stencils of the clearance planes: built from the heuristics the network was
    /// trained on (their defaults, judging [`Cnn::judged_swing`]), once per process or instance. Without them a network
    /// that reads the planes predicts no safe cell.
    pub fn set_clearance(&mut self, table: Arc<ClearanceTable>) {
        self.clearance = Some(table);
    }

    pub fn clearance(&self) -> Option<&Arc<ClearanceTable>> {
        self.clearance.as_ref()
    }

    /// The table the network reads: given exactly when it reads the planes.
    fn table(&self) -> Option<&ClearanceTable> {
        self.clearance.as_deref().filter(|_| self.arch.clearance)
    }

    /// The safety margin, in cells: a cell's safety logit is the least "passes" logit
    /// within this radius (the heuristics' safety margin as a fixed min-pooling).
    pub fn set_margin(&mut self, cells: f32) -> Result<(), String> {
        if !(cells.is_finite() && (0.0..=MAX_MARGIN as f32).contains(&cells)) {
            return Err(format!("margin_cells {cells} must be within 0..{MAX_MARGIN}"));
        }
        self.margin = cells;
        self.disk = margin_disk(cells);
        self.pointwise.set_margin(&self.disk, &self.order);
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

    /// Multiply-accumulates per template, every cell scored (clearance planes: a stencil
    /// entry counts as two, its interpolation and its comparison).
    pub fn macs(&self) -> usize {
        macs(&self.arch) + self.table().map_or(0, ClearanceTable::macs)
    }

    /// A metadata entry of the weights file.
    pub fn metadata(&self, key: &str) -> Option<&str> {
        self.metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// The swing the heuristics that labelled the network's data judged ([`JUDGED_SWING`]):
    /// the heuristics and the clearance planes to use with it. Weights that do not say are
    /// older than the choice and judged the arc.
    pub fn judged_swing(&self) -> Result<JudgedSwing, String> {
        self.metadata(JUDGED_SWING).map_or(Ok(JudgedSwing::Arc), str::parse)
    }

    /// The per-cell safety logits of a template, in the template's frame (index
    /// `row * 15 + col`), clamped to +- [`SCORE_LIMIT`]. Allocation-free.
    pub fn scores(&self, t: &Template, scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        self.full.scores(t, self.table(), &self.disk, scratch, out)
    }

    /// [`Cnn::scores`] on the portable path (no SIMD beyond what the baseline target has), for tests.
    pub fn scores_portable(&self, t: &Template, scratch: &mut CnnScratch, out: &mut [f32; TEMPLATE_CELLS]) {
        self.full.scores_portable(t, self.table(), &self.disk, scratch, out)
    }

    /// Whether [`Cnn::best`] looks at the cells its choice needs only: the network has its
    /// clearance table if it reads the planes, and its threshold lies inside the scores'
    /// clamp (outside it the answer is plain, and the full pass gives it).
    pub fn chooses_cell_by_cell(&self) -> bool {
        (!self.arch.clearance || self.clearance.is_some()) && (-SCORE_LIMIT..SCORE_LIMIT).contains(&self.threshold)
    }

    /// The foothold the network picks: the cell predicted safe nearest the nominal one;
    /// None when it predicts no safe cell. Allocation-free. Cell by cell where that applies
    /// ([`Cnn::chooses_cell_by_cell`]), with the same result as [`Cnn::best_of_all`].
    pub fn best(&self, t: &Template, scratch: &mut CnnScratch) -> Option<Cell> {
        if self.chooses_cell_by_cell() {
            self.pointwise.choose(t, self.table(), self.threshold, &self.order)
        } else {
            self.best_of_all(t, scratch)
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clearance::CLEARANCE_PLANES;
    use crate::features::{canonical_cell, input_features, LegKind, INPUT_CHANNELS};
    use crate::heuristics::tests::heuristic;
    use crate::template::TEMPLATE_SIZE;

    const N: usize = TEMPLATE_SIZE;

    /// The tensors of a network with seeded pseudo-random weights (a tiny LCG; no dependencies).
    fn random_tensors(arch: &Arch, seed: u64) -> Vec<NamedTensor> {
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        let mut tensors = Vec::new();
        for i in 0..=arch.layers.len() {
            let (cin, cout) = (arch.inputs(i), arch.outputs(i));
            tensors.push((format!("layer{i}.weight"), vec![cout, cin, 1, 1], (0..cout * cin).map(|_| next()).collect()));
            if i == 0 {
                tensors.push(("layer0.bias_map".into(), vec![2, cout, N, N], (0..2 * cout * 225).map(|_| next()).collect()));
            } else {
                tensors.push((format!("layer{i}.bias"), vec![cout], (0..cout).map(|_| next()).collect()));
            }
        }
        tensors
    }

    fn random_net(arch: &str, seed: u64) -> Cnn {
        let arch = parse_arch(arch).unwrap();
        Cnn::from_tensors(&arch, &random_tensors(&arch, seed), 0.0, vec![]).unwrap()
    }

    /// The network straight from its definition, in f64 from the tensors.
    fn reference(net: &Cnn, tensors: &[NamedTensor], t: &Template) -> [f32; TEMPLATE_CELLS] {
        let w = Weights::new(&net.arch, tensors).unwrap();
        let mut f = [0.0f32; INPUT_CHANNELS * TEMPLATE_CELLS];
        input_features(t, &mut f);
        let mut x: Vec<Vec<f64>> = f.chunks(TEMPLATE_CELLS).map(|p| p.iter().map(|&v| v as f64).collect()).collect();
        if let Some(table) = net.table() {
            let mut planes = [0.0f32; CLEARANCE_PLANES * TEMPLATE_CELLS];
            table.planes_portable(LegKind::of(t.leg), &f, &mut planes);
            x.extend(planes.chunks(TEMPLATE_CELLS).map(|p| p.iter().map(|&v| v as f64).collect::<Vec<f64>>()));
        }
        let kind = LegKind::of(t.leg) as usize;
        for (i, l) in w.layers.iter().enumerate() {
            let y: Vec<Vec<f64>> = (0..l.cout)
                .map(|co| {
                    (0..TEMPLATE_CELLS)
                        .map(|c| {
                            let bias = if i == 0 { w.bias_map[(kind * l.cout + co) * 225 + c] } else { l.bias[co] };
                            let s = (0..l.cin).fold(bias as f64, |s, ci| s + l.weight[co * l.cin + ci] as f64 * x[ci][c]);
                            if i + 1 < w.layers.len() {
                                s.max(0.0)
                            } else {
                                s
                            }
                        })
                        .collect()
                })
                .collect();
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
    fn the_full_pass_is_the_definition_on_every_path() {
        let table = Arc::new(ClearanceTable::new(&heuristic()));
        // One block and several, narrow and wide layers, with and without the planes and the criteria head.
        for (k, arch) in ["4k1", "6k1,5k1", "8k1,3k1,4k1", "4k1,c", "g,4k1,c", "g,8k1,8k1,c", "g,16k1,c", "g,32k1,4k1,c"].into_iter().enumerate() {
            let parsed = parse_arch(arch).unwrap();
            let tensors = random_tensors(&parsed, 3 + k as u64);
            let mut net = Cnn::from_tensors(&parsed, &tensors, 0.0, vec![]).unwrap();
            net.set_clearance(table.clone());
            let mut scratch = CnnScratch::new();
            for leg in Leg::ALL {
                for seed in 0..3 {
                    let t = bumpy(leg, seed);
                    // No margin: it is tested on its own below.
                    let want = reference(&net, &tensors, &t);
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
        let table = Arc::new(ClearanceTable::new(&heuristic()));
        let (mut chosen, mut none) = (0, 0);
        for (k, arch) in ["g,4k1,6k1,c", "g,8k1,c", "5k1,3k1", "g,16k1,16k1,c", "g,24k1,c", "g,32k1,4k1,c"].into_iter().enumerate() {
            let mut net = random_net(arch, 11 + k as u64);
            net.set_clearance(table.clone());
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
                        if inside {
                            let portable = net.pointwise.choose_on::<false>(&t, net.table(), net.threshold, &net.order);
                            assert_eq!(portable, net.select(t.leg, &s), "{arch} portable");
                        }
                        (chosen, none) = (chosen + want.is_some() as usize, none + want.is_none() as usize);
                    }
                }
            }
        }
        // Both outcomes occur.
        assert!(chosen > 0 && none > 0, "{chosen} chosen, {none} none");
    }

    #[test]
    fn a_network_reading_clearance_planes_without_their_table_picks_nothing() {
        let net = random_net("g,4k1,c", 5);
        let mut scratch = CnnScratch::new();
        let mut s = [0.0; TEMPLATE_CELLS];
        net.scores(&Template::flat(Leg::LF), &mut scratch, &mut s);
        assert!(s.iter().all(|&v| v == -SCORE_LIMIT));
        assert!(!net.chooses_cell_by_cell());
        assert_eq!(net.best(&Template::flat(Leg::LF), &mut scratch), None);
    }

    #[test]
    fn mirrored_templates_give_mirrored_scores_and_choices() {
        let net = random_net("6k1,6k1", 9);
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
        let net = random_net("2k1", 1);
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
        let a = parse_arch("g, 8k1,4k1,c").unwrap();
        assert_eq!(a, Arch { layers: vec![8, 4], criteria: true, clearance: true });
        assert_eq!(arch_string(&a), "g,8k1,4k1,c");
        assert_eq!(arch_string(&parse_arch("c,8k1,g").unwrap()), "g,8k1,c");
        assert_eq!(arch_string(&parse_arch("16k1").unwrap()), "16k1");
        for bad in ["", "x", "8k1,", "0k1", "33k1", "k1", "8q1", "c", "g,c", "1k1,1k1,1k1,1k1,1k1,1k1,1k1,1k1,1k1,1k1"] {
            assert!(parse_arch(bad).is_err(), "{bad}");
        }
        // The shipped network: 225 x (8 x 8 + 8 x 8 + 8 x 5).
        assert_eq!(macs(&parse_arch("g,8k1,8k1,c").unwrap()), 37_800);
        assert_eq!(macs(&parse_arch("8k1").unwrap()), 225 * (4 * 8 + 8));
    }

    #[test]
    fn kinds_of_layer_no_longer_run_are_refused_by_name() {
        for (token, what) in [("8", "1 x 1"), ("8k3", "1 x 1"), ("8d2", "1 x 1"), ("16k1d2", "1 x 1"), ("m8", "max-plus"), ("r3", "max-plus"), ("l2", "max-plus")] {
            let arch = format!("g,4k1,{token},4k1,c");
            let err = parse_arch(&arch).unwrap_err();
            assert!(err.contains(&format!("'{token}'")) && err.contains(what), "{arch}: {err}");
            // A file of that kind: the same error, no panic.
            let data = vec![0u8; 4];
            let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![1], &data).unwrap();
            let meta = std::collections::HashMap::from([("format".to_string(), FORMAT.to_string()), ("arch".to_string(), arch.clone())]);
            let bytes = safetensors::serialize(vec![("layer0.weight".to_string(), view)], &Some(meta)).unwrap();
            let err = Cnn::from_bytes(&bytes).unwrap_err();
            assert!(err.contains(&format!("'{token}'")), "{arch}: {err}");
        }
    }

    #[test]
    fn bad_weights_are_errors_that_say_why() {
        let err = |b: &[u8]| Cnn::from_bytes(b).unwrap_err();
        assert!(err(b"nonsense").contains("not a safetensors"));
        assert!(Cnn::load(Path::new("/nonexistent/cnn.safetensors")).unwrap_err().contains("cannot read"));
        let arch = parse_arch("4k1").unwrap();
        let w = |name: &str, shape: Vec<usize>| {
            let n = shape.iter().product();
            (name.to_string(), shape, vec![0.1f32; n])
        };
        let good = vec![
            w("layer0.weight", vec![4, 4, 1, 1]),
            w("layer0.bias_map", vec![2, 4, 15, 15]),
            w("layer1.weight", vec![1, 4, 1, 1]),
            w("layer1.bias", vec![1]),
        ];
        assert!(Cnn::from_tensors(&arch, &good, 0.0, vec![]).is_ok());
        // The first format's layer 0 (height and known mask only) is a shape error.
        let mut first = good.clone();
        first[0] = w("layer0.weight", vec![4, 2, 1, 1]);
        assert!(Cnn::from_tensors(&arch, &first, 0.0, vec![]).unwrap_err().contains("shape"));
        let mut wrong = good.clone();
        wrong[2] = w("layer1.weight", vec![1, 3, 1, 1]);
        assert!(Cnn::from_tensors(&arch, &wrong, 0.0, vec![]).unwrap_err().contains("shape"));
        let missing = good[..3].to_vec();
        assert!(Cnn::from_tensors(&arch, &missing, 0.0, vec![]).unwrap_err().contains("layer1.bias"));
        let mut nan = good.clone();
        nan[3].2[0] = f32::NAN;
        assert!(Cnn::from_tensors(&arch, &nan, 0.0, vec![]).unwrap_err().contains("NaN"));
        assert!(Cnn::from_tensors(&arch, &good, f32::INFINITY, vec![]).is_err());
        // A safetensors file without the format.
        let data = vec![0u8; 4];
        let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![1], &data).unwrap();
        let bytes = safetensors::serialize(vec![("x".to_string(), view)], &None).unwrap();
        assert!(err(&bytes).contains("format"));
    }

    #[test]
    fn the_margin_is_a_min_over_the_heuristics_disk() {
        assert_eq!(margin_disk(2.0).len(), 13);
        assert_eq!(margin_disk(0.0), vec![(0, 0)]);
        let mut net = random_net("5k1,5k1", 4);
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
    fn odd_templates_do_not_break_the_full_pass() {
        let net = random_net("8k1,8k1", 5);
        let mut s = CnnScratch::new();
        let mut out = [0.0; 225];
        let all_nan = Template { leg: Leg::RH, heights: [[f32::NAN; 15]; 15] };
        let huge = Template { leg: Leg::LF, heights: [[f32::INFINITY; 15]; 15] };
        for t in [all_nan, huge] {
            net.scores(&t, &mut s, &mut out);
            assert!(out.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn the_judged_swing_is_the_weights_metadata_and_arc_without_it() {
        let arch = parse_arch("g,4k1,c").unwrap();
        let tensors = random_tensors(&arch, 2);
        let with = |meta: &[(&str, &str)]| {
            let meta = meta.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
            Cnn::from_tensors(&arch, &tensors, 0.0, meta).unwrap().judged_swing()
        };
        assert_eq!(with(&[]), Ok(JudgedSwing::Arc));
        assert_eq!(with(&[(JUDGED_SWING, "arc")]), Ok(JudgedSwing::Arc));
        assert_eq!(with(&[("seed", "1"), (JUDGED_SWING, "flown")]), Ok(JudgedSwing::Flown));
        assert!(with(&[(JUDGED_SWING, "ellipse")]).unwrap_err().contains("'ellipse'"));
    }
}
