//! `hyq bench`: per-template timing of the foothold evaluators, on one core.
//!
//! The templates are the generator's default mix (a realistic spread of flat ground and
//! obstacles), or a template set given with --templates. Each template is evaluated once
//! after a warm-up pass; min, median and max are over the templates.
//!
//! Three evaluators: the reference heuristics (`hyq_foothold::heuristics`, the paper's
//! comparison), the fast exact heuristics (`hyq_foothold::fast`, the same verdicts: what
//! the FMU's mode 2 and the labels use; timed as the FMU calls it, the choice alone
//! computed nearest first, and as the labels do, every cell), and the CNN (the FMU's own
//! forward pass and selection, `hyq_foothold::cnn`, with the shipped weights or --weights).
//! The fast heuristics and the CNN are timed per template as median and p99 over `--repeat`
//! passes over the same templates, with the ratios of the medians. The FMU
//! runs the corrector for each swing leg every command period (4 ms on HyQ): the table
//! also gives four legs' worth of p99 against that period.

use hyq_training::templates::dataset::TemplateSet;
use hyq_training::templates::generate::{Generator, GeneratorConfig};
use hyq_training::heuristic::heuristic;
use anyhow::{anyhow, bail, Result};
use clap::Args;
use hyq_foothold::cnn::{arch_string, Cnn, CnnScratch};
use hyq_foothold::{FastHeuristic, Template};
use serde::Serialize;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Templates to time (generated with the default mix; 1 to 10 million).
    #[arg(long, default_value_t = 2000, value_parser = hyq_training::args::templates::<u64>)]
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
    /// CNN weights to time [default: models/cnn/cnn.safetensors, skipped when absent].
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Passes over the templates for the fast heuristics' and the CNN's timings (their
    /// per-call time is short; 1 to 1000).
    #[arg(long, default_value_t = 5, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1000))]
    pub repeat: usize,
}

/// The CNN's share of the --json object.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct CnnTiming {
    pub cnn_arch: String,
    pub cnn_macs: usize,
    pub cnn_us_median: f64,
    pub cnn_us_p99: f64,
    pub cnn_us_max: f64,
    /// Per template the fastest of the --repeat passes, then the median and p99 over the
    /// templates: the cost without the interruptions a shared machine adds to single calls.
    pub cnn_us_best_median: f64,
    pub cnn_us_best_p99: f64,
    /// The slowest template at its fastest pass: the evaluator's worst case without the
    /// machine's interruptions, which a single timing of the maximum takes in.
    pub cnn_us_best_max: f64,
    /// The same choice from the scores of all 225 cells (`Cnn::best_of_all`; the timings
    /// above are `Cnn::best`, which a pointwise network answers cell by cell).
    pub cnn_all_cells_us_median: f64,
    pub cnn_all_cells_us_p99: f64,
    /// Reference heuristic median / CNN median (the paper's comparison).
    pub speedup_median: f64,
    /// Fast heuristic median / CNN median, both the choice alone (ours).
    pub speedup_over_fast_median: f64,
    /// The same at p99.
    pub speedup_over_fast_p99: f64,
    /// Four legs at the CNN's p99, against the 4 ms command period, %.
    pub four_legs_p99_pct_of_4ms: f64,
    /// The SIMD path the CPU runs ("avx2+fma" or "portable").
    pub simd: String,
}

/// The --json object: microseconds per template.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct BenchSummary {
    pub count: usize,
    pub seed: Option<u64>,
    pub heuristic_us_min: f64,
    pub heuristic_us_median: f64,
    pub heuristic_us_max: f64,
    /// The fast exact heuristics' choice (`FastHeuristic::best`, mode 2 of the FMU), µs.
    pub heuristic_fast_us_median: f64,
    pub heuristic_fast_us_p99: f64,
    pub heuristic_fast_us_max: f64,
    /// Per template the fastest of the --repeat passes (as `cnn_us_best_*`).
    pub heuristic_fast_us_best_median: f64,
    pub heuristic_fast_us_best_p99: f64,
    /// As [`CnnTiming::cnn_us_best_max`].
    pub heuristic_fast_us_best_max: f64,
    /// Their full verdict on every cell (`FastHeuristic::evaluate`, the labels), µs.
    pub heuristic_fast_all_cells_us_median: f64,
    pub heuristic_fast_all_cells_us_p99: f64,
    /// Reference median / fast choice median.
    pub fast_speedup_median: f64,
    #[serde(flatten)]
    pub cnn: Option<CnnTiming>,
}

