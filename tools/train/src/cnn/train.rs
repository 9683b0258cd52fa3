//! Training the CNN with candle on the CPU: per-cell safety, a weighted binary
//! cross-entropy, AdamW with a cosine schedule; seeded (initialisation and batch order).
//!
//! The loss weights the cells that decide the choice: those at least as near the centre
//! as the optimal cell (plus the next rings), where a false "safe" would steal the choice
//! and a false "unsafe" would lose the optimum; the rest of the template counts less.

use super::metrics::{self, Report};
use super::model::{batch_inputs, candle_scores, Net};
use crate::templates::dataset::TemplateSet;
use crate::output::{progress_bar, say};
use anyhow::{bail, Result};
use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use hyq_foothold::cnn::{margin_disk, Arch, Cnn, CRITERIA};
use hyq_foothold::features::canonical_cell;
use hyq_foothold::{Cell, Criterion, JudgedSwing, Template, TEMPLATE_CELLS};
use rand::seq::SliceRandom;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;

/// Everything a training run needs besides the data.
#[derive(Clone, Debug)]
pub struct TrainConfig {
    pub arch: Arch,
    pub seed: u64,
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub weight_decay: f64,
    /// Logit above which a cell counts as safe.
    pub threshold: f32,
    /// Loss weight of cells beyond the deciding rings.
    pub far_weight: f32,
    /// Deciding rings: cells up to the optimum's distance plus the margin plus this many.
    pub ring_margin: i32,
    /// The safety margin, cells (the heuristics').
    pub margin: f32,
    /// Extra loss weight of unsafe cells in the deciding rings (false "safe" there lands the foot badly).
    pub unsafe_weight: f32,
    /// The swing the labels judged: the clearance planes judge it too.
    pub judged_swing: JudgedSwing,
}

/// One epoch's numbers.
#[derive(Serialize, Debug, Clone)]
pub struct EpochStats {
    pub epoch: usize,
    pub loss: f64,
    pub train_optimal_pct: f64,
    pub train_safe_pct: f64,
    pub test_optimal_pct: f64,
    pub test_safe_pct: f64,
    pub seconds: f64,
}

/// Each criterion's failure [N, CRITERIA, 225] in the left-leg frame (a criteria head's targets).
fn failures(set: &TemplateSet) -> Result<Vec<f32>> {
    let Some(labels) = &set.labels else { bail!("the training set has no labels") };
    let mut out = Vec::with_capacity(set.len() * CRITERIA * TEMPLATE_CELLS);
    for (n, t) in set.templates.iter().enumerate() {
        for j in 0..CRITERIA {
            for canon in Cell::all() {
                let cell = canonical_cell(t.leg, canon);
                out.push(((labels.rejected[n * TEMPLATE_CELLS + cell.index()] >> j) & 1) as f32);
            }
        }
    }
    Ok(out)
}

/// Targets ("passes its own criteria", "safe") and loss weights [N, 225] in the left-leg frame.
fn targets(set: &TemplateSet, c: &TrainConfig) -> Result<(Vec<f32>, Vec<f32>, Vec<f32>)> {
    let Some(labels) = &set.labels else { bail!("the training set has no labels") };
    let (mut y, mut w) = (Vec::with_capacity(set.len() * 225), Vec::with_capacity(set.len() * 225));
    let mut pass = Vec::with_capacity(set.len() * 225);
    for (n, t) in set.templates.iter().enumerate() {
        let opt = Cell::from_index(labels.label[n].max(0) as usize).filter(|_| labels.label[n] >= 0);
        let d2 = |cell: Cell| {
            let (f, l) = cell.offset();
            f * f + l * l
        };
        for canon in Cell::all() {
            let cell = canonical_cell(t.leg, canon);
            let safe = labels.safe[n * TEMPLATE_CELLS + cell.index()];
            y.push(safe as f32);
            pass.push((labels.rejected[n * TEMPLATE_CELLS + cell.index()] & !Criterion::SafetyMargin.bit() == 0) as u8 as f32);
            // Cells that can steal the choice, and those within the margin of them.
            let reach = c.margin as f64 + c.ring_margin as f64;
            let deciding = opt.is_none_or(|o| (d2(cell) as f64).sqrt() <= (d2(o) as f64).sqrt() + reach);
            w.push(match (deciding, safe != 0) {
                (true, false) => c.unsafe_weight,
                (true, true) => 1.0,
                (false, _) => c.far_weight,
            });
        }
    }
    Ok((pass, y, w))
}

