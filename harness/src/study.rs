//! `hyq study FILE`: a Monte-Carlo study (hyq_sim::study) run trial by trial in worker
//! processes, each finished trial's row appended to OUT/rows.jsonl at once; at the end
//! the rows as Parquet, a summary per mode (success rate, Wilson 95 % interval, exact
//! McNemar between modes) and plots of success against every sampled factor.
//!
//! Workers are this executable (`hyq study FILE --worker`): one line "TRIAL MODE" in, one
//! JSON row out. A worker that crashes or outlives the time-out is killed with its
//! process group, its trial becomes a failed row with the reason, and a new worker takes
//! the next trial. Workers die with the study (PR_SET_PDEATHSIG).

use anyhow::{bail, Context, Result};
use clap::Args;
use fmi2_import::Fmu;
use hyq_plot as plot;
use hyq_sim::study::stats::{self, McNemar, Rate};
use hyq_sim::study::trial::{self, Outcome, Row};
use hyq_sim::study::{table, Study};
use indicatif::{ProgressBar, ProgressStyle};
use plotters::style::RGBColor;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

#[derive(Args, Debug, Clone)]
pub struct StudyArgs {
    /// The study file (TOML; studies/ has the shipped ones).
    pub file: PathBuf,
    /// Run this many trials instead of the file's count (the study stays the same
    /// study: --resume with more trials extends it).
    #[arg(long)]
    pub trials: Option<u64>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Output folder [default: out/study/NAME].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Go on with the rows already in the output folder: trials done are not rerun.
    #[arg(long)]
    pub resume: bool,
    /// Worker processes [default: the cores].
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..1025))]
    pub jobs: Option<usize>,
    /// Wall-clock limit of one trial in one mode, s (1 or more): past it the trial is a
    /// failed row.
    #[arg(long, default_value_t = 600.0, value_parser = parse_timeout)]
    pub timeout: f64,
    /// The FMU to run [default: $HYQ_FMU, else target/fmu/hyq_vfa.fmu under the root].
    #[arg(long)]
    pub fmu: Option<PathBuf>,
    /// Run no trial: take the output folder for the study (checked as always) and write
    /// the Parquet rows, summary and plots from the rows it holds (what the Dask driver,
    /// python -m hyq_vfa.study, calls before and after its trials).
    #[arg(long)]
    pub report: bool,
    /// Serve trials on stdin/stdout ("TRIAL MODE" in, a JSON row out); what the study
    /// starts its workers with.
    #[arg(long, hide = true)]
    pub worker: bool,
}

/// What makes a study the same study: OUT/study.json.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Record {
    pub file: String,
    /// The study as parsed, its trial count aside (extending a study keeps it the same).
    pub study: Study,
    pub seed: u64,
    pub modes: Vec<String>,
    pub versions: Versions,
}

#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Versions {
    pub hyq: String,
    /// The controller FMU's GUID (a hash of its variables) and the CRC-32 of its shared
    /// library (any change of the controller's code).
    pub fmu_guid: String,
    pub fmu_library_crc32: String,
    pub mujoco: i32,
}

/// Per mode: outcomes and the success rate over the trials that ran.
#[derive(Serialize, Debug, Clone)]
pub struct ModeSummary {
    pub mode: String,
    pub rows: usize,
    pub crossed: usize,
    pub fell: usize,
    pub stalled: usize,
    pub failed: usize,
    /// Crossed over the trials that ran (failed rows are left out, never counted as falls).
    pub success: Rate,
    pub speed_mean: f64,
}

#[derive(Serialize, Debug, Clone)]
pub struct Comparison {
    pub first: String,
    pub second: String,
    #[serde(flatten)]
    pub test: McNemar,
}

#[derive(Serialize, Debug, Clone)]
pub struct Summary {
    pub study: String,
    pub file: String,
    pub seed: u64,
    pub trials: u64,
    pub modes: Vec<ModeSummary>,
    /// Every pair of modes on the trials where both ran.
    pub comparisons: Vec<Comparison>,
    /// Mean wall time per row: set-up before the first step (of it, the scene), and the
    /// whole trial, s.
    pub startup_s_mean: f64,
    pub scene_s_mean: f64,
    pub wall_s_mean: f64,
    /// Mean wall time per loop step and, of it, in MuJoCo's step, us; their ratio.
    pub loop_step_us_mean: f64,
    pub physics_step_us_mean: f64,
    pub loop_to_physics: f64,
    /// The feet in stance (after settling, rows that ran): the mean over rows of a foot's
    /// mean travel over one stance, and the largest travel, mm; the trunk's largest turn
    /// of heading, deg (null where no row has them).
    pub slip_mean_mm: Option<f64>,
    pub slip_max_mm: Option<f64>,
    pub heading_drift_deg_max: Option<f64>,
    pub out: String,
}

