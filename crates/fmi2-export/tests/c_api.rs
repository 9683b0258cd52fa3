//! The exported C functions as an importer calls them, on a model of three variables:
//! NULL pointers, the status queries, the unsupported functions, and a panicking model
//! (which the shipped FMU never is) turned into fmi2Error with its message.

use fmi2::types::*;
use fmi2::{Causality, ModelDescription, VarType, Variability, Variable};
use fmi2_export::{Io, Model, Stepped, Variables};
use std::ffi::{c_char, c_void, CStr, CString};
use std::path::Path;
use std::ptr::{null, null_mut};
use std::sync::{Mutex, OnceLock};

/// y = p u; a step with u = 13 panics, as would a bug inside a model.
#[derive(Clone)]
struct Doubler {
    steps: u32,
}

fn variable(name: &str, var_type: VarType, vr: u32, causality: Causality, variability: Variability, start: Option<f64>) -> Variable {
    Variable { name: name.into(), var_type, vr, causality, variability, start, start_text: None, unit: None, description: String::new(), accepts_nan: false }
}

impl Model for Doubler {
    fn variables() -> &'static Variables {
        static TABLE: OnceLock<Variables> = OnceLock::new();
        TABLE.get_or_init(|| {
            Variables::new(&ModelDescription {
                model_name: "doubler",
                model_identifier: "doubler",
                description: "",
                documentation: "",
                step_size: 0.001,
                stop_time: 1.0,
                units: &[],
                variables: vec![
                    variable("u", VarType::Real, 0, Causality::Input, Variability::Continuous, Some(1.0)),
                    variable("p", VarType::Real, 1, Causality::Parameter, Variability::Fixed, Some(2.0)),
                    variable("y", VarType::Real, 2, Causality::Output, Variability::Continuous, None),
                    variable("n", VarType::Integer, 0, Causality::Input, Variability::Discrete, Some(0.0)),
                    variable("b", VarType::Boolean, 0, Causality::Input, Variability::Discrete, Some(0.0)),
                    Variable { start_text: Some("first".into()), ..variable("s", VarType::String, 0, Causality::Parameter, Variability::Tunable, None) },
                    variable("gain", VarType::Real, 3, Causality::Parameter, Variability::Tunable, Some(0.5)),
                ],
            })
        })
    }

    fn instantiate(resources: &Path) -> Result<Self, String> {
        if resources.ends_with("panic") {
            panic!("no model here");
        }
        Ok(Self { steps: 0 })
    }

    fn initialize(&mut self, io: &mut Io) -> Result<(), String> {
        io.real[2] = io.real[0] * io.real[1];
        Ok(())
    }

    fn do_step(&mut self, io: &mut Io, _t: f64, _h: f64) -> Result<Stepped, String> {
        assert!(io.real[0] != 13.0, "thirteen");
        self.steps += 1;
        io.real[2] = io.real[0] * io.real[1];
        Ok(if io.real[0] == 7.0 { Stepped::Warning("seven") } else { Stepped::Done })
    }

    fn check_step(&self, h: f64) -> Result<(), String> {
        if h > 0.5 {
            return Err(format!("steps of at most 0.5 s, not {h}"));
        }
        Ok(())
    }

    fn tuned(&mut self, io: &Io) -> Result<(), String> {
        if io.real[3] < 0.0 {
            return Err("gain must not be negative".into());
        }
        Ok(())
    }

    fn save(&self) -> Result<Vec<u8>, String> {
        Ok(self.steps.to_le_bytes().to_vec())
    }

    fn restore(&self, bytes: &[u8]) -> Result<Self, String> {
        Ok(Self { steps: u32::from_le_bytes(bytes.try_into().map_err(|_| "not 4 bytes".to_string())?) })
    }
}

fmi2_export::export_fmi2!(crate::Doubler);
use fmi2_symbols as fmi;

/// What the model logged: (status, category, message).
type Log = Mutex<Vec<(Fmi2Status, String, String)>>;

