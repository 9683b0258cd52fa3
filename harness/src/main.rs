//! `hyq`: run the hyq_vfa FMU against MuJoCo HyQ, package it, and work with templates.

use clap::{Parser, Subcommand};
use hyq::{bench, camera_frame, demo, package, run, study};
use hyq_training::{cnn, templates};

#[derive(Parser, Debug)]
#[command(name = "hyq", version, about = "HyQ foothold-correction FMU: closed-loop runs in MuJoCo, packaging, templates")]
struct Cli {
    /// The hyq-vfa checkout whose models/ and target/fmu/ to use [default: $HYQ_ROOT, else
    /// the checkout above this executable, else the one it was built from].
    #[arg(long, global = true)]
    root: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the FMU closed-loop against MuJoCo HyQ in a scene.
    Run(run::RunArgs),
    /// The gap-crossing demo: blind against corrected footholds, table and plots.
    Demo(demo::DemoArgs),
    /// One frame of HyQ's depth camera in a scene, as a PNG depth image.
    Camera(camera_frame::CameraArgs),
    /// A Monte-Carlo study from a study file: randomised courses, robots and sensors;
    /// success rates per correction mode with intervals, rows as JSON lines and Parquet.
    Study(study::StudyArgs),
    /// Build the .fmu from the release library.
    Package(package::PackageArgs),
    /// Generate, label and show terrain templates.
    #[command(subcommand)]
    Templates(templates::TemplatesCmd),
    /// Time the foothold evaluators per template.
    Bench(bench::BenchArgs),
    /// Build the CNN's dataset: artificial and collected templates, labelled, de-duplicated, split 50/50.
    Dataset(cnn::DatasetArgs),
    /// Train the CNN foothold corrector on a labelled template set.
    Train(cnn::TrainArgs),
    /// Evaluate the CNN against the heuristic labels (% optimal, % safe).
    Evaluate(cnn::EvaluateArgs),
}

fn main() {
    let cli = Cli::parse();
    if let Some(root) = &cli.root {
        if let Err(e) = hyq_sim::paths::set_root(root) {
            eprintln!("hyq: error: --root: {e}");
            std::process::exit(2);
        }
    }
    let result = match cli.command {
        Command::Run(a) => run::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Camera(a) => camera_frame::run(a),
        Command::Study(a) => study::run(a),
        Command::Package(a) => package::run(a),
        Command::Templates(c) => templates::run(c),
        Command::Bench(a) => bench::run(a),
        Command::Dataset(a) => cnn::dataset(a),
        Command::Train(a) => cnn::train(a),
        Command::Evaluate(a) => cnn::evaluate(a),
    };
    if let Err(e) = result {
        eprintln!("hyq: error: {e:#}");
        std::process::exit(1);
    }
}
