//! The maps the harness sends the FMU on the gap course, read back from the FMU's inputs:
//! checked here against the course's geometry, and written as JSON when
//! `HYQ_MAP_WINDOWS=path` is set, for the Python closed loop's test to compare its own
//! map with (tests/python/test_fmu.py).

mod common;

use hyq_sim::perception::Perception;
use hyq_sim::plant::{scene_path, Plant, PlantState};
use model_description::controller::{real, MAP_CELLS, MAP_COLS};

/// Trunk poses (x, y, yaw) whose windows cover the pallet, the gap and the beam, straight
/// and turned.
const POSES: [[f64; 3]; 4] = [[1.0, 0.0, 0.0], [1.7, 0.05, 0.0], [2.0, -0.03, 0.3], [2.6, 0.0, -0.5]];

#[test]
fn the_gap_course_map_as_sent_to_the_fmu() {
    let fmu = common::load();
    let plant = Plant::load(&scene_path("gap")).unwrap();
    let mut perception = Perception::new(fmu, &plant).unwrap();
    let mut inst = fmu.instantiate("map", false).unwrap();
    inst.setup_experiment(0.0, None).unwrap();
    inst.enter_initialization_mode().unwrap();
    let vrs: Vec<u32> = (real::MAP_ORIGIN..real::MAP_HEIGHT + MAP_CELLS as u32).collect();
    let mut windows = Vec::new();
    for [x, y, yaw] in POSES {
        let mut s: PlantState = plant.state();
        s.position = [x, y, 0.6];
        s.orientation = [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()];
        perception.update(&mut inst, &s).unwrap();
        let mut inputs = vec![0.0; vrs.len()];
        inst.get_real(&vrs, &mut inputs).unwrap();
        assert!((inputs[2] - yaw).abs() < 1e-12, "heading-aligned: map.yaw {}", inputs[2]);
        // The pallet's and the beam's tops and the ground between, all known.
        let heights = &inputs[3..];
        assert!(heights.iter().all(|h| h.is_finite() && (-1e-9..=0.15 + 1e-9).contains(h)), "pose {x}, {y}");
        let top = heights.iter().filter(|h| (*h - 0.15).abs() < 1e-9).count();
        let ground = heights.iter().filter(|h| h.abs() < 1e-9).count();
        assert!(top > MAP_COLS && ground > MAP_COLS, "pose {x}, {y}: {top} cells on top, {ground} on the ground");
        windows.push(serde_json::json!({ "position": s.position, "orientation": s.orientation, "inputs": inputs }));
    }
    if let Some(path) = std::env::var_os("HYQ_MAP_WINDOWS") {
        let json = serde_json::json!({ "scene": "gap", "windows": windows });
        std::fs::write(&path, serde_json::to_string(&json).unwrap()).unwrap();
    }
}
