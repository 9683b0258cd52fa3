//! The FMU through a real importer (libloading on the FMI 2.0 C API): state machine,
//! GUID, resource URIs, logging, bad inputs and step sizes, FMU states and their
//! serialized form, instances and threads. Every refusal is checked for its status, its
//! message, and for changing nothing.

mod common;

use common::drive::{self, Glide, DT};
use fmi2::types::Fmi2Status;
use fmi2_import::{FmiError, Fmu, Instance, ScalarType};
use model_description::controller::{boolean, real};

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

/// The call returned fmi2Error and logged, under logStatusError, a message containing `needle`.
#[track_caller]
fn refused<T>(i: &Instance, r: Result<T, FmiError>, needle: &str) {
    let Err(e) = r else { panic!("accepted; expected a refusal saying '{needle}'") };
    assert_eq!(e.status, Fmi2Status::Error, "{e}");
    let msg = last_error(i);
    assert!(msg.contains(needle), "logged '{msg}', expected '{needle}'");
}

fn get(i: &Instance, name: &str) -> f64 {
    drive::real(i, i.description().vr(name, ScalarType::Real).unwrap())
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
    let r = i.do_step(0.0, 0.001);
    refused(&i, r, "fmi2DoStep must not be called in state Instantiated");
    let mut out = [0.0];
    refused(&i, i.get_real(&[0], &mut out), "fmi2GetReal must not be called in state Instantiated");
    let r = i.terminate();
    refused(&i, r, "fmi2Terminate must not be called in state Instantiated");
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    let r = i.enter_initialization_mode();
    refused(&i, r, "fmi2EnterInitializationMode must not be called in state InitializationMode");
    i.exit_initialization_mode().unwrap();
    let r = i.setup_experiment(0.0, None);
    refused(&i, r, "fmi2SetupExperiment must not be called in state StepComplete");
    // A fixed parameter cannot change while stepping.
    let vr = i.description().vr("trunk_height", ScalarType::Real).unwrap();
    let r = i.set_real(&[vr], &[0.5]);
    refused(&i, r, "trunk_height (Parameter, Fixed) cannot be set in state StepComplete");
    // After an error only reset/free/restore are useful; reset brings it back.
    i.reset().unwrap();
    i.setup_experiment(0.0, None).unwrap();
}

#[test]
fn unknown_value_reference_is_an_error() {
    let fmu = common::load();
    let mut i = ready(fmu);
    let r = i.set_real(&[99_999], &[1.0]);
    refused(&i, r, "no Real variable has value reference 99999");
    let mut out = [0];
    refused(&i, i.get_integer(&[1], &mut out), "fmi2GetInteger: no Integer variable has value reference 1");
    // A refused get is not an error of the instance: it steps on.
    i.do_step(0.0, DT).unwrap();
}

#[test]
fn nan_or_inf_input_is_refused_with_its_name_and_not_stored() {
    let fmu = common::load();
    let d = fmu.description.clone();
    let x = d.vr("base.position.x", ScalarType::Real).unwrap();
    let z = d.vr("base.position.z", ScalarType::Real).unwrap();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut i = ready(fmu);
        i.do_step(0.0, DT).unwrap();
        let state = i.get_state().unwrap();
        let before = [get(&i, "base.position.x"), get(&i, "base.position.z")];
        // The bad value comes second: the whole call is refused, the good one before it too.
        let r = i.set_real(&[x, z], &[before[0] + 0.1, bad]);
        refused(&i, r, "base.position.z must be finite; the value was refused");
        // Read back (allowed in the Error state): nothing was stored.
        assert_eq!([get(&i, "base.position.x"), get(&i, "base.position.z")].map(f64::to_bits), before.map(f64::to_bits));
        // The instance is in the Error state: it does not step until restored.
        let r = i.do_step(DT, DT);
        refused(&i, r, "fmi2DoStep must not be called in state Error");
        // The state from before the refusal steps exactly as a copy that never saw it.
        i.set_state(&state).unwrap();
        i.do_step(DT, DT).unwrap();
        let mut j = ready(fmu);
        j.do_step(0.0, DT).unwrap();
        j.do_step(DT, DT).unwrap();
        assert_eq!(drive::outputs(&i), drive::outputs(&j));
        i.free_state(state).unwrap();
        i.reset().unwrap();
    }
    // Only map heights take NaN (unknown), and not infinity.
    let mut i = ready(fmu);
    let h = d.vr("map.height[3,4]", ScalarType::Real).unwrap();
    i.set_real(&[h], &[f64::NAN]).unwrap();
    let r = i.set_real(&[h], &[f64::INFINITY]);
    refused(&i, r, "map.height[3,4] must be finite or NaN (unknown)");
}

