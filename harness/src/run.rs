//! `hyq run`: closed-loop runs of the FMU against MuJoCo HyQ in a scene: one run
//! (CSV log, plots, summary) or a batch over seeds in parallel (table, --json).

use crate::map_figure::MapFigure;
use hyq_sim::closed_loop::{self, LoopConfig, Push, Sample, TimeSplit, Trace};
use hyq_sim::fmu_plant;
use hyq_sim::landing::SwingStats;
use fmi2_import::Fmu;
use hyq_sim::perception::{CameraSetup, PerceptionMode};
use hyq_sim::plant::{scene_path, Plant};
use hyq_sim::study::stats::{wilson, Rate};
use hyq_plot as plot;
use anyhow::Result;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use plotters::style::RGBColor;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// Scene: flat, step, gap, or a path to an MJCF scene file.
    #[arg(long, default_value = "flat")]
    pub scene: String,
    /// Simulated time, s (at most 3600: the trace keeps every 1 ms step).
    #[arg(long, default_value_t = 10.0, value_parser = parse_duration)]
    pub duration: f64,
    /// Commanded forward velocity, m/s (any velocity command makes HyQ trot).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = finite)]
    pub vx: f64,
    /// Commanded lateral velocity, m/s.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = finite)]
    pub vy: f64,
    /// Commanded yaw rate, rad/s.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = finite)]
    pub yaw_rate: f64,
    /// Trot even at zero velocity command.
    #[arg(long)]
    pub trot: bool,
    /// Push on the trunk: T,FX,FY,FZ,DURATION (s, N, N, N, s; world frame).
    #[arg(long)]
    pub push: Option<Push>,
    /// Number of seeded runs (in parallel). Seed k perturbs the start pose
    /// (x, y within 2 cm, yaw within 3 deg) and shifts the push start within one gait period.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
    /// Seed of a single run, or the first seed of a batch. A seeded run perturbs its
    /// start (see --seeds); without --seed a single run starts exactly at the keyframe.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// The FMU to run.
    /// The FMU to run [default: $HYQ_FMU, else target/fmu/hyq_vfa.fmu under the root].
    #[arg(long)]
    pub fmu: Option<PathBuf>,
    /// Output folder for CSV logs and plots.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// With --seeds: no CSV log and plots per seed, only runs.jsonl and summary.json
    /// (about 10 MB and a few tenths of a second less per run).
    #[arg(long)]
    pub no_logs: bool,
    /// Metrics ignore the first SETTLE seconds (drop, start of the gait). Default: 1 s
    /// standing, 2 s trotting.
    #[arg(long, value_parser = parse_settle)]
    pub settle: Option<f64>,
    /// Set an FMU parameter by name before initialisation: NAME=VALUE (repeatable).
    #[arg(long = "set", value_parser = parse_parameter)]
    pub parameters: Vec<(String, f64)>,
    /// Render the run (the first seed of a batch) as video.mp4 in its output folder:
    /// MuJoCo's offscreen renderer over the log, a chase camera with the depth camera's
    /// view inset (python -m hyq_vfa.video, in the set-up's .venv).
    #[arg(long)]
    pub video: bool,
    #[command(flatten)]
    pub perception: PerceptionArgs,
    /// The plant: the built-in MuJoCo plant, or the plant FMU (hyq_plant.fmu, a shipped
    /// scene only) driven through the FMI importer like the controller.
    #[arg(long, value_enum, default_value_t = PlantKind::Builtin)]
    pub plant: PlantKind,
    /// The plant FMU [default: $HYQ_PLANT_FMU, else target/fmu/hyq_plant.fmu under the root].
    #[arg(long)]
    pub plant_fmu: Option<PathBuf>,
}

/// Which plant a run drives.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PlantKind {
    /// MuJoCo HyQ inside the harness.
    #[default]
    Builtin,
    /// The plant FMU.
    Fmu,
}

/// Where the FMU's elevation map comes from.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PerceptionKind {
    /// The exact terrain, scanned once (for ablations).
    Exact,
    /// A depth camera on the trunk and the map the robot builds from it, placed with a
    /// drifting pose estimate.
    #[default]
    Camera,
}

