//! An FMI 2.0 Co-Simulation importer: unpacks a .fmu, reads its modelDescription.xml,
//! loads its shared library with libloading and calls the C API. It knows nothing
//! of HyQ: variables are found by name.

use anyhow::{anyhow, bail, Context, Result};
use fmi2::types::*;
use libloading::Library;
use std::collections::HashMap;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScalarType {
    Real,
    Integer,
    Boolean,
    String,
}

#[derive(Clone, Debug)]
pub struct ScalarVariable {
    pub name: String,
    pub vr: u32,
    pub scalar_type: ScalarType,
    pub causality: String,
    pub start: Option<String>,
}

/// The parts of modelDescription.xml an importer needs.
#[derive(Clone, Debug)]
pub struct ModelDescription {
    pub guid: String,
    pub model_identifier: String,
    pub default_step: Option<f64>,
    pub variables: Vec<ScalarVariable>,
    by_name: HashMap<String, usize>,
}

impl ModelDescription {
    pub fn parse(xml: &str) -> Result<Self> {
        let doc = roxmltree::Document::parse(xml).context("modelDescription.xml is not valid XML")?;
        let root = doc.root_element();
        if root.attribute("fmiVersion") != Some("2.0") {
            bail!("not an FMI 2.0 model description (fmiVersion {:?})", root.attribute("fmiVersion"));
        }
        let guid = root.attribute("guid").ok_or_else(|| anyhow!("modelDescription.xml has no guid"))?.to_string();
        let cs = root
            .children()
            .find(|n| n.has_tag_name("CoSimulation"))
            .ok_or_else(|| anyhow!("the FMU does not support Co-Simulation"))?;
        let model_identifier = cs.attribute("modelIdentifier").ok_or_else(|| anyhow!("no modelIdentifier"))?.to_string();
        let default_step = root
            .children()
            .find(|n| n.has_tag_name("DefaultExperiment"))
            .and_then(|n| n.attribute("stepSize"))
            .and_then(|s| s.parse().ok());
        let mut variables = Vec::new();
        for sv in root.descendants().filter(|n| n.has_tag_name("ScalarVariable")) {
            let name = sv.attribute("name").ok_or_else(|| anyhow!("ScalarVariable without name"))?.to_string();
            let vr = sv
                .attribute("valueReference")
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| anyhow!("{name}: bad valueReference"))?;
            let ty = sv.children().find(|n| n.is_element()).ok_or_else(|| anyhow!("{name}: no type element"))?;
            let scalar_type = match ty.tag_name().name() {
                "Real" => ScalarType::Real,
                "Integer" | "Enumeration" => ScalarType::Integer,
                "Boolean" => ScalarType::Boolean,
                "String" => ScalarType::String,
                other => bail!("{name}: unknown type {other}"),
            };
            variables.push(ScalarVariable {
                name,
                vr,
                scalar_type,
                causality: sv.attribute("causality").unwrap_or("local").to_string(),
                start: ty.attribute("start").map(str::to_string),
            });
        }
        let by_name = variables.iter().enumerate().map(|(i, v)| (v.name.clone(), i)).collect();
        Ok(Self { guid, model_identifier, default_step, variables, by_name })
    }

    pub fn variable(&self, name: &str) -> Result<&ScalarVariable> {
        self.by_name
            .get(name)
            .map(|&i| &self.variables[i])
            .ok_or_else(|| anyhow!("the FMU has no variable named '{name}'"))
    }

    /// Value reference of a variable of the expected type.
    pub fn vr(&self, name: &str, ty: ScalarType) -> Result<u32> {
        let v = self.variable(name)?;
        if v.scalar_type != ty {
            bail!("variable '{name}' is {:?}, not {ty:?}", v.scalar_type);
        }
        Ok(v.vr)
    }

    /// Value references of `names`, in order.
    pub fn vrs<S: AsRef<str>>(&self, names: &[S], ty: ScalarType) -> Result<Vec<u32>> {
        names.iter().map(|n| self.vr(n.as_ref(), ty)).collect()
    }
}

