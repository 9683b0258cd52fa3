//! The CNN foothold corrector's offline side: dataset, training (candle), evaluation.
//!
//! - [`data`]: `hyq dataset`: artificial + collected templates, labelled, de-duplicated, split 50/50;
//! - [`model`]: the network in candle and its export to the FMU's weights file;
//! - [`train`]: `hyq train`;
//! - [`metrics`]: % optimal, % safe, unsafe by reason, per terrain and leg (`hyq evaluate`).
//!
//! The FMU's own inference is `hyq_foothold::cnn`; evaluation runs it and checks it against
//! candle's forward pass.

pub mod data;
pub mod metrics;
pub mod model;
pub mod train;

use hyq_sim::paths::root as repository_root;
use crate::templates::dataset::TemplateSet;
use anyhow::{anyhow, Context, Result};
use candle_core::Device;
use clap::Args;
use data::Recipe;
use hyq_foothold::cnn::{parse_arch, Cnn, CnnScratch};
use hyq_foothold::{Cell, JudgedSwing, Template, TEMPLATE_CELLS};
use model::{candle_scores, Net};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Defaults of `hyq dataset` and `hyq train`: the artificial part and seed of the shipped
/// model's dataset, and the shipped model's arch and epochs (its command, in
/// models/cnn/README.md, also names the dataset with the templates collected in MuJoCo).
pub const DEFAULT_ARTIFICIAL: u64 = 40_000;
pub const DEFAULT_SEED: u64 = 1;
pub const DEFAULT_ARCH: &str = "g,8k1,8k1,c";
pub const DEFAULT_EPOCHS: usize = 60;
/// Where the shipped weights live, relative to the repository root.
pub const WEIGHTS: &str = "models/cnn/cnn.safetensors";
/// Where the dataset is built, relative to the repository root.
pub const DATA_DIR: &str = "target/cnn/dataset";

fn or_root(p: &Option<PathBuf>, default: &str) -> PathBuf {
    p.clone().unwrap_or_else(|| repository_root().join(default))
}

#[derive(Args, Debug, Clone)]
pub struct DatasetArgs {
    /// Artificial templates to generate (the generator's default mix; 0 to 10 million).
    #[arg(long, default_value_t = DEFAULT_ARTIFICIAL, value_parser = crate::args::templates_or_none)]
    pub artificial: u64,
    /// Template files to merge in (e.g. from `hyq templates collect`); labelled with the heuristics.
    #[arg(long, num_args = 1..)]
    pub collected: Vec<PathBuf>,
    /// Seed of the generator and of the 50/50 split (printed).
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Output directory: train.safetensors, test.safetensors, manifest.json [default: target/cnn/dataset].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The swing the labelling heuristics judge: arc (the paper's, the shipped labels') or
    /// flown (the controller's); the recipe records it.
    #[arg(long, default_value_t = JudgedSwing::Arc)]
    pub judged_swing: JudgedSwing,
    /// Print the manifest as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn dataset(a: DatasetArgs) -> Result<()> {
    let recipe = Recipe::new(a.artificial, a.seed, a.collected.clone()).judging(a.judged_swing);
    let m = data::build(&recipe, &or_root(&a.out, DATA_DIR))?;
    if a.json {
        println!("{}", serde_json::to_string(&m)?);
    } else {
        data::print_manifest(&m);
    }
    Ok(())
}

