//! The plant FMU (`hyq_plant.fmu`) through a real importer: its outputs against the
//! built-in plant, the FMI checks the controller passes (GUID, NaN inputs, step sizes and
//! communication points, state machine), FMU states replaying bit for bit (copied and
//! serialized), several instances at once, bad scenes and a diverging trial.

mod common;

use fmi2::types::Fmi2Status;
use fmi2_import::{FmiError, Instance};
use hyq_sim::plant::{scene_path, Plant};
use model_description::plant::{boolean, integer, real, string, MAP_VALUES, STATE_VALUES};

const DT: f64 = 0.001;

fn ready(scene: &str) -> Instance<'static> {
    let mut i = common::load_plant().instantiate("plant", false).unwrap();
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.set_string(&[string::SCENE], &[scene]).unwrap();
    i.exit_initialization_mode().unwrap();
    i
}

fn reals(i: &Instance) -> Vec<f64> {
    let vrs: Vec<u32> = (0..real::COUNT).collect();
    let mut v = vec![0.0; vrs.len()];
    i.get_real(&vrs, &mut v).unwrap();
    v
}

fn booleans(i: &Instance) -> Vec<bool> {
    let vrs: Vec<u32> = (0..boolean::COUNT).collect();
    let mut v = vec![false; vrs.len()];
    i.get_boolean(&vrs, &mut v).unwrap();
    v
}

