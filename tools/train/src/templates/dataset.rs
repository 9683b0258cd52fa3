//! Template sets on disk: safetensors files that Rust and Python read alike.
//!
//! Tensors (row-major, little endian):
//! - `heights` F32 [N, 15, 15]: m above the reference ground, NaN unknown; `[n][row][col]`
//!   with the row along x (forward), the column along y (left), (7, 7) the nominal
//!   foothold (see `hyq_foothold::template`);
//! - `leg` U8 [N]: 0..3 = LF, RF, LH, RH;
//! - `terrain` U8 [N], optional: the kind of terrain, named by the metadata `terrain_names`;
//!
//! and once labelled (`hyq templates label`):
//! - `label` I64 [N]: the optimal cell, `row * 15 + col`, or -1 when no cell is safe;
//! - `safe` U8 [N, 225]: 1 for a safe cell;
//! - `rejected` U8 [N, 225]: per cell, the bits of the criteria it fails (metadata
//!   `criteria`, e.g. `unknown=1,roughness=2,...`).
//!
//! Metadata (strings): `format`, `cell_size`, `legs`, `terrain_names`, `criteria`, and what
//! the generator and the labeller record (`seed`, `mix`, `heuristic_params` as JSON).
//! Tensors this code does not know are kept when a file is rewritten.

use anyhow::{anyhow, bail, Context, Result};
use hyq_foothold::{Cell, Criterion, Evaluation, Leg, Template, TEMPLATE_CELLS, TEMPLATE_SIZE};
use safetensors::tensor::{Dtype, SafeTensors, TensorView, View};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// The value of the `format` metadata entry.
pub const FORMAT: &str = "hyq-vfa-templates/1";

/// Labels of every template of a set, as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct Labels {
    /// Per template, the optimal cell index or -1.
    pub label: Vec<i64>,
    /// Per template and cell (N x 225), 1 when safe.
    pub safe: Vec<u8>,
    /// Per template and cell (N x 225), the criterion bits it fails.
    pub rejected: Vec<u8>,
}

impl Labels {
    pub fn from_evaluations(evaluations: &[Evaluation]) -> Self {
        Self {
            label: evaluations.iter().map(Evaluation::label).collect(),
            safe: evaluations.iter().flat_map(|e| e.safe.iter().map(|&s| s as u8)).collect(),
            rejected: evaluations.iter().flat_map(|e| e.rejected).collect(),
        }
    }

    /// The criterion bits of template `n`'s cells.
    pub fn rejected_of(&self, n: usize) -> &[u8] {
        &self.rejected[n * TEMPLATE_CELLS..(n + 1) * TEMPLATE_CELLS]
    }
}

/// A tensor kept verbatim.
#[derive(Clone, Debug, PartialEq)]
struct RawTensor {
    name: String,
    dtype: Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
}

/// A set of templates, with what is known about each.
#[derive(Clone, Debug, Default)]
pub struct TemplateSet {
    pub templates: Vec<Template>,
    /// Per template, the terrain id (see `terrain_names` in the metadata).
    pub terrain: Option<Vec<u8>>,
    pub labels: Option<Labels>,
    pub metadata: BTreeMap<String, String>,
    other: Vec<RawTensor>,
}

const KNOWN: [&str; 6] = ["heights", "leg", "terrain", "label", "safe", "rejected"];

impl TemplateSet {
    /// Keep the first `n` templates (and their terrain and labels).
    pub fn truncate(&mut self, n: usize) {
        let n = n.min(self.len());
        self.templates.truncate(n);
        if let Some(t) = self.terrain.as_mut() {
            t.truncate(n);
        }
        if let Some(l) = self.labels.as_mut() {
            l.label.truncate(n);
            l.safe.truncate(n * TEMPLATE_CELLS);
            l.rejected.truncate(n * TEMPLATE_CELLS);
        }
    }

    pub fn new(templates: Vec<Template>, terrain: Option<Vec<u8>>, metadata: BTreeMap<String, String>) -> Self {
        Self { templates, terrain, labels: None, metadata, other: Vec::new() }
    }

    pub fn len(&self) -> usize {
        self.templates.len()
    }