#[test]
fn a_step_before_any_state_is_passive_with_a_warning_and_a_bad_quaternion_is_refused() {
    // fmpy's SSP master sets every connected input to 0.0 before it has read any output.
    let fmu = common::load();
    let d = fmu.description.clone();
    let quaternion = d.vrs(&["base.orientation.w", "base.orientation.x", "base.orientation.y", "base.orientation.z"], ScalarType::Real).unwrap();
    let mut i = ready(fmu);
    i.set_debug_logging(true, &["logStatusWarning"]).unwrap();
    i.set_real(&quaternion, &[0.0; 4]).unwrap();
    i.do_step(0.0, DT).unwrap();
    let warned = i.messages().iter().any(|m| m.status == Fmi2Status::Warning as i32 && m.category == "logStatusWarning" && m.message.contains("no robot state"));
    assert!(warned, "{:?}", i.messages());
    assert!(torques(&i).iter().all(|&t| t == 0.0), "{:?}", torques(&i));
    // Once a state arrives the controller starts, and steps without a warning.
    i.set_real(&quaternion, &[1.0, 0.0, 0.0, 0.0]).unwrap();
    let before = i.messages().len();
    i.do_step(DT, DT).unwrap();
    assert!(i.messages()[before..].iter().all(|m| m.status < Fmi2Status::Warning as i32), "{:?}", i.messages());
    assert!(torques(&i).iter().any(|&t| t != 0.0));
    // A quaternion far from unit length is a bad input, not a missing one.
    i.set_real(&quaternion, &[0.3, 0.0, 0.0, 0.0]).unwrap();
    let r = i.do_step(2.0 * DT, DT);
    refused(&i, r, "not a unit quaternion");
}

#[test]
fn terminate_ends_stepping_and_keeps_the_outputs_readable() {
    let fmu = common::load();
    let mut i = ready(fmu);
    for k in 0..10 {
        i.do_step(k as f64 * DT, DT).unwrap();
    }
    let last = drive::outputs(&i);
    i.terminate().unwrap();
    // FMI 2.0: in Terminated, values can be read, nothing can be set or stepped.
    assert_eq!(drive::outputs(&i), last);
    let r = i.do_step(0.01, DT);
    refused(&i, r, "fmi2DoStep must not be called in state Terminated");
    let r = i.set_real(&[real::COMMAND], &[0.3]);
    refused(&i, r, "fmi2SetReal must not be called in state Terminated");
    let r = i.set_boolean(&[boolean::TROT], &[true]);
    refused(&i, r, "fmi2SetBoolean must not be called in state Terminated");
    let r = i.terminate();
    refused(&i, r, "fmi2Terminate must not be called in state Terminated");
    assert_eq!(drive::outputs(&i), last);
    // Reset: instantiated again, and it runs as a fresh instance.
    i.reset().unwrap();
    let mut out = [0.0];
    refused(&i, i.get_real(&[0], &mut out), "fmi2GetReal must not be called in state Instantiated");
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    i.do_step(0.0, DT).unwrap();
    let mut fresh = ready(fmu);
    fresh.do_step(0.0, DT).unwrap();
    assert_eq!(drive::outputs(&i), drive::outputs(&fresh));
}