type Instantiate = unsafe extern "C" fn(Fmi2String, Fmi2Type, Fmi2String, Fmi2String, *const Fmi2CallbackFunctions, Fmi2Boolean, Fmi2Boolean) -> Fmi2Component;
type Free = unsafe extern "C" fn(Fmi2Component);
type Setup = unsafe extern "C" fn(Fmi2Component, Fmi2Boolean, f64, f64, Fmi2Boolean, f64) -> c_int;
type Simple = unsafe extern "C" fn(Fmi2Component) -> c_int;
type GetReal = unsafe extern "C" fn(Fmi2Component, *const u32, usize, *mut f64) -> c_int;
type SetReal = unsafe extern "C" fn(Fmi2Component, *const u32, usize, *const f64) -> c_int;
type GetInt = unsafe extern "C" fn(Fmi2Component, *const u32, usize, *mut i32) -> c_int;
type SetInt = unsafe extern "C" fn(Fmi2Component, *const u32, usize, *const i32) -> c_int;
type GetString = unsafe extern "C" fn(Fmi2Component, *const u32, usize, *mut Fmi2String) -> c_int;
type SetString = unsafe extern "C" fn(Fmi2Component, *const u32, usize, *const Fmi2String) -> c_int;
type DoStep = unsafe extern "C" fn(Fmi2Component, f64, f64, Fmi2Boolean) -> c_int;
type GetState = unsafe extern "C" fn(Fmi2Component, *mut Fmi2FmuState) -> c_int;
type SetState = unsafe extern "C" fn(Fmi2Component, Fmi2FmuState) -> c_int;
type StateSize = unsafe extern "C" fn(Fmi2Component, Fmi2FmuState, *mut usize) -> c_int;
type Serialize = unsafe extern "C" fn(Fmi2Component, Fmi2FmuState, *mut Fmi2Byte, usize) -> c_int;
type Deserialize = unsafe extern "C" fn(Fmi2Component, *const Fmi2Byte, usize, *mut Fmi2FmuState) -> c_int;
type DebugLogging = unsafe extern "C" fn(Fmi2Component, Fmi2Boolean, usize, *const Fmi2String) -> c_int;

struct Api {
    instantiate: Instantiate,
    free_instance: Free,
    set_debug_logging: DebugLogging,
    setup_experiment: Setup,
    enter_initialization_mode: Simple,
    exit_initialization_mode: Simple,
    terminate: Simple,
    reset: Simple,
    get_real: GetReal,
    set_real: SetReal,
    get_integer: GetInt,
    set_integer: SetInt,
    get_boolean: GetInt,
    set_boolean: SetInt,
    get_string: GetString,
    set_string: SetString,
    do_step: DoStep,
    get_fmu_state: GetState,
    set_fmu_state: SetState,
    free_fmu_state: GetState,
    serialized_size: StateSize,
    serialize: Serialize,
    deserialize: Deserialize,
}

/// A loaded FMU: unpacked files, model description, and the library's functions.
pub struct Fmu {
    pub description: ModelDescription,
    pub dir: PathBuf,
    _unpacked: Option<tempfile::TempDir>,
    api: Api,
    _lib: Library,
}

fn sym<T: Copy>(lib: &Library, name: &str) -> Result<T> {
    // SAFETY: the type is the FMI 2.0 signature of that symbol.
    unsafe {
        let s: libloading::Symbol<T> =
            lib.get(name.as_bytes()).with_context(|| format!("the FMU's library does not export {name}"))?;
        Ok(*s)
    }
}

