//! `hyq camera`: one frame of HyQ's depth camera, standing at the start of a scene (or
//! moved along it), as a PNG depth image with its statistics.

use hyq_plot as plot;
use hyq_sim::camera::{CameraParams, DepthCamera, DepthNoise, Return};
use hyq_sim::plant::{scene_path, Plant};
use anyhow::Result;
use clap::Args;
use rand::SeedableRng;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CameraArgs {
    /// Scene: flat, step, gap, or a path to an MJCF scene file.
    #[arg(long, default_value = "gap")]
    pub scene: String,
    /// Move the robot this far forward from its start pose first, m (negative: back; within
    /// 1 km, where the plant counts a position as diverged).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = parse_x)]
    pub x: f64,
    /// Sensor noise as a multiple of the nominal model (0: a perfect sensor).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true, value_parser = crate::run::parse_scale)]
    pub noise: f64,
    /// One ray per SUBSAMPLE x SUBSAMPLE pixels (1: the sensor's full 640 x 480; the
    /// closed loop uses 12; at most 480, one row of rays).
    #[arg(long, default_value_t = 1, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=480))]
    pub subsample: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder: depth.png.
    #[arg(long, default_value = "out/camera")]
    pub out: PathBuf,
    /// Print the frame's statistics as JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_x(s: &str) -> Result<f64, String> {
    crate::run::number(s, |x| x.is_finite() && x.abs() <= 1000.0, "a finite distance within 1000 m")
}

pub fn run(a: CameraArgs) -> Result<()> {
    let path = a.out.join("depth.png");
    hyq_training::output::writable(&path)?;
    let mut plant = Plant::load(&scene_path(&a.scene))?;
    plant.perturb_start(a.x, 0.0, 0.0);
    let params = CameraParams { subsample: a.subsample, ..CameraParams::default() };
    let range = params.range;
    let mut camera = DepthCamera::new(params, DepthNoise::scaled(a.noise))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed);
    camera.capture(&mut plant, &mut rng)?;
    let (cols, rows) = camera.size();
    let kinds: Vec<Return> = camera.returns().map(|r| r.0).collect();
    let count = |k: Return| kinds.iter().filter(|x| **x == k).count();
    let robot: Vec<bool> = kinds.iter().map(|k| *k == Return::Robot).collect();
    let scale = (1280 / cols.max(1)).clamp(1, 16) as u32;
    // The ramp spans the depths seen (within the sensor's range), for contrast.
    let seen = camera.depth().iter().copied().filter(|d| d.is_finite());
    let (near, far) = seen.fold((range[1], range[0]), |(a, b), d| (a.min(d), b.max(d)));
    let (near, far) = if near < far { (near, far) } else { (range[0], range[1]) };
    let title = format!(
        "HyQ's depth camera, scene {} at x = {} m: z-depth {near:.2} m dark to {far:.2} m bright, black no return, red the robot",
        a.scene, a.x
    );
    plot::image(&path, &title, camera.depth(), &robot, cols, (near, far), scale)?;
    let stats = serde_json::json!({
        "scene": a.scene, "x": a.x, "noise": a.noise, "columns": cols, "rows": rows,
        "terrain_share": count(Return::Terrain) as f64 / kinds.len() as f64,
        "robot_share": count(Return::Robot) as f64 / kinds.len() as f64,
        "missing_share": count(Return::Missing) as f64 / kinds.len() as f64,
        "image": path,
    });
    if a.json {
        println!("{stats}");
    } else {
        println!("{cols} x {rows} rays: {:.1} % terrain, {:.1} % the robot, {:.1} % no return; {}", 100.0 * stats["terrain_share"].as_f64().unwrap_or(0.0), 100.0 * stats["robot_share"].as_f64().unwrap_or(0.0), 100.0 * stats["missing_share"].as_f64().unwrap_or(0.0), path.display());
    }
    Ok(())
}