/// The p-th percentile (0..100) of sorted timings.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// The SIMD path `Cnn::scores` takes on this CPU.
pub fn simd_path() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return "avx2+fma";
        }
    }
    "portable"
}

/// Per-template timings of `choose` over `repeat` passes (pass-major), µs, after a warm-up.
fn time_passes<R>(templates: &[Template], repeat: usize, mut choose: impl FnMut(&Template) -> R) -> Vec<f64> {
    for t in templates.iter().take(200) {
        black_box(choose(black_box(t)));
    }
    let mut us = Vec::with_capacity(templates.len() * repeat.max(1));
    for _ in 0..repeat.max(1) {
        for t in templates {
            let start = Instant::now();
            black_box(choose(black_box(t)));
            us.push(start.elapsed().as_secs_f64() * 1e6);
        }
    }
    us
}

/// Per-template CNN timings (forward pass and selection: `Cnn::best`, or with `all_cells`
/// `Cnn::best_of_all`), µs, over `repeat` passes.
pub fn time_cnn(cnn: &Cnn, templates: &[Template], repeat: usize, all_cells: bool) -> Vec<f64> {
    let mut scratch = CnnScratch::new();
    time_passes(templates, repeat, |t| if all_cells { cnn.best_of_all(t, &mut scratch) } else { cnn.best(t, &mut scratch) })
}

/// Per template its fastest time over the passes of [`time_cnn`] (pass-major: template
/// t's passes are at t, t + n, t + 2n, ...).
fn fastest_pass(us: &[f64], n: usize) -> Vec<f64> {
    (0..n).map(|t| us.iter().skip(t).step_by(n.max(1)).copied().fold(f64::INFINITY, f64::min)).collect()
}

/// One evaluator's timings over the passes of [`time_passes`], µs.
struct Timings {
    median: f64,
    p99: f64,
    max: f64,
    /// Over the templates, each at its fastest pass.
    best_median: f64,
    best_p99: f64,
    best_max: f64,
}

impl Timings {
    fn of(mut us: Vec<f64>, templates: usize) -> Timings {
        let mut best = fastest_pass(&us, templates);
        best.sort_by(f64::total_cmp);
        us.sort_by(f64::total_cmp);
        let p99 = percentile(&us, 99.0);
        let (_, median, max) = spread(us);
        let best_max = best.last().copied().unwrap_or(f64::NAN);
        Timings { median, p99, max, best_median: percentile(&best, 50.0), best_p99: percentile(&best, 99.0), best_max }
    }
}