impl Fmu {
    /// Unpack `path` (a .fmu) into a temporary folder, or use it as is if it is a folder.
    pub fn load(path: &Path) -> Result<Self> {
        let (dir, unpacked) = if path.is_dir() {
            (path.to_path_buf(), None)
        } else {
            let file = std::fs::File::open(path).with_context(|| format!("cannot open FMU {}", path.display()))?;
            let mut zip = zip::ZipArchive::new(file).with_context(|| format!("{} is not a zip archive", path.display()))?;
            let tmp = tempfile::Builder::new().prefix("hyq fmu ").tempdir()?;
            zip.extract(tmp.path()).with_context(|| format!("cannot unpack {}", path.display()))?;
            (tmp.path().to_path_buf(), Some(tmp))
        };
        let xml = std::fs::read_to_string(dir.join("modelDescription.xml"))
            .with_context(|| format!("{} has no modelDescription.xml", path.display()))?;
        let description = ModelDescription::parse(&xml)?;
        let so = dir.join("binaries/linux64").join(format!("{}.so", description.model_identifier));
        // SAFETY: loading the FMU's library runs its initialisers; that is what an FMU is for.
        let lib = unsafe { Library::new(&so) }.with_context(|| format!("cannot load {}", so.display()))?;
        let api = Api {
            instantiate: sym(&lib, "fmi2Instantiate")?,
            free_instance: sym(&lib, "fmi2FreeInstance")?,
            set_debug_logging: sym(&lib, "fmi2SetDebugLogging")?,
            setup_experiment: sym(&lib, "fmi2SetupExperiment")?,
            enter_initialization_mode: sym(&lib, "fmi2EnterInitializationMode")?,
            exit_initialization_mode: sym(&lib, "fmi2ExitInitializationMode")?,
            terminate: sym(&lib, "fmi2Terminate")?,
            reset: sym(&lib, "fmi2Reset")?,
            get_real: sym(&lib, "fmi2GetReal")?,
            set_real: sym(&lib, "fmi2SetReal")?,
            get_integer: sym(&lib, "fmi2GetInteger")?,
            set_integer: sym(&lib, "fmi2SetInteger")?,
            get_boolean: sym(&lib, "fmi2GetBoolean")?,
            set_boolean: sym(&lib, "fmi2SetBoolean")?,
            get_string: sym(&lib, "fmi2GetString")?,
            set_string: sym(&lib, "fmi2SetString")?,
            do_step: sym(&lib, "fmi2DoStep")?,
            get_fmu_state: sym(&lib, "fmi2GetFMUstate")?,
            set_fmu_state: sym(&lib, "fmi2SetFMUstate")?,
            free_fmu_state: sym(&lib, "fmi2FreeFMUstate")?,
            serialized_size: sym(&lib, "fmi2SerializedFMUstateSize")?,
            serialize: sym(&lib, "fmi2SerializeFMUstate")?,
            deserialize: sym(&lib, "fmi2DeSerializeFMUstate")?,
        };
        Ok(Self { description, dir, _unpacked: unpacked, api, _lib: lib })
    }

    /// The resources/ folder as a file URI, percent-encoded.
    pub fn resource_uri(&self) -> String {
        let path = self.dir.join("resources");
        let encoded = percent_encoding::utf8_percent_encode(&path.to_string_lossy(), URI_PATH).to_string();
        format!("file://{encoded}")
    }

