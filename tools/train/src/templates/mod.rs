//! `hyq templates`: generate, label and show terrain templates.
//!
//! - [`generate`]: the seeded artificial terrain generator;
//! - [`dataset`]: template sets as safetensors files;
//! - [`label`]: the heuristics over a set, and the summary of their verdicts;
//! - [`show`]: one evaluated template as a PNG;
//! - [`check`]: the fast heuristics against the reference, cell by cell.

pub mod check;
pub mod collect;
pub mod dataset;
pub mod generate;
pub mod label;
pub mod show;

use crate::heuristic;
use crate::output::{progress_bar, writable};
use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use dataset::TemplateSet;
use generate::{Generator, GeneratorConfig, Mix, Terrain};
use hyq_foothold::JudgedSwing;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum TemplatesCmd {
    /// Generate artificial templates (bars, gaps, blocks, stairs, flat and rough ground) into a safetensors file.
    Generate(GenerateArgs),
    /// Evaluate every template of a file with the heuristics and store the labels in it.
    Label(LabelArgs),
    /// Draw one template with its evaluation and the leg at touchdown as a PNG.
    Show(ShowArgs),
    /// Collect templates while HyQ trots over seeded random courses in MuJoCo.
    Collect(collect::CollectArgs),
    /// Compare the fast heuristics with the reference on every cell and criterion of generated and given templates.
    Check(check::CheckArgs),
}

#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Number of templates (1 to 10 million).
    #[arg(long, value_parser = crate::args::templates::<u64>)]
    pub count: u64,
    /// Seed of the random generator (printed; the same seed gives the same file).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output file (safetensors).
    #[arg(long)]
    pub out: PathBuf,
    /// Relative weights of the terrain kinds: flat, rough, bar, gap, block, stairs.
    #[arg(long, default_value_t = Mix::default())]
    pub mix: Mix,
    /// Tallest bar, block or riser, m (0.05 to 1).
    #[arg(long, default_value_t = GeneratorConfig::default().max_height)]
    pub max_height: f64,
    /// Half-width of the uniform height noise of the simulated map, m.
    #[arg(long, default_value_t = GeneratorConfig::default().noise)]
    pub noise: f64,
}

#[derive(Args, Debug)]
pub struct LabelArgs {
    /// Template set to label (safetensors); the labels are written into it.
    pub file: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the labelled set here instead of over FILE.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The swing the heuristics judge: arc (the paper's, the shipped labels') or flown (the controller's).
    #[arg(long, default_value_t = JudgedSwing::Arc)]
    pub judged_swing: JudgedSwing,
}

#[derive(Args, Debug)]
pub struct ShowArgs {
    /// Template set (safetensors).
    pub file: PathBuf,
    /// Which template, from 0.
    #[arg(long)]
    pub index: usize,
    /// Output image (PNG).
    #[arg(long)]
    pub out: PathBuf,
    /// The swing the heuristics judge (and the image draws): arc or flown.
    #[arg(long, default_value_t = JudgedSwing::Arc)]
    pub judged_swing: JudgedSwing,
}

pub fn run(cmd: TemplatesCmd) -> Result<()> {
    match cmd {
        TemplatesCmd::Generate(a) => generate_cmd(&a).map(|_| ()),
        TemplatesCmd::Label(a) => label_cmd(&a),
        TemplatesCmd::Show(a) => show_cmd(&a),
        TemplatesCmd::Collect(a) => collect::collect_cmd(&a).map(|_| ()),
        TemplatesCmd::Check(a) => check::check_cmd(&a).map(|_| ()),
    }
}

/// The set `hyq templates generate` writes, returned for tests and callers.
pub fn generate_cmd(a: &GenerateArgs) -> Result<TemplateSet> {
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    // Refused before the templates are made: a folder, or a place it cannot write.
    writable(&a.out)?;
    let config = GeneratorConfig { mix: a.mix.clone(), max_height: a.max_height, noise: a.noise, ..Default::default() };
    let generator = Generator::new(a.seed, config.clone()).map_err(|e| anyhow::anyhow!("{e}"))?;
    println!("generating {} templates, seed {}, mix {}", a.count, a.seed, config.mix);
    let bar = progress_bar(a.count, "generating");
    let mut templates = Vec::with_capacity(a.count as usize);
    let mut terrain = Vec::with_capacity(a.count as usize);
    for i in 0..a.count {
        let g = generator.template(i).map_err(|e| anyhow::anyhow!("template {i}: {e}"))?;
        templates.push(g.template);
        terrain.push(g.terrain.id());
        bar.inc(1);
    }
    bar.finish_and_clear();
    let metadata = BTreeMap::from([
        ("seed".to_string(), a.seed.to_string()),
        ("mix".to_string(), config.mix.to_string()),
        ("max_height".to_string(), config.max_height.to_string()),
        ("noise".to_string(), config.noise.to_string()),
        ("stride_length".to_string(), config.stride_length.to_string()),
        ("terrain_names".to_string(), Terrain::ALL.map(Terrain::name).join(",")),
        ("source".to_string(), "hyq templates generate".to_string()),
    ]);
    let set = TemplateSet::new(templates, Some(terrain), metadata);
    set.write(&a.out)?;
    println!("wrote {}", a.out.display());
    Ok(set)
}

fn label_cmd(a: &LabelArgs) -> Result<()> {
    let mut set = TemplateSet::read(&a.file)?;
    let heuristic = heuristic::fast(a.judged_swing)?;
    let started = std::time::Instant::now();
    let evaluations = label::evaluate_all(&set, &heuristic);
    let seconds = started.elapsed().as_secs_f64();
    label::attach(&mut set, heuristic.reference(), &evaluations)?;
    let out = a.out.as_ref().unwrap_or(&a.file);
    writable(out)?;
    set.write(out)?;
    let summary = label::LabelSummary { seconds, ..label::LabelSummary::of(&set, &evaluations) };
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        summary.print_table();
        println!("labels written to {}", out.display());
    }
    Ok(())
}

