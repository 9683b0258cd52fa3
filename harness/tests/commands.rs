//! The command line as a user runs it (target/release/hyq, on the FMU under test): `hyq
//! demo`, `hyq templates collect` and `hyq bench`, each small, write the files and JSON
//! they promise; a `hyq run` batch survives trials that fail; arguments that cannot make a
//! run are refused before it.

mod common;

use hyq_training::templates::dataset::TemplateSet;
use std::path::Path;
use std::process::{Command, Output};

fn hyq(args: &[&str], cwd: &Path) -> Output {
    // The `hyq` of this build: cargo builds it for the integration tests.
    let out = Command::new(env!("CARGO_BIN_EXE_hyq"))
        .args(args)
        .env("HYQ_FMU", common::fmu_path())
        .current_dir(cwd)
        .output()
        .expect("hyq runs");
    assert!(out.status.success(), "hyq {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    out
}

/// The command's output, whatever its exit status.
fn hyq_status(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hyq")).args(args).env("HYQ_FMU", common::fmu_path()).current_dir(cwd).output().expect("hyq runs")
}

fn json(text: &[u8]) -> serde_json::Value {
    let s = String::from_utf8_lossy(text);
    serde_json::from_str(s.lines().last().unwrap_or_default()).unwrap_or_else(|e| panic!("{e}: {s}"))
}

#[test]
fn demo_writes_its_table_json_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = hyq(&["demo", "--seeds", "1", "--duration", "3", "--out", out.to_str().unwrap()], dir.path());
    let text = String::from_utf8_lossy(&o.stdout);
    let modes = ["off", "heuristic", "cnn"];
    let results: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let rows = results.as_array().unwrap();
    assert_eq!(rows.iter().map(|r| r["correction"].as_str().unwrap()).collect::<Vec<_>>(), modes);
    let table = std::fs::read_to_string(out.join("results.md")).unwrap();
    for (mode, r) in modes.iter().zip(rows) {
        let s = &r["summary"];
        assert_eq!((s["runs"].as_u64(), s["failures"].as_u64(), s["scene"].as_str()), (Some(1), Some(0), Some("gap")), "{mode}: {s}");
        assert!(s["speed_mean"].as_f64().unwrap() > 0.2, "{mode}: it trotted forward: {s}");
        // Rates with their Wilson intervals, over the runs that ran.
        for key in ["no_fall_rate", "crossed_rate"] {
            let r = &s[key];
            let (k, n) = (r["successes"].as_u64().unwrap(), r["n"].as_u64().unwrap());
            let [rate, low, high] = ["rate", "low", "high"].map(|f| r[f].as_f64().unwrap());
            assert!(n == 1 && k <= n && rate == k as f64 && low < high && (low..=high).contains(&rate), "{mode} {key}: {r}");
        }
        assert!(table.contains(&format!("| {mode} | 1 |")), "{table}");
        assert!(text.contains(&format!("| {mode} | 1 |")), "the table is printed: {text}");
        // Seed 0 of each mode keeps its log, plots, map figure and video.
        for f in ["log.csv", "trunk_height.png", "speed.png", "feet_side.png", "map_top.png", "video.mp4"] {
            let p = out.join(mode).join(f);
            assert!(std::fs::metadata(&p).map(|m| m.len() > 0).unwrap_or(false), "{} is missing", p.display());
        }
    }
    let csv = std::fs::read_to_string(out.join("off/log.csv")).unwrap();
    assert!(csv.lines().next().unwrap().starts_with("time,base_x"), "CSV header");
    assert_eq!(csv.lines().count(), 3001, "a row per 1 ms step of 3 s, and the header");
    assert!(std::fs::metadata(out.join("crossed.png")).unwrap().len() > 0);
}

#[test]
fn camera_writes_a_depth_image_and_its_statistics() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("camera");
    let o = hyq(&["camera", "--scene", "gap", "--subsample", "4", "--json", "--out", out.to_str().unwrap()], dir.path());
    let stats = json(&o.stdout);
    let share = |k: &str| stats[k].as_f64().unwrap();
    assert_eq!((stats["columns"].as_u64(), stats["rows"].as_u64()), (Some(160), Some(120)), "{stats}");
    assert!((share("terrain_share") + share("robot_share") + share("missing_share") - 1.0).abs() < 1e-9, "{stats}");
    assert!(share("terrain_share") > 0.5, "standing, the camera sees the course ahead: {stats}");
    assert!(std::fs::metadata(out.join("depth.png")).unwrap().len() > 0);
}

