//! Labelling a template set with the heuristics, and what the labels say about it.

use super::dataset::{Labels, TemplateSet};
use crate::output::progress_bar;
use hyq_foothold::{Cell, Criterion, Evaluation, FastHeuristic, Heuristic, JudgedSwing, TEMPLATE_CELLS};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Evaluate every template of the set, in parallel (progress on stderr).
pub fn evaluate_all(set: &TemplateSet, heuristic: &FastHeuristic) -> Vec<Evaluation> {
    let bar = progress_bar(set.len() as u64, "labelling");
    let evaluations = set
        .templates
        .par_iter()
        .map(|t| {
            bar.inc(1);
            heuristic.evaluate(t)
        })
        .collect();
    bar.finish_and_clear();
    evaluations
}

/// Shares among some templates.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct Shares {
    pub count: usize,
    /// Templates with at least one safe cell.
    pub safe_share: f64,
    /// Templates whose optimal foothold is the nominal one (the centre).
    pub centre_share: f64,
}

/// The `label --json` object.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct LabelSummary {
    pub count: usize,
    pub safe_share: f64,
    pub centre_share: f64,
    /// Per criterion, the share of all cells it rejects (a cell can fail several).
    pub rejected_share: BTreeMap<&'static str, f64>,
    /// Share of all cells that are not safe.
    pub unsafe_cell_share: f64,
    /// Mean length of the correction where a safe cell exists, m.
    pub mean_correction_m: f64,
    /// The same shares per terrain kind, when the set records it.
    pub per_terrain: BTreeMap<String, Shares>,
    /// Wall-clock time of the labelling, s (0 where the summary is made of labels alone).
    pub seconds: f64,
}

fn shares<'a>(evaluations: impl Iterator<Item = &'a Evaluation>) -> Shares {
    let (mut count, mut safe, mut centre) = (0usize, 0usize, 0usize);
    for e in evaluations {
        count += 1;
        safe += e.optimal.is_some() as usize;
        centre += (e.optimal == Some(Cell::CENTRE)) as usize;
    }
    let share = |k: usize| if count == 0 { 0.0 } else { k as f64 / count as f64 };
    Shares { count, safe_share: share(safe), centre_share: share(centre) }
}

impl LabelSummary {
    pub fn of(set: &TemplateSet, evaluations: &[Evaluation]) -> Self {
        let all = shares(evaluations.iter());
        let cells = (evaluations.len() * TEMPLATE_CELLS).max(1) as f64;
        let rejected_share = Criterion::ALL
            .iter()
            .map(|c| {
                let n: usize = evaluations.iter().map(|e| e.rejected.iter().filter(|&&r| r & c.bit() != 0).count()).sum();
                (c.name(), n as f64 / cells)
            })
            .collect();
        let unsafe_cells: usize = evaluations.iter().map(|e| e.safe.iter().filter(|&&s| !s).count()).sum();
        let corrections: Vec<f64> = evaluations.iter().filter(|e| e.optimal.is_some()).map(|e| e.correction().norm()).collect();
        let mut per_terrain: BTreeMap<String, Vec<&Evaluation>> = BTreeMap::new();
        for (n, e) in evaluations.iter().enumerate() {
            if let Some(name) = set.terrain_name(n) {
                per_terrain.entry(name.to_string()).or_default().push(e);
            }
        }
        Self {
            count: all.count,
            safe_share: all.safe_share,
            centre_share: all.centre_share,
            rejected_share,
            unsafe_cell_share: unsafe_cells as f64 / cells,
            mean_correction_m: if corrections.is_empty() { 0.0 } else { corrections.iter().sum::<f64>() / corrections.len() as f64 },
            per_terrain: per_terrain.into_iter().map(|(k, v)| (k, shares(v.into_iter()))).collect(),
            seconds: 0.0,
        }
    }

    pub fn print_table(&self) {
        println!("{:<28} {} (labelled in {:.2} s)", "templates", self.count, self.seconds);
        println!("{:<28} {:.3}", "with a safe cell", self.safe_share);
        println!("{:<28} {:.3}", "optimum at the centre", self.centre_share);
        println!("{:<28} {:.4} m", "mean correction", self.mean_correction_m);
        println!("{:<28} {:.3}", "unsafe cells", self.unsafe_cell_share);
        for c in Criterion::ALL {
            println!("  {:<26} {:.3}", format!("rejected: {}", c.name()), self.rejected_share[c.name()]);
        }
        if !self.per_terrain.is_empty() {
            println!("{:<12} {:>7} {:>10} {:>10}", "terrain", "count", "safe", "centre");
            for (name, s) in &self.per_terrain {
                println!("{:<12} {:>7} {:>10.3} {:>10.3}", name, s.count, s.safe_share, s.centre_share);
            }
        }
    }
}

/// The swing the heuristics that labelled the set judged (from its `heuristic_params`;
/// labels made before the choice existed judged the arc); None for a set without labels.
pub fn judged_swing(set: &TemplateSet) -> Option<JudgedSwing> {
    #[derive(Deserialize)]
    struct Recorded {
        #[serde(default)]
        swing: JudgedSwing,
    }
    set.labels.as_ref()?;
    let recorded = set.metadata.get("heuristic_params").and_then(|p| serde_json::from_str::<Recorded>(p).ok());
    Some(recorded.map_or(JudgedSwing::Arc, |r| r.swing))
}

/// Store the evaluations in the set, with the parameters that produced them.
pub fn attach(set: &mut TemplateSet, heuristic: &Heuristic, evaluations: &[Evaluation]) -> anyhow::Result<()> {
    set.labels = Some(Labels::from_evaluations(evaluations));
    set.metadata.insert("heuristic_params".into(), serde_json::to_string(heuristic.params())?);
    Ok(())
}