pub fn run(a: StudyArgs) -> Result<()> {
    let mut study = Study::load(&a.file)?;
    if let Some(n) = a.trials {
        if n == 0 {
            bail!("--trials must be at least 1");
        }
        study.trials = n;
    }
    let fmu_path = crate::run::fmu_path(&a.fmu);
    if a.worker {
        return serve(&study, &fmu_path);
    }
    // Everything that could stop every trial is tried before the first one.
    let fmu = Fmu::load(&fmu_path)?;
    if study.modes.iter().any(|m| m == "cnn") && !fmu.dir.join("resources/cnn.safetensors").is_file() {
        bail!("mode cnn: the FMU {} ships no CNN weights", fmu_path.display());
    }
    trial::plant(&study.sample(0)).context("trial 0's scene")?;
    let out = a.out.clone().unwrap_or_else(|| hyq_sim::paths::root().join("out/study").join(&study.name));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    // One study at a time in a folder: a second would run every trial again beside it.
    let lock = std::fs::File::create(out.join(".lock")).with_context(|| format!("cannot lock {}", out.display()))?;
    if lock.try_lock().is_err() {
        bail!("{} is in use by another run of a study; wait for it, or use another --out", out.display());
    }
    let record = Record {
        file: a.file.display().to_string(),
        study: Study { trials: 0, ..study.clone() },
        seed: study.seed,
        modes: study.modes.clone(),
        versions: versions(&fmu, &fmu_path)?,
    };
    let rows_path = out.join("rows.jsonl");
    let mut rows = claim(&out, &record, a.resume)?;
    let done: BTreeSet<(u64, String)> = rows.iter().map(|r| (r.trial, r.mode.clone())).collect();
    let jobs: VecDeque<(u64, String)> = (0..study.trials)
        .flat_map(|k| study.modes.iter().map(move |m| (k, m.clone())))
        .filter(|j| !done.contains(j) && !a.report)
        .collect();
    let total = jobs.len();
    let workers = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get())).clamp(1, total.max(1));
    eprintln!(
        "study {}: {} trials x {} modes, {} done before, {} to run on {} workers -> {}",
        study.name,
        study.trials,
        study.modes.len(),
        rows.len(),
        total,
        workers,
        out.display()
    );
    let mut journal = std::fs::OpenOptions::new().create(true).append(true).open(&rows_path).with_context(|| format!("cannot write {}", rows_path.display()))?;
    let bar = ProgressBar::new(total as u64);
    bar.set_style(ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} trial runs, {elapsed} elapsed, ETA {eta}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar.set_message(format!("study {}", study.name));
    let queue = Arc::new(Mutex::new(jobs));
    let (tx, rx) = mpsc::channel::<Row>();
    let pool = Pool { file: a.file.clone(), trials: study.trials, fmu: fmu_path.clone(), timeout: Duration::from_secs_f64(a.timeout) };
    let mut handles = Vec::new();
    for _ in 0..workers {
        let (queue, tx, pool, study) = (queue.clone(), tx.clone(), pool.clone(), study.clone());
        handles.push(std::thread::spawn(move || pool.drain(&study, &queue, &tx)));
    }
    drop(tx);
    for row in rx {
        // On disk before the next one: a killed study loses no finished trial.
        let line = serde_json::to_string(&row)?;
        writeln!(journal, "{line}").and_then(|_| journal.flush()).with_context(|| format!("cannot write {}", rows_path.display()))?;
        bar.inc(1);
        rows.push(row);
    }
    for h in handles {
        if h.join().is_err() {
            bail!("a worker thread of the study panicked");
        }
    }
    bar.finish_and_clear();
    rows.sort_by(|x, y| (x.trial, mode_rank(&study, &x.mode)).cmp(&(y.trial, mode_rank(&study, &y.mode))));
    rows.retain(|r| r.trial < study.trials);
    table::write(&out.join("rows.parquet"), &rows)?;
    let summary = summarize(&study, &a.file, &rows, &out);
    std::fs::write(out.join("summary.json"), serde_json::to_string_pretty(&summary)?)?;
    let md = markdown(&summary);
    std::fs::write(out.join("summary.md"), &md)?;
    if let Err(e) = plots(&study, &rows, &out) {
        eprintln!("plots not written: {e:#}");
    }
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        print!("{md}");
        println!("rows: {} (and rows.parquet), summary: {}, plots: {}/success_*.png", rows_path.display(), out.join("summary.json").display(), out.display());
    }
    Ok(())
}