    pub fn instantiate(&self, name: &str, logging_on: bool) -> Result<Instance<'_>> {
        self.instantiate_with(name, &self.description.guid, &self.resource_uri(), logging_on)
    }

    /// Instantiate with an explicit GUID and resource URI (tests use wrong ones).
    pub fn instantiate_with(&self, name: &str, guid: &str, resource_uri: &str, logging_on: bool) -> Result<Instance<'_>> {
        let sink = Box::new(LogSink { messages: Mutex::new(Vec::new()), echo: logging_on });
        let callbacks = Box::new(Fmi2CallbackFunctions {
            logger: Some(fmi2_import_logger),
            allocate_memory: Some(calloc_cb),
            free_memory: Some(free_cb),
            step_finished: None,
            component_environment: &*sink as *const LogSink as *mut c_void,
        });
        let cname = CString::new(name)?;
        let cguid = CString::new(guid)?;
        let curi = CString::new(resource_uri)?;
        // SAFETY: FMI 2.0 call with valid strings and callbacks that outlive the instance.
        let c = unsafe {
            (self.api.instantiate)(cname.as_ptr(), FMI2_CO_SIMULATION, cguid.as_ptr(), curi.as_ptr(), &*callbacks, FMI2_FALSE, logging_on as Fmi2Boolean)
        };
        if c.is_null() {
            bail!("fmi2Instantiate failed: {}", sink.joined());
        }
        Ok(Instance { fmu: self, c, _callbacks: callbacks, sink })
    }
}

const URI_PATH: &percent_encoding::AsciiSet =
    &percent_encoding::NON_ALPHANUMERIC.remove(b'/').remove(b'-').remove(b'_').remove(b'.').remove(b'~');

/// Messages the FMU logged, kept per instance.
pub struct LogSink {
    pub messages: Mutex<Vec<LogMessage>>,
    echo: bool,
}

#[derive(Clone, Debug)]
pub struct LogMessage {
    pub status: i32,
    pub category: String,
    pub message: String,
}

impl LogSink {
    fn joined(&self) -> String {
        let m = self.messages.lock().map(|m| m.clone()).unwrap_or_default();
        m.iter().map(|m| format!("[{}] {}", m.category, m.message)).collect::<Vec<_>>().join("; ")
    }
}

unsafe fn text(s: Fmi2String) -> String {
    if s.is_null() {
        "<NULL>".into()
    } else {
        CStr::from_ptr(s).to_string_lossy().into_owned()
    }
}

/// An FMU's status as an int: any value a C library returns is representable.
fn status_of(s: c_int) -> Fmi2Status {
    match s {
        0 => Fmi2Status::Ok,
        1 => Fmi2Status::Warning,
        2 => Fmi2Status::Discard,
        3 => Fmi2Status::Error,
        5 => Fmi2Status::Pending,
        _ => Fmi2Status::Fatal,
    }
}

extern "C" {
    /// The variadic FMI 2.0 logger, in src/logger.c: it expands the message's printf format
    /// with vsnprintf and passes the text to [`fmi2_import_log_sink`].
    fn fmi2_import_logger(env: Fmi2ComponentEnvironment, instance: Fmi2String, status: Fmi2Status, category: Fmi2String, message: Fmi2String, ...);
}

/// How the C logger produced the text it passes (the enum in src/logger.c).
const LOG_FORMATTED: c_int = 0;
const LOG_TRUNCATED: c_int = 1;
const LOG_UNFORMATTED: c_int = 2;

/// Receives every message from the C logger, formatted: `message` holds `len` bytes (or is
/// NULL when the FMU passed NULL), `env` is the instance's [`LogSink`]. The FMU doubles
/// every '%' in its text, so the format expansion has already made them single again.
#[no_mangle]
unsafe extern "C" fn fmi2_import_log_sink(
    env: Fmi2ComponentEnvironment,
    instance: Fmi2String,
    status: c_int,
    category: Fmi2String,
    message: *const c_char,
    len: usize,
    outcome: c_int,
) {
    // A panic must not unwind into C: a failed eprintln or anything else is dropped here.
    let _ = std::panic::catch_unwind(|| {
        if env.is_null() {
            return;
        }
        let sink = &*(env as *const LogSink);
        let mut text_of_message = if message.is_null() {
            "<NULL>".to_string()
        } else {
            String::from_utf8_lossy(std::slice::from_raw_parts(message.cast::<u8>(), len)).into_owned()
        };
        match outcome {
            LOG_FORMATTED => {}
            LOG_TRUNCATED => text_of_message.push_str(" [truncated: no memory for the whole message]"),
            LOG_UNFORMATTED => text_of_message.push_str(" [unformatted: vsnprintf rejected the format]"),
            _ => text_of_message.push_str(" [unknown logger outcome]"),
        }
        let m = LogMessage { status, category: text(category), message: text_of_message };
        if sink.echo || status >= Fmi2Status::Warning as i32 {
            eprintln!("[fmu {} {:?} {}] {}", text(instance), status_of(status), m.category, m.message);
        }
        if let Ok(mut v) = sink.messages.lock() {
            v.push(m);
        }
    });
}

