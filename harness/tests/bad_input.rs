//! Bad input on the command lines (target/release/hyq as a user runs it): numbers that
//! cannot make a run, an output that is a folder, a run into another command's output
//! folder, and paths it cannot write are each refused with one plain line (no debug
//! text, no panic) and a non-zero exit, before anything runs, and lose nothing.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn hyq(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hyq")).args(args).env("HYQ_FMU", common::fmu_path()).current_dir(cwd).output().expect("hyq runs")
}

/// The names in a folder, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

/// `hyq args` failed with a message holding `needle`, plain: no panic, no Rust debug text
/// (a struct's `{ .. }`), no backtrace.
fn refused(args: &[&str], cwd: &Path, needle: &str) -> String {
    let o = hyq(args, cwd);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "{args:?} ran: {err}");
    assert!(err.contains(needle), "{args:?}: wanted '{needle}' in: {err}");
    assert!(!err.contains("panicked") && !err.contains('{') && !err.contains("backtrace"), "{args:?}: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(lines.len(), 1, "{args:?}: one error line: {err}");
    err
}

#[test]
fn an_output_that_is_a_folder_is_refused_and_nothing_is_left_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep"), "kept").unwrap();
    let (before, inside) = (listing(dir.path()), listing(&out));
    let o = out.to_str().unwrap();
    refused(&["templates", "generate", "--count", "3", "--out", o], dir.path(), "is a folder");
    // A file the command did write goes nowhere else either.
    let set = dir.path().join("t.safetensors");
    assert!(hyq(&["templates", "generate", "--count", "3", "--out", set.to_str().unwrap()], dir.path()).status.success());
    let before_set = listing(dir.path());
    assert_eq!(before_set.len(), before.len() + 1);
    refused(&["templates", "label", set.to_str().unwrap(), "--out", o], dir.path(), "is a folder");
    refused(&["templates", "show", set.to_str().unwrap(), "--index", "0", "--out", o], dir.path(), "is a folder");
    // Training refuses it before it builds a dataset or trains.
    let data = dir.path().join("data");
    refused(&["train", "--data", data.to_str().unwrap(), "--out", o], dir.path(), "is a folder");
    assert!(!data.exists(), "no dataset was built");
    // Packaging writes the FMU beside its name and moves it there last.
    refused(&["package", "--out", o], dir.path(), "is a folder");
    assert_eq!(listing(dir.path()), before_set, "no partial file beside the folder");
    assert_eq!(listing(&out), inside, "nothing in the folder");
    assert_eq!(std::fs::read_to_string(out.join("keep")).unwrap(), "kept");
}

