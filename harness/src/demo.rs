//! `hyq demo`: the paper's gap course (15 cm pallet, 10 cm gap, 15 cm beam) at 0.5 m/s,
//! trotted blind and with foothold correction (heuristics, and the CNN when the FMU
//! ships one), over seeded runs; a result table (markdown, JSON) and plots.

use fmi2_import::Fmu;
use hyq_plot as plot;
use crate::run::{aggregate, trial, BatchSummary, PerceptionArgs, RunArgs, RunSummary};
use anyhow::Result;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use plotters::style::RGBColor;
use rayon::prelude::*;
use std::fmt::Write;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Seeded runs per correction mode.
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// Simulated time per run, s.
    #[arg(long, default_value_t = 15.0)]
    pub duration: f64,
    /// Forward velocity command, m/s.
    #[arg(long, default_value_t = 0.5)]
    pub vx: f64,
    /// Scene.
    #[arg(long, default_value = "gap")]
    pub scene: String,
    /// The FMU to run [default: $HYQ_FMU, else target/fmu/hyq_vfa.fmu under the root].
    #[arg(long)]
    pub fmu: Option<PathBuf>,
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    #[command(flatten)]
    pub perception: PerceptionArgs,
    /// The correction modes to run, of off, heuristic, cnn [default: all the FMU offers].
    /// Without correction the map is not used: `off` needs no rerun when only the map
    /// changes.
    #[arg(long, value_delimiter = ',')]
    pub modes: Vec<String>,
    /// Skip the videos (seed 0 of each correction mode, <out>/<mode>/video.mp4).
    #[arg(long)]
    pub no_video: bool,
}

/// The correction modes the FMU offers: (name, correction.mode).
fn modes(fmu: &Fmu) -> Vec<(&'static str, f64)> {
    let mut m = vec![("off", 0.0), ("heuristic", 2.0)];
    if fmu.dir.join("resources/cnn.safetensors").is_file() {
        m.push(("cnn", 1.0));
    }
    m
}

pub fn run(a: DemoArgs) -> Result<()> {
    let fmu = Fmu::load(&crate::run::fmu_path(&a.fmu))?;
    std::fs::create_dir_all(&a.out)?;
    let mut modes = modes(&fmu);
    if !a.modes.is_empty() {
        if let Some(bad) = a.modes.iter().find(|m| !modes.iter().any(|(n, _)| n == m)) {
            anyhow::bail!("--modes: this FMU has no mode '{bad}' (it has {})", modes.iter().map(|m| m.0).collect::<Vec<_>>().join(", "));
        }
        modes.retain(|(n, _)| a.modes.iter().any(|m| m == n));
    }
    let jobs: Vec<(usize, u64)> = (0..modes.len()).flat_map(|m| (0..a.seeds).map(move |s| (m, s))).collect();
    let args: Vec<RunArgs> = modes
        .iter()
        .map(|(name, mode)| RunArgs {
            scene: a.scene.clone(),
            duration: a.duration,
            vx: a.vx,
            vy: 0.0,
            yaw_rate: 0.0,
            trot: true,
            push: None,
            seeds: a.seeds,
            seed: Some(0),
            json: false,
            fmu: a.fmu.clone(),
            out: a.out.join(name),
            no_logs: false,
            settle: None,
            parameters: vec![("correction.mode".into(), *mode)],
            perception: a.perception.clone(),
            video: !a.no_video,
            plant: Default::default(),
            plant_fmu: None,
        })
        .collect();
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(ProgressStyle::with_template("demo [{bar:30}] {pos}/{len} runs, ETA {eta}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let results: Vec<(usize, RunSummary)> = jobs
        .par_iter()
        .map(|&(m, seed)| {
            // Seed 0 of each mode keeps its log, plots and video.
            let dir = (seed == 0).then(|| args[m].out.clone());
            let r = trial(&args[m], &fmu, seed, dir.as_deref());
            bar.inc(1);
            (m, r)
        })
        .collect();
    bar.finish_and_clear();
    let batches: Vec<BatchSummary> = (0..modes.len())
        .map(|m| {
            let rows: Vec<RunSummary> = results.iter().filter(|(k, _)| *k == m).map(|(_, r)| r.clone()).collect();
            aggregate(&args[m], &rows)
        })
        .collect();
    // The map's columns only when the camera made it (the exact map's table is unchanged).
    let camera = batches.iter().any(|b| b.map_rmse_m_mean.is_some());
    let mut table = String::new();
    let _ = write!(table, "| correction | runs | crossed (of those that ran, Wilson 95 % interval) | falls | failed to run | mean speed (m/s) | roll max (deg) | pitch max (deg) |");
    let _ = writeln!(table, "{}", if camera { " map RMSE (mm) | unknown cells (%) |" } else { "" });
    let _ = writeln!(table, "|---|---|---|---|---|---|---|---|{}", if camera { "---|---|" } else { "" });
    for ((name, _), b) in modes.iter().zip(&batches) {
        let _ = write!(
            table,
            "| {name} | {} | {} | {} | {} | {:.3} | {:.1} | {:.1} |",
            b.runs,
            b.crossed_rate.map_or("-".into(), |r| format!("{} ({r})", r.successes)),
            b.falls,
            b.failures,
            b.speed_mean,
            b.roll_max_deg,
            b.pitch_max_deg
        );
        if camera {
            let _ = write!(table, " {:.1} | {:.1} |", b.map_rmse_m_mean.unwrap_or(f64::NAN) * 1000.0, b.unknown_share_mean.unwrap_or(f64::NAN) * 100.0);
        }
        let _ = writeln!(table);
    }
    let seen = match a.perception.perception {
        crate::run::PerceptionKind::Exact => String::new(),
        crate::run::PerceptionKind::Camera => format!(", camera map (noise x{}, drift x{})", a.perception.perception_noise, a.perception.drift),
    };
    println!("{} at {} m/s, {} seeds per mode, {} s each{seen}\n", a.scene, a.vx, a.seeds, a.duration);
    print!("{table}");
    std::fs::write(a.out.join("results.md"), &table)?;
    let json: Vec<serde_json::Value> = modes
        .iter()
        .zip(&batches)
        .map(|((name, _), b)| serde_json::json!({ "correction": name, "summary": b }))
        .collect();
    std::fs::write(a.out.join("results.json"), serde_json::to_string_pretty(&json)?)?;
    let bars: Vec<(String, f64)> = modes
        .iter()
        .zip(&batches)
        .map(|((n, _), b)| (n.to_string(), 100.0 * b.crossed.unwrap_or(0) as f64 / b.runs.max(1) as f64))
        .collect();
    plot::bars(&a.out.join("crossed.png"), &format!("Runs that crossed the {} course (%)", a.scene), "crossed (%)", &bars, RGBColor(31, 119, 180))?;
    println!("\ntable: {}  plots: {}, {}/<mode>/feet_side.png", a.out.join("results.md").display(), a.out.join("crossed.png").display(), a.out.display());
    Ok(())
}