fn mode_rank(study: &Study, mode: &str) -> usize {
    study.modes.iter().position(|m| m == mode).unwrap_or(usize::MAX)
}

fn versions(fmu: &Fmu, path: &Path) -> Result<Versions> {
    let lib = fmu.dir.join("binaries/linux64").join(format!("{}.so", fmu.description.model_identifier));
    Ok(Versions {
        hyq: env!("CARGO_PKG_VERSION").to_string(),
        fmu_guid: fmu.description.guid.clone(),
        fmu_library_crc32: format!("{:08x}", crc32fast::hash(&std::fs::read(&lib).with_context(|| format!("{}: no {}", path.display(), lib.display()))?)),
        // SAFETY: mj_version only returns a constant.
        mujoco: unsafe { mujoco_rs::mujoco_c::mj_version() },
    })
}

fn parse_timeout(s: &str) -> std::result::Result<f64, String> {
    crate::run::number(s, |v| v.is_finite() && v >= 1.0, "a trial's time-out: a finite number of seconds, 1 or more")
}

/// Take the output folder for this study: record it in a fresh folder, or check that the
/// folder holds this same study; with --resume, the rows already there (a last line cut
/// by a kill is dropped, and the file cut back to the whole rows).
fn claim(out: &Path, record: &Record, resume: bool) -> Result<Vec<Row>> {
    let record_path = out.join("study.json");
    let rows_path = out.join("rows.jsonl");
    if record_path.is_file() {
        let text = std::fs::read_to_string(&record_path)?;
        let before: Record = serde_json::from_str(&text).with_context(|| format!("{} is not a study record", record_path.display()))?;
        if before != *record {
            let what = if before.study != record.study {
                "another study (file contents differ)"
            } else if before.versions != record.versions {
                "the same study with another FMU or MuJoCo"
            } else {
                "another study"
            };
            bail!("{} holds {what} ({}); refusing to mix them: use another --out", out.display(), before.file);
        }
    } else if rows_path.exists() {
        bail!("{} has rows but no study.json; refusing to mix: use another --out", out.display());
    }
    let text = std::fs::read_to_string(&rows_path).unwrap_or_default();
    if !text.is_empty() && !resume {
        bail!("{} already holds rows of this study: --resume to go on, or another --out", out.display());
    }
    let mut rows = Vec::new();
    let mut kept = 0;
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    for (n, line) in lines.iter().enumerate() {
        match (line.ends_with('\n'), serde_json::from_str::<Row>(line.trim_end())) {
            (true, Ok(r)) => {
                rows.push(r);
                kept += line.len();
            }
            // Only the last line can be cut by a kill; a bad one before it is damage that
            // dropping would lose the rows after.
            (_, Err(e)) if n + 1 < lines.len() => {
                bail!("{} line {}: not a row ({e}); the rows after it are whole: mend or remove that line", rows_path.display(), n + 1);
            }
            _ => break,
        }
    }
    if kept < text.len() {
        eprintln!("{}: dropping a cut last row ({} bytes)", rows_path.display(), text.len() - kept);
        let f = std::fs::OpenOptions::new().write(true).open(&rows_path)?;
        f.set_len(kept as u64)?;
    }
    // A row written twice (two studies resumed into one folder at once) counts once.
    let mut seen = BTreeSet::new();
    rows.retain(|r| seen.insert((r.trial, r.mode.clone())));
    std::fs::write(&record_path, serde_json::to_string_pretty(record)?)?;
    Ok(rows)
}