#[test]
fn numbers_that_cannot_make_a_run_are_refused_before_it() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let set = dir.path().join("t.safetensors");
    let (d, s) = (data.to_str().unwrap(), set.to_str().unwrap());
    for (args, needle) in [
        (vec!["train", "--data", d, "--threshold", "NaN"], "'NaN' must be a finite number"),
        (vec!["train", "--data", d, "--threshold", "1e39"], "must be a finite number"),
        (vec!["train", "--data", d, "--lr", "-1"], "'-1' must be a finite number above 0"),
        (vec!["train", "--data", d, "--lr", "0"], "must be a finite number above 0"),
        (vec!["train", "--data", d, "--lr", "inf"], "must be a finite number above 0"),
        (vec!["train", "--data", d, "--unsafe-weight", "NaN"], "a finite weight, 0 or more"),
        (vec!["train", "--data", d, "--unsafe-weight", "-1"], "a finite weight, 0 or more"),
        (vec!["train", "--data", d, "--epochs", "0"], "a whole number, 1 or more"),
        (vec!["train", "--data", d, "--batch", "0"], "a whole number, 1 or more"),
        (vec!["train", "--data", d, "--limit", "0"], "a whole number, 1 or more"),
        (vec!["train", "--data", d, "--artificial", "100000000"], "from 0 to 10000000"),
        (vec!["dataset", "--out", d, "--artificial", "100000000"], "from 0 to 10000000"),
        (vec!["evaluate", "--data", d, "--threshold", "inf"], "must be a finite number"),
        (vec!["templates", "generate", "--out", s, "--count", "0"], "from 1 to 10000000"),
        (vec!["templates", "generate", "--out", s, "--count", "99999999999999"], "from 1 to 10000000"),
        (vec!["templates", "generate", "--out", s, "--count", "2", "--max-height", "NaN"], "max height must be within 0.05 .. 1 m"),
        (vec!["templates", "generate", "--out", s, "--count", "2", "--max-height", "1e300"], "max height must be within 0.05 .. 1 m"),
        (vec!["templates", "generate", "--out", s, "--count", "2", "--noise", "NaN"], "noise must be within"),
        (vec!["templates", "collect", "--out", s, "--count", "2", "--duration", "NaN"], "a run's length"),
        (vec!["templates", "collect", "--out", s, "--count", "2", "--every", "0"], "a finite number above 0"),
        (vec!["templates", "collect", "--out", s, "--count", "2", "--every", "-0.04"], "a finite number above 0"),
        (vec!["templates", "collect", "--out", s, "--count", "2", "--vx", "NaN"], "a finite number"),
        (vec!["templates", "collect", "--out", s, "--count", "2", "--correction", "3"], "3 is not in 0..=2"),
        (vec!["templates", "check", "--per-kind", "99999999999"], "from 0 to 10000000"),
        (vec!["camera", "--out", d, "--x", "NaN"], "'NaN' must be a finite distance within 1000 m"),
        (vec!["camera", "--out", d, "--x", "inf"], "a finite distance within 1000 m"),
        (vec!["camera", "--out", d, "--noise", "NaN"], "a finite multiple, 0 or more"),
        (vec!["camera", "--out", d, "--noise", "-1"], "a finite multiple, 0 or more"),
        (vec!["camera", "--out", d, "--subsample", "0"], "0 is not in 1..=480"),
        (vec!["bench", "--repeat", "0"], "0 is not in 1..=1000"),
        (vec!["bench", "--count", "0"], "from 1 to 10000000"),
        (vec!["run", "--out", d, "--vx", "NaN"], "'NaN' must be a finite number"),
    ] {
        refused(&args, dir.path(), needle);
    }
    // Nothing ran, so nothing was written.
    assert!(listing(dir.path()).is_empty(), "{:?}", listing(dir.path()));
    // A negative threshold is a logit like any other, no longer taken for an option.
    let o = hyq(&["train", "--data", d, "--threshold", "-0.5", "--epochs", "0"], dir.path());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--epochs"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_run_into_a_study_or_batch_folder_is_refused_and_its_summary_kept() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("t.toml");
    std::fs::write(&file, "name = \"t\"\nseed = 1\ntrials = 1\nmodes = [\"off\"]\nduration = 2.5\n[course]\nfamily = \"mixed\"\n").unwrap();
    let study = dir.path().join("study");
    // --report records the study in the folder and writes its summary, running no trial.
    let o = hyq(&["study", file.to_str().unwrap(), "--out", study.to_str().unwrap(), "--report", "--json"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = std::fs::read(study.join("summary.json")).unwrap();
    let files = listing(&study);
    for args in [vec!["--seeds", "2"], vec![]] {
        refused(&[&["run", "--duration", "1", "--out", study.to_str().unwrap()], &args[..]].concat(), dir.path(), "holds the output of hyq study");
    }
    assert_eq!(std::fs::read(study.join("summary.json")).unwrap(), summary, "the study's summary is kept");
    assert_eq!(listing(&study), files);
    // The Python batch's folder (its record, batch.json) likewise.
    let batch = dir.path().join("batch");
    std::fs::create_dir(&batch).unwrap();
    std::fs::write(batch.join("batch.json"), "{}").unwrap();
    std::fs::write(batch.join("summary.json"), "the batch's").unwrap();
    refused(&["run", "--seeds", "2", "--duration", "1", "--out", batch.to_str().unwrap()], dir.path(), "holds the output of python -m hyq_vfa.batch");
    assert_eq!(std::fs::read_to_string(batch.join("summary.json")).unwrap(), "the batch's");
}

#[test]
fn paths_it_cannot_write_are_plain_errors_before_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, "").unwrap();
    let under = file.join("p.png");
    let data = dir.path().join("data");
    let (u, d) = (under.to_str().unwrap(), data.to_str().unwrap());
    let weights = dir.path().join("w.safetensors");
    // The plot path was checked only after the training, and failed with the drawing
    // library's debug text (`ImageError(IoError(Os { .. }))`).
    refused(&["train", "--data", d, "--out", weights.to_str().unwrap(), "--plot", u], dir.path(), "cannot create");
    assert!(!data.exists() && !weights.exists(), "refused before the dataset and the training");
    refused(&["camera", "--subsample", "8", "--out", u], dir.path(), "cannot create");
    refused(&["templates", "generate", "--count", "2", "--out", u], dir.path(), "cannot create");
    assert_eq!(listing(dir.path()), ["a_file"]);
}