unsafe extern "C" fn calloc_cb(n: usize, size: usize) -> *mut c_void {
    libc_calloc(n, size)
}

unsafe extern "C" fn free_cb(p: *mut c_void) {
    libc_free(p)
}

extern "C" {
    #[link_name = "calloc"]
    fn libc_calloc(n: usize, size: usize) -> *mut c_void;
    #[link_name = "free"]
    fn libc_free(p: *mut c_void);
}

/// An error status from an FMI call, with what the FMU logged.
#[derive(Debug)]
pub struct FmiError {
    pub function: &'static str,
    pub status: Fmi2Status,
    pub log: String,
}

impl std::fmt::Display for FmiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} returned {:?}: {}", self.function, self.status, self.log)
    }
}

impl std::error::Error for FmiError {}

/// The FMU reads as many values as there are value references: a shorter buffer would be
/// read or written past its end, so a mismatch is refused before the call.
fn same_len(function: &'static str, vrs: usize, values: usize) -> Result<(), FmiError> {
    if vrs == values {
        Ok(())
    } else {
        Err(FmiError {
            function,
            status: Fmi2Status::Error,
            log: format!("{vrs} value references but {values} values (the importer did not call the FMU)"),
        })
    }
}

/// One instance of the FMU; freed on drop.
pub struct Instance<'a> {
    fmu: &'a Fmu,
    c: Fmi2Component,
    _callbacks: Box<Fmi2CallbackFunctions>,
    pub sink: Box<LogSink>,
}

/// An FMU state owned by the FMU (fmi2GetFMUstate); free it with [`Instance::free_state`].
pub struct FmuState(Fmi2FmuState);

impl<'a> Instance<'a> {
    fn check(&self, function: &'static str, s: c_int) -> std::result::Result<(), FmiError> {
        let s = status_of(s);
        if matches!(s, Fmi2Status::Ok | Fmi2Status::Warning) {
            Ok(())
        } else {
            let log = self.sink.messages.lock().ok().and_then(|m| m.last().map(|m| m.message.clone())).unwrap_or_default();
            Err(FmiError { function, status: s, log })
        }
    }

    pub fn description(&self) -> &ModelDescription {
        &self.fmu.description
    }