#[derive(Args, Debug, Clone)]
pub struct PerceptionArgs {
    /// The map's source: the depth camera and the robot's own map (the default: the
    /// robot sees), or the exact terrain (for ablations).
    #[arg(long, value_enum, default_value_t = PerceptionKind::Camera)]
    pub perception: PerceptionKind,
    /// Camera noise as a multiple of the nominal sensor model (0: a perfect sensor);
    /// with --perception camera. Seeded by the run's seed.
    #[arg(long, default_value_t = 1.0, value_parser = parse_scale)]
    pub perception_noise: f64,
    /// Pose-estimate drift as a multiple of the nominal model (0: the exact pose); with
    /// --perception camera. Seeded by the run's seed.
    #[arg(long, default_value_t = 1.0, value_parser = parse_scale)]
    pub drift: f64,
    /// Start the camera's map empty: the ground under and just ahead of the robot, which
    /// the camera cannot see from where the robot starts, stays unknown until seen (by
    /// default it is assumed flat at the feet); with --perception camera.
    #[arg(long)]
    pub cold_start: bool,
}

impl PerceptionArgs {
    /// The loop's perception for the run with `seed`.
    pub fn mode(&self, seed: u64) -> PerceptionMode {
        match self.perception {
            PerceptionKind::Exact => PerceptionMode::Exact,
            PerceptionKind::Camera => PerceptionMode::Camera(CameraSetup { assume_start: !self.cold_start, ..CameraSetup::nominal(self.perception_noise, self.drift, seed) }),
        }
    }
}

/// The command lines' one number parser (the study's time-out is one too).
pub(crate) use hyq_training::args::number;
use hyq_training::args::{duration as parse_duration, finite};

/// A multiple of a nominal model (the camera's noise, the pose estimate's drift).
pub(crate) fn parse_scale(s: &str) -> Result<f64, String> {
    number(s, |k| k.is_finite() && k >= 0.0, "a finite multiple, 0 or more")
}

fn parse_settle(s: &str) -> Result<f64, String> {
    number(s, |v| v.is_finite() && v >= 0.0, "a settle time: a finite number of seconds, 0 or more")
}

fn parse_parameter(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s.split_once('=').ok_or_else(|| format!("'{s}' is not NAME=VALUE"))?;
    let v: f64 = value.parse().map_err(|e| format!("'{s}': {e}"))?;
    Ok((name.to_string(), v))
}

impl RunArgs {
    pub fn command(&self) -> [f64; 3] {
        [self.vx, self.vy, self.yaw_rate]
    }

    pub fn trotting(&self) -> bool {
        self.trot || self.command().iter().any(|c| *c != 0.0)
    }

    pub fn settle_time(&self) -> f64 {
        self.settle.unwrap_or(if self.trotting() { 2.0 } else { 1.0 })
    }
}

/// The summary of one run.
#[derive(Serialize, Debug, Clone)]
pub struct RunSummary {
    pub scene: String,
    pub seed: u64,
    pub duration: f64,
    pub simulated: f64,
    pub fell: bool,
    pub failure: Option<String>,
    /// The trunk passed the far end of the scene's obstacles (None on flat ground).
    pub crossed: Option<bool>,
    pub trunk_height_target: f64,
    pub trunk_height_min: f64,
    pub trunk_height_mean: f64,
    pub trunk_height_max: f64,
    pub trunk_height_dev_max: f64,
    pub roll_max_deg: f64,
    pub pitch_max_deg: f64,
    /// Mean forward and lateral velocity in the heading frame after settling, m/s.
    pub speed_mean: f64,
    pub lateral_speed_mean: f64,
    pub realtime_factor: f64,
    /// Where the loop's wall time went, s.
    pub time_split: TimeSplit,
    /// With the camera: RMS height error of the known cells of the swing legs' templates
    /// (around their nominal footholds, every 20 ms of swing, after settling), against
    /// the exact terrain, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_rmse_m: Option<f64>,
    /// With the camera: share of those template cells the map did not know.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unknown_share: Option<f64>,
    #[serde(flatten)]
    pub swings: SwingSummary,
}

/// The swings that touched down after settling: how often their target switched and
/// how far from it they landed (`hyq_sim::landing`).
#[derive(Serialize, Debug, Clone, Default)]
pub struct SwingSummary {
    pub swings: usize,
    /// The FMU's count of target switches per swing (absent when the FMU has no such output).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub switches_per_swing_mean: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub switches_per_swing_max: Option<f64>,
    /// Per swing, jumps of the correction by more than 4 cm in one step (any FMU).
    pub jumps_per_swing_mean: f64,
    pub jumps_per_swing_max: f64,
    /// Horizontal distance from the foot at touchdown to the swing's last target, m.
    pub landing_error_mean_m: f64,
    pub landing_error_max_m: f64,
}