/// The worker: trials by request, rows by reply, until stdin closes.
fn serve(study: &Study, fmu_path: &Path) -> Result<()> {
    let fmu = Fmu::load(fmu_path)?;
    let mut runner = trial::Runner::new(&fmu);
    let stdout = std::io::stdout();
    for line in std::io::stdin().lock().lines() {
        let line = line?;
        let mut it = line.splitn(4, ' ');
        let (Some(k), Some(mode)) = (it.next(), it.next()) else { bail!("worker: expected 'TRIAL MODE', got '{line}'") };
        let k: u64 = k.parse().with_context(|| format!("worker: trial '{k}'"))?;
        let row = match (it.next(), it.next()) {
            (None, _) => runner.run(study, k, mode),
            // The row of a run that produced none elsewhere (a lost Dask task).
            (Some("failed"), Some(reason)) => Row::failed(study, k, mode, reason),
            _ => bail!("worker: expected 'TRIAL MODE' or 'TRIAL MODE failed REASON', got '{line}'"),
        };
        let mut out = stdout.lock();
        writeln!(out, "{}", serde_json::to_string(&row)?)?;
        out.flush()?;
    }
    Ok(())
}

/// How the study starts and watches its workers.
#[derive(Clone)]
struct Pool {
    file: PathBuf,
    trials: u64,
    fmu: PathBuf,
    timeout: Duration,
}

struct Worker {
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<String>,
    stderr: Arc<Mutex<VecDeque<String>>>,
}

impl Pool {
    fn spawn(&self) -> Result<Worker> {
        let exe = std::env::current_exe()?;
        let mut cmd = Command::new(exe);
        cmd.arg("--root").arg(hyq_sim::paths::root()).arg("study").arg(&self.file).arg("--worker");
        cmd.arg("--trials").arg(self.trials.to_string()).arg("--fmu").arg(&self.fmu);
        cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped());
        // SAFETY: between fork and exec only async-signal-safe calls (setpgid, prctl,
        // getppid). The worker leads a process group of its own (a time-out kills the
        // group: the worker and anything it started) and gets SIGKILL when the study dies.
        unsafe {
            use std::os::unix::process::CommandExt;
            let parent = libc::getpid();
            cmd.pre_exec(move || {
                libc::setpgid(0, 0);
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                if libc::getppid() != parent {
                    return Err(std::io::Error::other("the study died before its worker started"));
                }
                Ok(())
            });
        }
        let mut child = cmd.spawn().context("cannot start a study worker")?;
        let stdin = child.stdin.take().context("worker stdin")?;
        let stdout = child.stdout.take().context("worker stdout")?;
        let stderr_pipe = child.stderr.take().context("worker stderr")?;
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        // The last lines of the worker's stderr, for the reason of a crash.
        let stderr = Arc::new(Mutex::new(VecDeque::new()));
        let tail = stderr.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr_pipe).lines().map_while(Result::ok) {
                if let Ok(mut t) = tail.lock() {
                    t.push_back(line);
                    if t.len() > 5 {
                        t.pop_front();
                    }
                }
            }
        });
        Ok(Worker { child, stdin, lines, stderr })
    }

    /// Run trials from the queue until it is empty, each row sent to `rows`.
    fn drain(&self, study: &Study, queue: &Mutex<VecDeque<(u64, String)>>, rows: &mpsc::Sender<Row>) {
        let mut worker: Option<Worker> = None;
        loop {
            let Some((k, mode)) = queue.lock().ok().and_then(|mut q| q.pop_front()) else { break };
            let row = self.attempt(study, &mut worker, k, &mode);
            if rows.send(row).is_err() {
                break;
            }
        }
        if let Some(w) = worker {
            drop(w.stdin); // the worker ends at the end of its input
            let mut child = w.child;
            let _ = child.wait();
        }
    }

    fn attempt(&self, study: &Study, slot: &mut Option<Worker>, k: u64, mode: &str) -> Row {
        if slot.is_none() {
            match self.spawn() {
                Ok(w) => *slot = Some(w),
                Err(e) => return Row::failed(study, k, mode, &format!("{e:#}")),
            }
        }
        let Some(w) = slot.as_mut() else { return Row::failed(study, k, mode, "no worker") };
        if let Err(e) = writeln!(w.stdin, "{k} {mode}").and_then(|_| w.stdin.flush()) {
            let why = format!("the worker took no trial: {e}; {}", ended(slot));
            return Row::failed(study, k, mode, &why);
        }
        match w.lines.recv_timeout(self.timeout) {
            Ok(line) => match serde_json::from_str::<Row>(&line) {
                Ok(r) if r.trial == k && r.mode == mode => r,
                Ok(r) => Row::failed(study, k, mode, &format!("the worker answered trial {} {} instead", r.trial, r.mode)),
                Err(e) => Row::failed(study, k, mode, &format!("unreadable row from the worker: {e}")),
            },
            Err(RecvTimeoutError::Timeout) => {
                kill(slot);
                Row::failed(study, k, mode, &format!("timed out after {:.0} s", self.timeout.as_secs_f64()))
            }
            Err(RecvTimeoutError::Disconnected) => {
                let why = ended(slot);
                Row::failed(study, k, mode, &format!("the trial's process died: {why}"))
            }
        }
    }
}