/// Bitwise equality, NaN included (the map's unknown cells, the fall time).
fn same(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[track_caller]
fn refused<T>(r: Result<T, FmiError>, i: &Instance, needle: &str) {
    let Err(e) = r else { panic!("accepted; expected a refusal saying '{needle}'") };
    assert_eq!(e.status, Fmi2Status::Error, "{e}");
    let m = i.messages();
    let last = m.iter().rev().find(|m| m.status >= Fmi2Status::Error as i32).expect("an error was logged");
    assert_eq!(last.category, "logStatusError");
    assert!(last.message.contains(needle), "logged '{}', expected '{needle}'", last.message);
}

/// A PD on the joints towards the pose they have: HyQ sags but keeps its feet down, so
/// contacts come and go and the map, the state and the diagnostics all move.
fn hold(i: &mut Instance, t: f64) {
    let v = reals(i);
    let tau: Vec<f64> = (0..12).map(|j| -200.0 * (v[13 + j] - hyq_robot::legs::stand_angle(j)) - 8.0 * v[25 + j]).collect();
    let push = if (0.2..0.3).contains(&t) { [0.0, 150.0, 0.0] } else { [0.0; 3] };
    i.set_real(&(real::TORQUE..real::TORQUE + 12).collect::<Vec<_>>(), &tau).unwrap();
    i.set_real(&[real::PUSH, real::PUSH + 1, real::PUSH + 2], &push).unwrap();
}

/// `n` steps from step `k0`, the outputs after each (Reals, Booleans, the packed map).
fn run(i: &mut Instance, k0: usize, n: usize) -> Vec<(Vec<f64>, Vec<bool>, String)> {
    (k0..k0 + n)
        .map(|k| {
            let t = k as f64 * DT;
            hold(i, t);
            i.do_step(t, DT).unwrap();
            (reals(i), booleans(i), i.get_string(&[string::MAP_PACKED]).unwrap().remove(0))
        })
        .collect()
}

#[test]
fn the_outputs_are_the_built_in_plant_stepped_with_the_same_torques() {
    let mut i = ready("gap");
    let mut plant = Plant::load(&scene_path("gap")).unwrap();
    for k in 0..300 {
        hold(&mut i, k as f64 * DT);
        let v = reals(&i);
        let s = plant.state();
        assert!(same(&v[..STATE_VALUES], &hyq_sim::closed_loop::state_vector(&s)), "state at step {k}");
        assert_eq!(&booleans(&i)[..4], &s.contact, "contacts at step {k}");
        let tau: [f64; 12] = std::array::from_fn(|j| v[real::TORQUE as usize + j]);
        plant.set_torques(&tau);
        plant.set_push(std::array::from_fn(|a| v[real::PUSH as usize + a]));
        plant.step().unwrap();
        i.do_step(k as f64 * DT, DT).unwrap();
    }
    // The map is the exact terrain's window ahead of the trunk: the pallet (15 cm) is in it.
    let v = reals(&i);
    let map = &v[real::MAP as usize + 3..real::MAP as usize + MAP_VALUES];
    assert!(map.iter().all(|h| h.is_finite()), "the exact terrain is known everywhere near the start");
    assert!(map.iter().any(|&h| (h - 0.15).abs() < 1e-9) && map.iter().any(|&h| h.abs() < 1e-9));
    assert!(v[real::TRUNK_HEIGHT as usize] > 0.3 && v[real::FALL_TIME as usize].is_nan());
}

/// `map.packed` decodes to the Real map outputs, bit for bit, at every step: with the exact
/// terrain's window (re-placed as the trunk moves) and with the camera's map.
#[test]
fn the_packed_map_is_the_real_map_outputs() {
    let mut codec = model_description::packed::Codec::default();
    let mut decoded = vec![0.0; MAP_VALUES];
    for perception in [0, 1] {
        let mut i = common::load_plant().instantiate("plant", false).unwrap();
        i.setup_experiment(0.0, None).unwrap();
        i.enter_initialization_mode().unwrap();
        i.set_integer(&[integer::PERCEPTION_MODE], &[perception]).unwrap();
        i.exit_initialization_mode().unwrap();
        let mut origins = Vec::new();
        for k in 0..400 {
            let v = reals(&i);
            let text = i.get_string(&[string::MAP_PACKED]).unwrap().remove(0);
            model_description::packed::check(&text).unwrap();
            codec.decode(&text, &mut decoded).unwrap();
            let map = &v[real::MAP as usize..real::MAP as usize + MAP_VALUES];
            assert!(same(&decoded, map), "perception {perception}, step {k}: map.packed is not the map");
            if !origins.contains(&[map[0], map[1]]) {
                origins.push([map[0], map[1]]);
            }
            hold(&mut i, k as f64 * DT);
            i.do_step(k as f64 * DT, DT).unwrap();
        }
        assert!(origins.len() > 1, "perception {perception}: the window never moved");
    }
}

#[test]
fn a_copied_or_serialized_state_replays_bit_for_bit() {
    let mut i = ready("gap");
    run(&mut i, 0, 150);
    let state = i.get_state().unwrap();
    let bytes = i.serialize_state(&state).unwrap();
    let reference = run(&mut i, 150, 200);
    i.set_state(&state).unwrap();
    let again = run(&mut i, 150, 200);
    // Into another instance that never stepped.
    let mut other = ready("gap");
    let restored = other.deserialize_state(&bytes).unwrap();
    other.set_state(&restored).unwrap();
    let moved = run(&mut other, 150, 200);
    for k in 0..reference.len() {
        assert!(same(&reference[k].0, &again[k].0) && reference[k].1 == again[k].1 && reference[k].2 == again[k].2, "copied state, step {k}");
        assert!(same(&reference[k].0, &moved[k].0) && reference[k].1 == moved[k].1 && reference[k].2 == moved[k].2, "serialized state, step {k}");
    }
}

#[test]
fn instances_are_independent_and_run_in_threads() {
    let lone = run(&mut ready("gap"), 0, 200);
    let runs: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..3).map(|_| s.spawn(|| run(&mut ready("gap"), 0, 200))).collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for r in runs {
        assert!(r.iter().zip(&lone).all(|(a, b)| same(&a.0, &b.0) && a.1 == b.1));
    }
}

#[test]
fn nan_torques_are_refused_with_the_variables_name() {
    let mut i = ready("flat");
    refused(i.set_real(&[real::TORQUE + 4], &[f64::NAN]), &i, "joint.RF_HFE.torque must be finite");
}