impl SwingSummary {
    fn of(s: &SwingStats) -> Self {
        let n = s.swings as f64;
        // No swing: the statistics are unknown (NaN), not zero.
        let per = |sum: f64| if s.swings == 0 { f64::NAN } else { sum / n };
        SwingSummary {
            swings: s.swings,
            switches_per_swing_mean: s.switches_sum.map(per),
            switches_per_swing_max: s.switches_max,
            jumps_per_swing_mean: per(s.jumps_sum as f64),
            jumps_per_swing_max: if s.swings == 0 { f64::NAN } else { s.jumps_max as f64 },
            landing_error_mean_m: per(s.landing_error_sum),
            landing_error_max_m: if s.swings == 0 { f64::NAN } else { s.landing_error_max },
        }
    }

    /// The swings of several runs pooled: means weighted by their swings.
    fn pooled(runs: &[&RunSummary]) -> Self {
        let with: Vec<&SwingSummary> = runs.iter().map(|r| &r.swings).filter(|s| s.swings > 0).collect();
        let n: usize = with.iter().map(|s| s.swings).sum();
        if n == 0 {
            return SwingSummary::of(&SwingStats::default());
        }
        let mean = |f: &dyn Fn(&SwingSummary) -> f64| with.iter().map(|s| f(s) * s.swings as f64).sum::<f64>() / n as f64;
        let max = |f: &dyn Fn(&SwingSummary) -> f64| with.iter().map(|s| f(s)).fold(f64::NEG_INFINITY, f64::max);
        let counted = with.iter().all(|s| s.switches_per_swing_mean.is_some());
        SwingSummary {
            swings: n,
            switches_per_swing_mean: counted.then(|| mean(&|s| s.switches_per_swing_mean.unwrap_or(f64::NAN))),
            switches_per_swing_max: counted.then(|| max(&|s| s.switches_per_swing_max.unwrap_or(f64::NAN))),
            jumps_per_swing_mean: mean(&|s| s.jumps_per_swing_mean),
            jumps_per_swing_max: max(&|s| s.jumps_per_swing_max),
            landing_error_mean_m: mean(&|s| s.landing_error_mean_m),
            landing_error_max_m: max(&|s| s.landing_error_max_m),
        }
    }
}

/// Aggregate of a batch (the --json object with --seeds > 1).
#[derive(Serialize, Debug, Clone)]
pub struct BatchSummary {
    pub scene: String,
    pub command: [f64; 3],
    pub runs: usize,
    pub falls: usize,
    pub failures: usize,
    pub crossed: Option<usize>,
    /// The share of the runs that ran which did not fall, with its Wilson 95 % interval.
    pub no_fall_rate: Rate,
    /// The share of the runs that ran which crossed the course, with its interval (None
    /// without a course).
    pub crossed_rate: Option<Rate>,
    pub speed_mean: f64,
    /// Largest |mean speed - command| / command over the runs, % (at zero command: m/s drift x 100).
    pub speed_error_max_pct: f64,
    pub drift_max: f64,
    pub trunk_height_dev_max: f64,
    pub roll_max_deg: f64,
    pub pitch_max_deg: f64,
    pub realtime_factor_mean: f64,
    /// With the camera: the runs' mean map_rmse_m and unknown_share.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_rmse_m_mean: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unknown_share_mean: Option<f64>,
    /// Every run's settled swings pooled.
    #[serde(flatten)]
    pub swings: SwingSummary,
    pub seeds: Vec<u64>,
}

/// A fall ([`Sample::fallen`]) at any time of the run.
pub fn fallen(trace: &Trace) -> bool {
    trace.fell()
}

