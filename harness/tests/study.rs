//! `hyq study` as a user runs it: a study that cannot run stops before its first trial
//! with a non-zero exit; an output folder refuses a second study and a rerun without
//! --resume; a study killed mid-way resumes with no trial repeated or lost and leaves no
//! worker behind; a trial past its time-out is a failed row, not a fall.

mod common;

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output, Stdio};

const STUDY: &str = r#"
name = "t"
seed = 3
trials = 3
modes = ["off", "cnn"]
duration = 2.2
[course]
family = "mixed"
"#;

fn hyq(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hyq")).args(args).env("HYQ_FMU", common::fmu_path()).output().expect("hyq runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn rows(out: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("rows.jsonl")).unwrap_or_default().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn keys(rows: &[serde_json::Value]) -> Vec<(u64, String)> {
    rows.iter().map(|r| (r["trial"].as_u64().unwrap(), r["mode"].as_str().unwrap().to_string())).collect()
}

#[test]
fn a_study_that_cannot_run_stops_before_its_first_trial() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    for (bad, says) in [("\"cnn\"", "unknown mode 'nope'"), ("family = \"mixed\"", "unknown variant `ramp`")] {
        let file = dir.path().join("bad.toml");
        let text = STUDY.replace(bad, if bad == "\"cnn\"" { "\"nope\"" } else { "family = \"ramp\"" });
        std::fs::write(&file, text).unwrap();
        let o = hyq(&["study", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
        assert!(!out.join("rows.jsonl").exists());
    }
    let o = hyq(&["study", dir.path().join("missing.toml").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("cannot read the study file"), "{}", stderr(&o));
}

#[test]
fn a_killed_study_resumes_without_repeats_or_losses_and_folders_keep_to_one_study() {
    let dir = tempfile::tempdir().unwrap();
    let (file, out) = (dir.path().join("t.toml"), dir.path().join("out"));
    std::fs::write(&file, STUDY).unwrap();
    let (f, o) = (file.to_str().unwrap(), out.to_str().unwrap());
    let mut study = Command::new(env!("CARGO_BIN_EXE_hyq"))
        .args(["study", f, "--out", o, "--jobs", "2"])
        .env("HYQ_FMU", common::fmu_path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once the first row is on disk (or it ended), with its workers listed.
    let mut workers = BTreeSet::new();
    while rows(&out).is_empty() && study.try_wait().unwrap().is_none() {
        let children = std::fs::read_dir(format!("/proc/{}/task", study.id())).into_iter().flatten().flatten();
        for t in children {
            for pid in std::fs::read_to_string(t.path().join("children")).unwrap_or_default().split_whitespace() {
                workers.insert(pid.to_string());
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    study.kill().unwrap();
    study.wait().unwrap();
    let before = keys(&rows(&out));
    assert!(!before.is_empty());
    // The workers die with the study.
    for _ in 0..100 {
        if workers.iter().all(|p| !Path::new(&format!("/proc/{p}")).exists() || std::fs::read_to_string(format!("/proc/{p}/stat")).unwrap_or_default().contains(") Z ")) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    for p in &workers {
        let stat = std::fs::read_to_string(format!("/proc/{p}/stat")).unwrap_or_default();
        assert!(stat.is_empty() || stat.contains(") Z "), "worker {p} outlived its study: {stat}");
    }
    // Without --resume the folder is refused; another study is refused even with it.
    let again = hyq(&["study", f, "--out", o]);
    assert_eq!(again.status.code(), Some(1));
    assert!(stderr(&again).contains("--resume"), "{}", stderr(&again));
    let other = dir.path().join("other.toml");
    std::fs::write(&other, STUDY.replace("seed = 3", "seed = 4")).unwrap();
    let mixed = hyq(&["study", other.to_str().unwrap(), "--out", o, "--resume"]);
    assert_eq!(mixed.status.code(), Some(1));
    assert!(stderr(&mixed).contains("refusing to mix"), "{}", stderr(&mixed));
    // Resumed: every trial and mode exactly once, the rows before kept as they were.
    let done = hyq(&["study", f, "--out", o, "--resume", "--json"]);
    assert!(done.status.success(), "{}", stderr(&done));
    let all = keys(&rows(&out));
    assert_eq!(&all[..before.len()], &before[..]);
    let unique: BTreeSet<_> = all.iter().cloned().collect();
    assert_eq!(unique.len(), all.len(), "a trial ran twice: {all:?}");
    let want: BTreeSet<_> = (0..3).flat_map(|k| ["off", "cnn"].map(|m| (k, m.to_string()))).collect();
    assert_eq!(unique, want);
    let summary: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&done.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(summary["modes"][0]["rows"], 3);
    assert!(out.join("rows.parquet").is_file() && out.join("study.json").is_file());
}

#[test]
fn a_trial_past_its_time_out_is_a_failed_row_not_a_fall() {
    let dir = tempfile::tempdir().unwrap();
    let (file, out) = (dir.path().join("t.toml"), dir.path().join("out"));
    std::fs::write(&file, STUDY.replace("duration = 2.2", "duration = 300").replace("trials = 3", "trials = 1")).unwrap();
    let o = hyq(&["study", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--timeout", "1", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = rows(&out);
    assert_eq!(r.len(), 2);
    for row in &r {
        assert_eq!(row["outcome"], "failed", "{row}");
        assert!(row["reason"].as_str().unwrap().contains("timed out after 1 s"), "{row}");
    }
    let s: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().last().unwrap()).unwrap();
    for m in s["modes"].as_array().unwrap() {
        assert_eq!((m["failed"].as_u64(), m["fell"].as_u64()), (Some(1), Some(0)), "{m}");
    }
}

#[test]
fn trials_run_for_their_courses_own_duration() {
    // Without `duration` a trial lasts as its course and speed ask, rarely whole
    // milliseconds; its FMUs are given the end of the last step as their stop time.
    let dir = tempfile::tempdir().unwrap();
    let (file, out) = (dir.path().join("t.toml"), dir.path().join("out"));
    std::fs::write(&file, STUDY.replace("duration = 2.2\n", "").replace("trials = 3", "trials = 2").replace("[\"off\", \"cnn\"]", "[\"cnn\"]") + "[command]\nvx = [0.4, 0.6]\n").unwrap();
    let o = hyq(&["study", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = rows(&out);
    assert_eq!(r.len(), 2);
    for row in &r {
        assert_ne!(row["outcome"], "failed", "{row}");
        let duration = row["duration"].as_f64().unwrap_or(f64::NAN);
        assert!(((duration * 1000.0).round() - duration * 1000.0).abs() > 1e-6, "this trial's duration {duration} is whole milliseconds: the test tests nothing");
    }
}

#[test]
fn a_damaged_row_is_refused_not_dropped_and_a_folder_in_use_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("t.toml");
    std::fs::write(&file, STUDY.replace("trials = 3", "trials = 1").replace(r#"modes = ["off", "cnn"]"#, r#"modes = ["off"]"#)).unwrap();
    let out = dir.path().join("out");
    let (f, o) = (file.to_str().unwrap(), out.to_str().unwrap());
    assert!(hyq(&["study", f, "--out", o, "--jobs", "1"]).status.success());
    let whole = std::fs::read_to_string(out.join("rows.jsonl")).unwrap();
    // A bad line before whole rows is damage, not a kill's cut: refused, nothing dropped.
    std::fs::write(out.join("rows.jsonl"), format!("{{\"trial\": 0, garbage\n{whole}")).unwrap();
    let r = hyq(&["study", f, "--out", o, "--resume", "--jobs", "1"]);
    assert!(!r.status.success() && stderr(&r).contains("line 1: not a row"), "{}", stderr(&r));
    assert!(std::fs::read_to_string(out.join("rows.jsonl")).unwrap().ends_with(&whole), "rows were dropped");
    std::fs::write(out.join("rows.jsonl"), &whole).unwrap();
    // While another run holds the folder, a second is refused.
    let held = std::fs::File::open(out.join(".lock")).unwrap();
    held.lock().unwrap();
    let r = hyq(&["study", f, "--out", o, "--resume", "--jobs", "1"]);
    assert!(!r.status.success() && stderr(&r).contains("in use by another run"), "{}", stderr(&r));
    held.unlock().unwrap();
    assert!(hyq(&["study", f, "--out", o, "--resume", "--jobs", "1"]).status.success());
}