/// The choices of a network on a set (candle's forward pass, the FMU's selection rule).
pub fn choices(net: &Net, cnn: &Cnn, templates: &[&Template], dev: &Device) -> Result<Vec<Option<Cell>>> {
    Ok(candle_scores(net, templates, dev)?.iter().zip(templates).map(|(s, t)| cnn.select(t.leg, s)).collect())
}

fn evaluate(net: &Net, c: &TrainConfig, set: &TemplateSet, limit: usize, dev: &Device) -> Result<Report> {
    let cnn = net.to_cnn(c.threshold)?;
    let n = set.len().min(limit);
    let templates: Vec<&Template> = set.templates[..n].iter().collect();
    let picked = choices(net, &cnn, &templates, dev)?;
    let mut sub = set.clone();
    sub.truncate(n);
    metrics::report(&sub, &picked)
}

/// Train on `train`, reporting the held-out `test` per epoch (never used to choose anything).
pub fn train(c: &TrainConfig, train: &TemplateSet, test: &TemplateSet) -> Result<(Net, Vec<EpochStats>)> {
    if train.is_empty() {
        bail!("the training set is empty");
    }
    let dev = Device::Cpu;
    let net = Net::init(&c.arch, c.margin, c.seed, c.judged_swing, &dev)?;
    let templates: Vec<&Template> = train.templates.iter().collect();
    let (x, kind) = batch_inputs(&templates, &dev)?;
    let (pass, y, w) = targets(train, c)?;
    let n = train.len();
    let y = Tensor::from_vec(y, (n, TEMPLATE_CELLS), &dev)?;
    let pass = Tensor::from_vec(pass, (n, TEMPLATE_CELLS), &dev)?;
    let w = Tensor::from_vec(w, (n, TEMPLATE_CELLS), &dev)?;
    let fails = if c.arch.criteria { Some(Tensor::from_vec(failures(train)?, (n, CRITERIA, TEMPLATE_CELLS), &dev)?) } else { None };
    let mut opt = AdamW::new(net.vars(), ParamsAdamW { lr: c.lr, weight_decay: c.weight_decay, ..Default::default() })?;
    let mut rng = ChaCha8Rng::seed_from_u64(c.seed ^ 0xBA7C_4E5);
    let batches = n.div_ceil(c.batch);
    let total = (c.epochs * batches) as f64;
    let bar = progress_bar((c.epochs * batches) as u64, "training");
    let mut stats = Vec::new();
    let start = Instant::now();
    let mut step = 0usize;
    for epoch in 1..=c.epochs {
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.shuffle(&mut rng);
        let mut loss_sum = 0.0;
        for chunk in order.chunks(c.batch) {
            // Cosine from lr down to 2 % of it.
            let lr = c.lr * (0.02 + 0.98 * 0.5 * (1.0 + (std::f64::consts::PI * step as f64 / total).cos()));
            opt.set_learning_rate(lr);
            let idx = Tensor::from_slice(chunk, chunk.len(), &dev)?;
            let head = net.forward_head(&x.index_select(&idx, 0)?, &kind.index_select(&idx, 0)?)?;
            let logits = net.passes(&head)?;
            let (yb, pb, wb) = (y.index_select(&idx, 0)?, pass.index_select(&idx, 0)?, w.index_select(&idx, 0)?);
            let wsum = wb.sum_all()?.to_scalar::<f32>()? as f64;
            // Both what the network predicts (passes) and what the FMU uses (safe, after the margin).
            let mut sum = (bce(&logits, &pb)?.mul(&wb)?.sum_all()? + bce(&net.erode(&logits)?, &yb)?.mul(&wb)?.sum_all()?)?;
            // A criteria head also learns each criterion on its own: cleaner targets per feature.
            if let Some(f) = &fails {
                let fb = f.index_select(&idx, 0)?;
                sum = (sum + bce(&head, &fb)?.broadcast_mul(&wb.unsqueeze(1)?)?.sum_all()?)?;
            }
            let loss = (sum / wsum)?;
            let grads = loss.backward()?;
            opt.step(&grads)?;
            loss_sum += loss.to_scalar::<f32>()? as f64;
            step += 1;
            bar.inc(1);
        }
        // The curves' samples: enough to see the trend, small beside an epoch's work.
        let tr = evaluate(&net, c, train, 2000, &dev)?;
        let te = evaluate(&net, c, test, 2500, &dev)?;
        let s = EpochStats {
            epoch,
            loss: loss_sum / batches as f64,
            train_optimal_pct: tr.optimal_pct,
            train_safe_pct: tr.safe_pct,
            test_optimal_pct: te.optimal_pct,
            test_safe_pct: te.safe_pct,
            seconds: start.elapsed().as_secs_f64(),
        };
        let line = format!(
            "epoch {:>3}  loss {:.5}  train optimal {:.2} % safe {:.2} %  held-out optimal {:.2} % safe {:.2} %  ({:.0} s)",
            s.epoch, s.loss, s.train_optimal_pct, s.train_safe_pct, s.test_optimal_pct, s.test_safe_pct, s.seconds
        );
        say(&bar, line);
        stats.push(s);
    }
    bar.finish_and_clear();
    Ok((net, stats))
}

