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

use crate::templates::collect::{collect_cmd, CollectArgs, Collection};
use crate::templates::dataset::TemplateSet;
use crate::templates::generate::{Generator, GeneratorConfig, Terrain};
use crate::heuristic;
use crate::templates::label;
use anyhow::{anyhow, bail, Context, Result};
use hyq_foothold::{JudgedSwing, Leg, Template};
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
    /// How those of them that `hyq templates collect` wrote were made (their metadata
    /// `collection`), so that a missing one is collected again. Recipes written before
    /// this was recorded have none.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub collections: BTreeMap<PathBuf, Collection>,
    /// The swing the labelling heuristics judge. Recipes written before the choice existed
    /// judged the arc, and an arc recipe is written as they were.
    #[serde(default, skip_serializing_if = "is_arc")]
    pub judged_swing: JudgedSwing,
}

fn is_arc(swing: &JudgedSwing) -> bool {
    *swing == JudgedSwing::Arc
}

/// The collected file of the shipped weights (models/cnn/cnn.safetensors), whose recipe
/// predates recorded collections: models/cnn/README.md's provenance made it with
/// `hyq templates collect --count 6000 --seed 2` and the other options at their defaults.
const SHIPPED_COLLECTED: &str = "target/cnn/collected.safetensors";
const SHIPPED_COLLECTION: (usize, u64) = (6000, 2);

impl Recipe {
    /// Artificial templates and collected files, none of them collected in simulation.
    pub fn new(artificial: u64, seed: u64, collected: Vec<PathBuf>) -> Recipe {
        Recipe { artificial, seed, collected, collections: BTreeMap::new(), judged_swing: JudgedSwing::Arc }
    }

    /// The same recipe, labelled by heuristics judging `swing`.
    pub fn judging(self, swing: JudgedSwing) -> Recipe {
        Recipe { judged_swing: swing, ..self }
    }

    /// Whether both make the same dataset: the collections only say how to remake files.
    pub fn same_data(&self, other: &Recipe) -> bool {
        (self.artificial, self.seed, &self.collected, self.judged_swing) == (other.artificial, other.seed, &other.collected, other.judged_swing)
    }

    /// How the collected file `path` was made, when the recipe knows.
    fn collection(&self, path: &Path) -> Option<Collection> {
        if let Some(c) = self.collections.get(path) {
            return Some(c.clone());
        }
        let shipped = self.collections.is_empty() && (self.artificial, self.seed) == (40_000, 1) && self.collected == [PathBuf::from(SHIPPED_COLLECTED)];
        shipped.then(|| Collection::new(SHIPPED_COLLECTION.0, SHIPPED_COLLECTION.1))
    }
}