/// Two instances trotting over the gap with the default correction (the CNN).
fn twins() -> (Glide, Instance<'static>, Instance<'static>) {
    let g = Glide::trotting(0.5, drive::gap);
    let fmu = common::load();
    (g, drive::instance(fmu, "one", &g, &[]), drive::instance(fmu, "two", &g, &[]))
}

#[test]
fn bad_step_sizes_are_refused_and_change_nothing() {
    let (g, mut i, mut reference) = twins();
    for k in 0..100 {
        g.step(&mut i, k).unwrap();
        g.step(&mut reference, k).unwrap();
    }
    let before = drive::outputs(&i);
    let t = 100.0 * DT;
    for (t, h) in [(t, 0.0), (t, -DT), (t, f64::NAN), (t, f64::INFINITY), (f64::NAN, DT), (f64::INFINITY, DT)] {
        let r = i.do_step(t, h);
        refused(&i, r, &format!("fmi2DoStep: communication step {h} from {t} is not a positive finite step"));
        assert_eq!(drive::outputs(&i), before, "h = {h}, t = {t}");
    }
    // Not the Error state: it steps on, exactly as an instance that never saw them.
    for k in 100..400 {
        g.step(&mut i, k).unwrap();
        g.step(&mut reference, k).unwrap();
        assert_eq!(drive::outputs(&i), drive::outputs(&reference), "step {k}");
    }
}

#[test]
fn a_communication_point_off_the_fmu_time_is_refused() {
    let fmu = common::load();
    let mut i = ready(fmu);
    i.do_step(0.0, DT).unwrap();
    let before = drive::outputs(&i);
    let e = i.do_step(0.5, DT).unwrap_err().to_string();
    let m = i.messages();
    let w = m.last().unwrap();
    assert_eq!((w.status, w.category.as_str()), (Fmi2Status::Error as i32, "logStatusError"), "{e}");
    assert!(w.message.contains("communication point 0.5 differs from the FMU time 0.001"), "{}", w.message);
    // Refused, not failed: nothing changed, and the step from the FMU's own time goes on.
    assert_eq!(drive::outputs(&i), before);
    i.do_step(DT, DT).unwrap();
}

#[test]
fn a_long_step_is_ticks_of_one_millisecond() {
    // A 4 ms communication step equals four 1 ms steps with the same inputs, bit for bit,
    // trotting over a gap with the corrector on (it judges every 4 ms).
    let (g, mut long, mut ticks) = twins();
    long.set_debug_logging(true, &["logStatusWarning"]).unwrap();
    let mut corrected = 0.0f64;
    for n in 0..250 {
        let k = 4 * n;
        let t = k as f64 * DT;
        for i in [&mut long, &mut ticks] {
            if k % 20 == 0 {
                i.set_real(&drive::map_vrs(), &g.map(t)).unwrap();
            }
            i.set_real(&drive::state_vrs(), &drive::state_vector(&g.state(t))).unwrap();
        }
        long.do_step(t, 4.0 * DT).unwrap();
        for m in 0..4 {
            ticks.do_step(t + m as f64 * DT, DT).unwrap();
        }
        assert_eq!(drive::outputs(&long), drive::outputs(&ticks), "at t = {t}");
        corrected = corrected.max(drive::corrections(&long).into_iter().fold(0.0, f64::max));
    }
    assert!(corrected > 0.03, "the gap was never corrected for ({corrected} m)");
    // The FMU's time advanced by the whole step: no communication point was off it.
    assert!(long.messages().iter().all(|m| m.status < Fmi2Status::Warning as i32), "{:?}", long.messages());
}