/// Stable binary cross-entropy with logits: max(z, 0) - z y + log(1 + exp(-|z|)).
fn bce(z: &Tensor, y: &Tensor) -> candle_core::Result<Tensor> {
    (z.relu()? - z.mul(y)?)?.add(&z.abs()?.neg()?.exp()?.log1p_()?)
}

/// log(1 + x) for the tensor (x >= 0 here).
trait Log1p {
    fn log1p_(&self) -> candle_core::Result<Tensor>;
}

impl Log1p for Tensor {
    fn log1p_(&self) -> candle_core::Result<Tensor> {
        self.affine(1.0, 1.0)?.log()
    }
}

/// What the threshold and offset choices maximise, from (optimal %, safe %): a false
/// "safe" lands the foot badly, a false "unsafe" only loses the optimum.
fn objective((optimal, safe): (f64, f64)) -> f64 {
    2.0 * safe + optimal
}

/// The safety threshold (logit) chosen on (the first `limit` templates of) the training half:
/// the one of a grid that maximises 2 x safe % + optimal % (a false "safe" lands the foot
/// badly, a false "unsafe" only loses the optimum). Returns it and the grid's (t, optimal %, safe %).
pub fn choose_threshold(net: &Net, set: &TemplateSet, limit: usize) -> Result<(f32, Vec<(f32, f64, f64)>)> {
    let dev = Device::Cpu;
    let n = set.len().min(limit);
    let mut sub = set.clone();
    sub.truncate(n);
    let templates: Vec<&Template> = sub.templates.iter().collect();
    let scores = candle_scores(net, &templates, &dev)?;
    let mut cnn = net.to_cnn(0.0)?;
    let mut grid = Vec::new();
    let mut best = (f64::NEG_INFINITY, 0.0f32);
    for k in -4..=16 {
        let t = k as f32 * 0.25;
        cnn.set_threshold(t).map_err(|e| anyhow::anyhow!("{e}"))?;
        let picked: Vec<Option<Cell>> = scores.iter().zip(&templates).map(|(s, tp)| cnn.select(tp.leg, s)).collect();
        let r = metrics::report(&sub, &picked)?;
        let score = objective((r.optimal_pct, r.safe_pct));
        if score > best.0 + 1e-9 {
            best = (score, t);
        }
        grid.push((t, r.optimal_pct, r.safe_pct));
    }
    Ok((best.1, grid))
}


