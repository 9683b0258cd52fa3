//! The network in candle (training and the reference forward pass), its seeded
//! initialisation, and its export to the FMU's weights format (`hyq_foothold::cnn`).

use anyhow::{anyhow, bail, Result};
use candle_core::{DType, Device, Tensor, Var};
use hyq_foothold::clearance::{ClearanceTable, CLEARANCE_PLANES};
use hyq_foothold::cnn::{self, Arch, Cnn, NamedTensor};
use hyq_foothold::JudgedSwing;
use hyq_foothold::features::{canonical_cell, input_features, LegKind, INPUT_CHANNELS};
use hyq_foothold::{Cell, Template, TEMPLATE_CELLS, TEMPLATE_SIZE};
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Arc;

const N: usize = TEMPLATE_SIZE;

/// The network's trainable tensors; layer 0 has a bias map [2, C0, 15, 15], the others a bias [C].
pub struct Net {
    pub arch: Arch,
    /// The safety margin's radius, cells (the fixed min-pooling after the head).
    pub margin: f32,
    weights: Vec<Var>,
    biases: Vec<Var>,
    /// The clearance planes' stencils, for an arch that reads them (fixed, not trained).
    pub clearance: Option<Arc<ClearanceTable>>,
    /// The swing its labels judged, and so its stencils (the weights file records it).
    pub judged_swing: JudgedSwing,
}

/// The clearance stencils of the heuristics that label the data, when `arch` reads them.
fn clearance_for(arch: &Arch, swing: JudgedSwing) -> Result<Option<Arc<ClearanceTable>>> {
    Ok(if arch.clearance { Some(Arc::new(ClearanceTable::new(&crate::heuristic::judging(swing)?))) } else { None })
}

/// The layers of an architecture with the head: (input channels, output channels).
fn with_head(arch: &Arch) -> Vec<(usize, usize)> {
    (0..=arch.layers.len()).map(|i| (arch.inputs(i), arch.outputs(i))).collect()
}

