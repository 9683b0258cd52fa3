//! The FMU through a real importer (libloading on the FMI 2.0 C API): state machine,
//! GUID, resource URIs, logging, bad inputs, FMU states, instances and threads.

mod common;

use fmi2_import::{Fmu, Instance, ScalarType};

fn ready(fmu: &Fmu) -> Instance<'_> {
    let mut i = fmu.instantiate("t", false).unwrap();
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    i
}

fn torques(i: &Instance) -> Vec<f64> {
    let d = i.description();
    let names: Vec<String> = d.variables.iter().filter(|v| v.name.ends_with(".torque")).map(|v| v.name.clone()).collect();
    let vrs = d.vrs(&names, ScalarType::Real).unwrap();
    let mut out = vec![0.0; vrs.len()];
    i.get_real(&vrs, &mut out).unwrap();
    out
}

fn last_error(i: &Instance) -> String {
    let m = i.messages();
    let e = m.iter().rev().find(|m| m.status >= 3).expect("an error was logged");
    assert!(!e.category.is_empty() && e.category != "<NULL>");
    assert_eq!(e.category, "logStatusError");
    e.message.clone()
}

#[test]
fn wrong_guid_gives_null_and_says_why() {
    let fmu = common::load();
    let err = fmu.instantiate_with("t", "{00000000-0000-0000-0000-000000000000}", &fmu.resource_uri(), false).err().unwrap();
    let text = err.to_string();
    assert!(text.contains("wrong GUID"), "{text}");
}

#[test]
fn missing_resources_give_null_and_say_why() {
    let fmu = common::load();
    let guid = fmu.description.guid.clone();
    let err = fmu.instantiate_with("t", &guid, "file:///nonexistent/resources", false).err().unwrap();
    assert!(err.to_string().contains("missing resource file"), "{err}");
    let err = fmu.instantiate_with("t", &guid, "http://example.invalid/r", false).err().unwrap();
    assert!(err.to_string().contains("not a file: URI"), "{err}");
}

#[test]
fn resource_uri_in_every_form() {
    // Copy the unpacked FMU into a folder whose name has a space.
    let fmu = common::load();
    let tmp = tempfile::Builder::new().prefix("with space ").tempdir().unwrap();
    let res = tmp.path().join("resources");
    std::fs::create_dir_all(&res).unwrap();
    for e in std::fs::read_dir(fmu.dir.join("resources")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), res.join(e.file_name())).unwrap();
    }
    let raw = res.to_string_lossy().to_string();
    let enc = raw.replace(' ', "%20");
    let guid = fmu.description.guid.clone();
    for uri in [format!("file://{enc}"), format!("file://{enc}/"), format!("file:{enc}"), format!("file:{raw}/"), format!("file://localhost{enc}")] {
        let mut i = fmu.instantiate_with("t", &guid, &uri, false).unwrap_or_else(|e| panic!("{uri}: {e}"));
        i.setup_experiment(0.0, None).unwrap();
    }
}

#[test]
fn calls_in_the_wrong_state_are_errors_with_a_message() {
    let fmu = common::load();
    let mut i = fmu.instantiate("t", false).unwrap();
    assert!(i.do_step(0.0, 0.001).is_err());
    assert!(last_error(&i).contains("fmi2DoStep must not be called in state Instantiated"));
    let mut out = [0.0];
    assert!(i.get_real(&[0], &mut out).is_err());
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    assert!(i.enter_initialization_mode().is_err());
    i.exit_initialization_mode().unwrap();
    assert!(i.setup_experiment(0.0, None).is_err());
    // A fixed parameter cannot change while stepping.
    let vr = i.description().vr("trunk_height", ScalarType::Real).unwrap();
    assert!(i.set_real(&[vr], &[0.5]).is_err());
    assert!(last_error(&i).contains("trunk_height"));
    // After an error only reset/free/restore are useful; reset brings it back.
    i.reset().unwrap();
    i.setup_experiment(0.0, None).unwrap();
}

#[test]
fn unknown_value_reference_is_an_error() {
    let fmu = common::load();
    let mut i = ready(&fmu);
    assert!(i.set_real(&[99_999], &[1.0]).is_err());
    assert!(last_error(&i).contains("99999"));
}

