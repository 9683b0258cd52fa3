//! HyQ stands: dropped from 0.65 m onto flat ground it settles and holds its trunk
//! height target within 1 cm and |roll|, |pitch| < 1 deg for 10 s, and survives a
//! 0.1 s, 300 N lateral push.

mod common;

use hyq_sim::closed_loop::{self, LoopConfig, Push, Trace};
use hyq_sim::plant::{scene_path, Plant};

fn stand(push: Option<Push>, duration: f64) -> Trace {
    let fmu = common::load();
    let mut plant = Plant::load(&scene_path("flat")).unwrap();
    let mut inst = fmu.instantiate("stand", false).unwrap();
    let mut cfg = LoopConfig { duration, push, command: [0.0; 3], trot: false, stop_at: None, parameters: &[], csv: None, observer: None };
    let trace = closed_loop::run(fmu, &mut inst, &mut plant, &mut cfg).unwrap();
    assert!(trace.failure.is_none(), "{:?}", trace.failure);
    trace
}

#[test]
fn settles_and_holds_height_and_attitude_for_10_s() {
    // 1 s to settle after the drop, then 10 s of standing.
    let trace = stand(None, 11.0);
    let target = trace.trunk_height_target;
    assert!((0.58..=0.60).contains(&target), "target {target}");
    for s in trace.samples.iter().filter(|s| s.time >= 1.0) {
        assert!((s.trunk_height - target).abs() < 0.01, "t {:.3}: height {} vs {target}", s.time, s.trunk_height);
        assert!(s.roll.abs().to_degrees() < 1.0 && s.pitch.abs().to_degrees() < 1.0, "t {:.3}: roll {} pitch {}", s.time, s.roll, s.pitch);
    }
}

#[test]
fn survives_a_300_n_lateral_push() {
    let trace = stand(Some(Push { start: 2.0, force: [0.0, 300.0, 0.0], duration: 0.1 }), 6.0);
    assert!(!hyq::run::fallen(&trace));
    let end = trace.samples.last().unwrap();
    assert!((end.trunk_height - trace.trunk_height_target).abs() < 0.02, "{}", end.trunk_height);
}