fn show_cmd(a: &ShowArgs) -> Result<()> {
    let set = TemplateSet::read(&a.file)?;
    let Some(template) = set.templates.get(a.index) else {
        bail!("--index {} is out of range: {} holds {} templates", a.index, a.file.display(), set.len());
    };
    let terrain = set.terrain_name(a.index).map(|t| format!(", terrain {t}")).unwrap_or_default();
    let title = format!("{} #{}: leg {}{}", a.file.display(), a.index, template.leg.name(), terrain);
    writable(&a.out)?;
    let evaluation = show::draw(&a.out, &title, template, &heuristic::judging(a.judged_swing)?)?;
    match evaluation.optimal {
        Some(c) => println!("optimal cell (row {}, col {}); image {}", c.row, c.col, a.out.display()),
        None => println!("no safe cell; image {}", a.out.display()),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn generate_args(dir: &Path, count: u64) -> GenerateArgs {
        GenerateArgs { count, seed: 11, out: dir.join("sets/small.safetensors"), mix: Mix::default(), max_height: 0.25, noise: 0.002 }
    }

    #[test]
    fn templates_generate_then_label_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let args = generate_args(dir.path(), 24);
        let generated = generate_cmd(&args).unwrap();
        let read = TemplateSet::read(&args.out).unwrap();
        assert_eq!(read.len(), 24);
        assert_eq!(read.metadata["seed"], "11");
        assert!(read.labels.is_none());
        for (a, b) in generated.templates.iter().zip(&read.templates) {
            assert_eq!(a.leg, b.leg);
            let bits = |t: &hyq_foothold::Template| t.heights.iter().flatten().map(|h| h.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(a), bits(b));
        }
        for swing in JudgedSwing::ALL {
            label_cmd(&LabelArgs { file: args.out.clone(), json: true, out: None, judged_swing: swing }).unwrap();
            let labelled = TemplateSet::read(&args.out).unwrap();
            let labels = labelled.labels.as_ref().expect("labels written");
            let h = heuristic::judging(swing).unwrap();
            for (n, t) in labelled.templates.iter().enumerate() {
                let e = h.evaluate(t);
                assert_eq!(labels.label[n], e.label());
                assert_eq!(labels.rejected_of(n), &e.rejected[..]);
            }
            assert!(labelled.metadata.contains_key("heuristic_params"));
            assert_eq!(label::judged_swing(&labelled), Some(swing));
        }
        // The same seed again gives the same file content.
        let again = generate_cmd(&GenerateArgs { out: dir.path().join("again.safetensors"), ..generate_args(dir.path(), 24) }).unwrap();
        assert!(again
            .templates
            .iter()
            .zip(&generated.templates)
            .all(|(a, b)| a.leg == b.leg
                && a.heights.iter().flatten().zip(b.heights.iter().flatten()).all(|(x, y)| x.to_bits() == y.to_bits())));
    }

    #[test]
    fn templates_show_writes_a_png_and_refuses_bad_indices() {
        let dir = tempfile::tempdir().unwrap();
        let args = generate_args(dir.path(), 3);
        generate_cmd(&args).unwrap();
        let png = dir.path().join("shown/t.png");
        show_cmd(&ShowArgs { file: args.out.clone(), index: 2, out: png.clone(), judged_swing: JudgedSwing::Flown }).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        let err = show_cmd(&ShowArgs { file: args.out.clone(), index: 3, out: png, judged_swing: JudgedSwing::Arc }).unwrap_err();
        assert!(err.to_string().contains("out of range"));
    }

    #[test]
    fn templates_commands_refuse_missing_and_corrupt_files() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.safetensors");
        let err = label_cmd(&LabelArgs { file: missing.clone(), json: false, out: None, judged_swing: JudgedSwing::Arc }).unwrap_err();
        assert!(format!("{err:#}").contains("cannot read template set"), "{err:#}");
        let corrupt = dir.path().join("corrupt.safetensors");
        std::fs::write(&corrupt, [0xffu8; 64]).unwrap();
        let err = label_cmd(&LabelArgs { file: corrupt.clone(), json: false, out: None, judged_swing: JudgedSwing::Arc }).unwrap_err();
        assert!(format!("{err:#}").contains("not a safetensors file"), "{err:#}");
        let err = show_cmd(&ShowArgs { file: corrupt, index: 0, out: dir.path().join("x.png"), judged_swing: JudgedSwing::Arc }).unwrap_err();
        assert!(format!("{err:#}").contains("not a valid template set"), "{err:#}");
        assert!(generate_cmd(&GenerateArgs { count: 0, ..generate_args(dir.path(), 1) }).is_err());
        for max_height in [-1.0, f64::NAN, 1e300] {
            assert!(generate_cmd(&GenerateArgs { max_height, ..generate_args(dir.path(), 1) }).is_err(), "{max_height}");
        }
    }
}