/// Median and p99 of per-item timings, µs.
fn median_p99(mut us: Vec<f64>) -> (f64, f64) {
    us.sort_by(f64::total_cmp);
    (percentile(&us, 50.0), percentile(&us, 99.0))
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
    let fast = FastHeuristic::new(h);
    let f = Timings::of(time_passes(&templates, args.repeat, |t| fast.best(t)), templates.len());
    let fast_all = median_p99(time_passes(&templates, args.repeat, |t| fast.evaluate(t)));
    let weights = args.weights.clone().unwrap_or_else(|| hyq_sim::paths::root().join(hyq_training::cnn::WEIGHTS));
    let cnn = if args.weights.is_some() || weights.exists() { Some(hyq_training::cnn::model::load_cnn(&weights)?) } else { None };
    let cnn_timing = cnn.as_ref().map(|cnn| {
        let c = Timings::of(time_cnn(cnn, &templates, args.repeat, false), templates.len());
        let all = median_p99(time_cnn(cnn, &templates, args.repeat, true));
        CnnTiming {
            cnn_arch: arch_string(cnn.arch()),
            cnn_macs: cnn.macs(),
            cnn_us_median: c.median,
            cnn_us_p99: c.p99,
            cnn_us_max: c.max,
            cnn_us_best_median: c.best_median,
            cnn_us_best_p99: c.best_p99,
            cnn_us_best_max: c.best_max,
            cnn_all_cells_us_median: all.0,
            cnn_all_cells_us_p99: all.1,
            speedup_median: median / c.median,
            speedup_over_fast_median: f.median / c.median,
            speedup_over_fast_p99: f.p99 / c.p99,
            four_legs_p99_pct_of_4ms: 100.0 * 4.0 * c.p99 / 4000.0,
            simd: simd_path().to_string(),
        }
    });
    let s = BenchSummary {
        count: templates.len(),
        seed,
        heuristic_us_min: min,
        heuristic_us_median: median,
        heuristic_us_max: max,
        heuristic_fast_us_median: f.median,
        heuristic_fast_us_p99: f.p99,
        heuristic_fast_us_max: f.max,
        heuristic_fast_us_best_median: f.best_median,
        heuristic_fast_us_best_p99: f.best_p99,
        heuristic_fast_us_best_max: f.best_max,
        heuristic_fast_all_cells_us_median: fast_all.0,
        heuristic_fast_all_cells_us_p99: fast_all.1,
        fast_speedup_median: median / f.median,
        cnn: cnn_timing.clone(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!("{:<12} {:>10} {:>10} {:>10} {:>10}   (us per template)", "evaluator", "min", "median", "p99", "max");
        println!("{:<12} {:>10.1} {:>10.1} {:>10} {:>10.1}   (the reference, every cell)", "heuristic", min, median, "", max);
        println!("{:<12} {:>10} {:>10.2} {:>10.2} {:>10.1}   (fast exact, the choice: mode 2)", "fast", "", f.median, f.p99, f.max);
        println!("{:<12} {:>10} {:>10.2} {:>10.2} {:>10.1}   (per template the fastest of {} passes)", "fast best", "", s.heuristic_fast_us_best_median, s.heuristic_fast_us_best_p99, s.heuristic_fast_us_best_max, args.repeat);
        println!("{:<12} {:>10} {:>10.2} {:>10.2}   (fast exact, every cell: the labels)", "fast all", "", s.heuristic_fast_all_cells_us_median, s.heuristic_fast_all_cells_us_p99);
        match &cnn_timing {
            Some(c) => {
                println!("{:<12} {:>10} {:>10.2} {:>10.2} {:>10.1}", "cnn", "", c.cnn_us_median, c.cnn_us_p99, c.cnn_us_max);
                println!("{:<12} {:>10} {:>10.2} {:>10.2} {:>10.1}   (per template the fastest of {} passes)", "cnn best", "", c.cnn_us_best_median, c.cnn_us_best_p99, c.cnn_us_best_max, args.repeat);
                println!("{:<12} {:>10} {:>10.2} {:>10.2}   (the same choice from all 225 cells' scores)", "cnn all", "", c.cnn_all_cells_us_median, c.cnn_all_cells_us_p99);
                println!(
                    "cnn {} ({} MACs, {}): {:.0}x faster than the reference at the median, {:.1}x than the fast heuristics; four legs at p99 take {:.2} % of the 4 ms command period",
                    c.cnn_arch, c.cnn_macs, c.simd, c.speedup_median, c.speedup_over_fast_median, c.four_legs_p99_pct_of_4ms
                );
            }
            None => println!("cnn: no weights at {} (train them with hyq train)", weights.display()),
        }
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
        let sorted: Vec<f64> = (0..101).map(f64::from).collect();
        assert_eq!(percentile(&sorted, 99.0), 99.0);
        assert_eq!(percentile(&sorted, 0.0), 0.0);
        assert_eq!(percentile(&[3.0], 99.0), 3.0);
    }

    #[test]
    fn fastest_pass_takes_each_templates_minimum() {
        // Two passes over three templates; the second pass's template 1 was interrupted.
        assert_eq!(fastest_pass(&[5.0, 6.0, 9.0, 4.0, 60.0, 7.0], 3), vec![4.0, 6.0, 7.0]);
    }
}