impl Net {
    /// He-uniform weights from a seeded stream, zero biases: the same seed, the same net.
    /// `swing`: the one its labels judge.
    pub fn init(arch: &Arch, margin: f32, seed: u64, swing: JudgedSwing, dev: &Device) -> Result<Net> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut weights, mut biases) = (Vec::new(), Vec::new());
        let layers = with_head(arch);
        for (i, &(cin, cout)) in layers.iter().enumerate() {
            let bound = if i + 1 == layers.len() { (3.0 / cin as f64).sqrt() } else { (6.0 / cin as f64).sqrt() };
            let w: Vec<f32> = (0..cout * cin).map(|_| rng.gen_range(-bound..bound) as f32).collect();
            weights.push(Var::from_tensor(&Tensor::from_vec(w, (cout, cin, 1, 1), dev)?)?);
            let b = if i == 0 { Tensor::zeros((2, cout, N, N), DType::F32, dev)? } else { Tensor::zeros(cout, DType::F32, dev)? };
            biases.push(Var::from_tensor(&b)?);
        }
        Ok(Net { arch: arch.clone(), margin, weights, biases, clearance: clearance_for(arch, swing)?, judged_swing: swing })
    }

    /// The clearance planes [B, 4, 15, 15] of features [B, 4, 15, 15] (on the host:
    /// fixed features, no gradient).
    fn clearance_planes(&self, table: &ClearanceTable, x: &Tensor, kind: &Tensor) -> Result<Tensor> {
        let b = x.dim(0)?;
        let f: Vec<f32> = x.narrow(1, 0, INPUT_CHANNELS)?.flatten_all()?.to_vec1()?;
        let kinds: Vec<u32> = kind.to_vec1()?;
        let mut out = vec![0.0f32; b * CLEARANCE_PLANES * TEMPLATE_CELLS];
        out.par_chunks_mut(CLEARANCE_PLANES * TEMPLATE_CELLS).zip(f.par_chunks(INPUT_CHANNELS * TEMPLATE_CELLS)).zip(kinds.par_iter()).for_each(|((o, f), &k)| {
            if let (Ok(o), Ok(f)) = (<&mut [f32; CLEARANCE_PLANES * TEMPLATE_CELLS]>::try_from(o), <&[f32; INPUT_CHANNELS * TEMPLATE_CELLS]>::try_from(f)) {
                table.planes(if k == 0 { LegKind::Front } else { LegKind::Hind }, f, o);
            }
        });
        Ok(Tensor::from_vec(out, (b, CLEARANCE_PLANES, N, N), x.device())?)
    }

    /// Add `offsets` to the head's biases (one per head channel): per-criterion thresholds
    /// folded into the weights, so the FMU needs nothing new.
    pub fn offset_head(&self, offsets: &[f32]) -> Result<()> {
        let Some(b) = self.biases.last() else { bail!("the network has no head") };
        if b.dims() != [offsets.len()] {
            bail!("{} offsets for a head of {:?} biases", offsets.len(), b.dims());
        }
        b.set(&(b.as_tensor() + Tensor::from_slice(offsets, offsets.len(), b.device())?)?)?;
        Ok(())
    }

    /// The trainable tensors.
    pub fn vars(&self) -> Vec<Var> {
        self.weights.iter().chain(&self.biases).cloned().collect()
    }

    /// Safety logits [B, 225]: the least "passes" logit within the margin (cells beyond the template do not count).
    pub fn erode(&self, pass: &Tensor) -> Result<Tensor> {
        let disk = cnn::margin_disk(self.margin);
        if disk.len() <= 1 {
            return Ok(pass.clone());
        }
        let reach = disk.iter().map(|&(r, _)| r.unsigned_abs() as usize).max().unwrap_or(0);
        let b = pass.dim(0)?;
        let z = pass.reshape((b, N, N))?;
        let big = |rows: usize, cols: usize| Tensor::full(f32::MAX, (b, rows, cols), pass.device());
        let z = Tensor::cat(&[&big(reach, N)?, &z, &big(reach, N)?], 1)?;
        let z = Tensor::cat(&[&big(N + 2 * reach, reach)?, &z, &big(N + 2 * reach, reach)?], 2)?;
        let mut out: Option<Tensor> = None;
        for (dr, dc) in disk {
            let s = z.narrow(1, (reach as i32 + dr) as usize, N)?.narrow(2, (reach as i32 + dc) as usize, N)?;
            out = Some(match out {
                None => s,
                Some(o) => o.minimum(&s)?,
            });
        }
        Ok(out.ok_or_else(|| anyhow!("empty margin"))?.reshape((b, TEMPLATE_CELLS))?)
    }

    /// "Passes" logits [B, 225] in the left-leg frame from features [B, 4, 15, 15] and leg kinds [B] (u32).
    pub fn forward(&self, x: &Tensor, kind: &Tensor) -> Result<Tensor> {
        let head = self.forward_head(x, kind)?;
        self.passes(&head)
    }

    /// "Passes" logits [B, 225] from the head's output [B, J, 225]: a criteria head's is minus its largest failure logit.
    pub fn passes(&self, head: &Tensor) -> Result<Tensor> {
        let j = head.dim(1)?;
        let mut worst = head.narrow(1, 0, 1)?;
        for i in 1..j {
            worst = worst.maximum(&head.narrow(1, i, 1)?)?;
        }
        let b = head.dim(0)?;
        Ok(if self.arch.criteria { worst.neg()? } else { worst }.reshape((b, TEMPLATE_CELLS))?)
    }

    /// The head's output [B, J, 225] (J = 1, or [`cnn::CRITERIA`] failure logits).
    pub fn forward_head(&self, x: &Tensor, kind: &Tensor) -> Result<Tensor> {
        let layers = with_head(&self.arch);
        let mut h = x.clone();
        if self.arch.clearance {
            let table = self.clearance.as_ref().ok_or_else(|| anyhow!("the network reads clearance planes but has no stencils"))?;
            h = Tensor::cat(&[&h, &self.clearance_planes(table, x, kind)?], 1)?;
        }
        for (i, &(cin, cout)) in layers.iter().enumerate() {
            // A 1x1 convolution is a matrix product per template: much faster in candle
            // (forward and backward) than its general convolution.
            let b = h.dim(0)?;
            let w = self.weights[i].as_tensor().reshape((cout, cin))?;
            h = w.broadcast_matmul(&h.reshape((b, cin, TEMPLATE_CELLS))?)?.reshape((b, cout, N, N))?;
            h = if i == 0 {
                h.add(&self.biases[0].as_tensor().index_select(kind, 0)?)?
            } else {
                h.broadcast_add(&self.biases[i].as_tensor().reshape((1, cout, 1, 1))?)?
            };
            if i + 1 < layers.len() {
                h = h.relu()?;
            }
        }
        Ok(h.reshape((h.dim(0)?, self.arch.head_channels(), TEMPLATE_CELLS))?)
    }

    /// The tensors under the weights file's names.
    pub fn named(&self) -> Result<Vec<NamedTensor>> {
        let mut out = Vec::new();
        for (i, (w, b)) in self.weights.iter().zip(&self.biases).enumerate() {
            out.push((format!("layer{i}.weight"), w.dims().to_vec(), w.flatten_all()?.to_vec1::<f32>()?));
            let name = if i == 0 { "layer0.bias_map".to_string() } else { format!("layer{i}.bias") };
            out.push((name, b.dims().to_vec(), b.flatten_all()?.to_vec1::<f32>()?));
        }
        Ok(out)
    }

    /// The FMU's inference of these weights.
    pub fn to_cnn(&self, threshold: f32) -> Result<Cnn> {
        let meta = vec![(cnn::JUDGED_SWING.to_string(), self.judged_swing.name().to_string())];
        let mut c = Cnn::from_tensors(&self.arch, &self.named()?, threshold, meta).map_err(|e| anyhow!("{e}"))?;
        c.set_margin(self.margin).map_err(|e| anyhow!("{e}"))?;
        if let Some(t) = &self.clearance {
            c.set_clearance(t.clone());
        }
        Ok(c)
    }

    /// Write the weights file (metadata: format, arch, threshold, margin, the judged swing and `extra`).
    pub fn save(&self, path: &Path, threshold: f32, extra: &BTreeMap<String, String>) -> Result<()> {
        let named = self.named()?;
        let bytes: Vec<Vec<u8>> = named.iter().map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect()).collect();
        let views = named
            .iter()
            .zip(&bytes)
            .map(|((name, shape, _), b)| {
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), b)
                    .map(|v| (name.clone(), v))
                    .map_err(|e| anyhow!("tensor {name}: {e}"))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut meta: HashMap<String, String> = extra.clone().into_iter().collect();
        meta.insert("format".into(), cnn::FORMAT.into());
        meta.insert("arch".into(), cnn::arch_string(&self.arch));
        meta.insert("threshold".into(), threshold.to_string());
        meta.insert("margin_cells".into(), self.margin.to_string());
        meta.insert(cnn::JUDGED_SWING.into(), self.judged_swing.name().into());
        crate::output::create_parent(path)?;
        crate::output::write_whole(path, |tmp| {
            safetensors::serialize_to_file(views, &Some(meta), tmp).map_err(|e| anyhow!("cannot write {}: {e}", tmp.display()))
        })
    }

    /// The candle twin of a loaded FMU network (same tensors), for the comparison of the two forward passes.
    pub fn from_file(path: &Path, dev: &Device) -> Result<(Net, Cnn)> {
        let fmu = load_cnn(path)?;
        let clearance = fmu.clearance().cloned();
        let tensors = candle_core::safetensors::load(path, dev)?;
        let get = |name: String| -> Result<Var> {
            Ok(Var::from_tensor(tensors.get(&name).ok_or_else(|| anyhow!("{} has no tensor {name}", path.display()))?)?)
        };
        let (mut weights, mut biases) = (Vec::new(), Vec::new());
        for i in 0..with_head(fmu.arch()).len() {
            weights.push(get(format!("layer{i}.weight"))?);
            biases.push(get(if i == 0 { "layer0.bias_map".into() } else { format!("layer{i}.bias") })?);
        }
        let judged_swing = fmu.judged_swing().map_err(|e| anyhow!("{}: {e}", path.display()))?;
        Ok((Net { arch: fmu.arch().clone(), margin: fmu.margin(), weights, biases, clearance, judged_swing }, fmu))
    }
}

