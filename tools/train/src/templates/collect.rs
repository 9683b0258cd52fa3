//! `hyq templates collect`: templates seen by HyQ while it trots over seeded random
//! courses in MuJoCo. Every 40 ms, for every swinging leg, the template around the
//! FMU's nominal foothold is cut from the same terrain the FMU's map comes from.

use super::dataset::TemplateSet;
use super::generate::Terrain;
use crate::output::{progress_bar, writable};
use hyq_sim::closed_loop::{self, Diagnostics, LoopConfig};
use hyq_sim::course;
use fmi2_import::Fmu;
use hyq_sim::plant::{Plant, PlantState};
use anyhow::{bail, Context, Result};
use clap::Args;
use hyq_foothold::{Leg, Template};
use hyq_robot::legs::LEGS;
use rayon::prelude::*;
use std::collections::BTreeMap;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Args, Debug, Clone)]
pub struct CollectArgs {
    #[command(flatten)]
    pub collection: Collection,
    /// Output template set (safetensors).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value = hyq_sim::paths::CONTROLLER_FMU)]
    pub fmu: PathBuf,
}

/// What decides the templates a collection gathers (the output and the FMU's path only say
/// where). The set records it (metadata `collection`) and so does a dataset's recipe, so a
/// missing file can be collected again.
#[derive(Args, Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Collection {
    /// Templates to collect (runs continue until there are at least this many; 1 to 10 million).
    #[arg(long, value_parser = crate::args::templates::<usize>)]
    pub count: usize,
    /// Seed: course k of this collection is random course seed * 1000 + k (printed).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulated time per course, s (more than 0, at most 3600).
    #[arg(long, default_value_t = DEFAULT_DURATION, value_parser = crate::args::duration)]
    pub duration: f64,
    /// Forward velocity, m/s (finite).
    #[arg(long, allow_negative_numbers = true, default_value_t = DEFAULT_VX, value_parser = crate::args::finite)]
    pub vx: f64,
    /// Foothold correction while collecting (0 off, 1 CNN, 2 heuristics): corrected
    /// runs get further over the obstacles.
    #[arg(long, allow_negative_numbers = true, default_value_t = DEFAULT_CORRECTION, value_parser = clap::value_parser!(i32).range(0..=2))]
    pub correction: i32,
    /// Sampling interval during a swing, s (above 0).
    #[arg(long, allow_negative_numbers = true, default_value_t = DEFAULT_EVERY, value_parser = crate::args::positive)]
    pub every: f64,
}

const DEFAULT_DURATION: f64 = 25.0;
const DEFAULT_VX: f64 = 0.5;
const DEFAULT_CORRECTION: i32 = 2;
const DEFAULT_EVERY: f64 = 0.04;

impl Collection {
    /// `count` templates of `seed`, the other options at their defaults.
    pub fn new(count: usize, seed: u64) -> Collection {
        Collection { count, seed, duration: DEFAULT_DURATION, vx: DEFAULT_VX, correction: DEFAULT_CORRECTION, every: DEFAULT_EVERY }
    }

    /// The command that makes this collection into `out`.
    pub fn command(&self, out: &Path) -> String {
        let d = Collection::new(self.count, self.seed);
        let mut c = format!("hyq templates collect --count {} --seed {}", self.count, self.seed);
        for (name, v, default) in [("duration", self.duration, d.duration), ("vx", self.vx, d.vx), ("every", self.every, d.every)] {
            if v != default {
                c += &format!(" --{name} {v}");
            }
        }
        if self.correction != d.correction {
            c += &format!(" --correction {}", self.correction);
        }
        c + &format!(" --out {}", out.display())
    }
}

