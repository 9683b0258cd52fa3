//! `hyq run --plant fmu` against the built-in plant: the same trial through the plant FMU
//! gives the same verdicts (crossed, fell) for every seed and the same trunk path.

mod common;

use clap::Parser;
use hyq::run::{run_one, RunArgs};

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    run: RunArgs,
}

/// The trunk's path (base x, y, z per step) from a run's CSV log.
fn path(dir: &std::path::Path) -> Vec<[f64; 3]> {
    let text = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (x, y, z) = (col("base_x"), col("base_y"), col("base_z"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|c| c.parse().unwrap()).collect();
            [v[x], v[y], v[z]]
        })
        .collect()
}

#[test]
fn the_plant_fmu_trots_the_gap_course_as_the_built_in_plant_does() {
    let fmu = common::load();
    let plant = common::plant_fmu_path();
    let tmp = tempfile::tempdir().unwrap();
    for seed in 0..3u64 {
        let mut runs = Vec::new();
        for kind in ["builtin", "fmu"] {
            let out = tmp.path().join(format!("{kind}{seed}"));
            std::fs::create_dir_all(&out).unwrap();
            let plant_arg = plant.to_string_lossy().into_owned();
            let argv = ["hyq", "--scene", "gap", "--vx", "0.5", "--duration", "15", "--seeds", "3", "--plant", kind, "--plant-fmu", plant_arg.as_str()];
            let args = Cli::parse_from(argv).run;
            let summary = run_one(&args, fmu, seed, Some(&out)).unwrap();
            assert!(summary.failure.is_none(), "{kind} seed {seed}: {:?}", summary.failure);
            runs.push((summary, path(&out)));
        }
        let (builtin, fmu_run) = (&runs[0], &runs[1]);
        assert_eq!((builtin.0.crossed, builtin.0.fell), (fmu_run.0.crossed, fmu_run.0.fell), "seed {seed}");
        assert_eq!(builtin.1.len(), fmu_run.1.len());
        let worst = builtin.1.iter().zip(&fmu_run.1).map(|(a, b)| (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)).fold(0.0, f64::max);
        assert!(worst < 1e-3, "seed {seed}: the trunk paths differ by {worst} m");
        // Both loops audit the swings the same way: the same swings, switches and landings.
        let (a, b) = (&builtin.0.swings, &fmu_run.0.swings);
        assert!(a.swings > 20, "seed {seed}: {} swings", a.swings);
        assert_eq!((a.swings, a.switches_per_swing_max), (b.swings, b.switches_per_swing_max), "seed {seed}");
        assert!((a.landing_error_mean_m - b.landing_error_mean_m).abs() < 1e-3, "seed {seed}: {a:?} against {b:?}");
        // The trial moved: it is a comparison of trots, not of two robots standing still.
        assert!(builtin.1.last().unwrap()[0] > 2.0, "seed {seed} did not get past the gap");
    }
}

#[test]
fn the_plant_fmu_runs_a_scene_file_as_the_built_in_plant_does() {
    let plant = common::plant_fmu_path().to_string_lossy().into_owned();
    // A scene the FMU does not ship, by its file: the same run as the built-in plant's.
    let file = hyq_sim::paths::root().join("models/hyq/scenes/tilted.xml").to_string_lossy().into_owned();
    let run = |plant_args: &[&str]| {
        let args = Cli::parse_from(["hyq", "--scene", file.as_str(), "--vx", "0.5", "--duration", "3", "--perception", "exact"].iter().chain(plant_args)).run;
        run_one(&args, common::load(), 0, None).unwrap()
    };
    let (by_fmu, built_in) = (run(&["--plant", "fmu", "--plant-fmu", plant.as_str()]), run(&[]));
    assert!(by_fmu.failure.is_none(), "{:?}", by_fmu.failure);
    assert_eq!((by_fmu.fell, by_fmu.crossed), (built_in.fell, built_in.crossed));
    assert!((by_fmu.speed_mean - built_in.speed_mean).abs() < 1e-3 && built_in.speed_mean > 0.2, "{by_fmu:?} against {built_in:?}");
    // (The FMU's own refusal of an unknown scene is in tests/plant_fmu.rs; the run stops first.)
    let args = Cli::parse_from(["hyq", "--scene", "moon.xml", "--plant", "fmu", "--plant-fmu", plant.as_str()]).run;
    let e = format!("{:#}", run_one(&args, common::load(), 0, None).unwrap_err());
    assert!(e.contains("no scene file moon.xml"), "{e}");
}