unsafe extern "C" fn log_sink(env: Fmi2ComponentEnvironment, _instance: Fmi2String, status: Fmi2Status, category: Fmi2String, message: Fmi2String) {
    let text = |s: Fmi2String| CStr::from_ptr(s).to_string_lossy().into_owned();
    // The exporter doubles '%' for the printf format; the C shim of an importer undoes it.
    (*(env as *const Log)).lock().unwrap().push((status, text(category), text(message).replace("%%", "%")));
}

/// The exporter calls the logger with its five fixed arguments only (messages are
/// formatted before), which on the C ABIs of x86-64 and AArch64 Linux reaches a
/// non-variadic function exactly as it reaches a variadic one. Rust cannot define a
/// variadic function, so the test's logger is that non-variadic one.
fn logger() -> Fmi2CallbackLogger {
    type Fixed = unsafe extern "C" fn(Fmi2ComponentEnvironment, Fmi2String, Fmi2Status, Fmi2String, Fmi2String);
    // SAFETY: as above; the two pointer types differ only in the variadic tail.
    Some(unsafe { std::mem::transmute::<Fixed, unsafe extern "C" fn(Fmi2ComponentEnvironment, Fmi2String, Fmi2Status, Fmi2String, Fmi2String, ...)>(log_sink) })
}

struct Fixture {
    c: Fmi2Component,
    log: Box<Log>,
    _callbacks: Box<Fmi2CallbackFunctions>,
}

impl Fixture {
    fn new(resources: &str) -> (Fmi2Component, Box<Log>, Box<Fmi2CallbackFunctions>) {
        let log: Box<Log> = Box::new(Mutex::new(Vec::new()));
        let callbacks = Box::new(Fmi2CallbackFunctions {
            logger: logger(),
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: &*log as *const Log as *mut c_void,
        });
        let guid = CString::new(Doubler::variables().guid.clone()).unwrap();
        let uri = CString::new(resources).unwrap();
        // SAFETY: valid strings and callbacks that outlive the instance; logging on.
        let c = unsafe { fmi::fmi2Instantiate(c"t".as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), uri.as_ptr(), &*callbacks, 0, 1) };
        (c, log, callbacks)
    }

    /// Instantiated and initialised, stepping.
    fn stepping() -> Self {
        let (c, log, callbacks) = Self::new("file:///tmp");
        assert!(!c.is_null());
        unsafe {
            assert_eq!(fmi::fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), Fmi2Status::Ok);
            assert_eq!(fmi::fmi2EnterInitializationMode(c), Fmi2Status::Ok);
            assert_eq!(fmi::fmi2ExitInitializationMode(c), Fmi2Status::Ok);
        }
        Self { c, log, _callbacks: callbacks }
    }

    /// The last message, which must have `status` and contain `needle`.
    #[track_caller]
    fn said(&self, status: Fmi2Status, needle: &str) {
        let log = self.log.lock().unwrap();
        let (s, category, message) = log.last().expect("a message was logged");
        let expected = match status {
            Fmi2Status::Error => "logStatusError",
            Fmi2Status::Discard => "logStatusDiscard",
            Fmi2Status::Warning => "logStatusWarning",
            _ => "logEvents",
        };
        assert_eq!((*s, category.as_str()), (status, expected), "{message}");
        assert!(message.contains(needle), "logged '{message}', expected '{needle}'");
    }

    fn y(&self) -> f64 {
        let mut y = 0.0;
        assert_eq!(unsafe { fmi::fmi2GetReal(self.c, &2, 1, &mut y) }, Fmi2Status::Ok);
        y
    }
}

impl Drop for Fixture {
    fn drop(&mut self) {
        unsafe { fmi::fmi2FreeInstance(self.c) };
    }
}