#[derive(Args, Debug, Clone)]
pub struct TrainArgs {
    /// Dataset directory (train.safetensors, test.safetensors) [default: target/cnn/dataset].
    /// Built from --artificial/--collected/--seed when missing or when either is given.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Build the dataset with this many artificial templates first (0 to 10 million) [default when missing: 40000].
    #[arg(long, value_parser = crate::args::templates_or_none)]
    pub artificial: Option<u64>,
    /// Build the dataset with these template files merged in first.
    #[arg(long, num_args = 1..)]
    pub collected: Vec<PathBuf>,
    /// The swing the labels judge (arc or flown); the weights record it. A dataset built here
    /// is labelled so; an existing one must have been [default: the dataset's; arc when built here].
    #[arg(long)]
    pub judged_swing: Option<JudgedSwing>,
    /// Seed of the dataset, the initialisation and the batch order (printed).
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// The network: comma list of 1 x 1 layers Ck1, `g` (clearance planes in), `c` (criteria head); see hyq_foothold::cnn.
    #[arg(long, default_value = DEFAULT_ARCH)]
    pub arch: String,
    /// Passes over the training half (1 or more).
    #[arg(long, default_value_t = DEFAULT_EPOCHS, value_parser = crate::args::one_or_more::<usize>)]
    pub epochs: usize,
    /// Templates per optimiser step (1 or more).
    #[arg(long, default_value_t = 128, value_parser = crate::args::one_or_more::<usize>)]
    pub batch: usize,
    /// Learning rate (a finite number above 0).
    #[arg(long, allow_negative_numbers = true, default_value_t = 5e-3, value_parser = crate::args::positive)]
    pub lr: f64,
    /// Logit above which the FMU counts a cell as safe [default: chosen on the training half,
    /// maximising 2 x safe % + optimal %: for a criteria head one offset per criterion,
    /// folded into the head's biases (threshold 0); otherwise the grid -1..4 step 0.25]; finite.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::args::finite_f32)]
    pub threshold: Option<f32>,
    /// Loss weight of unsafe cells near enough the centre to steal the choice (safe ones
    /// weigh 1); finite, 0 or more.
    #[arg(long, allow_negative_numbers = true, default_value_t = 3.0, value_parser = crate::args::weight)]
    pub unsafe_weight: f32,
    /// Train on the first N training templates only (quick runs; 1 or more).
    #[arg(long, value_parser = crate::args::one_or_more::<usize>)]
    pub limit: Option<usize>,
    /// Weights file to write [default: models/cnn/cnn.safetensors].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// PNG of loss and accuracy per epoch [default: next to --out, <name>_training.png].
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Print one JSON object at the end.
    #[arg(long)]
    pub json: bool,
}

/// The `train --json` object.
#[derive(Serialize, Debug, Clone)]
pub struct TrainSummary {
    pub weights: PathBuf,
    pub arch: String,
    pub macs: usize,
    pub seed: u64,
    pub train_count: usize,
    pub seconds: f64,
    pub epochs: Vec<train::EpochStats>,
    /// A criteria head's per-criterion offsets (when the threshold was not given).
    pub criterion_offsets: Option<[f32; hyq_foothold::cnn::CRITERIA]>,
    /// Optimal % and safe % on the training half with those offsets, as the search saw them.
    pub calibration: Option<(f64, f64)>,
}

/// The dataset in `dir`, built from the recipe when asked or missing (then judging `swing`).
fn dataset_in(dir: &Path, recipe: Option<Recipe>, swing: JudgedSwing) -> Result<(TemplateSet, TemplateSet, Recipe)> {
    let test_path = dir.join("test.safetensors");
    if let Some(r) = &recipe {
        data::build(r, dir)?;
    } else if !test_path.exists() || !dir.join("train.safetensors").exists() {
        let r = Recipe::new(DEFAULT_ARTIFICIAL, DEFAULT_SEED, vec![]).judging(swing);
        println!("no dataset in {}: building the default one", dir.display());
        data::build(&r, dir)?;
    }
    let train = TemplateSet::read(&dir.join("train.safetensors"))?;
    let test = TemplateSet::read(&test_path)?;
    let recipe = train
        .metadata
        .get("recipe")
        .and_then(|r| serde_json::from_str(r).ok())
        .ok_or_else(|| anyhow!("{} records no recipe", dir.display()))?;
    Ok((train, test, recipe))
}

pub fn train(a: TrainArgs) -> Result<()> {
    train_run(&a).map(|_| ())
}

