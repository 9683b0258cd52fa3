//! The CNN's dataset: artificial templates from the generator merged with any number of
//! template files (e.g. collected in MuJoCo), all labelled with the heuristics,
//! de-duplicated, and split 50/50 by a seed into `train.safetensors` and
//! `test.safetensors` (the template-set format of `templates::dataset`), with a
//! `manifest.json`.
//!
//! Terrain names: each input file names its terrain ids in its own metadata; the merged
//! table is the generator's, then every new name in the order met; templates without a
//! terrain (or with an id the file does not name) are `unknown`.
//!
//! The split keeps the merged order inside each half, so the sources stay contiguous:
//! the metadata `sources` lists them as `name:start..end` ranges.

use crate::templates::dataset::TemplateSet;
use crate::templates::generate::{Generator, GeneratorConfig, Terrain};
use crate::templates::{heuristic, label, progress_bar};
use anyhow::{anyhow, bail, Context, Result};
use hyq_foothold::{Leg, Template};
use rand::seq::SliceRandom;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// How a dataset is made: enough to make it again.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recipe {
    /// Artificial templates generated (before de-duplication).
    pub artificial: u64,
    /// Seed of the generator and of the split.
    pub seed: u64,
    /// Template files merged in, as given.
    pub collected: Vec<PathBuf>,
}

/// Counts of one part of the dataset.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    pub total: usize,
    pub per_terrain: BTreeMap<String, usize>,
    pub per_leg: BTreeMap<String, usize>,
    pub per_source: BTreeMap<String, usize>,
    /// Templates without any safe cell.
    pub no_safe_cell: usize,
}

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub recipe: Recipe,
    /// Templates read or generated, before de-duplication.
    pub read: usize,
    /// Duplicates dropped (same leg, same heights to 0.1 mm, unknown cells alike).
    pub duplicates: usize,
    pub train: Counts,
    pub test: Counts,
    pub terrain_names: Vec<String>,
    pub heuristic_params: String,
}

/// One merged template and where it came from.
struct Item {
    template: Template,
    terrain: String,
    source: usize,
}

/// The terrain names of a set's metadata.
fn terrain_names(set: &TemplateSet) -> Vec<String> {
    set.metadata.get("terrain_names").map(|s| s.split(',').map(|n| n.trim().to_string()).collect()).unwrap_or_default()
}

/// A key equal for templates the network cannot tell apart.
fn dedup_key(t: &Template) -> (u8, Vec<i32>) {
    let q = t.heights.iter().flatten().map(|&h| if h.is_finite() { (h as f64 * 1e4).round() as i32 } else { i32::MIN }).collect();
    (t.leg.index() as u8, q)
}

/// Generate `count` artificial templates of `seed` (the generator's defaults).
pub fn artificial(count: u64, seed: u64) -> Result<TemplateSet> {
    let generator = Generator::new(seed, GeneratorConfig::default()).map_err(|e| anyhow!("{e}"))?;
    let generated = (0..count)
        .into_par_iter()
        .map(|i| generator.template(i).map_err(|e| anyhow!("template {i}: {e}")))
        .collect::<Result<Vec<_>>>()?;
    let metadata = BTreeMap::from([
        ("seed".to_string(), seed.to_string()),
        ("terrain_names".to_string(), Terrain::ALL.map(Terrain::name).join(",")),
        ("source".to_string(), "artificial".to_string()),
    ]);
    Ok(TemplateSet::new(
        generated.iter().map(|g| g.template).collect(),
        Some(generated.iter().map(|g| g.terrain.id()).collect()),
        metadata,
    ))
}

/// Label every template with the heuristics (in parallel) and store the labels.
pub fn label_set(set: &mut TemplateSet) -> Result<()> {
    let h = heuristic()?;
    let bar = progress_bar(set.len() as u64, "labelling");
    let evaluations: Vec<_> = set
        .templates
        .par_iter()
        .map(|t| {
            bar.inc(1);
            h.evaluate(t)
        })
        .collect();
    bar.finish_and_clear();
    label::attach(set, &h, &evaluations)
}

/// Read a template file for evaluation or merging, labelled with the heuristics when it is not.
pub fn read_labelled(path: &Path) -> Result<TemplateSet> {
    let mut set = TemplateSet::read(path)?;
    if set.labels.is_none() {
        eprintln!("{} has no labels: labelling its {} templates with the heuristics", path.display(), set.len());
        label_set(&mut set)?;
    }
    Ok(set)
}

fn counts(items: &[&Item], set: &TemplateSet, sources: &[String]) -> Counts {
    let mut c = Counts { total: items.len(), ..Default::default() };
    for (n, it) in items.iter().enumerate() {
        *c.per_terrain.entry(it.terrain.clone()).or_default() += 1;
        *c.per_leg.entry(it.template.leg.name().to_string()).or_default() += 1;
        *c.per_source.entry(sources[it.source].clone()).or_default() += 1;
        if set.labels.as_ref().is_some_and(|l| l.label[n] < 0) {
            c.no_safe_cell += 1;
        }
    }
    c
}

