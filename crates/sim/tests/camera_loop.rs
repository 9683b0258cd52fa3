//! The camera's map in the closed loop with the packaged controller FMU (`hyq package`,
//! which scripts/test.sh runs first): a blind camera leaves the controller its nominal
//! footholds, and a seeded run with noise and drift repeats bit for bit.

use fmi2_import::Fmu;
use hyq_sim::camera::CameraParams;
use hyq_sim::closed_loop::{run_with, Diagnostics, LoopConfig, Trace};
use hyq_sim::perception::{window_pose, CameraSetup, PerceptionMode};
use hyq_sim::plant::{scene_path, Plant, PlantState};
use hyq_robot::legs::LEGS;

fn fmu() -> Fmu {
    let p = hyq_sim::paths::controller_fmu();
    assert!(p.is_file(), "{} is missing: run `hyq package` (scripts/test.sh does)", p.display());
    Fmu::load(&p).expect("the packaged FMU loads")
}

/// Trot over the gap course with the camera's map (and the default correction, the CNN).
fn trot(fmu: &Fmu, setup: CameraSetup, duration: f64, observer: Option<&mut dyn FnMut(&PlantState, &Diagnostics)>) -> Trace {
    let mut plant = Plant::load(&scene_path("gap")).unwrap();
    let mut inst = fmu.instantiate("camera", false).unwrap();
    let mut cfg = LoopConfig { duration, push: None, command: [0.5, 0.0, 0.0], trot: true, stop_at: None, parameters: &[], csv: None, observer };
    run_with(fmu, &mut inst, &mut plant, &mut cfg, &PerceptionMode::Camera(setup)).unwrap()
}

#[test]
fn a_camera_that_sees_nothing_leaves_the_nominal_footholds() {
    let fmu = fmu();
    let mut sky = CameraSetup::nominal(1.0, 1.0, 3);
    sky.camera = CameraParams { pitch: -60f64.to_radians(), ..CameraParams::default() };
    // Nothing but the camera: the ground assumed at the start is no return of it.
    sky.assume_start = false;
    let names: Vec<String> = LEGS.iter().flat_map(|l| ["x", "y"].map(|a| format!("leg.{l}.correction.{a}"))).collect();
    let mut steps = 0;
    let mut check = |s: &PlantState, d: &Diagnostics| {
        steps += 1;
        for n in &names {
            assert_eq!(d.get(n), Some(0.0), "{n} at step {steps}");
        }
        if steps % 100 == 1 {
            // Every cell of the window the FMU has is unknown (sampled at cell centres,
            // the window placed as when it was sent: at most 20 ms ago).
            let (origin, yaw) = window_pose(s);
            let rot = nalgebra::Rotation2::new(yaw);
            for r in (0..d.map.rows()).step_by(3) {
                for c in (0..d.map.cols()).step_by(3) {
                    let p = origin + rot * nalgebra::Vector2::new(r as f64, c as f64) * 0.02;
                    assert_eq!(d.map.height_at(p.x, p.y), None, "cell ({r}, {c}) at step {steps}");
                }
            }
        }
    };
    let trace = trot(&fmu, sky, 3.0, Some(&mut check));
    assert!(trace.failure.is_none(), "{:?}", trace.failure);
    assert_eq!(steps, 3000);
    let q = trace.map_quality(0.0).expect("the camera's map is judged");
    assert_eq!(q.unknown_share, 1.0);
    assert!(q.cells > 0 && q.rmse_m.is_nan());
}

#[test]
fn a_seeded_camera_run_repeats_bit_for_bit() {
    let fmu = fmu();
    let run = || trot(&fmu, CameraSetup::nominal(1.0, 1.0, 9), 2.5, None);
    let (a, b) = (run(), run());
    assert!(a.failure.is_none(), "{:?}", a.failure);
    let bits = |t: &Trace| t.samples.iter().flat_map(|s| s.position.into_iter().chain(s.feet.into_iter().flatten())).map(f64::to_bits).collect::<Vec<_>>();
    assert!(bits(&a) == bits(&b), "the same seed ran another trial");
    let (qa, qb) = (a.map_quality(0.0).unwrap(), b.map_quality(0.0).unwrap());
    assert_eq!((qa.rmse_m.to_bits(), qa.unknown_share.to_bits(), qa.cells), (qb.rmse_m.to_bits(), qb.unknown_share.to_bits(), qb.cells));
    assert!(qa.unknown_share < 1.0 && qa.rmse_m.is_finite());
}

#[test]
fn the_camera_map_gives_the_controller_its_safety_margin_unless_a_parameter_says_otherwise() {
    let fmu = fmu();
    let vr = fmu.description.vr("correction.safety_margin", fmi2_import::ScalarType::Real).unwrap();
    let set = [("correction.safety_margin".to_string(), 0.05)];
    let cases: [(PerceptionMode, &[(String, f64)], f64); 3] = [
        (PerceptionMode::Camera(CameraSetup::nominal(1.0, 1.0, 3)), &[], hyq_sim::perception::CAMERA_SAFETY_MARGIN),
        (PerceptionMode::Camera(CameraSetup::nominal(1.0, 1.0, 3)), &set, 0.05),
        (PerceptionMode::Exact, &[], model_description::controller::SAFETY_MARGIN_START),
    ];
    for (perception, parameters, want) in cases {
        let mut plant = Plant::load(&scene_path("gap")).unwrap();
        let mut inst = fmu.instantiate("margin", false).unwrap();
        let mut cfg = LoopConfig { duration: 0.05, push: None, command: [0.5, 0.0, 0.0], trot: true, stop_at: None, parameters, csv: None, observer: None };
        let trace = run_with(&fmu, &mut inst, &mut plant, &mut cfg, &perception).unwrap();
        assert!(trace.failure.is_none(), "{:?}", trace.failure);
        let mut v = [0.0];
        inst.get_real(&[vr], &mut v).unwrap();
        assert_eq!(v[0], want, "{perception:?}");
    }
    assert_ne!(hyq_sim::perception::CAMERA_SAFETY_MARGIN, model_description::controller::SAFETY_MARGIN_START);
}