#[test]
fn values_during_initialisation_are_the_initial_outputs() {
    let fmu = common::load();
    let g = Glide::trotting(0.5, drive::gap);
    let start = |name| {
        let mut i = fmu.instantiate(name, false).unwrap();
        i.setup_experiment(0.0, None).unwrap();
        i.enter_initialization_mode().unwrap();
        i.set_parameter("trunk_height", 0.55).unwrap();
        i.set_parameter("correction.mode", 2.0).unwrap();
        i.set_boolean(&[boolean::TROT], &[true]).unwrap();
        i.set_real(&[real::COMMAND], &[g.speed]).unwrap();
        i.set_real(&drive::state_vrs(), &drive::state_vector(&g.state(0.0))).unwrap();
        i.set_real(&drive::map_vrs(), &g.map(0.0)).unwrap();
        i
    };
    let mut asked = start("asked");
    // Parameters and inputs read back as set, outputs as computed from them.
    assert_eq!(get(&asked, "trunk_height"), 0.55);
    let mut mode = [0];
    asked.get_integer(&[0], &mut mode).unwrap();
    assert_eq!(mode, [2]);
    let during = drive::outputs(&asked);
    assert!(torques(&asked).iter().any(|t| t.abs() > 5.0), "{:?}", torques(&asked));
    asked.exit_initialization_mode().unwrap();
    assert_eq!(drive::outputs(&asked), during);
    // Asking did not start the model: it runs as one that was not asked.
    let mut quiet = start("quiet");
    quiet.exit_initialization_mode().unwrap();
    for k in 0..300 {
        g.step(&mut asked, k).unwrap();
        g.step(&mut quiet, k).unwrap();
    }
    assert_eq!(drive::outputs(&asked), drive::outputs(&quiet));
}

/// Every Real input and parameter, by value reference, with its start value in the XML.
fn real_starts(fmu: &Fmu) -> Vec<(u32, String, f64)> {
    fmu.description
        .variables
        .iter()
        .filter(|v| v.scalar_type == ScalarType::Real && v.causality != "output")
        .map(|v| (v.vr, v.name.clone(), v.start.as_deref().unwrap().parse().unwrap()))
        .collect()
}