#[test]
fn a_step_off_the_fmu_time_or_off_the_physics_step_is_refused() {
    let mut i = ready("flat");
    i.do_step(0.0, DT).unwrap();
    let before = reals(&i);
    refused(i.do_step(0.5, DT), &i, "communication point 0.5 differs from the FMU time 0.001");
    assert!(same(&reals(&i), &before), "a refused step changed the outputs");
    i.do_step(DT, 4.0 * DT).unwrap();
    refused(i.do_step(5.0 * DT, 1.5 * DT), &i, "not a whole number of the plant's 0.001 s physics steps");
    refused(i.do_step(5.0 * DT, DT * (1.0 + 1e-7)), &i, "not a whole number");
    // Refused, not failed: the instance steps on.
    i.do_step(5.0 * DT, DT).unwrap();
}

#[test]
fn a_scene_stepped_at_another_timestep_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("slow.xml");
    let flat = std::fs::read_to_string(hyq_sim::plant::scene_path("flat")).unwrap();
    let robot = hyq_sim::paths::root().join("models/hyq");
    // The flat scene with its includes made absolute and MuJoCo's step doubled.
    let text = flat
        .replace("file=\"../hyq.xml", &format!("file=\"{}/hyq.xml", robot.display()))
        .replace("file=\"world.xml", &format!("file=\"{}/scenes/world.xml", robot.display()))
        .replace("</mujoco>", "<option timestep=\"0.002\"/></mujoco>");
    std::fs::write(&scene, text).unwrap();
    let mut i = common::load_plant().instantiate("plant", false).unwrap();
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.set_string(&[string::SCENE], &[scene.to_str().unwrap()]).unwrap();
    refused(i.exit_initialization_mode(), &i, "steps MuJoCo at 0.002 s; the plant steps it at 0.001 s");
}

#[test]
fn an_unknown_scene_or_perception_is_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken.xml");
    std::fs::write(&broken, "<mujoco><worldbody><geom type=\"nonsense\"/></worldbody></mujoco>").unwrap();
    let broken = broken.to_str().unwrap().to_string();
    let start = || {
        let mut i = common::load_plant().instantiate("plant", false).unwrap();
        i.setup_experiment(0.0, None).unwrap();
        i.enter_initialization_mode().unwrap();
        i
    };
    // A scene that names nothing is refused when it is set, and the scene stays as it was.
    for (scene, needle) in [("moon", "scene 'moon' is neither a shipped scene (flat, step, gap) nor an MJCF file"), ("", "scene '' is neither")] {
        let mut i = start();
        refused(i.set_string(&[string::SCENE], &[scene]), &i, needle);
        assert_eq!(i.get_string(&[string::SCENE]).unwrap(), ["gap"], "a refused scene was set");
    }
    // After initialisation the scene is fixed: that is what a set hears first, whatever the value.
    let mut i = ready("gap");
    refused(i.set_string(&[string::SCENE], &["moon"]), &i, "scene (Parameter, Fixed) cannot be set in state StepComplete");
    // One that does not parse, or a perception mode that does not exist, when the trial is built.
    for (scene, perception, needle) in [(broken.as_str(), 0, "scene '"), ("gap", 3, "perception.mode 3")] {
        let mut i = start();
        i.set_string(&[string::SCENE], &[scene]).unwrap();
        i.set_integer(&[integer::PERCEPTION_MODE], &[perception]).unwrap();
        refused(i.exit_initialization_mode(), &i, needle);
    }
}