pub fn summarize(args: &RunArgs, seed: u64, trace: &Trace, obstacle_end: Option<f64>) -> RunSummary {
    let settle = args.settle_time();
    let settled: Vec<&Sample> = trace.samples.iter().filter(|s| s.time >= settle).collect();
    let n = if settled.is_empty() { f64::NAN } else { settled.len() as f64 };
    // A run no longer than its settle time has no metrics: unknown (NaN), not infinite.
    let none = if settled.is_empty() { f64::NAN } else { f64::NEG_INFINITY };
    let max_of = |g: &dyn Fn(&Sample) -> f64| settled.iter().map(|s| g(s)).fold(none, f64::max);
    let simulated = trace.samples.last().map(|s| s.time).unwrap_or(0.0);
    let target = trace.trunk_height_target;
    // A run that failed (FMU error, diverged plant) is a failure, not a fall.
    let failed = trace.failure.is_some();
    let fell = !failed && fallen(trace);
    RunSummary {
        scene: args.scene.clone(),
        seed,
        duration: args.duration,
        simulated,
        fell,
        failure: trace.failure.clone(),
        crossed: obstacle_end.map(|end| !fell && !failed && trace.samples.iter().any(|s| s.position[0] > end)),
        trunk_height_target: target,
        trunk_height_min: -max_of(&|s| -s.trunk_height),
        trunk_height_mean: settled.iter().map(|s| s.trunk_height).sum::<f64>() / n,
        trunk_height_max: max_of(&|s| s.trunk_height),
        trunk_height_dev_max: max_of(&|s| (s.trunk_height - target).abs()),
        roll_max_deg: max_of(&|s| s.roll.abs()).to_degrees(),
        pitch_max_deg: max_of(&|s| s.pitch.abs()).to_degrees(),
        speed_mean: settled.iter().map(|s| s.velocity_h[0]).sum::<f64>() / n,
        lateral_speed_mean: settled.iter().map(|s| s.velocity_h[1]).sum::<f64>() / n,
        realtime_factor: simulated / trace.wall_seconds.max(1e-9),
        time_split: trace.time,
        map_rmse_m: trace.map_quality(settle).map(|q| q.rmse_m),
        unknown_share: trace.map_quality(settle).map(|q| q.unknown_share),
        swings: SwingSummary::of(&SwingStats::of(&trace.swings, settle)),
    }
}

/// One seeded run; `out` gets the CSV log and the plots when given.
/// `--fmu`, or the packaged controller FMU.
pub fn fmu_path(arg: &Option<PathBuf>) -> PathBuf {
    arg.clone().unwrap_or_else(hyq_sim::paths::controller_fmu)
}

pub fn run_one(args: &RunArgs, fmu: &Fmu, seed: u64, out: Option<&Path>) -> Result<RunSummary> {
    let mut plant = Plant::load(&scene_path(&args.scene))?;
    let mut push = args.push;
    let mut offset = [0.0; 3];
    if args.seed.is_some() || args.seeds > 1 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        offset = [rng.gen_range(-0.02..0.02), rng.gen_range(-0.02..0.02), rng.gen_range(-3f64..3.0).to_radians()];
        plant.perturb_start(offset[0], offset[1], offset[2]);
        if let Some(p) = push.as_mut() {
            p.start += rng.gen_range(0.0..0.6);
        }
    }
    let csv = out.map(|o| o.join("log.csv"));
    let camera = matches!(args.perception.perception, PerceptionKind::Camera);
    let x_end = plant.obstacle_end_x().map(|e| e + 0.5).unwrap_or((args.vx.abs() * args.duration).clamp(1.0, 10.0));
    let mut figure = out.filter(|_| args.trotting()).map(|_| MapFigure::new(&plant, camera, x_end));
    let mut observe = |s: &hyq_sim::plant::PlantState, d: &closed_loop::Diagnostics| {
        if let Some(f) = figure.as_mut() {
            f.observe(s, d);
        }
    };
    let mut inst = fmu.instantiate(&format!("hyq-{seed}"), false)?;
    let mut cfg = LoopConfig {
        duration: args.duration,
        push,
        command: args.command(),
        trot: args.trotting(),
        stop_at: None,
        parameters: &args.parameters,
        csv: csv.as_deref(),
        observer: Some(&mut observe),
    };
    let trace = match args.plant {
        PlantKind::Builtin => closed_loop::run_with(fmu, &mut inst, &mut plant, &mut cfg, &args.perception.mode(seed))?,
        PlantKind::Fmu => {
            // The built-in plant above only names the scene's obstacles and draws its profile.
            let plant_fmu = Fmu::load(&args.plant_fmu.clone().unwrap_or_else(hyq_sim::paths::plant_fmu))?;
            let mut plant_inst = plant_fmu.instantiate(&format!("plant-{seed}"), false)?;
            let parameters = plant_parameters(args, seed, offset)?;
            fmu_plant::run(fmu, &mut inst, &plant_fmu, &mut plant_inst, &args.scene, &parameters, args.perception.mode(seed).safety_margin(), &mut cfg)?
        }
    };
    let summary = summarize(args, seed, &trace, plant.obstacle_end_x());
    if let Some(o) = out {
        // The terrain under the path, for the side view of the feet.
        let x0 = trace.samples.iter().map(|s| s.position[0]).fold(f64::INFINITY, f64::min) - 0.5;
        let x1 = trace.samples.iter().map(|s| s.position[0]).fold(f64::NEG_INFINITY, f64::max) + 0.5;
        let profile: Vec<(f64, f64)> = (0..=((x1 - x0).max(0.0) / 0.005) as usize)
            .map(|i| x0 + i as f64 * 0.005)
            .map(|x| (x, plant.terrain_height_below([x, 0.0, 5.0]).unwrap_or(0.0)))
            .collect();
        // A plot that cannot be drawn loses the picture, not the trial.
        if let Err(e) = plots(args, &trace, &profile, o) {
            eprintln!("seed {seed}: plots not written: {e:#}");
        }
        if let Some(f) = figure.as_ref() {
            let source = if camera { "the map HyQ built with its camera" } else { "the exact terrain" };
            let title = format!("Scene {}, {source}: footholds nominal (hollow) and corrected (filled), feet paths", args.scene);
            if let Err(e) = f.draw(&o.join("map_top.png"), &title, &trace) {
                eprintln!("seed {seed}: map figure not written: {e:#}");
            }
        }
        if args.video {
            // A video that cannot be made loses the video, not the trial.
            if let Err(e) = video(args, o) {
                eprintln!("seed {seed}: video not written: {e:#}");
            }
        }
    }
    Ok(summary)
}