#[test]
fn reset_restores_parameters_inputs_and_behaviour() {
    let fmu = common::load();
    let g = Glide::trotting(0.4, drive::gap);
    let mut i = drive::instance(fmu, "r", &g, &[("trunk_height", 0.55), ("gains.kp.HFE", 250.0), ("correction.mode", 0.0)]);
    for k in 0..200 {
        g.step(&mut i, k).unwrap();
    }
    i.set_parameter("gait.period", 0.5).unwrap();
    i.reset().unwrap();
    i.setup_experiment(0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    for (vr, name, start) in real_starts(fmu) {
        let v = drive::real(&i, vr);
        assert!(v.to_bits() == start.to_bits() || (v.is_nan() && start.is_nan()), "{name}: {v} after reset, start {start}");
    }
    let mut mode = [0];
    i.get_integer(&[0], &mut mode).unwrap();
    assert_eq!(mode, [1], "correction.mode after reset");
    let mut trot = [true];
    i.get_boolean(&[boolean::TROT], &mut trot).unwrap();
    assert_eq!(trot, [false]);
    // And it runs as a fresh instance given the same inputs.
    i.set_boolean(&[boolean::TROT], &[true]).unwrap();
    i.set_real(&[real::COMMAND], &[g.speed]).unwrap();
    i.set_real(&drive::state_vrs(), &drive::state_vector(&g.state(0.0))).unwrap();
    i.set_real(&drive::map_vrs(), &g.map(0.0)).unwrap();
    i.exit_initialization_mode().unwrap();
    let mut fresh = drive::instance(fmu, "fresh", &g, &[]);
    for k in 0..300 {
        g.step(&mut i, k).unwrap();
        g.step(&mut fresh, k).unwrap();
    }
    assert_eq!(drive::outputs(&i), drive::outputs(&fresh));
}

/// Runs `g` from step `from` for `n` steps; every output after every step.
fn run(i: &mut Instance, g: &Glide, from: usize, n: usize) -> Vec<Vec<u64>> {
    (from..from + n)
        .map(|k| {
            g.step(i, k).unwrap();
            drive::outputs(i)
        })
        .collect()
}

/// Steps until a leg is half-way through a swing with its foothold corrected: where the
/// gait's, the swing's and the corrector's state all matter.
fn to_mid_swing(i: &mut Instance, g: &Glide) -> usize {
    for k in 0..1000 {
        g.step(i, k).unwrap();
        let stance = drive::booleans(i, boolean::STANCE);
        let c = drive::corrections(i);
        let mid = (0..4).any(|l| !stance[l] && c[l] > 0.02 && (0.72..0.85).contains(&drive::real(i, real::LEG_PHASE + l as u32)));
        if mid {
            return k + 1;
        }
    }
    panic!("no corrected swing in 1 s");
}

#[test]
fn a_state_restored_mid_swing_reproduces_torques_and_footholds_bit_for_bit() {
    let fmu = common::load();
    for mode in [1.0, 2.0] {
        let g = Glide::trotting(0.5, drive::gap);
        let mut i = drive::instance(fmu, "a", &g, &[("correction.mode", mode)]);
        let k = to_mid_swing(&mut i, &g);
        let state = i.get_state().unwrap();
        let bytes = i.serialize_state(&state).unwrap();
        // 0.6 s: the rest of this swing and the next pair's, both met with corrections.
        let first = run(&mut i, &g, k, 600);
        let changed = (1..first.len()).filter(|&n| first[n] != first[n - 1]).count();
        assert!(changed > 590, "the outputs barely changed ({changed} of 600 steps)");
        i.set_state(&state).unwrap();
        assert_eq!(run(&mut i, &g, k, 600), first, "mode {mode}: restored in place");
        // Serialized into a fresh instance, even one not yet initialised.
        let mut j = fmu.instantiate("fresh", false).unwrap();
        let restored = j.deserialize_state(&bytes).unwrap();
        j.set_state(&restored).unwrap();
        assert_eq!(run(&mut j, &g, k, 600), first, "mode {mode}: deserialized");
        j.free_state(restored).unwrap();
        i.free_state(state).unwrap();
    }
}

#[test]
fn a_state_restored_into_an_instance_with_other_parameters_brings_its_own() {
    let fmu = common::load();
    // Over a block, where a low swing makes the heuristics choose other cells.
    let g = Glide::trotting(0.5, drive::block);
    let theirs = [("trunk_height", 0.53), ("gait.step_height", 0.06), ("gains.kd.KFE", 5.0), ("correction.mode", 2.0)];
    let mut a = drive::instance(fmu, "a", &g, &theirs);
    let k = to_mid_swing(&mut a, &g);
    let state = a.get_state().unwrap();
    let bytes = a.serialize_state(&state).unwrap();
    let first = run(&mut a, &g, k, 400);
    let mut b = drive::instance(fmu, "b", &Glide::trotting(0.2, drive::flat), &[("trunk_height", 0.62), ("correction.mode", 0.0)]);
    for n in 0..50 {
        Glide::trotting(0.2, drive::flat).step(&mut b, n).unwrap();
    }
    let restored = b.deserialize_state(&bytes).unwrap();
    b.set_state(&restored).unwrap();
    for (name, v) in &theirs[..3] {
        assert_eq!(get(&b, name), *v, "{name}");
    }
    // Including the heuristics, which are built from trunk and step height at initialisation.
    assert!(run(&mut b, &g, k, 400) == first, "the restored instance does not run as the one saved");
    b.free_state(restored).unwrap();
    a.free_state(state).unwrap();
}

fn varint(bytes: &[u8], at: &mut usize) -> u64 {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = bytes[*at];
        *at += 1;
        v |= ((b & 0x7f) as u64) << shift;
        if b & 0x80 == 0 {
            break;
        }
    }
    v
}

fn put_varint(mut v: u64, out: &mut Vec<u8>) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

/// Offsets in the serialized state (postcard): version, GUID, the Real values' count, and
/// the model's own bytes at the end.
struct Layout {
    version: u64,
    guid: std::ops::Range<usize>,
    reals: std::ops::Range<usize>,
    real_count: u64,
    model: usize,
}