/// `hyq train`, returning its summary (for tests).
pub fn train_run(a: &TrainArgs) -> Result<TrainSummary> {
    let arch = parse_arch(&a.arch).map_err(|e| anyhow!("{e}"))?;
    if a.epochs == 0 || a.batch == 0 {
        anyhow::bail!("--epochs and --batch must be at least 1");
    }
    let out = or_root(&a.out, WEIGHTS);
    let plot = a.plot.clone().unwrap_or_else(|| out.with_file_name(format!("{}_training.png", stem(&out))));
    let loss_png = plot.with_file_name(format!("{}_loss.png", stem(&plot)));
    // What it writes, checked before the dataset and the training rather than after them.
    for path in [&out, &plot, &loss_png] {
        crate::output::writable(path)?;
    }
    let dir = or_root(&a.data, DATA_DIR);
    let swing = a.judged_swing.unwrap_or_default();
    let recipe = (a.artificial.is_some() || !a.collected.is_empty())
        .then(|| Recipe::new(a.artificial.unwrap_or(0), a.seed, a.collected.clone()).judging(swing));
    let (mut train_set, test_set, recipe) = dataset_in(&dir, recipe, swing)?;
    // The labels' swing is what the network learns and what its planes must judge.
    let judged = crate::templates::label::judged_swing(&train_set).unwrap_or(recipe.judged_swing);
    if let Some(want) = a.judged_swing.filter(|&w| w != judged) {
        anyhow::bail!(
            "{}'s labels judged the {judged} swing, not the {want} one: build it with `hyq dataset --judged-swing {want} --out {}` or train with --judged-swing {judged}",
            dir.display(),
            dir.display()
        );
    }
    if let Some(n) = a.limit {
        train_set.truncate(n);
    }
    let config = train::TrainConfig {
        arch: arch.clone(),
        seed: a.seed,
        epochs: a.epochs,
        batch: a.batch,
        lr: a.lr,
        weight_decay: 1e-4,
        threshold: 0.0,
        far_weight: 0.2,
        ring_margin: 1,
        margin: (hyq_foothold::HeuristicParams::default().safety_margin / hyq_foothold::CELL_SIZE) as f32,
        unsafe_weight: a.unsafe_weight,
        judged_swing: judged,
    };
    println!(
        "training {} ({} MACs) on {} templates, {} held out, labels judging the {judged} swing; seed {}, {} epochs, batch {}, lr {}",
        a.arch,
        hyq_foothold::cnn::macs(&arch),
        train_set.len(),
        test_set.len(),
        a.seed,
        a.epochs,
        a.batch,
        a.lr
    );
    let start = std::time::Instant::now();
    let (net, epochs) = train::train(&config, &train_set, &test_set)?;
    let (mut offsets, mut calibration) = (None, None);
    let threshold = match a.threshold {
        Some(t) => t,
        None if arch.criteria => {
            // Per-criterion thresholds, folded into the head's biases: the file's threshold is then 0.
            let (off, (o, s)) = train::choose_offsets(&net, &train_set, usize::MAX)?;
            net.offset_head(&off)?;
            println!("chose per-criterion offsets {off:?} on the training half (max 2 x safe % + optimal %): optimal {o:.2} % safe {s:.2} %");
            (offsets, calibration) = (Some(off), Some((o, s)));
            0.0
        }
        None => {
            let (t, grid) = train::choose_threshold(&net, &train_set, 8000)?;
            for (g, o, s) in &grid {
                println!("  threshold {g:>5.2}: training half optimal {o:.2} % safe {s:.2} %");
            }
            println!("chose threshold {t} on the training half (max 2 x safe % + optimal %)");
            t
        }
    };
    let seconds = start.elapsed().as_secs_f64();
    let last = epochs.last().cloned();
    let command: Vec<String> = std::env::args().collect();
    let mut meta = BTreeMap::from([
        ("seed".to_string(), a.seed.to_string()),
        ("epochs".to_string(), a.epochs.to_string()),
        ("batch".to_string(), a.batch.to_string()),
        ("lr".to_string(), a.lr.to_string()),
        ("unsafe_weight".to_string(), a.unsafe_weight.to_string()),
        ("train_count".to_string(), train_set.len().to_string()),
        ("dataset_recipe".to_string(), serde_json::to_string(&recipe)?),
        ("command".to_string(), command.join(" ")),
        ("training_seconds".to_string(), format!("{seconds:.1}")),
    ]);
    if let Some(l) = &last {
        meta.insert("final_epoch".into(), serde_json::to_string(l)?);
    }
    if let Some(off) = &offsets {
        meta.insert("criterion_offsets".into(), serde_json::to_string(off)?);
    }
    net.save(&out, threshold, &meta)?;
    let series = |name: &'static str, f: fn(&train::EpochStats) -> f64, color| hyq_plot::Series {
        name,
        points: epochs.iter().map(|e| (e.epoch as f64, f(e))).collect(),
        color,
    };
    use plotters::style::colors::{BLUE, GREEN, RED};
    hyq_plot::lines(&loss_png, "CNN training loss (weighted BCE)", "epoch", "loss", &[series("train loss", |e| e.loss, BLUE)], None)?;
    hyq_plot::lines(
        &plot,
        &format!("CNN {} accuracy per epoch (seed {})", a.arch, a.seed),
        "epoch",
        "%",
        &[
            series("train optimal", |e| e.train_optimal_pct, BLUE),
            series("held-out optimal", |e| e.test_optimal_pct, RED),
            series("held-out safe", |e| e.test_safe_pct, GREEN),
        ],
        Some((95.0, "95 % optimal target")),
    )?;
    println!("wrote {} ({seconds:.0} s of training); curves {} and {}", out.display(), plot.display(), loss_png.display());
    let summary = TrainSummary {
        weights: out,
        arch: a.arch.clone(),
        macs: hyq_foothold::cnn::macs(&arch),
        seed: a.seed,
        train_count: train_set.len(),
        seconds,
        epochs,
        criterion_offsets: offsets,
        calibration,
    };
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    }
    Ok(summary)
}

