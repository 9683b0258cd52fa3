//! HyQ trots under the FMU: blind (correction off) it tracks the velocity and yaw-rate
//! commands on flat ground, lifts every foot when trotting in place, climbs the 15 cm
//! pallet (and crosses it with correction), starts from and stops back to standing; with foothold corrections (the CNN's,
//! the heuristics') it crosses the paper's gap course from perturbed starts, level where
//! the blind controller tilts.

mod common;

use clap::Parser;
use hyq::run::{run_one, RunArgs, RunSummary};
use hyq_sim::closed_loop::{self, LoopConfig, Observer, Trace};
use hyq_sim::plant::{heading, scene_path, Plant};
use rayon::prelude::*;

/// Correction off.
fn blind() -> [(String, f64); 1] {
    [("correction.mode".to_string(), 0.0)]
}

fn trot(scene: &str, command: [f64; 3], duration: f64) -> (Trace, Option<f64>) {
    trot_with(scene, command, duration, None, &blind(), None)
}

/// `observer` sees every step's plant state.
fn trot_with<'a>(scene: &str, command: [f64; 3], duration: f64, stop_at: Option<f64>, parameters: &'a [(String, f64)], observer: Option<Observer<'a>>) -> (Trace, Option<f64>) {
    let fmu = common::load();
    let mut plant = Plant::load(&scene_path(scene)).unwrap();
    let mut inst = fmu.instantiate("trot", false).unwrap();
    let mut cfg = LoopConfig { duration, push: None, command, trot: true, stop_at, parameters, csv: None, observer };
    let trace = closed_loop::run(fmu, &mut inst, &mut plant, &mut cfg).unwrap();
    assert!(trace.failure.is_none(), "{:?}", trace.failure);
    (trace, plant.obstacle_end_x())
}

fn mean_forward_speed(t: &Trace, from: f64) -> f64 {
    let s: Vec<_> = t.samples.iter().filter(|s| s.time >= from).collect();
    s.iter().map(|s| s.velocity_h[0]).sum::<f64>() / s.len() as f64
}

#[test]
fn trots_at_half_a_metre_per_second_level_and_at_height() {
    let (t, _) = trot("flat", [0.5, 0.0, 0.0], 8.0);
    assert!(!hyq::run::fallen(&t));
    let v = mean_forward_speed(&t, 2.0);
    assert!((v - 0.5).abs() < 0.025, "mean speed {v}");
    for s in t.samples.iter().filter(|s| s.time >= 2.0) {
        assert!((s.trunk_height - t.trunk_height_target).abs() < 0.02, "t {:.2}: {}", s.time, s.trunk_height);
        assert!(s.roll.abs().to_degrees() < 3.0 && s.pitch.abs().to_degrees() < 3.0, "t {:.2}", s.time);
    }
    // Heading held: no lateral drift.
    let last = t.samples.last().unwrap();
    assert!(last.position[1].abs() < 0.1, "lateral drift {}", last.position[1]);
}