fn layout(bytes: &[u8]) -> Layout {
    let mut at = 0;
    let version = varint(bytes, &mut at);
    let n = varint(bytes, &mut at) as usize;
    let guid = at..at + n;
    at += n;
    varint(bytes, &mut at); // the state machine's state
    at += 8; // time
    let start = at;
    let real_count = varint(bytes, &mut at);
    let reals = start..at + 8 * real_count as usize;
    at = reals.end;
    let ints = varint(bytes, &mut at);
    for _ in 0..ints {
        varint(bytes, &mut at);
    }
    at += varint(bytes, &mut at) as usize; // booleans, a byte each
    for _ in 0..varint(bytes, &mut at) {
        at += varint(bytes, &mut at) as usize; // strings: a length, the bytes
    }
    Layout { version, guid, reals, real_count, model: at }
}

#[test]
fn a_corrupt_serialized_state_is_refused_with_the_reason() {
    let fmu = common::load();
    let g = Glide::trotting(0.5, drive::gap);
    let mut i = drive::instance(fmu, "s", &g, &[]);
    run(&mut i, &g, 0, 100);
    let state = i.get_state().unwrap();
    let bytes = i.serialize_state(&state).unwrap();
    let l = layout(&bytes);
    assert_eq!(&bytes[l.guid.clone()], fmu.description.guid.as_bytes(), "the layout is read wrongly");
    let mut newer = bytes.clone();
    newer[0] += 1;
    let mut other = bytes.clone();
    other[l.guid.start + 1] = if other[l.guid.start + 1] == b'a' { b'b' } else { b'a' };
    let mut fewer = bytes[..l.reals.start].to_vec();
    put_varint(l.real_count - 1, &mut fewer);
    let count_len = l.reals.len() - 8 * l.real_count as usize;
    fewer.extend_from_slice(&bytes[l.reals.start + count_len + 8..]);
    let mut model = bytes[..l.model].to_vec();
    model.extend_from_slice(&[3, 0xff, 0xff, 0xff]);
    let cases: [(&str, Vec<u8>, String); 6] = [
        ("newer layout", newer, format!("state layout version {}, this FMU reads {}", l.version + 1, l.version)),
        ("another FMU", other.clone(), format!("state is from another FMU (GUID {})", String::from_utf8_lossy(&other[l.guid.clone()]))),
        ("a variable short", fewer, "state has the wrong number of variables".into()),
        ("model state garbage", model, "controller state does not decode".into()),
        ("truncated", bytes[..bytes.len() - 1].to_vec(), "not a serialized state of this FMU".into()),
        ("not a state", b"not a state".to_vec(), "not a serialized state of this FMU".into()),
    ];
    let before = drive::outputs(&i);
    for (what, b, needle) in cases {
        let r = i.deserialize_state(&b);
        assert!(r.is_err(), "{what}: accepted");
        let msg = last_error(&i);
        assert!(msg.starts_with("fmi2DeSerializeFMUstate: ") && msg.contains(&needle), "{what}: '{msg}'");
        assert_eq!(drive::outputs(&i), before, "{what}");
    }
    // Refusing a state changed nothing: it steps on as before.
    g.step(&mut i, 100).unwrap();
    let restored = i.deserialize_state(&bytes).unwrap();
    i.free_state(restored).unwrap();
    i.free_state(state).unwrap();
}