fn stem(p: &Path) -> String {
    p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "cnn".into())
}


#[derive(Args, Debug, Clone)]
pub struct EvaluateArgs {
    /// Weights file [default: models/cnn/cnn.safetensors].
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Dataset directory whose test half is evaluated [default: target/cnn/dataset]; rebuilt
    /// from the recipe recorded in the weights when it is missing.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Evaluate these template files instead (labelled with the heuristics when they are not).
    #[arg(long, num_args = 1..)]
    pub templates: Vec<PathBuf>,
    /// Override the weights' safety threshold (logit, finite), to explore the trade-off.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::args::finite_f32)]
    pub threshold: Option<f32>,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// The FMU's forward pass against candle's on one set.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct Agreement {
    /// Largest |FMU logit - candle logit| over every cell of every template.
    pub max_abs_diff: f64,
    /// Templates where both pick the same foothold (the selection rule on each one's logits), %.
    pub same_choice_pct: f64,
    /// Templates where the plain argmax of the 225 logits is the same, %.
    pub same_argmax_pct: f64,
    /// Templates where the FMU's own choice (`Cnn::best`: cell by cell for a pointwise
    /// network) is the choice from all its logits, %.
    pub best_same_pct: f64,
}

#[derive(Serialize, Debug, Clone)]
pub struct SetEvaluation {
    pub name: String,
    #[serde(flatten)]
    pub report: metrics::Report,
    pub fmu_vs_candle: Agreement,
}

/// The `evaluate --json` object: the first set's headline numbers, then every set.
#[derive(Serialize, Debug, Clone)]
pub struct Evaluation {
    pub weights: PathBuf,
    pub arch: String,
    pub macs: usize,
    pub threshold: f32,
    /// The swing the weights' labels judged, and so the labels they are judged against here.
    pub judged_swing: JudgedSwing,
    pub optimal_pct: f64,
    pub safe_pct: f64,
    pub sets: Vec<SetEvaluation>,
}

fn argmax(s: &[f32; TEMPLATE_CELLS]) -> usize {
    (0..TEMPLATE_CELLS).fold(0, |b, i| if s[i] > s[b] { i } else { b })
}