#[test]
fn turns_at_the_commanded_yaw_rate() {
    const YAW_RATE: f64 = 0.5;
    let parameters = blind();
    let mut yaw: Vec<(f64, f64)> = Vec::new();
    let mut record = |s: &hyq_sim::plant::PlantState, _: &closed_loop::Diagnostics| yaw.push((s.time, heading(&s.orientation)));
    let (t, _) = trot_with("flat", [0.3, 0.0, YAW_RATE], 6.0, None, &parameters, Some(&mut record));
    assert!(!hyq::run::fallen(&t));
    // Unwrapped heading, then its mean rate over whole gait periods after the start.
    let mut turned = vec![(yaw[0].0, yaw[0].1)];
    for w in yaw.windows(2) {
        let step = (w[1].1 - w[0].1 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        turned.push((w[1].0, turned.last().unwrap().1 + step));
    }
    let at = |time: f64| turned.iter().find(|(t, _)| *t >= time).unwrap().1;
    let rate = (at(5.6) - at(2.0)) / 3.6;
    // Measured: 0.4998 rad/s.
    assert!((rate - YAW_RATE).abs() < 0.1 * YAW_RATE, "yaw rate {rate} rad/s, commanded {YAW_RATE}");
    // And while turning it keeps the commanded forward speed in its own frame.
    let v = mean_forward_speed(&t, 2.0);
    assert!((v - 0.3).abs() < 0.03, "forward speed {v}");
}

#[test]
fn climbs_the_pallet_blind_and_crosses_it_with_correction() {
    // Blind, the trot climbs the 15 cm pallet (its reflexes find the top); stepping off its
    // far edge blind, a front foot that lands on the edge rolls off it, and the trunk
    // falls in about half the seeded runs (RESULTS, "The trot, blind": 11 of 20), this
    // unperturbed start among them. With the CNN's correction it crosses.
    let (blind, end) = trot("step", [0.5, 0.0, 0.0], 3.4);
    assert!(!hyq::run::fallen(&blind));
    let top = 0.15 + 0.5;
    assert!(blind.samples.last().unwrap().position[2] > top, "blind: the trunk is not up on the pallet");
    let end = end.expect("the step scene has an obstacle");
    let (corrected, _) = trot_with("step", [0.5, 0.0, 0.0], 9.0, None, &[("correction.mode".to_string(), 1.0)], None);
    assert!(!hyq::run::fallen(&corrected));
    assert!(corrected.samples.last().unwrap().position[0] > end, "corrected: did not pass x = {end}");
}

#[test]
fn trots_in_place_lifting_every_foot_without_drift() {
    let (t, _) = trot("flat", [0.0, 0.0, 0.0], 6.0);
    assert!(!hyq::run::fallen(&t));
    let v = mean_forward_speed(&t, 2.0);
    assert!(v.abs() < 0.05, "drift {v}");
    // Every gait period (0.6 s) after the start, each foot rises most of the 0.15 m step
    // height above the ground it stands on: a trot, not a shuffle (measured: 0.18 m).
    for period in 0..6 {
        let from = 2.0 + 0.6 * period as f64;
        let window: Vec<_> = t.samples.iter().filter(|s| s.time >= from && s.time < from + 0.6).collect();
        for foot in 0..4 {
            let (low, high) = window.iter().map(|s| s.feet[foot][2]).fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), z| (l.min(z), h.max(z)));
            assert!(high - low > 0.1, "from t = {from:.1}: foot {foot} rose only {:.3} m", high - low);
        }
    }
}

#[test]
fn starts_from_standing_and_stops_back_to_standing() {
    let (t, _) = trot_with("flat", [0.5, 0.0, 0.0], 8.0, Some(4.0), &blind(), None);
    assert!(!hyq::run::fallen(&t));
    // Two seconds after the stop command every foot is down and the trunk still.
    let late: Vec<_> = t.samples.iter().filter(|s| s.time >= 6.5).collect();
    for s in &late {
        assert!(s.velocity_h[0].abs() < 0.05, "t {:.2}: still moving at {}", s.time, s.velocity_h[0]);
        for f in &s.feet {
            assert!(f[2] < 0.03, "t {:.2}: a foot is in the air ({})", s.time, f[2]);
        }
    }
}

/// `hyq run --scene gap --set correction.mode=M` for each (M, seed), as the command line
/// runs them (seed k perturbs the start: x, y within 2 cm, yaw within 3 deg), in parallel.
fn gap_runs(jobs: &[(u32, u64)]) -> Vec<RunSummary> {
    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        run: RunArgs,
    }
    // Any --seeds above 1 makes each seed perturb its start.
    let args = |mode: u32| {
        let mode = format!("correction.mode={mode}");
        // The exact map: what this test's thresholds were measured with (the camera's runs
        // are in RESULTS, with their tilts).
        Cli::parse_from(["hyq", "--scene", "gap", "--vx", "0.5", "--duration", "9", "--seeds", "2", "--set", &mode, "--perception", "exact"]).run
    };
    let fmu = common::load();
    jobs.par_iter().map(|&(mode, seed)| run_one(&args(mode), fmu, seed, None).unwrap()).collect()
}

#[test]
fn corrections_cross_the_gap_course_level_where_blind_trotting_tilts() {
    // Measured over seeds 0..16 (9 s at 0.5 m/s): with the CNN and with the heuristics every
    // run crossed with roll at most 2.6 deg; blind, every run rolled past 14 deg (5 of 16
    // fell). The heuristics, slower to run, on fewer seeds.
    const ROLL_DEG: f64 = 5.0;
    let jobs: Vec<(u32, u64)> = (0..6).flat_map(|s| [(1, s), (0, s)]).chain((0..2).map(|s| (2, s))).collect();
    let runs = gap_runs(&jobs);
    for (&(mode, seed), r) in jobs.iter().zip(&runs) {
        assert!(r.failure.is_none(), "mode {mode}, seed {seed}: {:?}", r.failure);
        if mode == 0 {
            assert!(r.roll_max_deg > ROLL_DEG, "seed {seed}: blind, roll stayed at {:.2} deg", r.roll_max_deg);
        } else {
            assert!(!r.fell && r.crossed == Some(true), "mode {mode}, seed {seed}: did not cross: {r:?}");
            assert!(r.roll_max_deg < ROLL_DEG, "mode {mode}, seed {seed}: roll {:.2} deg", r.roll_max_deg);
        }
    }
}
