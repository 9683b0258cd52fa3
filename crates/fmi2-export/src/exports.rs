//! The FMI 2.0 Co-Simulation C functions, generic over the model. Every function
//! catches panics (none may cross the C ABI) and checks its pointers.
//! [`export_fmi2!`](crate::export_fmi2) emits the `#[no_mangle]` symbols.

use super::instance::{FmiResult, Instance, Logged, Snapshot, ANY};
use super::logger::{emit, Category, Logger};
use super::types::*;
use super::{Model, Stepped};
use fmi2::VarType;
use std::ffi::{CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

pub static TYPES_PLATFORM: &CStr = c"default";
pub static VERSION: &CStr = c"2.0";

fn status(r: FmiResult) -> Fmi2Status {
    match r {
        Ok(()) => Fmi2Status::Ok,
        Err(Logged) => Fmi2Status::Error,
    }
}

/// What a caught panic said.
fn panic_text(panic: &(dyn std::any::Any + Send)) -> String {
    panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned()).unwrap_or_default()
}

/// Run `f` on the instance behind `c`; a panic becomes fmi2Error with a log line.
fn with<M: Model>(c: Fmi2Component, function: &str, f: impl FnOnce(&mut Instance<M>) -> FmiResult) -> Fmi2Status {
    if c.is_null() {
        return Fmi2Status::Error;
    }
    // SAFETY: c was returned by fmi2Instantiate below and not yet freed (FMI contract).
    let inst = unsafe { &mut *(c as *mut Instance<M>) };
    let result = catch_unwind(AssertUnwindSafe(|| f(&mut *inst)));
    match result {
        Ok(r) => status(r),
        Err(panic) => {
            let inst = unsafe { &mut *(c as *mut Instance<M>) };
            inst.fail(&format!("{function}: internal error (panic: {})", panic_text(&*panic)));
            Fmi2Status::Error
        }
    }
}

unsafe fn str_arg(s: Fmi2String) -> Option<String> {
    if s.is_null() {
        None
    } else {
        Some(CStr::from_ptr(s).to_string_lossy().into_owned())
    }
}

unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        Some(std::slice::from_raw_parts(p, n))
    }
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        Some(std::slice::from_raw_parts_mut(p, n))
    }
}