/// Per-criterion offsets of a criteria head, chosen on (the first `limit` templates of) the
/// training half: a cell passes when every `failure logit + offset[j] < 0`, so one common
/// offset is a safety threshold and unequal ones trade a false "safe" of one criterion
/// against a lost optimum of another. Coordinate search from the best common offset of the
/// grid, maximising 2 x safe % + optimal % as [`choose_threshold`] does. Returns the
/// offsets and the (optimal %, safe %) reached.
pub fn choose_offsets(net: &Net, set: &TemplateSet, limit: usize) -> Result<([f32; CRITERIA], (f64, f64))> {
    use rayon::prelude::*;
    if !net.arch.criteria {
        bail!("per-criterion offsets need a criteria head (arch token c)");
    }
    let dev = Device::Cpu;
    let mut sub = set.clone();
    sub.truncate(limit);
    let templates: Vec<&Template> = sub.templates.iter().collect();
    // The head's logits once ([n][CRITERIA * 225], left-leg frame); every trial is then host arithmetic.
    let mut head: Vec<Vec<f32>> = Vec::with_capacity(templates.len());
    for chunk in templates.chunks(1024) {
        let (x, k) = batch_inputs(chunk, &dev)?;
        head.extend(net.forward_head(&x, &k)?.flatten_from(1)?.to_vec2::<f32>()?);
    }
    let cnn = net.to_cnn(0.0)?;
    let disk = margin_disk(net.margin);
    let score = |off: &[f32; CRITERIA]| -> Result<(f64, f64)> {
        let picked: Vec<Option<Cell>> = head
            .par_iter()
            .zip(&templates)
            .map(|(h, t)| {
                let passes: Vec<f32> = (0..TEMPLATE_CELLS).map(|c| -(0..CRITERIA).map(|j| h[j * TEMPLATE_CELLS + c] + off[j]).fold(f32::NEG_INFINITY, f32::max)).collect();
                let mut s = [0.0f32; TEMPLATE_CELLS];
                for cell in Cell::all() {
                    let canon = canonical_cell(t.leg, cell);
                    let (r, c) = (canon.row as i32, canon.col as i32);
                    // The margin's min over the disk, cells beyond the template not counting (as `Net::erode`).
                    s[cell.index()] = disk
                        .iter()
                        .filter_map(|&(dr, dc)| Cell::new(usize::try_from(r + dr).ok()?, usize::try_from(c + dc).ok()?))
                        .map(|nb| passes[nb.index()])
                        .fold(f32::INFINITY, f32::min);
                }
                cnn.select(t.leg, &s)
            })
            .collect();
        let r = metrics::report(&sub, &picked)?;
        Ok((r.optimal_pct, r.safe_pct))
    };
    // The best common offset first (a plain threshold), then each criterion's own.
    let mut best = ([0.0f32; CRITERIA], (0.0, 0.0));
    let mut best_value = f64::NEG_INFINITY;
    for k in -16..=4 {
        let off = [k as f32 * 0.25; CRITERIA];
        let r = score(&off)?;
        if objective(r) > best_value + 1e-9 {
            (best, best_value) = ((off, r), objective(r));
        }
    }
    for _round in 0..3 {
        let mut moved = false;
        for j in 0..CRITERIA {
            for step in [-1.0f32, -0.5, -0.25, 0.25, 0.5, 1.0] {
                let mut off = best.0;
                off[j] += step;
                let r = score(&off)?;
                if objective(r) > best_value + 1e-9 {
                    (best, best_value, moved) = ((off, r), objective(r), true);
                }
            }
        }
        if !moved {
            break;
        }
    }
    Ok(best)
}