#[test]
fn nan_or_inf_input_is_refused_with_its_name() {
    let fmu = common::load();
    for bad in [f64::NAN, f64::INFINITY] {
        let mut i = ready(&fmu);
        let vr = i.description().vr("base.position.z", ScalarType::Real).unwrap();
        let before = torques(&i);
        assert!(i.set_real(&[vr], &[bad]).is_err());
        let msg = last_error(&i);
        assert!(msg.contains("base.position.z"), "{msg}");
        // The refused value was not stored, and the instance can still be reset.
        assert_eq!(torques(&i), before);
        i.reset().unwrap();
    }
}

/// Trotting with heuristic correction, so the gait, the swings and the corrector's
/// state all have to come back.
fn ready_trotting(fmu: &Fmu) -> Instance<'_> {
    let mut i = fmu.instantiate("t", false).unwrap();
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.set_parameter("correction.mode", 2.0).unwrap();
    i.set_parameter("command.trot", 1.0).unwrap();
    i.set_parameter("command.velocity.x", 0.5).unwrap();
    i.exit_initialization_mode().unwrap();
    i
}

#[test]
fn restored_state_reproduces_outputs_bit_for_bit() {
    let fmu = common::load();
    let mut i = ready_trotting(&fmu);
    let d = i.description().clone();
    let q_vr = d.vr("joint.LF_HFE.position", ScalarType::Real).unwrap();
    let drive = |i: &mut Instance, t0: f64| -> Vec<Vec<f64>> {
        (0..50)
            .map(|k| {
                let t = t0 + k as f64 * 0.001;
                i.set_real(&[q_vr], &[0.75 + 0.05 * (37.0 * t).sin()]).unwrap();
                i.do_step(t, 0.001).unwrap();
                torques(i)
            })
            .collect()
    };
    drive(&mut i, 0.0);
    let state = i.get_state().unwrap();
    let bytes = i.serialize_state(&state).unwrap();
    let first = drive(&mut i, 0.05);
    i.set_state(&state).unwrap();
    let again = drive(&mut i, 0.05);
    assert_eq!(bits(&first), bits(&again));
    // Serialized into a fresh instance, even one not yet initialised.
    let mut j = fmu.instantiate("fresh", false).unwrap();
    let restored = j.deserialize_state(&bytes).unwrap();
    j.set_state(&restored).unwrap();
    let third = drive(&mut j, 0.05);
    assert_eq!(bits(&first), bits(&third));
    j.free_state(restored).unwrap();
    i.free_state(state).unwrap();
    // Garbage is refused with a message.
    assert!(j.deserialize_state(b"not a state").is_err());
}

fn bits(v: &[Vec<f64>]) -> Vec<u64> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn many_instances_in_several_threads() {
    let fmu = common::load();
    let results: Vec<Vec<f64>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..4)
            .map(|k| {
                let fmu = &fmu;
                s.spawn(move || {
                    let mut inst: Vec<Instance> = (0..3).map(|n| {
                        let mut i = fmu.instantiate(&format!("i{k}-{n}"), false).unwrap();
                        i.setup_experiment(0.0, None).unwrap();
                        i.enter_initialization_mode().unwrap();
                        i.exit_initialization_mode().unwrap();
                        i
                    }).collect();
                    for step in 0..200 {
                        for i in inst.iter_mut() {
                            i.do_step(step as f64 * 0.001, 0.001).unwrap();
                        }
                    }
                    torques(&inst[0])
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for r in &results {
        assert_eq!(bits(&[r.clone()]), bits(&[results[0].clone()]));
    }
}

#[test]
fn debug_logging_categories() {
    let fmu = common::load();
    let mut i = fmu.instantiate("t", false).unwrap();
    i.set_debug_logging(true, &["logEvents"]).unwrap();
    assert!(i.set_debug_logging(true, &["noSuchCategory"]).is_err());
    i.set_debug_logging(true, &[]).unwrap();
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    assert!(i.messages().iter().any(|m| m.category == "logEvents"));
    // fmi2Reset is a fresh fmi2Instantiate: logging is off again, as instantiated.
    let before = i.messages().len();
    i.reset().unwrap();
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    assert!(i.messages()[before..].iter().all(|m| m.category != "logEvents"), "{:?}", &i.messages()[before..]);
}

#[test]
fn default_state_asks_for_standing_torques() {
    let fmu = common::load();
    let mut i = ready(&fmu);
    i.do_step(0.0, 0.001).unwrap();
    let tau = torques(&i);
    assert_eq!(tau.len(), 12);
    assert!(tau.iter().all(|t| t.is_finite() && t.abs() <= 150.0));
    // Weight compensation: the knees carry load.
    assert!(tau.iter().any(|t| t.abs() > 5.0), "{tau:?}");
}
