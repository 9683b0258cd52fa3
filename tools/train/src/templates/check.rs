//! `hyq templates check`: the fast heuristics (`hyq_foothold::fast`, what the labels and
//! the FMU's mode 2 use) against the reference (`hyq_foothold::heuristics`) on every
//! cell, criterion by criterion, with the safe mask, the optimum and the nearest-first
//! choice: generated templates of each terrain kind alone and of the default mix, and any
//! template sets given (e.g. collected in simulation). Any difference is an error.

use super::dataset::TemplateSet;
use super::generate::{Generator, GeneratorConfig, Mix, Terrain};
use crate::heuristic;
use crate::output::progress_bar;
use anyhow::{anyhow, bail, Result};
use clap::Args;
use hyq_foothold::{Criterion, Heuristic, FastHeuristic, JudgedSwing, Template, TEMPLATE_CELLS};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug, Clone)]
pub struct CheckArgs {
    /// Template sets to check besides the generated ones (e.g. collected in simulation).
    pub files: Vec<PathBuf>,
    /// Generated templates of each terrain kind alone, and as many of the default mix (0:
    /// the files only; at most 10 million).
    #[arg(long, default_value_t = 14_000, value_parser = crate::args::templates_or_none)]
    pub per_kind: u64,
    /// Seed of the generated templates.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The swing the heuristics judge.
    #[arg(long, default_value_t = JudgedSwing::Arc)]
    pub judged_swing: JudgedSwing,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// The comparison on one source of templates.
#[derive(Serialize, Debug, Clone, Default)]
pub struct SourceCheck {
    pub source: String,
    pub templates: usize,
    pub cells: usize,
    /// Cells whose verdict differs on some criterion, the safe mask included.
    pub differing_cells: usize,
    /// Per criterion, the cells where the two disagree.
    pub differing_per_criterion: BTreeMap<&'static str, usize>,
    /// Templates whose optimal cell differs (full verdict), and whose nearest-first choice does.
    pub differing_optimal: usize,
    pub differing_choice: usize,
    /// Summed over the templates, one core, s: the reference's full verdict, the fast
    /// one's, and its nearest-first choice.
    pub reference_s: f64,
    pub fast_s: f64,
    pub fast_choice_s: f64,
}

/// The `check --json` object.
#[derive(Serialize, Debug, Clone)]
pub struct CheckSummary {
    pub judged_swing: JudgedSwing,
    pub templates: usize,
    pub cells: usize,
    pub differing_cells: usize,
    pub differing_optimal: usize,
    pub differing_choice: usize,
    pub sources: Vec<SourceCheck>,
}

/// One template compared: (differing cells, per criterion, optimal differs, choice differs, three times).
fn compare(reference: &Heuristic, fast: &FastHeuristic, t: &Template) -> SourceCheck {
    let clock = Instant::now();
    let want = reference.evaluate(t);
    let reference_s = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let got = fast.evaluate(t);
    let fast_s = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let choice = fast.best(t);
    let fast_choice_s = clock.elapsed().as_secs_f64();
    let mut per = BTreeMap::new();
    for c in Criterion::ALL {
        per.insert(c.name(), (0..TEMPLATE_CELLS).filter(|&i| (want.rejected[i] ^ got.rejected[i]) & c.bit() != 0).count());
    }
    SourceCheck {
        templates: 1,
        cells: TEMPLATE_CELLS,
        differing_cells: (0..TEMPLATE_CELLS).filter(|&i| want.rejected[i] != got.rejected[i] || want.safe[i] != got.safe[i]).count(),
        differing_per_criterion: per,
        differing_optimal: (want.optimal != got.optimal) as usize,
        differing_choice: (want.optimal != choice) as usize,
        reference_s,
        fast_s,
        fast_choice_s,
        ..Default::default()
    }
}

impl SourceCheck {
    fn add(mut self, o: SourceCheck) -> SourceCheck {
        self.templates += o.templates;
        self.cells += o.cells;
        self.differing_cells += o.differing_cells;
        for (k, v) in o.differing_per_criterion {
            *self.differing_per_criterion.entry(k).or_default() += v;
        }
        self.differing_optimal += o.differing_optimal;
        self.differing_choice += o.differing_choice;
        self.reference_s += o.reference_s;
        self.fast_s += o.fast_s;
        self.fast_choice_s += o.fast_choice_s;
        self
    }
}

/// Every source compared (in parallel over the templates); an error if any cell differs.
pub fn check_cmd(a: &CheckArgs) -> Result<CheckSummary> {
    let reference = heuristic::judging(a.judged_swing)?;
    let fast = FastHeuristic::new(reference.clone());
    let mut sources: Vec<(String, Vec<Template>)> = Vec::new();
    let generated = |mix: Mix| -> Result<Vec<Template>> {
        let g = Generator::new(a.seed, GeneratorConfig { mix, ..Default::default() }).map_err(|e| anyhow!("{e}"))?;
        (0..a.per_kind).map(|i| g.template(i).map(|g| g.template).map_err(|e| anyhow!("{e}"))).collect()
    };
    if a.per_kind > 0 {
        sources.push(("generated, default mix".into(), generated(Mix::default())?));
        for kind in Terrain::ALL {
            let mix: Mix = format!("{}=1", kind.name()).parse().map_err(|e: String| anyhow!(e))?;
            sources.push((format!("generated, {}", kind.name()), generated(mix)?));
        }
    }
    for f in &a.files {
        sources.push((f.display().to_string(), TemplateSet::read(f)?.templates));
    }
    let total: usize = sources.iter().map(|(_, t)| t.len()).sum();
    if total == 0 {
        bail!("no templates to check");
    }
    let bar = progress_bar(total as u64, "checking");
    let checks: Vec<SourceCheck> = sources
        .iter()
        .map(|(name, templates)| {
            let sum = templates
                .par_iter()
                .map(|t| {
                    bar.inc(1);
                    compare(&reference, &fast, t)
                })
                .reduce(SourceCheck::default, SourceCheck::add);
            SourceCheck { source: name.clone(), ..sum }
        })
        .collect();
    bar.finish_and_clear();
    let all = checks.iter().cloned().fold(SourceCheck::default(), SourceCheck::add);
    let summary = CheckSummary {
        judged_swing: a.judged_swing,
        templates: all.templates,
        cells: all.cells,
        differing_cells: all.differing_cells,
        differing_optimal: all.differing_optimal,
        differing_choice: all.differing_choice,
        sources: checks,
    };
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!("{:<40} {:>9} {:>11} {:>9} {:>9} {:>12} {:>10} {:>10}", "source", "templates", "cells", "differ", "optimum", "ref us/t", "fast us/t", "choice");
        for s in &summary.sources {
            let per = |x: f64| 1e6 * x / s.templates.max(1) as f64;
            println!(
                "{:<40} {:>9} {:>11} {:>9} {:>9} {:>12.1} {:>10.1} {:>10.1}",
                s.source, s.templates, s.cells, s.differing_cells, s.differing_optimal + s.differing_choice, per(s.reference_s), per(s.fast_s), per(s.fast_choice_s)
            );
        }
        println!("{} templates, {} cells: {} cells differ ({} judging the {} swing)", summary.templates, summary.cells, summary.differing_cells, "heuristics", a.judged_swing);
    }
    if summary.differing_cells + summary.differing_optimal + summary.differing_choice > 0 {
        bail!("the fast heuristics differ from the reference: {} cells, {} optima, {} choices", summary.differing_cells, summary.differing_optimal, summary.differing_choice);
    }
    Ok(summary)
}