/// The FMU's inference of a weights file, as the FMU sets it up (with the clearance
/// stencils of the labelling heuristics, judging the swing the file records, when the
/// network reads them).
pub fn load_cnn(path: &Path) -> Result<Cnn> {
    let mut cnn = Cnn::load(path).map_err(|e| anyhow!("{e}"))?;
    let swing = cnn.judged_swing().map_err(|e| anyhow!("CNN weights {}: {e}", path.display()))?;
    if let Some(t) = clearance_for(cnn.arch(), swing)? {
        cnn.set_clearance(t);
    }
    Ok(cnn)
}

/// Features [B, 4, 15, 15] (left-leg frame) and leg kinds [B] of templates, as the FMU makes them.
pub fn batch_inputs(templates: &[&Template], dev: &Device) -> Result<(Tensor, Tensor)> {
    let mut x = Vec::with_capacity(templates.len() * INPUT_CHANNELS * TEMPLATE_CELLS);
    let mut f = [0.0f32; INPUT_CHANNELS * TEMPLATE_CELLS];
    for t in templates {
        input_features(t, &mut f);
        x.extend_from_slice(&f);
    }
    let kinds: Vec<u32> = templates.iter().map(|t| LegKind::of(t.leg) as u32).collect();
    Ok((Tensor::from_vec(x, (templates.len(), INPUT_CHANNELS, N, N), dev)?, Tensor::from_vec(kinds, templates.len(), dev)?))
}

/// Safety logits [B][225] in each template's own frame (right legs mirrored back), by candle.
pub fn candle_scores(net: &Net, templates: &[&Template], dev: &Device) -> Result<Vec<[f32; TEMPLATE_CELLS]>> {
    let mut out = Vec::with_capacity(templates.len());
    for chunk in templates.chunks(1024) {
        let (x, k) = batch_inputs(chunk, dev)?;
        let logits = net.erode(&net.forward(&x, &k)?)?.to_vec2::<f32>()?;
        for (t, row) in chunk.iter().zip(logits) {
            let mut s = [0.0f32; TEMPLATE_CELLS];
            for c in Cell::all() {
                s[c.index()] = row[canonical_cell(t.leg, c).index()].clamp(-cnn::SCORE_LIMIT, cnn::SCORE_LIMIT);
            }
            out.push(s);
        }
    }
    Ok(out)
}