/// # Safety
/// FMI 2.0 contract for fmi2Instantiate.
pub unsafe fn instantiate<M: Model>(
    name: Fmi2String,
    fmu_type: Fmi2Type,
    guid: Fmi2String,
    resources: Fmi2String,
    functions: *const Fmi2CallbackFunctions,
    _visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Fmi2Component {
    let result = catch_unwind(AssertUnwindSafe(|| {
        if functions.is_null() {
            return std::ptr::null_mut();
        }
        let callbacks = *functions;
        let name = str_arg(name).unwrap_or_default();
        let fail = |msg: &str| {
            emit(&callbacks, &CString::new(name.clone()).unwrap_or_default(), Fmi2Status::Error, Category::Error, msg);
            std::ptr::null_mut()
        };
        if name.is_empty() {
            return fail("fmi2Instantiate: instanceName is missing");
        }
        if fmu_type != FMI2_CO_SIMULATION {
            return fail("fmi2Instantiate: this FMU supports Co-Simulation only");
        }
        let expected = &M::variables().guid;
        match str_arg(guid) {
            Some(g) if &g == expected => {}
            other => return fail(&format!("fmi2Instantiate: wrong GUID {other:?}; this FMU is {expected}")),
        }
        let Some(location) = str_arg(resources) else {
            return fail("fmi2Instantiate: fmuResourceLocation is missing; the model needs its resources/ folder");
        };
        let dir = match super::uri::resource_dir(&location) {
            Ok(d) => d,
            Err(e) => return fail(&format!("fmi2Instantiate: {e}")),
        };
        match M::instantiate(&dir) {
            Ok(model) => {
                let logger = Logger::new(callbacks, &name, logging_on != 0);
                logger.event(&format!("instantiated from {}", dir.display()));
                Box::into_raw(Box::new(Instance::new(logger, model))) as Fmi2Component
            }
            Err(e) => fail(&format!("fmi2Instantiate: {e}")),
        }
    }));
    result.unwrap_or_else(|panic| {
        // The importer still learns why it got NULL, if it gave a logger to tell.
        let _ = catch_unwind(AssertUnwindSafe(|| {
            if !functions.is_null() {
                let name = CString::new(str_arg(name).unwrap_or_default()).unwrap_or_default();
                emit(&*functions, &name, Fmi2Status::Error, Category::Error, &format!("fmi2Instantiate: internal error (panic: {})", panic_text(&*panic)));
            }
        }));
        std::ptr::null_mut()
    })
}

/// # Safety
/// `c` is an instance from [`instantiate`] or NULL.
pub unsafe fn free_instance<M: Model>(c: Fmi2Component) {
    if !c.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(c as *mut Instance<M>))));
    }
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn set_debug_logging<M: Model>(c: Fmi2Component, on: Fmi2Boolean, n: usize, categories: *const Fmi2String) -> Fmi2Status {
    with::<M>(c, "fmi2SetDebugLogging", |inst| {
        inst.check("fmi2SetDebugLogging", ANY)?;
        let Some(cats) = slice(categories, n) else {
            inst.logger.error("fmi2SetDebugLogging: categories is NULL");
            return Err(Logged);
        };
        let names: Vec<String> = cats.iter().filter_map(|&s| str_arg(s)).collect();
        inst.logger.set_debug_logging(on != 0, &names).map_err(|e| {
            inst.logger.error(&format!("fmi2SetDebugLogging: {e}"));
            Logged
        })
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn setup_experiment<M: Model>(c: Fmi2Component, _tol_defined: Fmi2Boolean, _tol: f64, start: f64, stop_defined: Fmi2Boolean, stop: f64) -> Fmi2Status {
    with::<M>(c, "fmi2SetupExperiment", |i| i.setup_experiment(start, (stop_defined != 0).then_some(stop)))
}

pub fn enter_initialization<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(c, "fmi2EnterInitializationMode", |i| i.enter_initialization())
}

pub fn exit_initialization<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(c, "fmi2ExitInitializationMode", |i| i.exit_initialization())
}

pub fn terminate<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(c, "fmi2Terminate", |i| i.terminate())
}

pub fn reset<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(c, "fmi2Reset", |i| {
        i.reset();
        Ok(())
    })
}

fn null_arg<M: Model>(i: &mut Instance<M>, function: &str) -> Logged {
    null_pointer(i, function, "a value or value-reference array")
}

fn null_pointer<M: Model>(i: &mut Instance<M>, function: &str, what: &str) -> Logged {
    i.logger.error(&format!("{function}: {what} is NULL"));
    Logged
}