#[test]
fn a_null_instance_is_an_error_not_a_crash() {
    let c = null_mut();
    let mut v = 0.0;
    let mut s: Fmi2FmuState = null_mut();
    let mut size = 0usize;
    unsafe {
        assert_eq!(fmi::fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), Fmi2Status::Error);
        assert_eq!(fmi::fmi2EnterInitializationMode(c), Fmi2Status::Error);
        assert_eq!(fmi::fmi2DoStep(c, 0.0, 0.001, 1), Fmi2Status::Error);
        assert_eq!(fmi::fmi2GetReal(c, &0, 1, &mut v), Fmi2Status::Error);
        assert_eq!(fmi::fmi2SetReal(c, &0, 1, &v), Fmi2Status::Error);
        assert_eq!(fmi::fmi2GetFMUstate(c, &mut s), Fmi2Status::Error);
        assert_eq!(fmi::fmi2SerializedFMUstateSize(c, s, &mut size), Fmi2Status::Error);
        assert_eq!(fmi::fmi2GetStatus(c, FMI2_DO_STEP_STATUS, null_mut()), Fmi2Status::Error);
        assert_eq!(fmi::fmi2Terminate(c), Fmi2Status::Error);
        assert_eq!(fmi::fmi2Reset(c), Fmi2Status::Error);
        fmi::fmi2FreeInstance(c);
    }
}