/// Kill the worker's process group and reap it.
fn kill(slot: &mut Option<Worker>) {
    if let Some(mut w) = slot.take() {
        // SAFETY: signals the process group the worker leads (its pid).
        unsafe {
            libc::kill(-(w.child.id() as i32), libc::SIGKILL);
        }
        let _ = w.child.wait();
    }
}

/// The worker ended (or is made to): how, with its last words.
fn ended(slot: &mut Option<Worker>) -> String {
    let Some(mut w) = slot.take() else { return "no worker".into() };
    // Its output closed: it is exiting; give it a moment, then make sure.
    let mut status = None;
    for _ in 0..50 {
        if let Ok(Some(s)) = w.child.try_wait() {
            status = Some(s);
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if status.is_none() {
        // SAFETY: as in `kill`.
        unsafe {
            libc::kill(-(w.child.id() as i32), libc::SIGKILL);
        }
        status = w.child.wait().ok();
    }
    std::thread::sleep(Duration::from_millis(20));
    let tail: Vec<String> = w.stderr.lock().map(|t| t.iter().cloned().collect()).unwrap_or_default();
    let how = status.map_or("unknown status".to_string(), |s| s.to_string());
    if tail.is_empty() {
        how
    } else {
        format!("{how}: {}", tail.join(" | "))
    }
}

pub fn summarize(study: &Study, file: &Path, rows: &[Row], out: &Path) -> Summary {
    fn by_mode<'a>(rows: &'a [Row], m: &'a str) -> impl Iterator<Item = &'a Row> + 'a {
        rows.iter().filter(move |r| r.mode == m)
    }
    let modes: Vec<ModeSummary> = study
        .modes
        .iter()
        .map(|m| {
            let count = |o: Outcome| by_mode(rows, m).filter(|r| r.outcome == o).count();
            let ran: Vec<&Row> = by_mode(rows, m).filter(|r| r.outcome != Outcome::Failed).collect();
            let crossed = count(Outcome::Crossed);
            ModeSummary {
                mode: m.clone(),
                rows: by_mode(rows, m).count(),
                crossed,
                fell: count(Outcome::Fell),
                stalled: count(Outcome::Stalled),
                failed: count(Outcome::Failed),
                success: stats::wilson(crossed as u64, ran.len() as u64),
                speed_mean: ran.iter().map(|r| r.speed_mean).sum::<f64>() / ran.len().max(1) as f64,
            }
        })
        .collect();
    // Paired: trial k in both modes, both ran.
    let outcome: BTreeMap<(u64, &str), &Row> = rows.iter().map(|r| ((r.trial, r.mode.as_str()), r)).collect();
    let mut comparisons = Vec::new();
    for (i, a) in study.modes.iter().enumerate() {
        for b in &study.modes[i + 1..] {
            let (mut x, mut y) = (Vec::new(), Vec::new());
            for k in 0..study.trials {
                if let (Some(ra), Some(rb)) = (outcome.get(&(k, a.as_str())), outcome.get(&(k, b.as_str()))) {
                    if ra.outcome != Outcome::Failed && rb.outcome != Outcome::Failed {
                        x.push(ra.success());
                        y.push(rb.success());
                    }
                }
            }
            comparisons.push(Comparison { first: a.clone(), second: b.clone(), test: stats::mcnemar(&x, &y) });
        }
    }
    let ran: Vec<&Row> = rows.iter().filter(|r| r.outcome != Outcome::Failed).collect();
    // Rows written before a metric existed lack it (NaN): the means skip them.
    let mean = |f: &dyn Fn(&Row) -> f64| {
        let v: Vec<f64> = ran.iter().map(|r| f(r)).filter(|x| x.is_finite()).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (loop_us, physics_us) = (mean(&|r| r.loop_step_us), mean(&|r| r.physics_step_us));
    let known = |f: &dyn Fn(&Row) -> Option<f64>| ran.iter().filter_map(|r| f(r)).filter(|x| x.is_finite()).collect::<Vec<f64>>();
    let slips = known(&|r| r.slip_mean_mm);
    let largest = |v: Vec<f64>| v.into_iter().reduce(f64::max);
    Summary {
        study: study.name.clone(),
        file: file.display().to_string(),
        seed: study.seed,
        trials: study.trials,
        modes,
        comparisons,
        startup_s_mean: mean(&|r| r.startup_s),
        scene_s_mean: mean(&|r| r.scene_s),
        wall_s_mean: mean(&|r| r.wall_s),
        loop_step_us_mean: loop_us,
        physics_step_us_mean: physics_us,
        loop_to_physics: loop_us / physics_us,
        slip_mean_mm: (!slips.is_empty()).then(|| slips.iter().sum::<f64>() / slips.len() as f64),
        slip_max_mm: largest(known(&|r| r.slip_max_mm)),
        heading_drift_deg_max: largest(known(&|r| r.heading_drift_deg)),
        out: out.display().to_string(),
    }
}

/// A p-value to three significant figures.
fn p_value(p: f64) -> String {
    if p >= 0.001 {
        format!("{p:.3}")
    } else {
        format!("{p:.2e}")
    }
}

pub fn markdown(s: &Summary) -> String {
    let mut t = format!("study {} ({}), seed {}, {} trials per mode\n\n", s.study, s.file, s.seed, s.trials);
    t += "| mode | trials | crossed | fell | stalled | failed to run | success (Wilson 95 %) | mean speed (m/s) |\n|---|---|---|---|---|---|---|---|\n";
    for m in &s.modes {
        t += &format!("| {} | {} | {} | {} | {} | {} | {} | {:.3} |\n", m.mode, m.rows, m.crossed, m.fell, m.stalled, m.failed, m.success, m.speed_mean);
    }
    if !s.comparisons.is_empty() {
        t += "\n| pair | paired trials | only first crossed | only second crossed | exact McNemar p |\n|---|---|---|---|---|\n";
        for c in &s.comparisons {
            t += &format!("| {} vs {} | {} | {} | {} | {} |\n", c.first, c.second, c.test.pairs, c.test.only_first, c.test.only_second, p_value(c.test.p_value));
        }
    }
    t += &format!(
        "\nper trial run (wall, mean): {:.3} s set-up (scene {:.3} s, loop set-up {:.3} s), {:.2} s in all; per step {:.1} us, of it MuJoCo's step {:.1} us (loop / MuJoCo {:.2})\n",
        s.startup_s_mean,
        s.scene_s_mean,
        s.startup_s_mean - s.scene_s_mean,
        s.wall_s_mean,
        s.loop_step_us_mean,
        s.physics_step_us_mean,
        s.loop_to_physics
    );
    if let (Some(mean), Some(max)) = (s.slip_mean_mm, s.slip_max_mm) {
        t += &format!(
            "feet in stance: {mean:.1} mm of travel per stance on average, {max:.1} mm at most; the trunk turned {:.1} deg at most\n",
            s.heading_drift_deg_max.unwrap_or(f64::NAN)
        );
    }
    t
}

const COLORS: [RGBColor; 3] = [RGBColor(127, 127, 127), RGBColor(31, 119, 180), RGBColor(214, 39, 40)];

/// One PNG per varying factor: success against the factor in 6 bins, per mode.
fn plots(study: &Study, rows: &[Row], out: &Path) -> Result<()> {
    for factor in study.varying_factors() {
        let series: Vec<(String, Vec<(f64, f64, f64, f64)>)> = study
            .modes
            .iter()
            .map(|m| {
                let pts: Vec<(f64, bool)> = rows
                    .iter()
                    .filter(|r| r.mode == *m && r.outcome != Outcome::Failed)
                    .filter_map(|r| r.factors.get(factor).map(|v| (*v, r.success())))
                    .collect();
                let bins = stats::binned(&pts, 6);
                (m.clone(), bins.iter().map(|b| (b.centre, b.rate.rate, b.rate.low, b.rate.high)).collect())
            })
            .collect();
        let s: Vec<plot::RateSeries> =
            series.iter().enumerate().map(|(i, (name, points))| plot::RateSeries { name, points: points.clone(), color: COLORS[i % COLORS.len()] }).collect();
        let file = out.join(format!("success_{}.png", factor.replace('.', "_")));
        plot::rates(&file, &format!("{}: crossed against {factor} (Wilson 95 %)", study.name), factor, "crossed (%)", &s)?;
    }
    Ok(())
}