/// Evaluate a loaded network on a labelled set: the FMU's choices, checked against candle's.
pub fn evaluate_set(name: &str, net: &Net, cnn: &Cnn, set: &TemplateSet) -> Result<SetEvaluation> {
    let templates: Vec<&Template> = set.templates.iter().collect();
    let reference = candle_scores(net, &templates, &Device::Cpu)?;
    let mut scratch = CnnScratch::new();
    let (mut max_diff, mut same_choice, mut same_argmax, mut best_same) = (0.0f64, 0usize, 0usize, 0usize);
    let mut picked: Vec<Option<Cell>> = Vec::with_capacity(set.len());
    for (t, r) in templates.iter().zip(&reference) {
        let mut s = [0.0f32; TEMPLATE_CELLS];
        cnn.scores(t, &mut scratch, &mut s);
        for (a, b) in s.iter().zip(r) {
            max_diff = max_diff.max((a - b).abs() as f64);
        }
        let choice = cnn.select(t.leg, &s);
        same_choice += (choice == cnn.select(t.leg, r)) as usize;
        same_argmax += (argmax(&s) == argmax(r)) as usize;
        // What the FMU does: the choice it reports is this one.
        let best = cnn.best(t, &mut scratch);
        best_same += (best == choice) as usize;
        picked.push(best);
    }
    let pct = |k: usize| 100.0 * k as f64 / set.len().max(1) as f64;
    Ok(SetEvaluation {
        name: name.to_string(),
        report: metrics::report(set, &picked)?,
        fmu_vs_candle: Agreement { max_abs_diff: max_diff, same_choice_pct: pct(same_choice), same_argmax_pct: pct(same_argmax), best_same_pct: pct(best_same) },
    })
}

pub fn evaluate(a: EvaluateArgs) -> Result<()> {
    let e = evaluate_run(&a)?;
    if a.json {
        println!("{}", serde_json::to_string(&e)?);
    } else {
        println!("weights {} ({}, {} MACs, labels judging the {} swing)", e.weights.display(), e.arch, e.macs, e.judged_swing);
        for s in &e.sets {
            s.report.print_table(&s.name);
            let g = &s.fmu_vs_candle;
            println!(
                "  FMU forward vs candle: max |diff| {:.2e}, same choice {:.3} %, same argmax {:.3} %; FMU choice (Cnn::best) = choice from all its logits on {:.3} %",
                g.max_abs_diff, g.same_choice_pct, g.same_argmax_pct, g.best_same_pct
            );
        }
    }
    Ok(())
}

/// `hyq evaluate`, returning its result (for tests).
pub fn evaluate_run(a: &EvaluateArgs) -> Result<Evaluation> {
    let weights = or_root(&a.weights, WEIGHTS);
    let (net, mut cnn) = Net::from_file(&weights, &Device::Cpu)?;
    if let Some(t) = a.threshold {
        cnn.set_threshold(t).map_err(|e| anyhow!("{e}"))?;
    }
    let swing = net.judged_swing;
    let mut sets = Vec::new();
    if a.templates.is_empty() {
        let dir = or_root(&a.data, DATA_DIR);
        let test_path = dir.join("test.safetensors");
        let recorded: Option<Recipe> = cnn.metadata("dataset_recipe").and_then(|r| serde_json::from_str(r).ok());
        let stored: Option<Recipe> =
            TemplateSet::read(&test_path).ok().and_then(|s| s.metadata.get("recipe").and_then(|r| serde_json::from_str(r).ok()));
        let same = matches!((&stored, &recorded), (Some(s), Some(r)) if s.same_data(r));
        if stored.is_none() || (recorded.is_some() && !same) {
            let r = recorded.ok_or_else(|| anyhow!("{} records no dataset recipe; pass --templates", weights.display()))?;
            eprintln!("the held-out half of {} is not in {}: rebuilding it from its recipe {}", weights.display(), dir.display(), serde_json::to_string(&r)?);
            data::build(&r, &dir)?;
        }
        let set = TemplateSet::read(&test_path)?;
        let judged = crate::templates::label::judged_swing(&set).unwrap_or_default();
        if judged != swing {
            anyhow::bail!("{}'s labels judged the {judged} swing, {}'s the {swing} one: pass the --data its recipe built", test_path.display(), weights.display());
        }
        sets.push(evaluate_set(&format!("held-out half ({})", test_path.display()), &net, &cnn, &set)?);
    }
    for path in &a.templates {
        let set = data::read_labelled(path, swing).with_context(|| format!("evaluating {}", path.display()))?;
        sets.push(evaluate_set(&path.display().to_string(), &net, &cnn, &set)?);
    }
    let first = &sets[0].report;
    Ok(Evaluation {
        weights,
        arch: hyq_foothold::cnn::arch_string(cnn.arch()),
        macs: cnn.macs(),
        threshold: cnn.threshold(),
        judged_swing: swing,
        optimal_pct: first.optimal_pct,
        safe_pct: first.safe_pct,
        sets,
    })
}
