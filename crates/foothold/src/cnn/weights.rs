//! The weights file: its architecture string and its tensors, read and checked (see the
//! format in `cnn.rs`).

use crate::clearance::CLEARANCE_PLANES;
use crate::features::INPUT_CHANNELS;
use crate::template::{TEMPLATE_CELLS, TEMPLATE_SIZE};
use safetensors::tensor::{Dtype, SafeTensors};

/// The value of the weights file's `format` metadata entry.
pub const FORMAT: &str = "hyq-vfa-cnn/1";
/// Limits of the architectures this inference runs.
pub const MAX_CHANNELS: usize = 32;
pub const MAX_LAYERS: usize = 10;
/// The criteria a criteria head predicts, in the order of `heuristics::Criterion`'s bits:
/// unknown, roughness, frontal collision, shin collision, reachability.
pub const CRITERIA: usize = 5;

/// An architecture: 1 x 1 hidden layers, then the head.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Arch {
    /// Output channels of each hidden layer (token `Ck1`).
    pub layers: Vec<usize>,
    /// The head predicts each criterion's failure ([`CRITERIA`] logits, token `c`) instead of one "passes" logit.
    pub criteria: bool,
    /// Layer 0 also reads the clearance planes (token `g`).
    pub clearance: bool,
}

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
    /// (then the clearance planes), the others the previous layer's.
    pub fn inputs(&self, i: usize) -> usize {
        match i {
            0 => INPUT_CHANNELS + if self.clearance { CLEARANCE_PLANES } else { 0 },
            _ => self.layers.get(i - 1).copied().unwrap_or(0),
        }
    }

    /// Output channels of layer `i` (the head is `layers.len()`).
    pub fn outputs(&self, i: usize) -> usize {
        self.layers.get(i).copied().unwrap_or_else(|| self.head_channels())
    }

    /// Channels the head reads.
    pub fn head_inputs(&self) -> usize {
        self.inputs(self.layers.len())
    }
}

/// Parse an architecture (`g,8k1,8k1,c`); the head is implicit. Kinds this inference no
/// longer runs are refused by name.
pub fn parse_arch(s: &str) -> Result<Arch, String> {
    let (mut layers, mut criteria, mut clearance) = (Vec::new(), false, false);
    for token in s.split(',').map(str::trim) {
        match token {
            "c" => criteria = true,
            "g" => clearance = true,
            _ => {
                let digits = token.find(|c: char| !c.is_ascii_digit()).unwrap_or(token.len());
                let channels: Option<usize> = token[..digits].parse().ok();
                let rest = &token[digits..];
                let channels = match channels {
                    Some(c) if rest == "k1" => c,
                    Some(_) => return Err(format!("architecture '{s}': '{token}' is not a 1 x 1 layer (Ck1): K x K and dilated convolutions are not supported")),
                    None if token.len() > 1 && token.starts_with(['m', 'r', 'l']) && token[1..].bytes().all(|b| b.is_ascii_digit()) => {
                        return Err(format!("architecture '{s}': '{token}' is a max-plus branch, which is not supported"));
                    }
                    None => return Err(format!("architecture '{s}': '{token}' is not a layer Ck1 (e.g. 8k1), g or c")),
                };
                if !(1..=MAX_CHANNELS).contains(&channels) {
                    return Err(format!("architecture '{s}': {channels} channels, expected 1..{MAX_CHANNELS}"));
                }
                layers.push(channels);
            }
        }
    }
    if layers.is_empty() || layers.len() + 1 > MAX_LAYERS {
        return Err(format!("architecture '{s}': 1..{} hidden layers", MAX_LAYERS - 1));
    }
    Ok(Arch { layers, criteria, clearance })
}

/// The canonical form of an architecture.
pub fn arch_string(arch: &Arch) -> String {
    let clearance = arch.clearance.then(|| "g".to_string());
    let layers = arch.layers.iter().map(|c| format!("{c}k1"));
    let criteria = arch.criteria.then(|| "c".to_string());
    clearance.into_iter().chain(layers).chain(criteria).collect::<Vec<_>>().join(",")
}

/// Multiply-accumulates of the layers and the head per template, every cell scored.
pub fn macs(arch: &Arch) -> usize {
    (0..=arch.layers.len()).map(|i| TEMPLATE_CELLS * arch.inputs(i) * arch.outputs(i)).sum()
}

/// The tensors of a network, as the trainer hands them over (name, shape, values).
pub type NamedTensor = (String, Vec<usize>, Vec<f32>);

/// One layer's weights (the head is the last layer).
#[derive(Clone, Debug)]
pub(super) struct Layer {
    pub cin: usize,
    pub cout: usize,
    /// [cout][cin]
    pub weight: Vec<f32>,
    /// [cout] (zeros for layer 0, whose bias is the map)
    pub bias: Vec<f32>,
}

/// A network's checked tensors.
#[derive(Clone, Debug)]
pub(super) struct Weights {
    pub layers: Vec<Layer>,
    /// Layer 0's per-position bias, [kind][c0][225].
    pub bias_map: Vec<f32>,
}

/// What a weights file holds.
pub(super) struct File {
    pub arch: Arch,
    pub tensors: Vec<NamedTensor>,
    pub threshold: f32,
    pub margin: f32,
    /// Every metadata entry, sorted by key.
    pub metadata: Vec<(String, String)>,
}

/// Parse the bytes of a weights file (its tensors are checked by [`Weights::new`]).
pub(super) fn read(bytes: &[u8]) -> Result<File, String> {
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
    let number = |key: &str| -> Result<f32, String> {
        meta(key).map_or(Ok(0.0), |t| t.parse().map_err(|_| format!("{key} '{t}' is not a number")))
    };
    let (threshold, margin) = (number("threshold")?, number("margin_cells")?);
    let mut tensors = Vec::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(format!("tensor '{name}' is {:?}, expected F32", view.dtype()));
        }
        let values = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        tensors.push((name, view.shape().to_vec(), values));
    }
    Ok(File { arch, tensors, threshold, margin, metadata })
}

impl Weights {
    /// The tensors of `arch`, every shape and value checked.
    pub(super) fn new(arch: &Arch, tensors: &[NamedTensor]) -> Result<Weights, String> {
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
        let mut layers = Vec::new();
        let mut bias_map = Vec::new();
        for i in 0..=arch.layers.len() {
            let (cin, cout) = (arch.inputs(i), arch.outputs(i));
            if cin > MAX_CHANNELS || cout > MAX_CHANNELS {
                return Err(format!("layer {i} ({cin} to {cout} channels) is outside the limits of this inference"));
            }
            let weight = get(&format!("layer{i}.weight"), &[cout, cin, 1, 1])?;
            let bias = if i == 0 {
                bias_map = get("layer0.bias_map", &[2, cout, TEMPLATE_SIZE, TEMPLATE_SIZE])?;
                vec![0.0; cout]
            } else {
                get(&format!("layer{i}.bias"), &[cout])?
            };
            layers.push(Layer { cin, cout, weight, bias });
        }
        Ok(Weights { layers, bias_map })
    }
}
