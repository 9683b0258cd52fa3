//! HyQ trots under the FMU: blind (correction off) it tracks the velocity command on
//! flat ground, crosses the 15 cm pallet, starts from and stops back to standing; with
//! the CNN's foothold corrections it crosses the paper's gap course.

mod common;

use hyq_sim::closed_loop::{self, LoopConfig, Trace};
use hyq_sim::plant::{scene_path, Plant};

fn trot(scene: &str, command: [f64; 3], duration: f64) -> (Trace, Option<f64>) {
    trot_then_stop(scene, command, duration, None)
}

fn trot_then_stop(scene: &str, command: [f64; 3], duration: f64, stop_at: Option<f64>) -> (Trace, Option<f64>) {
    trot_with(scene, command, duration, stop_at, 0.0)
}

/// `correction`: the FMU's correction.mode (0 blind).
fn trot_with(scene: &str, command: [f64; 3], duration: f64, stop_at: Option<f64>, correction: f64) -> (Trace, Option<f64>) {
    let fmu = common::load();
    let mut plant = Plant::load(&scene_path(scene)).unwrap();
    let mut inst = fmu.instantiate("trot", false).unwrap();
    let parameters = [("correction.mode".to_string(), correction)];
    let mut cfg = LoopConfig { duration, push: None, command, trot: true, stop_at, parameters: &parameters, csv: None, observer: None };
    let trace = closed_loop::run(&fmu, &mut inst, &mut plant, &mut cfg).unwrap();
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
    let (t, _) = trot("flat", [0.3, 0.0, 0.5], 6.0);
    assert!(!hyq::run::fallen(&t));
    let a = t.samples.iter().find(|s| s.time >= 2.0).unwrap();
    let b = t.samples.last().unwrap();
    // A robot turning left while walking forward curves its path to +y.
    assert!(b.position[1] > a.position[1] + 0.2, "no left turn: y {} -> {}", a.position[1], b.position[1]);
}

#[test]
fn crosses_the_pallet_blind() {
    let (t, end) = trot("step", [0.5, 0.0, 0.0], 9.0);
    assert!(!hyq::run::fallen(&t));
    let end = end.expect("the step scene has an obstacle");
    assert!(t.samples.last().unwrap().position[0] > end, "did not pass x = {end}");
}

#[test]
fn trots_in_place_without_drift() {
    let (t, _) = trot("flat", [0.0, 0.0, 0.0], 6.0);
    assert!(!hyq::run::fallen(&t));
    let v = mean_forward_speed(&t, 2.0);
    assert!(v.abs() < 0.05, "drift {v}");
}

#[test]
fn starts_from_standing_and_stops_back_to_standing() {
    let (t, _) = trot_then_stop("flat", [0.5, 0.0, 0.0], 8.0, Some(4.0));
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

#[test]
fn crosses_the_gap_course_with_cnn_corrections() {
    let (t, end) = trot_with("gap", [0.5, 0.0, 0.0], 9.0, None, 1.0);
    assert!(!hyq::run::fallen(&t));
    assert!(t.samples.last().unwrap().position[0] > end.unwrap(), "did not pass the beam");
    // Corrected footholds keep the trunk level over the course.
    let tilt = t.samples.iter().map(|s| s.pitch.abs().max(s.roll.abs())).fold(0.0, f64::max);
    assert!(tilt.to_degrees() < 10.0, "tilt {} deg", tilt.to_degrees());
}