/// `out`/video.mp4 from `out`/log.csv, by the Python renderer of the set-up's venv.
fn video(args: &RunArgs, out: &Path) -> Result<()> {
    let python = hyq_sim::paths::root().join(".venv/bin/python");
    anyhow::ensure!(python.is_file(), "no {} (run scripts/setup.sh)", python.display());
    let mode = args.parameters.iter().find(|(n, _)| n == "correction.mode").map(|p| p.1);
    let correction = match mode {
        Some(m) if m == 0.0 => "no correction",
        Some(m) if m == 2.0 => "heuristics",
        _ => "CNN",
    };
    let seen = match args.perception.perception {
        PerceptionKind::Exact => "exact map",
        PerceptionKind::Camera => "camera map",
    };
    let title = format!("HyQ, scene {}, {correction}, {seen}", args.scene);
    let status = std::process::Command::new(&python)
        .args(["-m", "hyq_vfa.video"])
        .arg(out.join("log.csv"))
        .args(["--scene", &args.scene, "--title", &title, "--out"])
        .arg(out.join("video.mp4"))
        .stdout(std::process::Stdio::null())
        .status()?;
    anyhow::ensure!(status.success(), "the renderer failed ({status})");
    Ok(())
}

/// The plant FMU's numeric parameters for this run: the start offset, the perception
/// (its `scene` is `--scene` as given: a shipped scene's name or an MJCF file).
pub fn plant_parameters(args: &RunArgs, seed: u64, offset: [f64; 3]) -> Result<Vec<(String, f64)>> {
    let camera = args.perception.perception == PerceptionKind::Camera;
    if camera && args.perception.cold_start {
        anyhow::bail!("--cold-start is not a parameter of the plant FMU: its camera map always assumes the ground it starts on");
    }
    Ok(vec![
        ("start.offset.x".into(), offset[0]),
        ("start.offset.y".into(), offset[1]),
        ("start.offset.yaw".into(), offset[2]),
        ("perception.mode".into(), camera as u8 as f64),
        ("perception.noise".into(), args.perception.perception_noise),
        ("perception.drift".into(), args.perception.drift),
        // The FMU's Integer seed holds the run seed's low 32 bits, as it reads them back.
        ("perception.seed".into(), (seed as u32 as i32) as f64),
    ])
}

/// One trial of a batch: whatever goes wrong (an error, even a panic) is that trial's
/// failure row, never the end of the batch.
pub fn trial(args: &RunArgs, fmu: &Fmu, seed: u64, out: Option<&Path>) -> RunSummary {
    let attempt = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        if let Some(o) = out {
            std::fs::create_dir_all(o)?;
        }
        run_one(args, fmu, seed, out)
    }));
    match attempt {
        Ok(Ok(s)) => s,
        Ok(Err(e)) => failed(args, seed, &format!("{e:#}")),
        Err(_) => failed(args, seed, "the trial panicked"),
    }
}