    pub fn is_empty(&self) -> bool {
        self.templates.is_empty()
    }

    /// The terrain name of template `n`, when the set records one.
    pub fn terrain_name(&self, n: usize) -> Option<&str> {
        let id = *self.terrain.as_ref()?.get(n)? as usize;
        self.metadata.get("terrain_names")?.split(',').nth(id)
    }

    /// Read and check a set; every way a file can be wrong is an error, never a panic.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read template set {}", path.display()))?;
        Self::from_bytes(&bytes).with_context(|| format!("{} is not a valid template set", path.display()))
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let st = SafeTensors::deserialize(bytes).map_err(|e| anyhow!("not a safetensors file ({e})"))?;
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| anyhow!("not a safetensors file ({e})"))?;
        let metadata: BTreeMap<String, String> = header.metadata().clone().unwrap_or_default().into_iter().collect();
        if let Some(f) = metadata.get("format") {
            if !f.starts_with("hyq-vfa-templates/") {
                bail!("its format is '{f}', not {FORMAT}");
            }
        }
        let heights = required(&st, "heights")?;
        let n = match View::shape(&heights) {
            [n, r, c] if *r == TEMPLATE_SIZE && *c == TEMPLATE_SIZE => *n,
            s => bail!("tensor 'heights' has shape {s:?}, expected [N, {TEMPLATE_SIZE}, {TEMPLATE_SIZE}]"),
        };
        let heights = f32s(&heights, "heights")?;
        let legs = u8s(&required(&st, "leg")?, "leg", &[n])?;
        let mut templates = Vec::with_capacity(n);
        for (i, (&leg, h)) in legs.iter().zip(heights.chunks_exact(TEMPLATE_CELLS)).enumerate() {
            let leg = Leg::from_index(leg as usize).ok_or_else(|| anyhow!("template {i} has leg {leg}, expected 0..3"))?;
            let mut t = Template::flat(leg);
            for cell in Cell::all() {
                t.heights[cell.row][cell.col] = h[cell.index()];
            }
            templates.push(t);
        }
        let terrain = optional(&st, "terrain")?.map(|v| u8s(&v, "terrain", &[n])).transpose()?;
        let labels = match (optional(&st, "label")?, optional(&st, "safe")?, optional(&st, "rejected")?) {
            (None, None, None) => None,
            (Some(label), Some(safe), Some(rejected)) => {
                let label = i64s(&label, "label", &[n])?;
                if let Some((i, l)) = label.iter().enumerate().find(|(_, &l)| !(-1..TEMPLATE_CELLS as i64).contains(&l)) {
                    bail!("template {i} has label {l}, expected -1..{}", TEMPLATE_CELLS - 1);
                }
                Some(Labels {
                    label,
                    safe: u8s(&safe, "safe", &[n, TEMPLATE_CELLS])?,
                    rejected: u8s(&rejected, "rejected", &[n, TEMPLATE_CELLS])?,
                })
            }
            _ => bail!("labels are incomplete: 'label', 'safe' and 'rejected' come together"),
        };
        let other = st
            .tensors()
            .into_iter()
            .filter(|(name, _)| !KNOWN.contains(&name.as_str()))
            .map(|(name, v)| RawTensor { name, dtype: v.dtype(), shape: View::shape(&v).to_vec(), data: v.data().to_vec() })
            .collect();
        Ok(Self { templates, terrain, labels, metadata, other })
    }

    /// Write the set, replacing `path` only once the new file is complete.
    pub fn write(&self, path: &Path) -> Result<()> {
        let n = self.len();
        let heights: Vec<u8> = self.templates.iter().flat_map(|t| t.heights.iter().flatten().flat_map(|h| h.to_le_bytes())).collect();
        let legs: Vec<u8> = self.templates.iter().map(|t| t.leg.index() as u8).collect();
        let mut tensors: Vec<(String, Dtype, Vec<usize>, &[u8])> = vec![
            ("heights".into(), Dtype::F32, vec![n, TEMPLATE_SIZE, TEMPLATE_SIZE], &heights),
            ("leg".into(), Dtype::U8, vec![n], &legs),
        ];
        if let Some(t) = &self.terrain {
            check_len("terrain", t.len(), n)?;
            tensors.push(("terrain".into(), Dtype::U8, vec![n], t));
        }
        let label_bytes: Vec<u8>;
        if let Some(l) = &self.labels {
            check_len("label", l.label.len(), n)?;
            check_len("safe", l.safe.len(), n * TEMPLATE_CELLS)?;
            check_len("rejected", l.rejected.len(), n * TEMPLATE_CELLS)?;
            label_bytes = l.label.iter().flat_map(|v| v.to_le_bytes()).collect();
            tensors.push(("label".into(), Dtype::I64, vec![n], &label_bytes));
            tensors.push(("safe".into(), Dtype::U8, vec![n, TEMPLATE_CELLS], &l.safe));
            tensors.push(("rejected".into(), Dtype::U8, vec![n, TEMPLATE_CELLS], &l.rejected));
        }
        for t in &self.other {
            tensors.push((t.name.clone(), t.dtype, t.shape.clone(), &t.data));
        }
        let views = tensors
            .into_iter()
            .map(|(name, dtype, shape, data)| {
                Ok((name.clone(), TensorView::new(dtype, shape, data).map_err(|e| anyhow!("tensor '{name}': {e}"))?))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut metadata: HashMap<String, String> = self.metadata.clone().into_iter().collect();
        metadata.insert("format".into(), FORMAT.into());
        metadata.insert("cell_size".into(), hyq_foothold::CELL_SIZE.to_string());
        metadata.insert("legs".into(), Leg::ALL.map(Leg::name).join(","));
        metadata
            .insert("criteria".into(), Criterion::ALL.iter().map(|c| format!("{}={}", c.name(), c.bit())).collect::<Vec<_>>().join(","));
        crate::output::write_whole(path, |tmp| {
            safetensors::serialize_to_file(views, &Some(metadata), tmp).map_err(|e| anyhow!("cannot write {}: {e}", tmp.display()))
        })
    }
}

fn check_len(name: &str, got: usize, expected: usize) -> Result<()> {
    if got != expected {
        bail!("'{name}' holds {got} values for {expected}");
    }
    Ok(())
}

fn optional<'a>(st: &SafeTensors<'a>, name: &str) -> Result<Option<TensorView<'a>>> {
    match st.tensor(name) {
        Ok(v) => Ok(Some(v)),
        Err(safetensors::SafeTensorError::TensorNotFound(_)) => Ok(None),
        Err(e) => Err(anyhow!("tensor '{name}': {e}")),
    }
}