    /// Every message logged so far.
    pub fn messages(&self) -> Vec<LogMessage> {
        self.sink.messages.lock().map(|m| m.clone()).unwrap_or_default()
    }

    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> Result<(), FmiError> {
        let c: Vec<CString> = categories.iter().map(|s| CString::new(*s).unwrap_or_default()).collect();
        let p: Vec<*const c_char> = c.iter().map(|s| s.as_ptr()).collect();
        let s = unsafe { (self.fmu.api.set_debug_logging)(self.c, on as i32, p.len(), p.as_ptr()) };
        self.check("fmi2SetDebugLogging", s)
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<(), FmiError> {
        let s = unsafe { (self.fmu.api.setup_experiment)(self.c, 0, 0.0, start, stop.is_some() as i32, stop.unwrap_or(0.0)) };
        self.check("fmi2SetupExperiment", s)
    }

    pub fn enter_initialization_mode(&mut self) -> Result<(), FmiError> {
        let s = unsafe { (self.fmu.api.enter_initialization_mode)(self.c) };
        self.check("fmi2EnterInitializationMode", s)
    }

    pub fn exit_initialization_mode(&mut self) -> Result<(), FmiError> {
        let s = unsafe { (self.fmu.api.exit_initialization_mode)(self.c) };
        self.check("fmi2ExitInitializationMode", s)
    }

    pub fn terminate(&mut self) -> Result<(), FmiError> {
        let s = unsafe { (self.fmu.api.terminate)(self.c) };
        self.check("fmi2Terminate", s)
    }

    pub fn reset(&mut self) -> Result<(), FmiError> {
        let s = unsafe { (self.fmu.api.reset)(self.c) };
        self.check("fmi2Reset", s)
    }

    pub fn get_real(&self, vr: &[u32], out: &mut [f64]) -> Result<(), FmiError> {
        same_len("fmi2GetReal", vr.len(), out.len())?;
        let s = unsafe { (self.fmu.api.get_real)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        self.check("fmi2GetReal", s)
    }

    pub fn set_real(&mut self, vr: &[u32], values: &[f64]) -> Result<(), FmiError> {
        same_len("fmi2SetReal", vr.len(), values.len())?;
        let s = unsafe { (self.fmu.api.set_real)(self.c, vr.as_ptr(), vr.len(), values.as_ptr()) };
        self.check("fmi2SetReal", s)
    }

    pub fn get_integer(&self, vr: &[u32], out: &mut [i32]) -> Result<(), FmiError> {
        same_len("fmi2GetInteger", vr.len(), out.len())?;
        let s = unsafe { (self.fmu.api.get_integer)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        self.check("fmi2GetInteger", s)
    }

    pub fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> Result<(), FmiError> {
        same_len("fmi2SetInteger", vr.len(), values.len())?;
        let s = unsafe { (self.fmu.api.set_integer)(self.c, vr.as_ptr(), vr.len(), values.as_ptr()) };
        self.check("fmi2SetInteger", s)
    }

    /// Set a Real or Integer parameter by name (an Integer takes the rounded value).
    pub fn set_parameter(&mut self, name: &str, value: f64) -> Result<()> {
        let v = self.fmu.description.variable(name)?.clone();
        match v.scalar_type {
            ScalarType::Real => self.set_real(&[v.vr], &[value])?,
            ScalarType::Integer => {
                if !(value.fract() == 0.0 && (i32::MIN as f64..=i32::MAX as f64).contains(&value)) {
                    bail!("{name} is an Integer: {value} is not one");
                }
                self.set_integer(&[v.vr], &[value as i32])?
            }
            ScalarType::Boolean => {
                if value != 0.0 && value != 1.0 {
                    bail!("{name} is a Boolean: {value} is neither 0 nor 1");
                }
                self.set_boolean(&[v.vr], &[value != 0.0])?
            }
            ScalarType::String => bail!("{name} is a String variable"),
        }
        Ok(())
    }

    pub fn get_boolean(&self, vr: &[u32], out: &mut [bool]) -> Result<(), FmiError> {
        same_len("fmi2GetBoolean", vr.len(), out.len())?;
        // fmi2Boolean is an int in C, so the values go through an int buffer.
        let mut raw = vec![FMI2_FALSE; vr.len()];
        let s = unsafe { (self.fmu.api.get_boolean)(self.c, vr.as_ptr(), vr.len(), raw.as_mut_ptr()) };
        for (o, r) in out.iter_mut().zip(raw) {
            *o = r != FMI2_FALSE;
        }
        self.check("fmi2GetBoolean", s)
    }

    pub fn set_boolean(&mut self, vr: &[u32], values: &[bool]) -> Result<(), FmiError> {
        same_len("fmi2SetBoolean", vr.len(), values.len())?;
        let raw: Vec<Fmi2Boolean> = values.iter().map(|&v| if v { FMI2_TRUE } else { FMI2_FALSE }).collect();
        let s = unsafe { (self.fmu.api.set_boolean)(self.c, vr.as_ptr(), vr.len(), raw.as_ptr()) };
        self.check("fmi2SetBoolean", s)
    }

    /// fmi2GetString, the values copied out (the FMU owns its pointers only until its next call).
    pub fn get_string(&self, vr: &[u32]) -> Result<Vec<String>, FmiError> {
        let mut raw: Vec<Fmi2String> = vec![std::ptr::null(); vr.len()];
        let s = unsafe { (self.fmu.api.get_string)(self.c, vr.as_ptr(), vr.len(), raw.as_mut_ptr()) };
        self.check("fmi2GetString", s)?;
        // SAFETY: on fmi2OK every pointer is a C string the FMU keeps until its next call.
        Ok(raw.iter().map(|&p| if p.is_null() { String::new() } else { unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned() }).collect())
    }

    /// fmi2SetString; a value with a NUL inside is refused before the call.
    pub fn set_string<S: AsRef<str>>(&mut self, vr: &[u32], values: &[S]) -> Result<(), FmiError> {
        same_len("fmi2SetString", vr.len(), values.len())?;
        let owned: Vec<CString> = values
            .iter()
            .map(|v| CString::new(v.as_ref()).map_err(|_| FmiError { function: "fmi2SetString", status: Fmi2Status::Error, log: format!("{:?} holds a NUL byte (the importer did not call the FMU)", v.as_ref()) }))
            .collect::<Result<_, _>>()?;
        let raw: Vec<Fmi2String> = owned.iter().map(|c| c.as_ptr()).collect();
        let s = unsafe { (self.fmu.api.set_string)(self.c, vr.as_ptr(), vr.len(), raw.as_ptr()) };
        self.check("fmi2SetString", s)
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmiError> {
        let s = unsafe { (self.fmu.api.do_step)(self.c, t, h, FMI2_TRUE) };
        self.check("fmi2DoStep", s)
    }

    pub fn get_state(&mut self) -> Result<FmuState, FmiError> {
        let mut st: Fmi2FmuState = std::ptr::null_mut();
        let s = unsafe { (self.fmu.api.get_fmu_state)(self.c, &mut st) };
        self.check("fmi2GetFMUstate", s).map(|_| FmuState(st))
    }

    pub fn set_state(&mut self, st: &FmuState) -> Result<(), FmiError> {
        let s = unsafe { (self.fmu.api.set_fmu_state)(self.c, st.0) };
        self.check("fmi2SetFMUstate", s)
    }

    pub fn free_state(&mut self, mut st: FmuState) -> Result<(), FmiError> {
        let s = unsafe { (self.fmu.api.free_fmu_state)(self.c, &mut st.0) };
        self.check("fmi2FreeFMUstate", s)
    }

    pub fn serialize_state(&mut self, st: &FmuState) -> Result<Vec<u8>, FmiError> {
        let mut size = 0usize;
        let s = unsafe { (self.fmu.api.serialized_size)(self.c, st.0, &mut size) };
        self.check("fmi2SerializedFMUstateSize", s)?;
        let mut buf = vec![0u8; size];
        let s = unsafe { (self.fmu.api.serialize)(self.c, st.0, buf.as_mut_ptr() as *mut Fmi2Byte, size) };
        self.check("fmi2SerializeFMUstate", s).map(|_| buf)
    }

    pub fn deserialize_state(&mut self, bytes: &[u8]) -> Result<FmuState, FmiError> {
        let mut st: Fmi2FmuState = std::ptr::null_mut();
        let s = unsafe { (self.fmu.api.deserialize)(self.c, bytes.as_ptr() as *const Fmi2Byte, bytes.len(), &mut st) };
        self.check("fmi2DeSerializeFMUstate", s).map(|_| FmuState(st))
    }
}

impl Drop for Instance<'_> {
    fn drop(&mut self) {
        unsafe { (self.fmu.api.free_instance)(self.c) };
    }
}

// An instance is used from one thread at a time; the FMU keeps no shared state.
unsafe impl Send for Instance<'_> {}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shim exactly as an FMU sees it: through the FMI 2.0 callback type.
    const LOGGER: Fmi2CallbackLogger = Some(fmi2_import_logger);

    fn new_sink() -> LogSink {
        LogSink { messages: Mutex::new(Vec::new()), echo: false }
    }

    fn env(sink: &LogSink) -> Fmi2ComponentEnvironment {
        sink as *const LogSink as *mut c_void
    }

    fn only(sink: &LogSink) -> LogMessage {
        let m = sink.messages.lock().unwrap();
        assert_eq!(m.len(), 1, "{m:?}");
        m[0].clone()
    }

    #[test]
    fn logger_expands_the_format() {
        let sink = new_sink();
        let logger = LOGGER.unwrap();
        unsafe {
            logger(env(&sink), c"fmu".as_ptr(), Fmi2Status::Ok, c"logEvents".as_ptr(), c"%s is %d%% at %.2f".as_ptr(), c"load".as_ptr(), 42 as c_int, 0.25f64);
        }
        let m = only(&sink);
        assert_eq!((m.status, m.category.as_str(), m.message.as_str()), (0, "logEvents", "load is 42% at 0.25"));
    }

    #[test]
    fn logger_prints_the_fmus_doubled_percent_once() {
        let sink = new_sink();
        unsafe {
            LOGGER.unwrap()(env(&sink), c"fmu".as_ptr(), Fmi2Status::Warning, c"logStatusWarning".as_ptr(), c"85 %% of the swing".as_ptr());
        }
        let m = only(&sink);
        assert_eq!((m.status, m.message.as_str()), (1, "85 % of the swing"));
    }

    #[test]
    fn logger_formats_messages_longer_than_its_stack_buffer() {
        let sink = new_sink();
        let long = "x".repeat(5000);
        let arg = CString::new(long.clone()).unwrap();
        unsafe {
            LOGGER.unwrap()(env(&sink), c"fmu".as_ptr(), Fmi2Status::Ok, c"logEvents".as_ptr(), c"<%s|%0700d>".as_ptr(), arg.as_ptr(), 7 as c_int);
        }
        let want = format!("<{long}|{:0700}>", 7);
        let m = only(&sink);
        assert_eq!(m.message.len(), want.len());
        assert_eq!(m.message, want);
    }

    #[test]
    fn logger_takes_null_strings() {
        let sink = new_sink();
        let null = std::ptr::null::<c_char>();
        unsafe {
            LOGGER.unwrap()(env(&sink), null, Fmi2Status::Error, null, c"step %d failed".as_ptr(), 3 as c_int);
            LOGGER.unwrap()(env(&sink), null, Fmi2Status::Ok, c"logEvents".as_ptr(), null);
            // No environment: nowhere to keep the message, and nothing to crash on.
            LOGGER.unwrap()(std::ptr::null_mut(), null, Fmi2Status::Ok, null, c"dropped".as_ptr());
        }
        let m = sink.messages.lock().unwrap().clone();
        assert_eq!(m.len(), 2, "{m:?}");
        assert_eq!((m[0].status, m[0].category.as_str(), m[0].message.as_str()), (3, "<NULL>", "step 3 failed"));
        assert_eq!((m[1].category.as_str(), m[1].message.as_str()), ("logEvents", "<NULL>"));
    }

    #[test]
    fn mismatched_lengths_are_an_error() {
        let e = same_len("fmi2SetBoolean", 65, 64).unwrap_err();
        assert_eq!((e.function, e.status), ("fmi2SetBoolean", Fmi2Status::Error));
        assert!(e.log.contains("65 value references but 64 values"), "{}", e.log);
        assert!(same_len("fmi2GetBoolean", 100, 100).is_ok());
    }
}