const BLUE: RGBColor = RGBColor(31, 119, 180);
const COLORS: [RGBColor; 4] = [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];

fn plots(args: &RunArgs, trace: &Trace, terrain: &[(f64, f64)], out: &Path) -> Result<()> {
    // A folder it cannot write in: the reason, not the drawing library's debug text.
    hyq_training::output::writable(&out.join("trunk_height.png"))?;
    let pts = |f: &dyn Fn(&Sample) -> (f64, f64)| trace.samples.iter().step_by(5).map(f).collect::<Vec<_>>();
    plot::lines(
        &out.join("trunk_height.png"),
        &format!("Trunk height, scene {}", args.scene),
        "time (s)",
        "trunk height above terrain (m)",
        &[plot::Series { name: "trunk height", points: pts(&|s| (s.time, s.trunk_height)), color: BLUE }],
        Some((trace.trunk_height_target, "target")),
    )?;
    if args.trotting() {
        plot::lines(
            &out.join("speed.png"),
            &format!("Forward speed, scene {}", args.scene),
            "time (s)",
            "forward speed, heading frame (m/s)",
            &[plot::Series { name: "forward speed", points: pts(&|s| (s.time, s.velocity_h[0])), color: BLUE }],
            Some((args.vx, "command")),
        )?;
        let mut feet: Vec<plot::Series> = hyq_robot::legs::LEGS
            .iter()
            .enumerate()
            .map(|(l, name)| plot::Series { name, points: pts(&|s| (s.feet[l][0], s.feet[l][2])), color: COLORS[l] })
            .collect();
        feet.push(plot::Series { name: "terrain (y = 0)", points: terrain.to_vec(), color: RGBColor(0, 0, 0) });
        plot::lines(&out.join("feet_side.png"), "Foot trajectories, side view", "x (m)", "z (m)", &feet, None)?;
    }
    Ok(())
}

/// The records of the other commands' output folders (`hyq study`'s, see study.rs, and
/// `python -m hyq_vfa.batch`'s), whose summary.json a run would write over.
const FOREIGN_RECORDS: [(&str, &str); 2] = [("study.json", "hyq study"), ("batch.json", "python -m hyq_vfa.batch")];