/// # Safety
/// FMI 2.0 contract: arrays of length `n`.
pub unsafe fn get_real<M: Model>(c: Fmi2Component, vr: *const u32, n: usize, out: *mut f64) -> Fmi2Status {
    with::<M>(c, "fmi2GetReal", |i| match (slice(vr, n), slice_mut(out, n)) {
        (Some(vr), Some(out)) => i.get("fmi2GetReal", VarType::Real, vr, out, |io, k| io.real[k]),
        _ => Err(null_arg(i, "fmi2GetReal")),
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn get_integer<M: Model>(c: Fmi2Component, vr: *const u32, n: usize, out: *mut i32) -> Fmi2Status {
    with::<M>(c, "fmi2GetInteger", |i| match (slice(vr, n), slice_mut(out, n)) {
        (Some(vr), Some(out)) => i.get("fmi2GetInteger", VarType::Integer, vr, out, |io, k| io.integer[k]),
        _ => Err(null_arg(i, "fmi2GetInteger")),
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn get_boolean<M: Model>(c: Fmi2Component, vr: *const u32, n: usize, out: *mut Fmi2Boolean) -> Fmi2Status {
    with::<M>(c, "fmi2GetBoolean", |i| match (slice(vr, n), slice_mut(out, n)) {
        (Some(vr), Some(out)) => i.get("fmi2GetBoolean", VarType::Boolean, vr, out, |io, k| io.boolean[k] as Fmi2Boolean),
        _ => Err(null_arg(i, "fmi2GetBoolean")),
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn set_real<M: Model>(c: Fmi2Component, vr: *const u32, n: usize, v: *const f64) -> Fmi2Status {
    with::<M>(c, "fmi2SetReal", |i| match (slice(vr, n), slice(v, n)) {
        (Some(vr), Some(v)) => i.set("fmi2SetReal", VarType::Real, vr, v, crate::real_accepted, |io, k, x| io.real[k] = x),
        _ => Err(null_arg(i, "fmi2SetReal")),
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn set_integer<M: Model>(c: Fmi2Component, vr: *const u32, n: usize, v: *const i32) -> Fmi2Status {
    with::<M>(c, "fmi2SetInteger", |i| match (slice(vr, n), slice(v, n)) {
        (Some(vr), Some(v)) => i.set("fmi2SetInteger", VarType::Integer, vr, v, |_, _| true, |io, k, x| io.integer[k] = x),
        _ => Err(null_arg(i, "fmi2SetInteger")),
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn set_boolean<M: Model>(c: Fmi2Component, vr: *const u32, n: usize, v: *const Fmi2Boolean) -> Fmi2Status {
    with::<M>(c, "fmi2SetBoolean", |i| match (slice(vr, n), slice(v, n)) {
        (Some(vr), Some(v)) => i.set("fmi2SetBoolean", VarType::Boolean, vr, v, |_, _| true, |io, k, x| io.boolean[k] = x != 0),
        _ => Err(null_arg(i, "fmi2SetBoolean")),
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn get_string<M: Model>(c: Fmi2Component, vr: *const u32, n: usize, out: *mut Fmi2String) -> Fmi2Status {
    with::<M>(c, "fmi2GetString", |i| match (slice(vr, n), slice_mut(out, n)) {
        (Some(vr), Some(out)) => i.get_strings("fmi2GetString", vr, out),
        _ => Err(null_arg(i, "fmi2GetString")),
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn set_string<M: Model>(c: Fmi2Component, vr: *const u32, n: usize, v: *const Fmi2String) -> Fmi2Status {
    with::<M>(c, "fmi2SetString", |i| match (slice(vr, n), slice(v, n)) {
        (Some(vr), Some(v)) => {
            // Every pointer checked before anything is set, so a bad one changes nothing.
            if let Some(k) = v.iter().position(|p| p.is_null()) {
                let state = i.state();
                i.logger.error(&format!("fmi2SetString: value reference {} got a NULL string (state {state:?}); nothing was set", vr[k]));
                return Err(Logged);
            }
            // SAFETY: non-NULL, and NUL-terminated C strings by the FMI 2.0 contract.
            i.set_strings("fmi2SetString", vr, |k| unsafe { CStr::from_ptr(v[k]) })
        }
        _ => Err(null_arg(i, "fmi2SetString")),
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn get_fmu_state<M: Model>(c: Fmi2Component, state: *mut Fmi2FmuState) -> Fmi2Status {
    with::<M>(c, "fmi2GetFMUstate", |i| {
        if state.is_null() {
            return Err(null_pointer(i, "fmi2GetFMUstate", "the FMU state pointer"));
        }
        let snap = i.snapshot()?;
        let old = *state as *mut Snapshot<M>;
        if old.is_null() {
            *state = Box::into_raw(Box::new(snap)) as Fmi2FmuState;
        } else {
            // FMI 2.0: a non-NULL state is overwritten in place.
            *old = snap;
        }
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn set_fmu_state<M: Model>(c: Fmi2Component, state: Fmi2FmuState) -> Fmi2Status {
    with::<M>(c, "fmi2SetFMUstate", |i| {
        if state.is_null() {
            return Err(null_pointer(i, "fmi2SetFMUstate", "the FMU state"));
        }
        i.restore(&*(state as *const Snapshot<M>))
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn free_fmu_state<M: Model>(c: Fmi2Component, state: *mut Fmi2FmuState) -> Fmi2Status {
    with::<M>(c, "fmi2FreeFMUstate", |_| {
        if !state.is_null() && !(*state).is_null() {
            drop(Box::from_raw(*state as *mut Snapshot<M>));
            *state = std::ptr::null_mut();
        }
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn serialized_size<M: Model>(c: Fmi2Component, state: Fmi2FmuState, size: *mut usize) -> Fmi2Status {
    with::<M>(c, "fmi2SerializedFMUstateSize", |i| {
        if state.is_null() {
            return Err(null_pointer(i, "fmi2SerializedFMUstateSize", "the FMU state"));
        }
        if size.is_null() {
            return Err(null_pointer(i, "fmi2SerializedFMUstateSize", "the size pointer"));
        }
        *size = i.serialize(&*(state as *const Snapshot<M>))?.len();
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn serialize<M: Model>(c: Fmi2Component, state: Fmi2FmuState, bytes: *mut Fmi2Byte, size: usize) -> Fmi2Status {
    with::<M>(c, "fmi2SerializeFMUstate", |i| {
        if state.is_null() {
            return Err(null_pointer(i, "fmi2SerializeFMUstate", "the FMU state"));
        }
        if bytes.is_null() {
            return Err(null_pointer(i, "fmi2SerializeFMUstate", "the byte buffer"));
        }
        let data = i.serialize(&*(state as *const Snapshot<M>))?;
        if data.len() > size {
            i.logger.error(&format!("fmi2SerializeFMUstate: buffer of {size} bytes, {} needed", data.len()));
            return Err(Logged);
        }
        std::ptr::copy_nonoverlapping(data.as_ptr(), bytes as *mut u8, data.len());
        Ok(())
    })
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn deserialize<M: Model>(c: Fmi2Component, bytes: *const Fmi2Byte, size: usize, state: *mut Fmi2FmuState) -> Fmi2Status {
    with::<M>(c, "fmi2DeSerializeFMUstate", |i| {
        let Some(data) = slice(bytes as *const u8, size) else {
            return Err(null_pointer(i, "fmi2DeSerializeFMUstate", "the byte buffer"));
        };
        if state.is_null() {
            return Err(null_pointer(i, "fmi2DeSerializeFMUstate", "the FMU state pointer"));
        }
        let snap = i.deserialize(data)?;
        let old = *state as *mut Snapshot<M>;
        if old.is_null() {
            *state = Box::into_raw(Box::new(snap)) as Fmi2FmuState;
        } else {
            *old = snap;
        }
        Ok(())
    })
}

pub fn unsupported<M: Model>(c: Fmi2Component, function: &str) -> Fmi2Status {
    with::<M>(c, function, |i| {
        i.logger.error(&format!("{function} is not supported by this FMU (see its capability flags)"));
        Err(Logged)
    })
}

pub fn do_step<M: Model>(c: Fmi2Component, t: f64, h: f64, _no_prior: Fmi2Boolean) -> Fmi2Status {
    let mut warned = false;
    let status = with::<M>(c, "fmi2DoStep", |i| i.do_step(t, h).map(|s| warned = s != Stepped::Done));
    if warned && status == Fmi2Status::Ok {
        Fmi2Status::Warning
    } else {
        status
    }
}

/// The fmi2Get*Status pattern: `answer` gives the value for the one kind this FMU
/// provides; any other kind, or a NULL value pointer, is fmi2Discard.
unsafe fn status_query<M: Model, T>(
    c: Fmi2Component,
    function: &str,
    kind: Fmi2StatusKind,
    provided: Fmi2StatusKind,
    value: *mut T,
    answer: impl FnOnce(&Instance<M>) -> T,
) -> Fmi2Status {
    let mut result = Fmi2Status::Discard;
    let s = with::<M>(c, function, |i| {
        if kind == provided && !value.is_null() {
            *value = answer(i);
            result = Fmi2Status::Ok;
        } else {
            i.logger.log(Fmi2Status::Discard, Category::Discard, &format!("{function}: status kind {kind} is not provided"));
        }
        Ok(())
    });
    if s == Fmi2Status::Ok { result } else { s }
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn get_status<M: Model>(c: Fmi2Component, kind: Fmi2StatusKind, value: *mut Fmi2Status) -> Fmi2Status {
    // doStep is synchronous: its status was returned by fmi2DoStep itself.
    status_query::<M, _>(c, "fmi2GetStatus", kind, FMI2_DO_STEP_STATUS, value, |_| Fmi2Status::Ok)
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn get_real_status<M: Model>(c: Fmi2Component, kind: Fmi2StatusKind, value: *mut f64) -> Fmi2Status {
    status_query::<M, _>(c, "fmi2GetRealStatus", kind, FMI2_LAST_SUCCESSFUL_TIME, value, |i| i.time())
}

/// # Safety
/// FMI 2.0 contract.
pub unsafe fn get_boolean_status<M: Model>(c: Fmi2Component, kind: Fmi2StatusKind, value: *mut Fmi2Boolean) -> Fmi2Status {
    // The FMU never asks to stop the simulation on its own.
    status_query::<M, _>(c, "fmi2GetBooleanStatus", kind, FMI2_TERMINATED, value, |_| FMI2_FALSE)
}

/// Emit every FMI 2.0 Co-Simulation symbol for a model type.
#[macro_export]
macro_rules! export_fmi2 {
    ($model:ty) => {
        pub mod fmi2_symbols {
            use std::ffi::c_char;
            use $crate::exports as x;
            use $crate::types::*;
            type M = $model;

            #[no_mangle]
            pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char { x::TYPES_PLATFORM.as_ptr() }
            #[no_mangle]
            pub extern "C" fn fmi2GetVersion() -> *const c_char { x::VERSION.as_ptr() }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetDebugLogging(c: Fmi2Component, on: Fmi2Boolean, n: usize, cats: *const Fmi2String) -> Fmi2Status { x::set_debug_logging::<M>(c, on, n, cats) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2Instantiate(name: Fmi2String, t: Fmi2Type, guid: Fmi2String, res: Fmi2String, f: *const Fmi2CallbackFunctions, vis: Fmi2Boolean, log: Fmi2Boolean) -> Fmi2Component { x::instantiate::<M>(name, t, guid, res, f, vis, log) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) { x::free_instance::<M>(c) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetupExperiment(c: Fmi2Component, td: Fmi2Boolean, tol: f64, start: f64, sd: Fmi2Boolean, stop: f64) -> Fmi2Status { x::setup_experiment::<M>(c, td, tol, start, sd, stop) }
            #[no_mangle]
            pub extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status { x::enter_initialization::<M>(c) }
            #[no_mangle]
            pub extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status { x::exit_initialization::<M>(c) }
            #[no_mangle]
            pub extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status { x::terminate::<M>(c) }
            #[no_mangle]
            pub extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status { x::reset::<M>(c) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetReal(c: Fmi2Component, vr: *const u32, n: usize, v: *mut f64) -> Fmi2Status { x::get_real::<M>(c, vr, n, v) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetInteger(c: Fmi2Component, vr: *const u32, n: usize, v: *mut i32) -> Fmi2Status { x::get_integer::<M>(c, vr, n, v) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetBoolean(c: Fmi2Component, vr: *const u32, n: usize, v: *mut Fmi2Boolean) -> Fmi2Status { x::get_boolean::<M>(c, vr, n, v) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetString(c: Fmi2Component, vr: *const u32, n: usize, v: *mut Fmi2String) -> Fmi2Status { x::get_string::<M>(c, vr, n, v) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetReal(c: Fmi2Component, vr: *const u32, n: usize, v: *const f64) -> Fmi2Status { x::set_real::<M>(c, vr, n, v) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetInteger(c: Fmi2Component, vr: *const u32, n: usize, v: *const i32) -> Fmi2Status { x::set_integer::<M>(c, vr, n, v) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetBoolean(c: Fmi2Component, vr: *const u32, n: usize, v: *const Fmi2Boolean) -> Fmi2Status { x::set_boolean::<M>(c, vr, n, v) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetString(c: Fmi2Component, vr: *const u32, n: usize, v: *const Fmi2String) -> Fmi2Status { x::set_string::<M>(c, vr, n, v) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetFMUstate(c: Fmi2Component, s: *mut Fmi2FmuState) -> Fmi2Status { x::get_fmu_state::<M>(c, s) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetFMUstate(c: Fmi2Component, s: Fmi2FmuState) -> Fmi2Status { x::set_fmu_state::<M>(c, s) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2FreeFMUstate(c: Fmi2Component, s: *mut Fmi2FmuState) -> Fmi2Status { x::free_fmu_state::<M>(c, s) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SerializedFMUstateSize(c: Fmi2Component, s: Fmi2FmuState, size: *mut usize) -> Fmi2Status { x::serialized_size::<M>(c, s, size) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SerializeFMUstate(c: Fmi2Component, s: Fmi2FmuState, b: *mut Fmi2Byte, size: usize) -> Fmi2Status { x::serialize::<M>(c, s, b, size) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2DeSerializeFMUstate(c: Fmi2Component, b: *const Fmi2Byte, size: usize, s: *mut Fmi2FmuState) -> Fmi2Status { x::deserialize::<M>(c, b, size, s) }
            #[no_mangle]
            pub extern "C" fn fmi2GetDirectionalDerivative(c: Fmi2Component, _a: *const u32, _na: usize, _b: *const u32, _nb: usize, _dv: *const f64, _dz: *mut f64) -> Fmi2Status { x::unsupported::<M>(c, "fmi2GetDirectionalDerivative") }
            #[no_mangle]
            pub extern "C" fn fmi2SetRealInputDerivatives(c: Fmi2Component, _vr: *const u32, _n: usize, _o: *const i32, _v: *const f64) -> Fmi2Status { x::unsupported::<M>(c, "fmi2SetRealInputDerivatives") }
            #[no_mangle]
            pub extern "C" fn fmi2GetRealOutputDerivatives(c: Fmi2Component, _vr: *const u32, _n: usize, _o: *const i32, _v: *mut f64) -> Fmi2Status { x::unsupported::<M>(c, "fmi2GetRealOutputDerivatives") }
            #[no_mangle]
            pub extern "C" fn fmi2DoStep(c: Fmi2Component, t: f64, h: f64, np: Fmi2Boolean) -> Fmi2Status { x::do_step::<M>(c, t, h, np) }
            #[no_mangle]
            pub extern "C" fn fmi2CancelStep(c: Fmi2Component) -> Fmi2Status { x::unsupported::<M>(c, "fmi2CancelStep") }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetStatus(c: Fmi2Component, k: Fmi2StatusKind, v: *mut Fmi2Status) -> Fmi2Status { x::get_status::<M>(c, k, v) }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetRealStatus(c: Fmi2Component, k: Fmi2StatusKind, v: *mut f64) -> Fmi2Status { x::get_real_status::<M>(c, k, v) }
            #[no_mangle]
            pub extern "C" fn fmi2GetIntegerStatus(c: Fmi2Component, _k: Fmi2StatusKind, _v: *mut i32) -> Fmi2Status { x::unsupported::<M>(c, "fmi2GetIntegerStatus") }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetBooleanStatus(c: Fmi2Component, k: Fmi2StatusKind, v: *mut Fmi2Boolean) -> Fmi2Status { x::get_boolean_status::<M>(c, k, v) }
            #[no_mangle]
            pub extern "C" fn fmi2GetStringStatus(c: Fmi2Component, _k: Fmi2StatusKind, _v: *mut Fmi2String) -> Fmi2Status { x::unsupported::<M>(c, "fmi2GetStringStatus") }
        }
    };
}