/// A collected file of the recipe: read, or collected again in simulation when it is
/// missing and the recipe says how it was made.
fn read_collected(recipe: &Recipe, path: &Path) -> Result<TemplateSet> {
    if !path.exists() {
        let Some(c) = recipe.collection(path) else {
            bail!(
                "{} is missing and the recipe does not record how it was collected: make it with `hyq templates collect --count N --seed S --out {}` (N and S as when it was made)",
                path.display(),
                path.display()
            );
        };
        eprintln!("{} is missing: collecting it again in simulation (`{}`)", path.display(), c.command(path));
        let args = CollectArgs { collection: c.clone(), out: path.to_path_buf(), fmu: hyq_sim::paths::controller_fmu() };
        collect_cmd(&args).with_context(|| format!("collecting {} again", path.display()))?;
    }
    TemplateSet::read(path)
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

/// Label every template with the heuristics judging `swing` (in parallel) and store the labels.
pub fn label_set(set: &mut TemplateSet, swing: JudgedSwing) -> Result<()> {
    let h = heuristic::fast(swing)?;
    let evaluations = label::evaluate_all(set, &h);
    label::attach(set, h.reference(), &evaluations)
}

/// Read a template file for evaluation, labelled by the heuristics judging `swing`: its own
/// labels when they judged it, else labelled here (the file is left as it is).
pub fn read_labelled(path: &Path, swing: JudgedSwing) -> Result<TemplateSet> {
    let mut set = TemplateSet::read(path)?;
    match label::judged_swing(&set) {
        Some(s) if s == swing => {}
        Some(s) => {
            eprintln!("{}'s labels judged the {s} swing: labelling its {} templates judging the {swing} swing", path.display(), set.len());
            label_set(&mut set, swing)?;
        }
        None => {
            eprintln!("{} has no labels: labelling its {} templates with the heuristics judging the {swing} swing", path.display(), set.len());
            label_set(&mut set, swing)?;
        }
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

/// Build the dataset of a recipe into `out` (train.safetensors, test.safetensors,
/// manifest.json). Progress goes to stderr, so that a command's `--json` stays one object.
pub fn build(recipe: &Recipe, out: &Path) -> Result<Manifest> {
    let mut inputs: Vec<(String, TemplateSet)> = Vec::new();
    if recipe.artificial > 0 {
        eprintln!("generating {} artificial templates, seed {}", recipe.artificial, recipe.seed);
        inputs.push(("artificial".to_string(), artificial(recipe.artificial, recipe.seed)?));
    }
    // The recipe as built: with how each collected file was made, when it says.
    let mut recipe = recipe.clone();
    for path in &recipe.collected.clone() {
        let set = read_collected(&recipe, path)?;
        eprintln!("read {} templates from {}", set.len(), path.display());
        if let Some(c) = set.metadata.get("collection").and_then(|c| serde_json::from_str(c).ok()) {
            recipe.collections.insert(path.clone(), c);
        }
        inputs.push((path.display().to_string(), set));
    }
    let recipe = &recipe;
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
    eprintln!("{read} templates, {duplicates} duplicates dropped, {} kept; split 50/50 with seed {}", items.len(), recipe.seed);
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
        label_set(&mut set, recipe.judged_swing)?;
        params = set.metadata.get("heuristic_params").cloned().unwrap_or_default();
        let path = out.join(format!("{name}.safetensors"));
        set.write(&path)?;
        eprintln!("wrote {} ({} templates)", path.display(), set.len());
        parts.push(counts(&part, &set, &sources));
    }
    let test = parts.pop().unwrap_or_default();
    let train = parts.pop().unwrap_or_default();
    let manifest = Manifest { recipe: recipe.clone(), read, duplicates, train, test, terrain_names: names, heuristic_params: params };
    let path = out.join("manifest.json");
    std::fs::write(&path, serde_json::to_string_pretty(&manifest)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!("wrote {}", path.display());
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recipes_without_collections_read_and_compare_as_before() {
        let old: Recipe = serde_json::from_str(r#"{"artificial":40000,"seed":1,"collected":["target/cnn/collected.safetensors"]}"#).unwrap();
        assert!(old.collections.is_empty());
        assert_eq!(serde_json::to_string(&old).unwrap(), r#"{"artificial":40000,"seed":1,"collected":["target/cnn/collected.safetensors"]}"#);
        // The shipped weights' recipe: its collection is the README's.
        assert_eq!(old.collection(Path::new(SHIPPED_COLLECTED)), Some(Collection::new(6000, 2)));
        let mut recorded = old.clone();
        recorded.collections.insert(PathBuf::from(SHIPPED_COLLECTED), Collection::new(6000, 2));
        assert!(recorded.same_data(&old) && old.same_data(&recorded));
        let back: Recipe = serde_json::from_str(&serde_json::to_string(&recorded).unwrap()).unwrap();
        assert_eq!(back, recorded);
        assert!(!Recipe::new(40000, 2, old.collected.clone()).same_data(&old));
        // Any other recipe knows only what it records.
        assert_eq!(Recipe::new(100, 1, old.collected.clone()).collection(Path::new(SHIPPED_COLLECTED)), None);
        // A recipe judging the flown swing says so, and makes another dataset.
        let flown = old.clone().judging(JudgedSwing::Flown);
        let written = serde_json::to_string(&flown).unwrap();
        assert!(written.contains(r#""judged_swing":"flown""#), "{written}");
        assert_eq!(serde_json::from_str::<Recipe>(&written).unwrap(), flown);
        assert!(!flown.same_data(&old) && !old.same_data(&flown));
    }

    #[test]
    fn a_missing_collected_file_without_its_collection_names_the_command() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("gone.safetensors");
        let err = build(&Recipe::new(0, 1, vec![missing.clone()]), &dir.path().join("data")).unwrap_err();
        let want = format!("hyq templates collect --count N --seed S --out {}", missing.display());
        assert!(format!("{err:#}").contains(&want), "{err:#}");
        // With its collection recorded it is collected again by this command.
        let c = Collection { vx: 0.3, ..Collection::new(10, 7) };
        assert_eq!(c.command(&missing), format!("hyq templates collect --count 10 --seed 7 --vx 0.3 --out {}", missing.display()));
    }
}