fn required<'a>(st: &SafeTensors<'a>, name: &str) -> Result<TensorView<'a>> {
    optional(st, name)?.ok_or_else(|| anyhow!("it has no tensor '{name}'"))
}

/// The raw bytes of a tensor after checking its type and shape.
fn checked<'a>(v: &TensorView<'a>, name: &str, dtype: Dtype, shape: &[usize]) -> Result<&'a [u8]> {
    if v.dtype() != dtype {
        bail!("tensor '{name}' is {:?}, expected {dtype:?}", v.dtype());
    }
    if View::shape(v) != shape {
        bail!("tensor '{name}' has shape {:?}, expected {shape:?}", View::shape(v));
    }
    Ok(v.data())
}

fn f32s(v: &TensorView, name: &str) -> Result<Vec<f32>> {
    let shape = View::shape(v).to_vec();
    Ok(checked(v, name, Dtype::F32, &shape)?.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
}

fn u8s(v: &TensorView, name: &str, shape: &[usize]) -> Result<Vec<u8>> {
    Ok(checked(v, name, Dtype::U8, shape)?.to_vec())
}

fn i64s(v: &TensorView, name: &str, shape: &[usize]) -> Result<Vec<i64>> {
    Ok(checked(v, name, Dtype::I64, shape)?
        .chunks_exact(8)
        .map(|b| i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small_set() -> TemplateSet {
        let mut a = Template::flat(Leg::RH);
        a.heights[1][2] = f32::NAN;
        a.heights[3][4] = 0.125;
        let meta = BTreeMap::from([("seed".to_string(), "5".to_string()), ("terrain_names".to_string(), "flat,bar".to_string())]);
        TemplateSet::new(vec![a, Template::flat(Leg::LF)], Some(vec![1, 0]), meta)
    }

    #[test]
    fn a_set_survives_the_round_trip_with_nan_and_labels() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("set.safetensors");
        let mut set = small_set();
        set.write(&path).unwrap();
        let back = TemplateSet::read(&path).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back.templates[0].leg, Leg::RH);
        assert!(back.templates[0].heights[1][2].is_nan());
        assert_eq!(back.templates[0].heights[3][4], 0.125);
        assert_eq!(back.terrain_name(0), Some("bar"));
        assert_eq!(back.metadata["seed"], "5");
        assert_eq!(back.metadata["format"], FORMAT);
        assert!(back.labels.is_none());
        set.labels = Some(Labels { label: vec![-1, 112], safe: vec![0; 450], rejected: vec![1; 450] });
        set.write(&path).unwrap();
        assert_eq!(TemplateSet::read(&path).unwrap().labels, set.labels);
    }

    #[test]
    fn bad_files_are_errors_that_say_why() {
        let dir = tempfile::tempdir().unwrap();
        let err = |bytes: Option<&[u8]>| {
            let path = dir.path().join("bad.safetensors");
            if let Some(b) = bytes {
                std::fs::write(&path, b).unwrap();
            } else {
                let _ = std::fs::remove_file(&path);
            }
            format!("{:#}", TemplateSet::read(&path).unwrap_err())
        };
        assert!(err(None).contains("cannot read"));
        assert!(err(Some(b"not a safetensors file at all")).contains("not a safetensors file"));
        let tensors = |list: Vec<(&str, Dtype, Vec<usize>, Vec<u8>)>| {
            let views: Vec<_> = list.iter().map(|(n, d, s, b)| (n.to_string(), TensorView::new(*d, s.clone(), b).unwrap())).collect();
            safetensors::serialize(views, &None).unwrap()
        };
        let heights = |n: usize| (n, vec![0u8; n * 225 * 4]);
        let (_, h2) = heights(2);
        assert!(err(Some(&tensors(vec![("leg", Dtype::U8, vec![2], vec![0, 1])]))).contains("no tensor 'heights'"));
        assert!(err(Some(&tensors(vec![("heights", Dtype::F32, vec![2, 225], h2.clone())]))).contains("shape [2, 225]"));
        let wrong_leg = tensors(vec![("heights", Dtype::F32, vec![2, 15, 15], h2.clone()), ("leg", Dtype::U8, vec![2], vec![0, 7])]);
        assert!(err(Some(&wrong_leg)).contains("leg 7"));
        let short_leg = tensors(vec![("heights", Dtype::F32, vec![2, 15, 15], h2.clone()), ("leg", Dtype::U8, vec![1], vec![0])]);
        assert!(err(Some(&short_leg)).contains("'leg' has shape [1]"));
        let half_labels = tensors(vec![
            ("heights", Dtype::F32, vec![2, 15, 15], h2.clone()),
            ("leg", Dtype::U8, vec![2], vec![0, 1]),
            ("label", Dtype::I64, vec![2], vec![0; 16]),
        ]);
        assert!(err(Some(&half_labels)).contains("incomplete"));
        // A valid file cut short.
        let mut path_bytes = Vec::new();
        let dir2 = tempfile::tempdir().unwrap();
        let p = dir2.path().join("ok.safetensors");
        small_set().write(&p).unwrap();
        path_bytes.extend(std::fs::read(&p).unwrap());
        path_bytes.truncate(path_bytes.len() - 10);
        assert!(err(Some(&path_bytes)).contains("not a safetensors file"));
    }

    #[test]
    fn unknown_tensors_are_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("set.safetensors");
        let mut set = small_set();
        set.other.push(RawTensor { name: "weights".into(), dtype: Dtype::F32, shape: vec![1], data: 1.5f32.to_le_bytes().to_vec() });
        set.write(&path).unwrap();
        let mut back = TemplateSet::read(&path).unwrap();
        back.labels = Some(Labels { label: vec![0, 0], safe: vec![1; 450], rejected: vec![0; 450] });
        back.write(&path).unwrap();
        assert_eq!(TemplateSet::read(&path).unwrap().other, set.other);
    }
}