/// One course: every template seen, with its terrain kind.
fn collect_course(a: &Collection, fmu: &Fmu, course_seed: u64, dir: &std::path::Path) -> Result<Vec<(Template, u8)>> {
    let course = course::random(course_seed);
    let scene = course.write(dir, &format!("course{course_seed}"))?;
    let mut plant = Plant::load(&scene)?;
    let foot_radius = crate::heuristic::kinematics()?.foot_radius;
    // A leg swings while its phase is past the duty factor (the FMU's, as described).
    let duty_factor: f64 = fmu.description.variable("gait.duty_factor")?.start.as_deref().unwrap_or("0.6").parse()?;
    let mut inst = fmu.instantiate(&format!("collect-{course_seed}"), false)?;
    let mut found: Vec<(Template, u8)> = Vec::new();
    let mut next = 0.0;
    let mut fallen = false;
    let mut observe = |s: &PlantState, d: &Diagnostics| {
        // After a fall the gait goes on, but what it sees is no longer a trot's view.
        let (roll, pitch) = hyq_sim::plant::roll_pitch(&s.orientation);
        fallen |= s.position[2] < 0.3 || roll.abs() > 0.8 || pitch.abs() > 0.8;
        if fallen || s.time < next {
            return;
        }
        next = s.time + a.every;
        let yaw = hyq_sim::plant::heading(&s.orientation);
        for (l, name) in LEGS.iter().enumerate() {
            let phase = d.get(&format!("leg.{name}.phase")).unwrap_or(0.0);
            let (Some(x), Some(y), Some(z)) = (
                d.get(&format!("leg.{name}.foothold.nominal.x")),
                d.get(&format!("leg.{name}.foothold.nominal.y")),
                d.get(&format!("leg.{name}.foothold.nominal.z")),
            ) else {
                continue;
            };
            if phase < duty_factor {
                continue;
            }
            let Some(leg) = Leg::from_index(l) else { continue };
            // In swing the nominal foothold's z is the lift-off foot centre; the template
            // comes from the very map the FMU was sent.
            let t = Template::extract(&d.map, leg, [x, y], yaw, z - foot_radius);
            let kind = Terrain::from_name(course.kind_at(x)).unwrap_or(Terrain::Flat);
            found.push((t, kind.id()));
        }
    };
    let mut cfg = LoopConfig {
        duration: a.duration,
        push: None,
        command: [a.vx, 0.0, 0.0],
        trot: true,
        stop_at: None,
        parameters: &[("correction.mode".to_string(), a.correction as f64)],
        csv: None,
        observer: Some(&mut observe),
    };
    // A run that falls still gave the templates it saw until then.
    closed_loop::run(fmu, &mut inst, &mut plant, &mut cfg)?;
    drop(cfg);
    Ok(found)
}

/// `hyq templates collect` (progress on stderr: a dataset build may run it inside a `--json` command).
pub fn collect_cmd(args: &CollectArgs) -> Result<TemplateSet> {
    let a = &args.collection;
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    // Refused before the simulation: a folder, or a place it cannot write.
    writable(&args.out)?;
    let fmu = Fmu::load(&args.fmu).with_context(|| format!("collecting needs the packaged FMU {} (`hyq package`)", args.fmu.display()))?;
    let dir = tempfile::tempdir()?;
    eprintln!("collecting {} templates in simulation, seed {} (courses {}000..)", a.count, a.seed, a.seed);
    let bar = progress_bar(a.count as u64, "collecting");
    let mut all: Vec<(Template, u8)> = Vec::new();
    let mut k = 0u64;
    while all.len() < a.count {
        // Two courses at a time, one per core.
        let batch: Vec<u64> = (k..k + 2).map(|i| a.seed * 1000 + i).collect();
        k += 2;
        let results: Vec<Result<Vec<(Template, u8)>>> = batch.par_iter().map(|&s| collect_course(a, &fmu, s, dir.path())).collect();
        for (r, s) in results.into_iter().zip(&batch) {
            // A course that cannot run is skipped, not the end of the collection.
            match r {
                Ok(found) => all.extend(found),
                Err(e) => eprintln!("course {s} skipped: {e:#}"),
            }
        }
        bar.set_position(all.len().min(a.count) as u64);
        if bar.is_hidden() {
            // No terminal for the bar (a pipe, a log): a line per pair of courses instead.
            eprintln!("  {} of {} templates after {k} courses", all.len().min(a.count), a.count);
        }
        if k > 2000 {
            bail!("collected only {} templates in {k} courses", all.len());
        }
    }
    bar.finish_and_clear();
    all.truncate(a.count);
    let (templates, terrain): (Vec<Template>, Vec<u8>) = all.into_iter().unzip();
    let metadata = BTreeMap::from([
        ("seed".to_string(), a.seed.to_string()),
        ("courses".to_string(), k.to_string()),
        ("collection".to_string(), serde_json::to_string(a)?),
        ("terrain_names".to_string(), Terrain::ALL.map(Terrain::name).join(",")),
        ("source".to_string(), format!("hyq templates collect (MuJoCo trot at {} m/s, correction mode {})", a.vx, a.correction)),
    ]);
    let set = TemplateSet::new(templates, Some(terrain), metadata);
    set.write(&args.out)?;
    eprintln!("wrote {} templates from {k} courses to {}", set.len(), args.out.display());
    Ok(set)
}
