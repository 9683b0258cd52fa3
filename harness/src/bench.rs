//! `hyq bench`: per-template timing of the foothold evaluators (issue 4, 5), on one core.
//!
//! The templates are the generator's default mix (a realistic spread of flat ground and
//! obstacles), or a template set given with --templates. Each template is evaluated once
//! after a warm-up pass; min, median and max are over the templates.

use crate::templates::dataset::TemplateSet;
use crate::templates::generate::{Generator, GeneratorConfig};
use crate::templates::heuristic;
use anyhow::{anyhow, bail, Result};
use clap::Args;
use hyq_vfa::vfa::Template;
use serde::Serialize;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Templates to time (generated with the default mix).
    #[arg(long, default_value_t = 2000)]
    pub count: u64,
    /// Seed of the generated templates (printed).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Time the templates of this set instead of generated ones.
    #[arg(long)]
    pub templates: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// The --json object: microseconds per template.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct BenchSummary {
    pub count: usize,
    pub seed: Option<u64>,
    pub heuristic_us_min: f64,
    pub heuristic_us_median: f64,
    pub heuristic_us_max: f64,
}

/// Min, median and max of per-item timings, µs.
fn spread(mut us: Vec<f64>) -> (f64, f64, f64) {
    us.sort_by(f64::total_cmp);
    let n = us.len();
    let median = if n % 2 == 1 { us[n / 2] } else { (us[n / 2 - 1] + us[n / 2]) / 2.0 };
    (us[0], median, us[n - 1])
}

pub fn run(args: BenchArgs) -> Result<()> {
    let (templates, seed): (Vec<Template>, Option<u64>) = match &args.templates {
        Some(path) => (TemplateSet::read(path)?.templates, None),
        None => {
            let g = Generator::new(args.seed, GeneratorConfig::default()).map_err(|e| anyhow!("{e}"))?;
            let t = (0..args.count).map(|i| g.template(i).map(|g| g.template).map_err(|e| anyhow!("{e}"))).collect::<Result<_>>()?;
            (t, Some(args.seed))
        }
    };
    if templates.is_empty() {
        bail!("no templates to time");
    }
    if !args.json {
        match seed {
            Some(s) => println!("{} generated templates, seed {s}, one core", templates.len()),
            None => println!("{} templates from the set, one core", templates.len()),
        }
    }
    let h = heuristic()?;
    // Warm caches and branch predictors on a few templates first.
    for t in templates.iter().take(50) {
        black_box(h.evaluate(black_box(t)));
    }
    let us: Vec<f64> = templates
        .iter()
        .map(|t| {
            let start = Instant::now();
            black_box(h.evaluate(black_box(t)));
            start.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    let (min, median, max) = spread(us);
    let s = BenchSummary { count: templates.len(), seed, heuristic_us_min: min, heuristic_us_median: median, heuristic_us_max: max };
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!("{:<12} {:>10} {:>10} {:>10}   (us per template)", "evaluator", "min", "median", "max");
        println!("{:<12} {:>10.1} {:>10.1} {:>10.1}", "heuristic", min, median, max);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_is_min_median_max() {
        assert_eq!(spread(vec![3.0, 1.0, 2.0]), (1.0, 2.0, 3.0));
        assert_eq!(spread(vec![4.0, 1.0, 2.0, 3.0]), (1.0, 2.5, 4.0));
    }
}