/// The instances of the threads test: each its own inputs, parameters and correction mode.
fn variant(k: usize) -> (Glide, Vec<(&'static str, f64)>) {
    let profile = [drive::gap, drive::flat][k % 2];
    let g = Glide { heading: 0.3 * k as f64, ..Glide::trotting(0.2 + 0.05 * k as f64, profile) };
    let parameters = vec![
        ("correction.mode", (k % 3) as f64),
        ("trunk_height", 0.55 + 0.005 * k as f64),
        ("gait.period", 0.5 + 0.02 * k as f64),
        ("swing.kp", 1200.0 + 50.0 * k as f64),
    ];
    (g, parameters)
}

#[test]
fn instances_in_threads_give_what_a_lone_instance_gives() {
    const STEPS: usize = 300;
    let fmu = common::load();
    let lone: Vec<Vec<Vec<u64>>> = (0..12)
        .map(|k| {
            let (g, p) = variant(k);
            run(&mut drive::instance(fmu, "lone", &g, &p), &g, 0, STEPS)
        })
        .collect();
    // The 12 distinct runs: 4 threads of 3 instances each, stepped in turn.
    let together: Vec<Vec<Vec<Vec<u64>>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..4)
            .map(|t| {
                s.spawn(move || {
                    let runs: Vec<_> = (0..3).map(|n| variant(3 * t + n)).collect();
                    let mut inst: Vec<Instance> = runs.iter().map(|(g, p)| drive::instance(fmu, &format!("i{t}"), g, p)).collect();
                    let mut out = vec![Vec::new(); 3];
                    for k in 0..STEPS {
                        for (n, i) in inst.iter_mut().enumerate() {
                            runs[n].0.step(i, k).unwrap();
                            out[n].push(drive::outputs(i));
                        }
                    }
                    out
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (k, run) in together.into_iter().flatten().enumerate() {
        assert!(run == lone[k], "instance {k} differs from its lone run");
    }
    // The variants do differ: shared state would have shown.
    assert!((1..12).all(|k| lone[k].last() != lone[0].last()));
}

#[test]
fn debug_logging_categories() {
    let fmu = common::load();
    let mut i = fmu.instantiate("t", false).unwrap();
    i.set_debug_logging(true, &["logEvents"]).unwrap();
    let r = i.set_debug_logging(true, &["noSuchCategory"]);
    refused(&i, r, "fmi2SetDebugLogging: unknown log category 'noSuchCategory'");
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
    let mut i = ready(fmu);
    i.do_step(0.0, 0.001).unwrap();
    let tau = torques(&i);
    assert_eq!(tau.len(), 12);
    assert!(tau.iter().all(|t| t.is_finite() && t.abs() <= 150.0));
    // Weight compensation: the knees carry load.
    assert!(tau.iter().any(|t| t.abs() > 5.0), "{tau:?}");
}

#[test]
fn a_tuned_parameter_the_controller_cannot_run_with_is_refused_and_put_back() {
    let fmu = common::load();
    let mut i = ready(&fmu);
    i.do_step(0.0, DT).unwrap();
    for (name, bad, needle) in [
        ("gait.duty_factor", 0.3, "gait.duty_factor in 0.55..0.9"),
        ("gait.period", -1.0, "gait.period must be > 0"),
        ("swing.kp", -5.0, "swing.kp must not be negative"),
        ("correction.mode", 7.0, "correction.mode must be 0 (off), 1 (CNN) or 2 (heuristics), got 7"),
        ("correction.safety_margin", 0.2, "correction.safety_margin must be within 0..0.1 m, got 0.2"),
    ] {
        let mut j = ready(&fmu);
        j.do_step(0.0, DT).unwrap();
        let before = get_any(&j, name);
        let v = j.description().variable(name).unwrap().clone();
        let r = match v.scalar_type {
            ScalarType::Integer => j.set_integer(&[v.vr], &[bad as i32]),
            _ => j.set_real(&[v.vr], &[bad]),
        };
        refused(&j, r, needle);
        assert!(last_error(&j).ends_with("the value was refused"), "{}", last_error(&j));
        // Refused between steps, the value is not kept (the instance is in the Error state).
        assert_eq!(get_any(&j, name), before, "{name}");
    }
    // A good one is taken, and the next step runs with it.
    i.set_parameter("gait.step_height", 0.1).unwrap();
    i.do_step(DT, DT).unwrap();
}

/// A Real or Integer parameter's value, as f64.
fn get_any(i: &Instance, name: &str) -> f64 {
    let v = i.description().variable(name).unwrap().clone();
    match v.scalar_type {
        ScalarType::Integer => {
            let mut out = [0];
            i.get_integer(&[v.vr], &mut out).unwrap();
            out[0] as f64
        }
        _ => get(i, name),
    }
}