#[test]
fn templates_collect_writes_the_templates_it_met() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim.safetensors");
    let fmu = common::fmu_path();
    hyq(&["templates", "collect", "--count", "30", "--seed", "7", "--duration", "3", "--fmu", fmu.to_str().unwrap(), "--out", out.to_str().unwrap()], dir.path());
    let set = TemplateSet::read(&out).unwrap();
    assert_eq!(set.len(), 30);
    assert_eq!(set.terrain.as_ref().map(Vec::len), Some(30), "a terrain kind per template");
    let collection: serde_json::Value = serde_json::from_str(&set.metadata["collection"]).unwrap();
    assert_eq!((collection["count"].as_u64(), collection["seed"].as_u64()), (Some(30), Some(7)));
    // Templates cut from a map of real terrain: most cells known, heights finite.
    for t in &set.templates {
        let known: Vec<f64> = hyq_foothold::Cell::all().filter_map(|c| t.height(c)).collect();
        assert!(known.len() > 200 && known.iter().all(|h| h.is_finite() && h.abs() < 1.0), "{} known cells", known.len());
    }
    // The same seed collects the same templates.
    let again = dir.path().join("again.safetensors");
    hyq(&["templates", "collect", "--count", "30", "--seed", "7", "--duration", "3", "--fmu", fmu.to_str().unwrap(), "--out", again.to_str().unwrap()], dir.path());
    let again = TemplateSet::read(&again).unwrap();
    assert_eq!(again.metadata, set.metadata);
    let differ: Vec<usize> = (0..30).filter(|&n| again.templates[n] != set.templates[n]).collect();
    assert!(differ.is_empty(), "templates {differ:?} differ");
}

#[test]
fn bench_reports_both_evaluators_as_json() {
    let dir = tempfile::tempdir().unwrap();
    let o = hyq(&["bench", "--count", "40", "--repeat", "1", "--json"], dir.path());
    let j = json(&o.stdout);
    assert_eq!(j["count"].as_u64(), Some(40), "{j}");
    for key in ["heuristic_us_min", "heuristic_us_median", "heuristic_us_max", "cnn_us_median", "cnn_us_p99", "speedup_median"] {
        let v = j[key].as_f64().unwrap_or_else(|| panic!("{key} missing: {j}"));
        assert!(v.is_finite() && v > 0.0, "{key} = {v}");
    }
    assert!(j["heuristic_us_min"].as_f64() <= j["heuristic_us_median"].as_f64() && j["heuristic_us_median"].as_f64() <= j["heuristic_us_max"].as_f64());
    assert!(!j["cnn_arch"].as_str().unwrap_or_default().is_empty(), "{j}");
}

#[test]
fn a_batch_whose_trials_fail_writes_failure_rows_and_exits_non_zero() {
    // A period the controller refuses at initialisation: every trial fails to run; the
    // batch still writes its rows and summary, and says so in its exit status.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("batch");
    let o = hyq_status(&["run", "--seeds", "2", "--duration", "3", "--set", "gait.period=-1", "--json", "--out", out.to_str().unwrap()], dir.path());
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no run of the batch ran"), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = json(&o.stdout);
    // Trials that failed to run are failures, never falls.
    assert_eq!((summary["runs"].as_u64(), summary["failures"].as_u64(), summary["falls"].as_u64()), (Some(2), Some(2), Some(0)), "{summary}");
    // Nor are they in a rate: none ran, so the rate is unknown.
    assert_eq!((summary["no_fall_rate"]["n"].as_u64(), summary["no_fall_rate"]["rate"].as_f64()), (Some(0), None), "{summary}");
    let rows: Vec<serde_json::Value> = std::fs::read_to_string(out.join("runs.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(rows.len(), 2);
    for (seed, r) in rows.iter().enumerate() {
        assert_eq!(r["seed"].as_u64(), Some(seed as u64), "{r}");
        assert!(r["failure"].as_str().unwrap_or_default().contains("gait.period"), "{r}");
    }
}

#[test]
fn run_arguments_that_cannot_make_a_run_are_refused_before_it() {
    let dir = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (vec!["--duration", "1e300"], "at most 3600 s"),
        (vec!["--duration", "0"], "more than 0"),
        (vec!["--duration", "NaN"], "more than 0"),
        (vec!["--seeds", "0"], "0 is not in 1.."),
        (vec!["--settle", "NaN"], "settle time"),
        (vec!["--seeds", "3", "--seed", "18446744073709551614"], "pass the largest seed"),
        (vec!["--duration", "2", "--set", "correction.mode=1.5"], "correction.mode is an Integer"),
        (vec!["--duration", "1", "--push", "5,100,0,0,0.1"], "the push starts at 5 s"),
    ] {
        let o = hyq_status(&[&["run", "--out", dir.path().join("r").to_str().unwrap()], &args[..]].concat(), dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