pub fn run(args: RunArgs) -> Result<()> {
    if let Some((record, what)) = FOREIGN_RECORDS.iter().find(|(record, _)| args.out.join(record).exists()) {
        anyhow::bail!("{} holds the output of {what} (its {record}): a run would write over its summary; use another --out", args.out.display());
    }
    if let Some(p) = args.push.filter(|p| p.start >= args.duration) {
        anyhow::bail!("the push starts at {} s, not before the run's end at {} s", p.start, args.duration);
    }
    let first = args.seed.unwrap_or(0);
    let Some(last) = first.checked_add(args.seeds - 1) else {
        anyhow::bail!("seeds {first} and the {} after it pass the largest seed, {}", args.seeds - 1, u64::MAX);
    };
    let fmu = Fmu::load(&fmu_path(&args.fmu))?;
    std::fs::create_dir_all(&args.out).map_err(|e| anyhow::anyhow!("cannot make the output folder {}: {e}", args.out.display()))?;
    if args.seeds <= 1 {
        let s = run_one(&args, &fmu, first, Some(&args.out))?;
        if args.json {
            println!("{}", serde_json::to_string(&s)?);
        } else {
            print_run(&args, &s);
        }
        // A run that failed (it did not finish) is not a result: the exit status says so.
        if let Some(f) = &s.failure {
            anyhow::bail!("the run failed: {f}");
        }
        return Ok(());
    }
    // Inputs that cannot run at all stop the batch before its first trial.
    Plant::load(&scene_path(&args.scene))?;
    let seeds: Vec<u64> = (first..=last).collect();
    let bar = ProgressBar::new(seeds.len() as u64);
    bar.set_style(ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} runs, ETA {eta}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar.set_message(format!("hyq run {}", args.scene));
    let results: Vec<RunSummary> = seeds
        .par_iter()
        .map(|&seed| {
            // Only the first seed renders a video.
            let one = RunArgs { video: args.video && seed == first, ..args.clone() };
            let logs = (!args.no_logs).then(|| args.out.join(format!("seed{seed}")));
            let r = trial(&one, &fmu, seed, logs.as_deref());
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let b = aggregate(&args, &results);
    let rows: Vec<String> = results.iter().map(|r| serde_json::to_string(r).unwrap_or_default()).collect();
    std::fs::write(args.out.join("runs.jsonl"), rows.join("\n") + "\n")?;
    std::fs::write(args.out.join("summary.json"), serde_json::to_string_pretty(&b)?)?;
    if args.json {
        println!("{}", serde_json::to_string(&b)?);
    } else {
        print_batch(&results, &b);
        println!("rows: {}, summary: {}", args.out.join("runs.jsonl").display(), args.out.join("summary.json").display());
    }
    if b.failures == b.runs {
        anyhow::bail!("no run of the batch ran; the first failure: {}", results[0].failure.as_deref().unwrap_or_default());
    }
    Ok(())
}

pub fn failed(args: &RunArgs, seed: u64, why: &str) -> RunSummary {
    RunSummary {
        scene: args.scene.clone(),
        seed,
        duration: args.duration,
        simulated: 0.0,
        fell: false,
        failure: Some(why.to_string()),
        crossed: None,
        trunk_height_target: f64::NAN,
        trunk_height_min: f64::NAN,
        trunk_height_mean: f64::NAN,
        trunk_height_max: f64::NAN,
        trunk_height_dev_max: f64::NAN,
        roll_max_deg: f64::NAN,
        pitch_max_deg: f64::NAN,
        speed_mean: f64::NAN,
        lateral_speed_mean: f64::NAN,
        realtime_factor: 0.0,
        time_split: TimeSplit::default(),
        map_rmse_m: None,
        unknown_share: None,
        swings: SwingSummary::of(&SwingStats::default()),
    }
}

pub fn aggregate(args: &RunArgs, r: &[RunSummary]) -> BatchSummary {
    let ok: Vec<&RunSummary> = r.iter().filter(|x| x.failure.is_none()).collect();
    // With no run to aggregate a statistic is unknown (NaN), not zero.
    let empty = if ok.is_empty() { f64::NAN } else { 0.0 };
    let max = |f: &dyn Fn(&RunSummary) -> f64| ok.iter().map(|x| f(x)).fold(empty, f64::max);
    let mean = |f: &dyn Fn(&RunSummary) -> f64| ok.iter().map(|x| f(x)).sum::<f64>() / ok.len() as f64;
    let vx = args.vx;
    BatchSummary {
        scene: args.scene.clone(),
        command: args.command(),
        runs: r.len(),
        falls: r.iter().filter(|x| x.fell).count(),
        failures: r.iter().filter(|x| x.failure.is_some()).count(),
        crossed: r.iter().any(|x| x.crossed.is_some()).then(|| r.iter().filter(|x| x.crossed == Some(true)).count()),
        // Over the runs that ran: a run that failed to run is neither a fall nor a success.
        no_fall_rate: wilson(ok.iter().filter(|x| !x.fell).count() as u64, ok.len() as u64),
        crossed_rate: ok.iter().any(|x| x.crossed.is_some()).then(|| wilson(ok.iter().filter(|x| x.crossed == Some(true)).count() as u64, ok.len() as u64)),
        speed_mean: mean(&|x| x.speed_mean),
        speed_error_max_pct: max(&|x| if vx != 0.0 { (x.speed_mean - vx).abs() / vx.abs() * 100.0 } else { x.speed_mean.abs() * 100.0 }),
        drift_max: max(&|x| x.lateral_speed_mean.abs().max(if vx == 0.0 { x.speed_mean.abs() } else { 0.0 })),
        trunk_height_dev_max: max(&|x| x.trunk_height_dev_max),
        roll_max_deg: max(&|x| x.roll_max_deg),
        pitch_max_deg: max(&|x| x.pitch_max_deg),
        realtime_factor_mean: mean(&|x| x.realtime_factor),
        map_rmse_m_mean: optional_mean(&ok, |x| x.map_rmse_m),
        unknown_share_mean: optional_mean(&ok, |x| x.unknown_share),
        swings: SwingSummary::pooled(&ok),
        seeds: r.iter().map(|x| x.seed).collect(),
    }
}

/// The mean of a statistic the runs may lack (None when no run has it).
fn optional_mean(runs: &[&RunSummary], f: impl Fn(&RunSummary) -> Option<f64>) -> Option<f64> {
    let v: Vec<f64> = runs.iter().filter_map(|x| f(x)).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn print_run(args: &RunArgs, s: &RunSummary) {
    println!("scene {}  duration {} s  seed {}  (metrics after {} s)", s.scene, s.duration, s.seed, args.settle_time());
    println!("{:<28} {}", "fell", s.fell);
    if let Some(f) = &s.failure {
        println!("{:<28} {f}", "failure");
    }
    if let Some(c) = s.crossed {
        println!("{:<28} {c}", "crossed");
    }
    println!("{:<28} {:.4} m", "trunk height target", s.trunk_height_target);
    println!("{:<28} {:.4} / {:.4} / {:.4} m", "trunk height min/mean/max", s.trunk_height_min, s.trunk_height_mean, s.trunk_height_max);
    println!("{:<28} {:.3} / {:.3} deg", "roll / pitch max", s.roll_max_deg, s.pitch_max_deg);
    if args.trotting() {
        println!("{:<28} {:.3} / {:.3} m/s", "speed forward / lateral", s.speed_mean, s.lateral_speed_mean);
    }
    let w = &s.swings;
    let switches = match (w.switches_per_swing_mean, w.switches_per_swing_max) {
        (Some(mean), Some(max)) => format!("{mean:.2} / {max:.0}"),
        _ => "- (the FMU does not count them)".into(),
    };
    println!("{:<28} {} ({} swings)", "switches per swing mean/max", switches, w.swings);
    println!("{:<28} {:.2} / {:.0}", "jumps per swing mean/max", w.jumps_per_swing_mean, w.jumps_per_swing_max);
    println!("{:<28} {:.1} / {:.1} mm", "landing error mean/max", w.landing_error_mean_m * 1000.0, w.landing_error_max_m * 1000.0);
    println!("{:<28} {:.1}", "real-time factor", s.realtime_factor);
    if let (Some(rmse), Some(unknown)) = (s.map_rmse_m, s.unknown_share) {
        println!("{:<28} {:.1} mm / {:.1} %", "map RMSE / unknown cells", rmse * 1000.0, unknown * 100.0);
    }
    println!("{:<28} {}", "log and plots", args.out.display());
}

fn print_batch(r: &[RunSummary], b: &BatchSummary) {
    println!("{:>5} {:>6} {:>8} {:>9} {:>9} {:>9} {:>8} {:>8}", "seed", "fell", "crossed", "speed", "lateral", "h dev", "roll", "pitch");
    for x in r {
        let crossed = x.crossed.map(|c| c.to_string()).unwrap_or_else(|| "-".into());
        println!(
            "{:>5} {:>6} {:>8} {:>9.3} {:>9.3} {:>9.4} {:>8.2} {:>8.2}{}",
            x.seed, x.fell, crossed, x.speed_mean, x.lateral_speed_mean, x.trunk_height_dev_max, x.roll_max_deg, x.pitch_max_deg,
            x.failure.as_ref().map(|f| format!("  {f}")).unwrap_or_default()
        );
    }
    println!(
        "runs {}  failed to run {}  falls {}  crossed {}  speed mean {:.3} m/s  speed error max {:.1} %  height dev max {:.4} m  roll max {:.2} deg  pitch max {:.2} deg",
        b.runs, b.failures, b.falls, b.crossed.map(|c| c.to_string()).unwrap_or_else(|| "-".into()), b.speed_mean, b.speed_error_max_pct,
        b.trunk_height_dev_max, b.roll_max_deg, b.pitch_max_deg
    );
    // The rates over the runs that ran, with Wilson 95 % intervals.
    let crossed = b.crossed_rate.map(|r| format!("  crossed {r}")).unwrap_or_default();
    println!("no fall {}{crossed}  (of the {} runs that ran)", b.no_fall_rate, b.no_fall_rate.n);
    let w = &b.swings;
    let switches = w.switches_per_swing_mean.zip(w.switches_per_swing_max).map_or("-".into(), |(m, x)| format!("{m:.2} / {x:.0}"));
    println!(
        "swings {}  switches per swing mean/max {}  jumps per swing mean/max {:.2} / {:.0}  landing error mean/max {:.1} / {:.1} mm",
        w.swings, switches, w.jumps_per_swing_mean, w.jumps_per_swing_max, w.landing_error_mean_m * 1000.0, w.landing_error_max_m * 1000.0
    );
}