#[test]
fn the_scene_is_a_shipped_name_or_an_mjcf_file_and_reads_back() {
    // A scene the FMU does not ship, by path and by file: URI: the same trial as the
    // built-in plant's of that file.
    let tilted = hyq_sim::paths::root().join("models/hyq/scenes/tilted.xml");
    let uri = format!("file://{}", tilted.display());
    for scene in [tilted.to_str().unwrap(), uri.as_str()] {
        let mut i = ready(scene);
        assert_eq!(i.get_string(&[string::SCENE]).unwrap(), [scene]);
        let built_in = Plant::load(&tilted).unwrap();
        let out = reals(&i);
        let s = built_in.state();
        assert!(same(&out[real::STATE as usize..real::STATE as usize + 3], &s.position), "the start pose of {scene}");
        i.do_step(0.0, 10.0 * DT).unwrap();
    }
    // Two values at once, one refused: nothing is set.
    let mut i = common::load_plant().instantiate("plant", false).unwrap();
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    assert_eq!(i.get_string(&[string::SCENE]).unwrap(), ["gap"], "the start value");
    refused(i.set_string(&[string::SCENE, 7], &["flat", "step"]), &i, "no String variable has value reference 7");
    assert_eq!(i.get_string(&[string::SCENE]).unwrap(), ["gap"], "a refused call changed the scene");
}

#[test]
fn missing_or_broken_scene_files_give_null_and_say_why() {
    let fmu = common::load_plant();
    let dir = tempfile::tempdir().unwrap();
    let copy = |from: &std::path::Path, to: &std::path::Path| {
        std::fs::create_dir_all(to.join("scenes")).unwrap();
        for e in std::fs::read_dir(from.join("scenes")).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), to.join("scenes").join(e.file_name())).unwrap();
        }
        std::fs::copy(from.join("hyq.xml"), to.join("hyq.xml")).unwrap();
    };
    let resources = fmu.dir.join("resources");
    let missing = dir.path().join("missing");
    copy(&resources, &missing);
    std::fs::remove_file(missing.join("scenes/step.xml")).unwrap();
    let broken = dir.path().join("broken");
    copy(&resources, &broken);
    std::fs::write(broken.join("scenes/gap.xml"), "<mujoco><worldbody><geom type=").unwrap();
    for (folder, needle) in [(&missing, "scene"), (&broken, "MuJoCo cannot load")] {
        let uri = format!("file://{}", folder.display());
        let e = fmu.instantiate_with("plant", &fmu.description.guid, &uri, false).err().expect("NULL").to_string();
        assert!(e.contains(needle), "{e}");
    }
}

#[test]
fn a_diverging_trial_ends_in_fmi2_error_with_a_message() {
    let mut i = ready("flat");
    i.set_real(&[real::PUSH + 2], &[1e300]).unwrap();
    let mut t = 0.0;
    let result = loop {
        match i.do_step(t, DT) {
            Ok(()) if t < 1.0 => t += DT,
            other => break other,
        }
    };
    refused(result, &i, "diverged");
    // The instance is in the Error state, and says so rather than crashing.
    refused(i.do_step(t + DT, DT), &i, "must not be called in state Error");
}

#[test]
fn the_diagnostics_report_a_fall() {
    // No torques: HyQ collapses. The fall's time is on the FMU's clock, from the
    // experiment's start time.
    let (start, mut falls) = (5.0, Vec::new());
    for t0 in [0.0, start] {
        let mut i = common::load_plant().instantiate("plant", false).unwrap();
        i.setup_experiment(t0, None).unwrap();
        i.enter_initialization_mode().unwrap();
        i.exit_initialization_mode().unwrap();
        for k in 0..1000 {
            i.do_step(t0 + k as f64 * DT, DT).unwrap();
        }
        let (v, b) = (reals(&i), booleans(&i));
        assert!(b[boolean::FELL as usize] && !b[boolean::CROSSED as usize]);
        assert!(v[real::TRUNK_HEIGHT as usize] < 0.3);
        falls.push(v[real::FALL_TIME as usize]);
    }
    assert!(falls[0] > 0.05 && falls[0] < 1.0, "fell at {}", falls[0]);
    assert!((falls[1] - start - falls[0]).abs() < 1e-9, "fell at {falls:?}");
}