#[test]
fn null_arguments_are_refused_with_a_message() {
    let f = Fixture::stepping();
    let c = f.c;
    let (mut y, mut n) = (0.0, 0);
    unsafe {
        assert_eq!(fmi::fmi2GetReal(c, null(), 1, &mut y), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetReal: a value or value-reference array is NULL");
        assert_eq!(fmi::fmi2GetReal(c, &2, 1, null_mut()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetReal: a value or value-reference array is NULL");
        assert_eq!(fmi::fmi2GetInteger(c, null(), 1, &mut n), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetInteger: a value or value-reference array is NULL");
        assert_eq!(fmi::fmi2GetBoolean(c, &0, 1, null_mut()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetBoolean: a value or value-reference array is NULL");
        assert_eq!(fmi::fmi2SetReal(c, &0, 1, null()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SetReal: a value or value-reference array is NULL");
        assert_eq!(fmi::fmi2SetInteger(c, null(), 1, &n), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SetInteger: a value or value-reference array is NULL");
        assert_eq!(fmi::fmi2SetBoolean(c, &0, 1, null()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SetBoolean: a value or value-reference array is NULL");
        // No values: NULL arrays are fine.
        assert_eq!(fmi::fmi2GetReal(c, null(), 0, null_mut()), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2SetBoolean(c, null(), 0, null()), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2SetDebugLogging(c, 1, 2, null()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SetDebugLogging: categories is NULL");
        // FMU states.
        assert_eq!(fmi::fmi2GetFMUstate(c, null_mut()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetFMUstate: the FMU state pointer is NULL");
        assert_eq!(fmi::fmi2SetFMUstate(c, null_mut()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SetFMUstate: the FMU state is NULL");
        let mut s: Fmi2FmuState = null_mut();
        assert_eq!(fmi::fmi2GetFMUstate(c, &mut s), Fmi2Status::Ok);
        let mut size = 0usize;
        assert_eq!(fmi::fmi2SerializedFMUstateSize(c, s, null_mut()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SerializedFMUstateSize: the size pointer is NULL");
        assert_eq!(fmi::fmi2SerializedFMUstateSize(c, null_mut(), &mut size), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SerializedFMUstateSize: the FMU state is NULL");
        assert_eq!(fmi::fmi2SerializedFMUstateSize(c, s, &mut size), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2SerializeFMUstate(c, s, null_mut(), size), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SerializeFMUstate: the byte buffer is NULL");
        let mut bytes = vec![0 as c_char; size];
        assert_eq!(fmi::fmi2SerializeFMUstate(c, s, bytes.as_mut_ptr(), size - 1), Fmi2Status::Error);
        f.said(Fmi2Status::Error, &format!("fmi2SerializeFMUstate: buffer of {} bytes, {size} needed", size - 1));
        assert_eq!(fmi::fmi2SerializeFMUstate(c, s, bytes.as_mut_ptr(), size), Fmi2Status::Ok);
        let mut back: Fmi2FmuState = null_mut();
        assert_eq!(fmi::fmi2DeSerializeFMUstate(c, null(), size, &mut back), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2DeSerializeFMUstate: the byte buffer is NULL");
        assert_eq!(fmi::fmi2DeSerializeFMUstate(c, bytes.as_ptr(), size, null_mut()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2DeSerializeFMUstate: the FMU state pointer is NULL");
        assert_eq!(fmi::fmi2DeSerializeFMUstate(c, bytes.as_ptr(), size, &mut back), Fmi2Status::Ok);
        // Freeing NULL, or a pointer to NULL, does nothing.
        assert_eq!(fmi::fmi2FreeFMUstate(c, null_mut()), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2FreeFMUstate(c, &mut back), Fmi2Status::Ok);
        assert!(back.is_null());
        assert_eq!(fmi::fmi2FreeFMUstate(c, &mut back), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2FreeFMUstate(c, &mut s), Fmi2Status::Ok);
    }
    // None of that harmed the instance.
    assert_eq!(fmi::fmi2DoStep(c, 0.0, 0.001, 1), Fmi2Status::Ok);
    assert_eq!(f.y(), 2.0);
}

#[test]
fn instantiate_refuses_missing_arguments_with_the_reason() {
    let guid = CString::new(Doubler::variables().guid.clone()).unwrap();
    let log: Box<Log> = Box::new(Mutex::new(Vec::new()));
    let callbacks = Fmi2CallbackFunctions {
        logger: logger(),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: &*log as *const Log as *mut c_void,
    };
    let uri = c"file:///tmp";
    let cases: [(Fmi2String, Fmi2Type, Fmi2String, Fmi2String, &str); 5] = [
        (null(), FMI2_CO_SIMULATION, guid.as_ptr(), uri.as_ptr(), "fmi2Instantiate: instanceName is missing"),
        (c"t".as_ptr(), FMI2_MODEL_EXCHANGE, guid.as_ptr(), uri.as_ptr(), "fmi2Instantiate: this FMU supports Co-Simulation only"),
        (c"t".as_ptr(), FMI2_CO_SIMULATION, null(), uri.as_ptr(), "fmi2Instantiate: wrong GUID None"),
        (c"t".as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), null(), "fmi2Instantiate: fmuResourceLocation is missing"),
        (c"t".as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), c"relative/path".as_ptr(), "is not a file: URI"),
    ];
    for (name, kind, g, r, needle) in cases {
        let c = unsafe { fmi::fmi2Instantiate(name, kind, g, r, &callbacks, 0, 0) };
        assert!(c.is_null(), "{needle}");
        let m = log.lock().unwrap().last().cloned().unwrap();
        assert_eq!((m.0, m.1.as_str()), (Fmi2Status::Error, "logStatusError"));
        assert!(m.2.contains(needle), "logged '{}', expected '{needle}'", m.2);
    }
    // No callbacks at all: NULL, and nothing to tell.
    assert!(unsafe { fmi::fmi2Instantiate(c"t".as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), uri.as_ptr(), null(), 0, 0) }.is_null());
}

#[test]
fn status_queries_answer_what_they_provide_and_discard_the_rest() {
    let f = Fixture::stepping();
    let c = f.c;
    unsafe {
        for k in 0..3 {
            assert_eq!(fmi::fmi2DoStep(c, k as f64 * 0.25, 0.25, 1), Fmi2Status::Ok);
        }
        let mut s = Fmi2Status::Fatal;
        assert_eq!(fmi::fmi2GetStatus(c, FMI2_DO_STEP_STATUS, &mut s), Fmi2Status::Ok);
        assert_eq!(s, Fmi2Status::Ok);
        assert_eq!(fmi::fmi2GetStatus(c, FMI2_PENDING_STATUS, &mut s), Fmi2Status::Discard);
        f.said(Fmi2Status::Discard, "fmi2GetStatus: status kind 1 is not provided");
        let mut t = 0.0;
        assert_eq!(fmi::fmi2GetRealStatus(c, FMI2_LAST_SUCCESSFUL_TIME, &mut t), Fmi2Status::Ok);
        assert_eq!(t, 0.75);
        assert_eq!(fmi::fmi2GetRealStatus(c, FMI2_DO_STEP_STATUS, &mut t), Fmi2Status::Discard);
        f.said(Fmi2Status::Discard, "fmi2GetRealStatus: status kind 0 is not provided");
        assert_eq!(fmi::fmi2GetRealStatus(c, FMI2_LAST_SUCCESSFUL_TIME, null_mut()), Fmi2Status::Discard);
        let mut b = FMI2_TRUE;
        assert_eq!(fmi::fmi2GetBooleanStatus(c, FMI2_TERMINATED, &mut b), Fmi2Status::Ok);
        assert_eq!(b, FMI2_FALSE, "the FMU never asks to stop");
        assert_eq!(fmi::fmi2GetBooleanStatus(c, FMI2_LAST_SUCCESSFUL_TIME, &mut b), Fmi2Status::Discard);
        f.said(Fmi2Status::Discard, "fmi2GetBooleanStatus: status kind 2 is not provided");
        let mut i = 0;
        assert_eq!(fmi::fmi2GetIntegerStatus(c, FMI2_DO_STEP_STATUS, &mut i), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetIntegerStatus is not supported by this FMU");
        let mut text: Fmi2String = null();
        assert_eq!(fmi::fmi2GetStringStatus(c, FMI2_PENDING_STATUS, &mut text), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetStringStatus is not supported by this FMU");
    }
}

#[test]
fn strings_are_set_copied_and_read_back_and_a_bad_one_changes_nothing() {
    let f = Fixture::stepping();
    let c = f.c;
    let read = || unsafe {
        let mut s: Fmi2String = null();
        assert_eq!(fmi::fmi2GetString(c, &0, 1, &mut s), Fmi2Status::Ok);
        CStr::from_ptr(s).to_str().unwrap().to_string()
    };
    assert_eq!(read(), "first", "the start value");
    unsafe {
        // The FMU copies the text: the caller's buffer may go away.
        let text = CString::new("second, with spaces").unwrap();
        assert_eq!(fmi::fmi2SetString(c, &0, 1, &text.as_ptr()), Fmi2Status::Ok);
        drop(text);
        assert_eq!(read(), "second, with spaces");
        let (vrs, values) = ([0u32, 0], [c"third".as_ptr(), null()]);
        assert_eq!(fmi::fmi2SetString(c, vrs.as_ptr(), 2, values.as_ptr()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SetString: value reference 0 got a NULL string");
        assert_eq!(read(), "second, with spaces", "a refused call set a value");
        let mut s: Fmi2String = null();
        assert_eq!(fmi::fmi2GetString(c, &1, 1, &mut s), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetString: no String variable has value reference 1");
        assert_eq!(fmi::fmi2GetString(c, &0, 1, null_mut()), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetString: a value or value-reference array is NULL");
        assert_eq!(fmi::fmi2GetString(c, null(), 0, null_mut()), Fmi2Status::Ok);
        // A copied FMU state keeps the text it had.
        let mut state: Fmi2FmuState = null_mut();
        assert_eq!(fmi::fmi2GetFMUstate(c, &mut state), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2SetString(c, &0, 1, &c"fourth".as_ptr()), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2SetFMUstate(c, state), Fmi2Status::Ok);
        assert_eq!(read(), "second, with spaces");
        assert_eq!(fmi::fmi2FreeFMUstate(c, &mut state), Fmi2Status::Ok);
        // Not an Error state: the instance steps on.
        assert_eq!(fmi::fmi2DoStep(c, 0.0, 0.001, 1), Fmi2Status::Ok);
    }
}

#[test]
fn unsupported_functions_are_errors_that_change_nothing() {
    let f = Fixture::stepping();
    let c = f.c;
    let (vr, order, mut v) = (0u32, 1i32, 0.0f64);
    unsafe {
        assert_eq!(fmi::fmi2GetDirectionalDerivative(c, &vr, 1, &vr, 1, &v, &mut v), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetDirectionalDerivative is not supported by this FMU (see its capability flags)");
        assert_eq!(fmi::fmi2SetRealInputDerivatives(c, &vr, 1, &order, &v), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SetRealInputDerivatives is not supported");
        assert_eq!(fmi::fmi2GetRealOutputDerivatives(c, &vr, 1, &order, &mut v), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2GetRealOutputDerivatives is not supported");
        assert_eq!(fmi::fmi2CancelStep(c), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2CancelStep is not supported");
        assert_eq!(CStr::from_ptr(fmi::fmi2GetVersion()).to_str(), Ok("2.0"));
        assert_eq!(CStr::from_ptr(fmi::fmi2GetTypesPlatform()).to_str(), Ok("default"));
        // Not an Error state: the instance steps on.
        assert_eq!(fmi::fmi2DoStep(c, 0.0, 0.001, 1), Fmi2Status::Ok);
    }
}

#[test]
fn a_step_with_a_warning_is_fmi2_warning_with_its_message_and_steps_on() {
    let f = Fixture::stepping();
    let c = f.c;
    unsafe {
        assert_eq!(fmi::fmi2SetDebugLogging(c, 1, 0, std::ptr::null()), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2SetReal(c, &0, 1, &7.0), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2DoStep(c, 0.0, 0.001, 1), Fmi2Status::Warning);
        f.said(Fmi2Status::Warning, "fmi2DoStep at t = 0: seven");
        assert_eq!(fmi::fmi2SetReal(c, &0, 1, &1.0), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2DoStep(c, 0.001, 0.001, 1), Fmi2Status::Ok);
    }
}

#[test]
fn a_panicking_model_is_an_error_with_its_message_and_resets() {
    let f = Fixture::stepping();
    let c = f.c;
    unsafe {
        assert_eq!(fmi::fmi2SetReal(c, &0, 1, &13.0), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2DoStep(c, 0.0, 0.001, 1), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2DoStep: internal error (panic: thirteen)");
        // The Error state: no more steps until reset.
        assert_eq!(fmi::fmi2DoStep(c, 0.0, 0.001, 1), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2DoStep must not be called in state Error");
        assert_eq!(fmi::fmi2Reset(c), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2EnterInitializationMode(c), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2ExitInitializationMode(c), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2DoStep(c, 0.0, 0.001, 1), Fmi2Status::Ok);
    }
    // Reset brought back the start value of u (1), not the 13 that panicked.
    assert_eq!(f.y(), 2.0);
    // A model that panics while instantiating gives NULL, with the reason.
    let (c, log, _callbacks) = Fixture::new("file:///tmp/panic");
    assert!(c.is_null());
    let m = log.lock().unwrap().last().cloned().unwrap();
    assert_eq!((m.0, m.1.as_str()), (Fmi2Status::Error, "logStatusError"));
    assert!(m.2.contains("fmi2Instantiate: internal error (panic: no model here)"), "{}", m.2);
}

#[test]
fn a_refused_tunable_value_is_put_back() {
    let f = Fixture::stepping();
    let c = f.c;
    let gain = || {
        let mut g = 0.0;
        assert_eq!(unsafe { fmi::fmi2GetReal(c, &3, 1, &mut g) }, Fmi2Status::Ok);
        g
    };
    unsafe {
        assert_eq!(fmi::fmi2SetReal(c, &3, 1, &0.25), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2SetReal(c, &3, 1, &-1.0), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2SetReal: gain must not be negative; the value was refused");
    }
    assert_eq!(gain(), 0.25, "a refused value was kept");
}

#[test]
fn steps_past_the_stop_time_or_that_the_model_cannot_take_are_refused_and_change_nothing() {
    let (c, log, callbacks) = Fixture::new("file:///tmp");
    let f = Fixture { c, log, _callbacks: callbacks };
    unsafe {
        assert_eq!(fmi::fmi2SetupExperiment(c, 0, 0.0, 0.0, 1, 2.002), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2EnterInitializationMode(c), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2ExitInitializationMode(c), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2DoStep(c, 0.0, 1.0, 1), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "fmi2DoStep: steps of at most 0.5 s, not 1; the step was refused");
        for k in 0..4 {
            assert_eq!(fmi::fmi2DoStep(c, k as f64 * 0.5, 0.5, 1), Fmi2Status::Ok);
        }
        assert_eq!(fmi::fmi2DoStep(c, 2.0, 0.002, 1), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2DoStep(c, 2.002, 0.001, 1), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "ends past the stop time 2.002 given to fmi2SetupExperiment");
        // Neither refusal moved the clock or ended the instance.
        let mut t = 0.0;
        assert_eq!(fmi::fmi2GetRealStatus(c, FMI2_LAST_SUCCESSFUL_TIME, &mut t), Fmi2Status::Ok);
        assert_eq!(t, 2.002);
        assert_eq!(fmi::fmi2Terminate(c), Fmi2Status::Ok);
    }
}

#[test]
fn a_serialized_state_brings_in_nothing_a_set_or_a_step_would_refuse() {
    let f = Fixture::stepping();
    let c = f.c;
    // The state's bytes with the first `from` (an f64's bytes) replaced by `to`'s.
    let replaced = |bytes: &[c_char], from: f64, to: f64| {
        let (from, to) = (from.to_le_bytes().map(|b| b as c_char), to.to_le_bytes().map(|b| b as c_char));
        let at = bytes.windows(8).position(|w| w == from).expect("the value is in the state");
        let mut out = bytes.to_vec();
        out[at..at + 8].copy_from_slice(&to);
        out
    };
    unsafe {
        assert_eq!(fmi::fmi2SetReal(c, &0, 1, &1.234_567_89), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2DoStep(c, 0.0, 0.001, 1), Fmi2Status::Ok);
        let mut s: Fmi2FmuState = null_mut();
        assert_eq!(fmi::fmi2GetFMUstate(c, &mut s), Fmi2Status::Ok);
        let mut size = 0usize;
        assert_eq!(fmi::fmi2SerializedFMUstateSize(c, s, &mut size), Fmi2Status::Ok);
        let mut bytes = vec![0 as c_char; size];
        assert_eq!(fmi::fmi2SerializeFMUstate(c, s, bytes.as_mut_ptr(), size), Fmi2Status::Ok);
        let mut back: Fmi2FmuState = null_mut();
        let mut longer = bytes.clone();
        longer.push(0);
        assert_eq!(fmi::fmi2DeSerializeFMUstate(c, longer.as_ptr(), longer.len(), &mut back), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "1 bytes past the end of the state");
        let nan_input = replaced(&bytes, 1.234_567_89, f64::NAN);
        assert_eq!(fmi::fmi2DeSerializeFMUstate(c, nan_input.as_ptr(), size, &mut back), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "u = NaN in the state, which fmi2SetReal refuses");
        let nan_time = replaced(&bytes, 0.001, f64::NAN);
        assert_eq!(fmi::fmi2DeSerializeFMUstate(c, nan_time.as_ptr(), size, &mut back), Fmi2Status::Error);
        f.said(Fmi2Status::Error, "the state's time NaN is not finite");
        assert!(back.is_null());
        assert_eq!(fmi::fmi2DeSerializeFMUstate(c, bytes.as_ptr(), size, &mut back), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2FreeFMUstate(c, &mut back), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2FreeFMUstate(c, &mut s), Fmi2Status::Ok);
        // The instance steps on from where it was.
        assert_eq!(fmi::fmi2DoStep(c, 0.001, 0.001, 1), Fmi2Status::Ok);
    }
}
