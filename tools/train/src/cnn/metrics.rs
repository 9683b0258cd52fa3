//! How the CNN's choices compare with the heuristics' labels.
//!
//! Per template the CNN lands the foot on its cell, or on the nominal one (the centre)
//! when it predicts no safe cell. **Optimal**: its choice is the heuristics' (both None
//! counts: no safe cell, keep the nominal foothold). **Safe**: the cell it lands on is
//! safe, or neither finds a safe cell. Otherwise **unsafe**, by every criterion the landing
//! cell fails (one cell may fail several).

use crate::templates::dataset::TemplateSet;
use anyhow::{bail, Result};
use hyq_foothold::{Cell, Criterion};
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Serialize, Debug, Clone, Default, PartialEq)]
pub struct Share {
    pub count: usize,
    pub optimal_pct: f64,
    pub safe_pct: f64,
}

#[derive(Serialize, Debug, Clone, Default, PartialEq)]
pub struct Report {
    pub count: usize,
    pub optimal_pct: f64,
    pub safe_pct: f64,
    /// Templates where the CNN kept the nominal foothold (no cell predicted safe) though a safe cell existed, %.
    pub missed_pct: f64,
    /// % of templates whose landing cell is unsafe for this reason.
    pub unsafe_by_reason_pct: BTreeMap<String, f64>,
    pub per_terrain: BTreeMap<String, Share>,
    pub per_leg: BTreeMap<String, Share>,
}

#[derive(Default)]
struct Tally {
    count: usize,
    optimal: usize,
    safe: usize,
}

impl Tally {
    fn share(&self) -> Share {
        let pct = |k: usize| if self.count == 0 { 0.0 } else { 100.0 * k as f64 / self.count as f64 };
        Share { count: self.count, optimal_pct: pct(self.optimal), safe_pct: pct(self.safe) }
    }
}

/// Score the choices (one per template of the labelled set).
pub fn report(set: &TemplateSet, choices: &[Option<Cell>]) -> Result<Report> {
    let Some(labels) = &set.labels else { bail!("the template set has no labels") };
    if choices.len() != set.len() {
        bail!("{} choices for {} templates", choices.len(), set.len());
    }
    let (mut all, mut missed) = (Tally::default(), 0usize);
    let mut reasons: BTreeMap<String, usize> = Criterion::ALL.iter().map(|c| (c.name().to_string(), 0)).collect();
    let mut terrain: BTreeMap<String, Tally> = BTreeMap::new();
    let mut leg: BTreeMap<String, Tally> = BTreeMap::new();
    for (n, choice) in choices.iter().enumerate() {
        let truth = Cell::from_index(labels.label[n].max(0) as usize).filter(|_| labels.label[n] >= 0);
        let landing = choice.unwrap_or(Cell::CENTRE);
        let optimal = *choice == truth;
        let safe = if truth.is_none() { choice.is_none() } else { labels.safe[n * 225 + landing.index()] != 0 };
        if !safe {
            let bits = labels.rejected_of(n)[landing.index()];
            for c in Criterion::ALL.iter().filter(|c| bits & c.bit() != 0) {
                *reasons.entry(c.name().to_string()).or_default() += 1;
            }
        }
        missed += (choice.is_none() && truth.is_some()) as usize;
        let tn = set.terrain_name(n).unwrap_or("unknown").to_string();
        for t in [&mut all, terrain.entry(tn).or_default(), leg.entry(set.templates[n].leg.name().to_string()).or_default()] {
            t.count += 1;
            t.optimal += optimal as usize;
            t.safe += safe as usize;
        }
    }
    let s = all.share();
    let pct = |k: usize| if all.count == 0 { 0.0 } else { 100.0 * k as f64 / all.count as f64 };
    Ok(Report {
        count: s.count,
        optimal_pct: s.optimal_pct,
        safe_pct: s.safe_pct,
        missed_pct: pct(missed),
        unsafe_by_reason_pct: reasons.into_iter().map(|(k, v)| (k, pct(v))).collect(),
        per_terrain: terrain.into_iter().map(|(k, v)| (k, v.share())).collect(),
        per_leg: leg.into_iter().map(|(k, v)| (k, v.share())).collect(),
    })
}

impl Report {
    pub fn print_table(&self, title: &str) {
        println!("{title}: {} templates", self.count);
        println!("  {:<24} {:>8.2} %", "optimal", self.optimal_pct);
        println!("  {:<24} {:>8.2} %", "safe", self.safe_pct);
        println!("  {:<24} {:>8.2} %", "kept nominal, wrongly", self.missed_pct);
        for (k, v) in &self.unsafe_by_reason_pct {
            println!("  {:<24} {:>8.2} %", format!("unsafe: {k}"), v);
        }
        println!("  {:<12} {:>7} {:>10} {:>10}", "", "count", "optimal %", "safe %");
        for (k, s) in self.per_terrain.iter().map(|(k, s)| (format!("terrain {k}"), s)).chain(self.per_leg.iter().map(|(k, s)| (format!("leg {k}"), s))) {
            println!("  {:<12} {:>7} {:>10.2} {:>10.2}", k, s.count, s.optimal_pct, s.safe_pct);
        }
    }
}
