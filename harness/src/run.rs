//! `hyq run`: one closed-loop run of the FMU against MuJoCo HyQ in a scene, with a
//! CSV log, a trunk-height plot and a summary (table or --json).

use crate::closed_loop::{self, LoopConfig, Push, Trace};
use crate::fmu::Fmu;
use crate::plant::{scene_path, Plant};
use crate::plot;
use anyhow::Result;
use clap::Args;
use plotters::style::RGBColor;
use serde::Serialize;
use std::path::PathBuf;

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// Scene: flat, step, gap, or a path to an MJCF scene file.
    #[arg(long, default_value = "flat")]
    pub scene: String,
    /// Simulated time, s.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Push on the trunk: T,FX,FY,FZ,DURATION (s, N, N, N, s; world frame).
    #[arg(long)]
    pub push: Option<Push>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// The FMU to run.
    #[arg(long, default_value = crate::package::DEFAULT_FMU)]
    pub fmu: PathBuf,
    /// Output folder for the CSV log and the plots.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Metrics ignore the first SETTLE seconds (the drop onto the ground).
    #[arg(long, default_value_t = 1.0)]
    pub settle: f64,
    /// Set an FMU parameter by name before initialisation: NAME=VALUE (repeatable).
    #[arg(long = "set", value_parser = parse_parameter)]
    pub parameters: Vec<(String, f64)>,
}

fn parse_parameter(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s.split_once('=').ok_or_else(|| format!("'{s}' is not NAME=VALUE"))?;
    let v: f64 = value.parse().map_err(|e| format!("'{s}': {e}"))?;
    Ok((name.to_string(), v))
}

/// The summary of one run (the --json object).
#[derive(Serialize, Debug, Clone)]
pub struct RunSummary {
    pub scene: String,
    pub duration: f64,
    pub simulated: f64,
    pub fell: bool,
    pub failure: Option<String>,
    pub trunk_height_target: f64,
    pub trunk_height_min: f64,
    pub trunk_height_mean: f64,
    pub trunk_height_max: f64,
    pub roll_max_deg: f64,
    pub pitch_max_deg: f64,
    pub realtime_factor: f64,
    pub log_csv: PathBuf,
    pub plot_png: PathBuf,
}

/// A fall: the trunk below 0.3 m over the terrain or tilted past 45 degrees.
pub fn fallen(trace: &Trace) -> bool {
    trace.samples.iter().any(|s| s.trunk_height < 0.3 || s.roll.abs() > 45f64.to_radians() || s.pitch.abs() > 45f64.to_radians())
}

pub fn summarize(args: &RunArgs, trace: &Trace, log_csv: PathBuf, plot_png: PathBuf) -> RunSummary {
    let settled: Vec<_> = trace.samples.iter().filter(|s| s.time >= args.settle).collect();
    let n = settled.len().max(1) as f64;
    let fold = |f: fn(f64, f64) -> f64, init: f64, g: &dyn Fn(&closed_loop::Sample) -> f64| settled.iter().map(|s| g(s)).fold(init, f);
    let simulated = trace.samples.last().map(|s| s.time).unwrap_or(0.0);
    RunSummary {
        scene: args.scene.clone(),
        duration: args.duration,
        simulated,
        fell: fallen(trace) || trace.failure.is_some(),
        failure: trace.failure.clone(),
        trunk_height_target: trace.trunk_height_target,
        trunk_height_min: fold(f64::min, f64::INFINITY, &|s| s.trunk_height),
        trunk_height_mean: settled.iter().map(|s| s.trunk_height).sum::<f64>() / n,
        trunk_height_max: fold(f64::max, f64::NEG_INFINITY, &|s| s.trunk_height),
        roll_max_deg: fold(f64::max, 0.0, &|s| s.roll.abs()).to_degrees(),
        pitch_max_deg: fold(f64::max, 0.0, &|s| s.pitch.abs()).to_degrees(),
        realtime_factor: simulated / trace.wall_seconds.max(1e-9),
        log_csv,
        plot_png,
    }
}

pub fn run(args: RunArgs) -> Result<()> {
    let fmu = Fmu::load(&args.fmu)?;
    let mut plant = Plant::load(&scene_path(&args.scene))?;
    std::fs::create_dir_all(&args.out)?;
    let csv = args.out.join("log.csv");
    let png = args.out.join("trunk_height.png");
    let mut inst = fmu.instantiate("hyq", false)?;
    let cfg = LoopConfig { duration: args.duration, push: args.push, command: [0.0; 3], parameters: &args.parameters, csv: Some(&csv) };
    let trace = closed_loop::run(&fmu, &mut inst, &mut plant, &cfg)?;
    let height: Vec<(f64, f64)> = trace.samples.iter().map(|s| (s.time, s.trunk_height)).collect();
    plot::lines(
        &png,
        &format!("Trunk height, scene {}", args.scene),
        "time (s)",
        "trunk height above terrain (m)",
        &[plot::Series { name: "trunk height", points: height, color: RGBColor(31, 119, 180) }],
        Some((trace.trunk_height_target, "target")),
    )?;
    let s = summarize(&args, &trace, csv, png);
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!("scene {}  duration {} s  (metrics after {} s)", s.scene, s.duration, args.settle);
        println!("{:<22} {}", "fell", s.fell);
        if let Some(f) = &s.failure {
            println!("{:<22} {f}", "failure");
        }
        println!("{:<22} {:.4} m", "trunk height target", s.trunk_height_target);
        println!("{:<22} {:.4} / {:.4} / {:.4} m", "trunk height min/mean/max", s.trunk_height_min, s.trunk_height_mean, s.trunk_height_max);
        println!("{:<22} {:.3} deg", "roll max", s.roll_max_deg);
        println!("{:<22} {:.3} deg", "pitch max", s.pitch_max_deg);
        println!("{:<22} {:.1}", "real-time factor", s.realtime_factor);
        println!("{:<22} {}", "log", s.log_csv.display());
        println!("{:<22} {}", "plot", s.plot_png.display());
    }
    Ok(())
}