/// Build the dataset of a recipe into `out` (train.safetensors, test.safetensors, manifest.json).
pub fn build(recipe: &Recipe, out: &Path) -> Result<Manifest> {
    let mut inputs: Vec<(String, TemplateSet)> = Vec::new();
    if recipe.artificial > 0 {
        println!("generating {} artificial templates, seed {}", recipe.artificial, recipe.seed);
        inputs.push(("artificial".to_string(), artificial(recipe.artificial, recipe.seed)?));
    }
    for path in &recipe.collected {
        let set = TemplateSet::read(path)?;
        println!("read {} templates from {}", set.len(), path.display());
        inputs.push((path.display().to_string(), set));
    }
    if inputs.is_empty() {
        bail!("nothing to build a dataset from: give --artificial N and/or --collected FILE");
    }
    // Merge, naming terrains in one table, dropping duplicates.
    let mut names: Vec<String> = Terrain::ALL.iter().map(|t| t.name().to_string()).collect();
    let mut seen = HashSet::new();
    let (mut items, mut read) = (Vec::new(), 0usize);
    let sources: Vec<String> = inputs.iter().map(|(n, _)| n.clone()).collect();
    for (source, (_, set)) in inputs.iter().enumerate() {
        let local = terrain_names(set);
        for (n, t) in set.templates.iter().enumerate() {
            read += 1;
            if !seen.insert(dedup_key(t)) {
                continue;
            }
            let terrain = set.terrain.as_ref().and_then(|ids| local.get(*ids.get(n)? as usize)).cloned().unwrap_or_else(|| "unknown".into());
            items.push(Item { template: *t, terrain, source });
        }
    }
    for it in &items {
        if !names.contains(&it.terrain) {
            names.push(it.terrain.clone());
        }
    }
    if names.len() > 256 {
        bail!("{} terrain names: more than a u8 id can hold", names.len());
    }
    let duplicates = read - items.len();
    println!("{read} templates, {duplicates} duplicates dropped, {} kept; split 50/50 with seed {}", items.len(), recipe.seed);
    // The split: a seeded permutation picks the test half; each half keeps the merged order.
    let mut order: Vec<usize> = (0..items.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(recipe.seed ^ 0x5EED_5B11));
    let mut in_test = vec![false; items.len()];
    for &i in &order[items.len() / 2..] {
        in_test[i] = true;
    }
    let half = |test: bool| -> Vec<&Item> { items.iter().zip(&in_test).filter(|(_, &t)| t == test).map(|(it, _)| it).collect() };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut params = String::new();
    let mut parts = Vec::new();
    for (name, test) in [("train", false), ("test", true)] {
        let part = half(test);
        let mut ranges: Vec<String> = Vec::new();
        for (s, src) in sources.iter().enumerate() {
            let idx: Vec<usize> = part.iter().enumerate().filter(|(_, it)| it.source == s).map(|(i, _)| i).collect();
            if let (Some(a), Some(b)) = (idx.first(), idx.last()) {
                ranges.push(format!("{src}:{a}..{}", b + 1));
            }
        }
        let metadata = BTreeMap::from([
            ("terrain_names".to_string(), names.join(",")),
            ("sources".to_string(), ranges.join(";")),
            ("recipe".to_string(), serde_json::to_string(recipe)?),
            ("split".to_string(), name.to_string()),
            ("source".to_string(), "hyq dataset".to_string()),
        ]);
        let terrain = part.iter().map(|it| names.iter().position(|n| *n == it.terrain).unwrap_or(0) as u8).collect();
        let mut set = TemplateSet::new(part.iter().map(|it| it.template).collect(), Some(terrain), metadata);
        label_set(&mut set)?;
        params = set.metadata.get("heuristic_params").cloned().unwrap_or_default();
        let path = out.join(format!("{name}.safetensors"));
        set.write(&path)?;
        println!("wrote {} ({} templates)", path.display(), set.len());
        parts.push(counts(&part, &set, &sources));
    }
    let test = parts.pop().unwrap_or_default();
    let train = parts.pop().unwrap_or_default();
    let manifest = Manifest { recipe: recipe.clone(), read, duplicates, train, test, terrain_names: names, heuristic_params: params };
    let path = out.join("manifest.json");
    std::fs::write(&path, serde_json::to_string_pretty(&manifest)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(manifest)
}

/// Print the manifest's counts as a table.
pub fn print_manifest(m: &Manifest) {
    println!("{:<14} {:>8} {:>8}", "", "train", "test");
    println!("{:<14} {:>8} {:>8}", "templates", m.train.total, m.test.total);
    println!("{:<14} {:>8} {:>8}", "no safe cell", m.train.no_safe_cell, m.test.no_safe_cell);
    for name in &m.terrain_names {
        let (a, b) = (m.train.per_terrain.get(name).copied().unwrap_or(0), m.test.per_terrain.get(name).copied().unwrap_or(0));
        if a + b > 0 {
            println!("{:<14} {:>8} {:>8}", format!("terrain {name}"), a, b);
        }
    }
    for leg in Leg::ALL {
        let n = leg.name();
        println!("{:<14} {:>8} {:>8}", format!("leg {n}"), m.train.per_leg.get(n).unwrap_or(&0), m.test.per_leg.get(n).unwrap_or(&0));
    }
    for (src, a) in &m.train.per_source {
        println!("{:<14} {:>8} {:>8}  {src}", "source", a, m.test.per_source.get(src).unwrap_or(&0));
    }
}
