//! One FMU instance: the FMI 2.0 Co-Simulation state machine around a [`Model`].

use super::logger::{Category, Logger};
use super::types::Fmi2Status;
use super::{Io, Model, Stepped};
use fmi2::{Causality, VarType, Variability, Variable};
use serde::{Deserialize, Serialize};

/// States of the FMI 2.0 Co-Simulation state machine, as bits so that each
/// function can name the states it is allowed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum State {
    Instantiated = 1,
    InitializationMode = 2,
    StepComplete = 4,
    StepFailed = 8,
    Terminated = 16,
    Error = 32,
}

pub const ANY: u32 = 63;
pub const GETTABLE: u32 = State::InitializationMode as u32
    | State::StepComplete as u32
    | State::StepFailed as u32
    | State::Terminated as u32
    | State::Error as u32;
pub const SETTABLE: u32 = State::Instantiated as u32 | State::InitializationMode as u32 | State::StepComplete as u32;
/// FMU-state functions are allowed in every state (FMI 2.0 table, Co-Simulation).
pub const STATE_OPS: u32 = ANY;

/// Bump when the serialized layout of the FMU state (or the model's state) changes.
const STATE_VERSION: u32 = 4;

/// An error already logged; the FMI function returns fmi2Error.
#[derive(Debug)]
pub struct Logged;

pub type FmiResult<T = ()> = Result<T, Logged>;

/// A snapshot for fmi2GetFMUstate / fmi2SetFMUstate.
#[derive(Clone)]
pub struct Snapshot<M> {
    state: State,
    time: f64,
    io: Io,
    model: M,
}

/// The serialized form: everything but the model travels through serde; the model
/// serializes its own dynamic state.
#[derive(Serialize, Deserialize)]
struct Wire {
    /// Layout version of this struct and of the model's state bytes.
    version: u32,
    guid: String,
    state: State,
    time: f64,
    io: Io,
    model: Vec<u8>,
}

pub struct Instance<M: Model> {
    pub logger: Logger,
    state: State,
    time: f64,
    stop_time: Option<f64>,
    io: Io,
    model: M,
    initial: M,
    /// What fmi2GetString handed out last: valid until the next call (FMI 2.0).
    strings_out: Vec<Vec<u8>>,
}

impl<M: Model> Instance<M> {
    pub fn new(logger: Logger, model: M) -> Self {
        Self {
            logger,
            state: State::Instantiated,
            time: 0.0,
            stop_time: None,
            io: M::variables().start_io(),
            initial: model.clone(),
            model,
            strings_out: Vec::new(),
        }
    }

    pub fn state(&self) -> State {
        self.state
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    /// Refuse a call made in a state that does not allow it.
    pub fn check(&mut self, function: &str, allowed: u32) -> FmiResult {
        if self.state as u32 & allowed != 0 {
            Ok(())
        } else {
            self.logger.error(&format!("{function} must not be called in state {:?}", self.state));
            Err(Logged)
        }
    }

    /// Log an error and move to the Error state (FMI 2.0: the instance may then only
    /// be reset, freed, read, or restored from an FMU state).
    pub fn fail(&mut self, message: &str) -> Logged {
        self.logger.error(message);
        self.state = State::Error;
        Logged
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> FmiResult {
        self.check("fmi2SetupExperiment", State::Instantiated as u32)?;
        if !start.is_finite() || stop.is_some_and(|s| !s.is_finite() || s < start) {
            self.logger.error(&format!("fmi2SetupExperiment: bad start {start} / stop {stop:?}"));
            return Err(Logged);
        }
        self.time = start;
        self.stop_time = stop;
        Ok(())
    }

    pub fn enter_initialization(&mut self) -> FmiResult {
        self.check("fmi2EnterInitializationMode", State::Instantiated as u32)?;
        self.state = State::InitializationMode;
        Ok(())
    }

    pub fn exit_initialization(&mut self) -> FmiResult {
        self.check("fmi2ExitInitializationMode", State::InitializationMode as u32)?;
        if let Err(e) = self.model.initialize(&mut self.io) {
            return Err(self.fail(&format!("initialisation failed: {e}")));
        }
        self.state = State::StepComplete;
        self.logger.event("initialised; stepping");
        Ok(())
    }

    pub fn terminate(&mut self) -> FmiResult {
        self.check("fmi2Terminate", State::StepComplete as u32 | State::StepFailed as u32)?;
        self.state = State::Terminated;
        Ok(())
    }

    pub fn reset(&mut self) {
        self.model = self.initial.clone();
        self.io = M::variables().start_io();
        self.time = 0.0;
        self.stop_time = None;
        self.state = State::Instantiated;
        self.logger.restore();
        self.logger.event("reset");
    }

    fn variable(&self, function: &str, t: VarType, vr: u32) -> FmiResult<&'static Variable> {
        M::variables().of_type(t).get(vr as usize).ok_or_else(|| self.no_variable(function, t, vr))
    }

    fn no_variable(&self, function: &str, t: VarType, vr: u32) -> Logged {
        self.logger.error(&format!("{function}: no {t:?} variable has value reference {vr}"));
        Logged
    }

    /// Check every value reference before touching any value, so a bad call changes nothing.
    pub fn get<T: Copy>(&mut self, function: &str, t: VarType, vrs: &[u32], out: &mut [T], read: impl Fn(&Io, usize) -> T) -> FmiResult {
        self.readable(function, t, vrs)?;
        for (o, &vr) in out.iter_mut().zip(vrs) {
            *o = read(&self.io, vr as usize);
        }
        Ok(())
    }

    /// A get may go on: the state allows it, every value reference names a variable of
    /// type `t`, and in initialisation mode the outputs are computed when one is asked for.
    fn readable(&mut self, function: &str, t: VarType, vrs: &[u32]) -> FmiResult {
        self.check(function, GETTABLE)?;
        let mut output = false;
        for &vr in vrs {
            output |= self.variable(function, t, vr)?.causality == Causality::Output;
        }
        if self.state == State::InitializationMode && output {
            // Outputs are initial unknowns: computed from the inputs and parameters set so
            // far, on a copy, so the model itself starts at fmi2ExitInitializationMode.
            if let Err(e) = self.model.clone().initialize(&mut self.io) {
                self.logger.error(&format!("{function}: outputs cannot be computed yet: {e}"));
                return Err(Logged);
            }
        }
        Ok(())
    }

    /// fmi2GetString: the values stay owned by the instance until its next call (in
    /// buffers kept from call to call, so a string read every step allocates nothing).
    pub fn get_strings(&mut self, function: &str, vrs: &[u32], out: &mut [*const std::ffi::c_char]) -> FmiResult {
        self.readable(function, VarType::String, vrs)?;
        if self.strings_out.len() < vrs.len() {
            self.strings_out.resize_with(vrs.len(), Vec::new);
        }
        for ((o, buffer), &vr) in out.iter_mut().zip(&mut self.strings_out).zip(vrs) {
            // A value came in through fmi2SetString (a C string) or is a start text: no NUL inside.
            buffer.clear();
            buffer.extend_from_slice(self.io.string[vr as usize].as_bytes());
            buffer.push(0);
            *o = buffer.as_ptr().cast();
        }
        Ok(())
    }

    /// fmi2SetString with `value(k)` the k-th value. After the state and the variables'
    /// causalities allow the call, a value equal to the one held is taken as it is (a
    /// master sends every connected String every step); a new one must pass
    /// [`Model::check_string`], else the call is refused with the reason, nothing is set and
    /// the instance stays as it was (the master may set a better value). Values are copied
    /// into the held strings' buffers, the last of a repeated reference winning; text that
    /// is not UTF-8 is taken with its bad bytes replaced. Allocates only for a string
    /// longer than its buffer or not UTF-8.
    pub fn set_strings<'v>(&mut self, function: &str, vrs: &[u32], value: impl Fn(usize) -> &'v std::ffi::CStr) -> FmiResult {
        let tuned = self.permit(function, VarType::String, vrs)?;
        for (k, &vr) in vrs.iter().enumerate() {
            let (c, held) = (value(k), &self.io.string[vr as usize]);
            if held.as_bytes() == c.to_bytes() {
                continue;
            }
            if let Err(e) = M::check_string(vr, &c.to_string_lossy()) {
                let name = &M::variables().string[vr as usize].name;
                self.logger.error(&format!("{function}: {name}: {e}; nothing was set"));
                return Err(Logged);
            }
        }
        let before = tuned.then(|| self.io.clone());
        for (k, &vr) in vrs.iter().enumerate() {
            let (c, held) = (value(k), &mut self.io.string[vr as usize]);
            if held.as_bytes() != c.to_bytes() {
                held.clear();
                held.push_str(&c.to_string_lossy());
            }
        }
        self.tune(function, before)
    }

    /// The state allows setting, and every value reference names a variable of type `t`
    /// that may be set now (else the call is refused: a variable that may never be set in
    /// this state moves the instance to the Error state). Whether a tunable parameter is
    /// among them.
    fn permit(&mut self, function: &str, t: VarType, vrs: &[u32]) -> FmiResult<bool> {
        self.check(function, SETTABLE)?;
        let access = M::variables().access(t);
        let mut tuned = false;
        for &vr in vrs {
            let Some(a) = access.get(vr as usize) else {
                return Err(self.no_variable(function, t, vr));
            };
            tuned |= a.causality == Causality::Parameter && self.state == State::StepComplete;
            let allowed = match (a.causality, self.state) {
                (Causality::Output, _) => false,
                (Causality::Input, _) => true,
                (Causality::Parameter, State::StepComplete) => a.variability == Variability::Tunable,
                (Causality::Parameter, _) => true,
            };
            if !allowed {
                let (state, v) = (self.state, self.variable(function, t, vr)?);
                return Err(self.fail(&format!("{function}: {} ({:?}, {:?}) cannot be set in state {state:?}", v.name, v.causality, v.variability)));
            }
        }
        Ok(tuned)
    }

    /// After a set that changed a tunable parameter (`before`: the values before the set),
    /// let the model prepare for it; if the model refuses them, the values are put back, so
    /// that a refused call changes nothing (the instance is in the Error state, and an FMU
    /// state saved before, or one read now, holds the parameters that were accepted).
    fn tune(&mut self, function: &str, before: Option<Io>) -> FmiResult {
        if let Some(before) = before {
            if let Err(e) = self.model.tuned(&self.io) {
                self.io = before;
                return Err(self.fail(&format!("{function}: {e}; the value was refused")));
            }
        }
        Ok(())
    }

    pub fn set<T: Copy>(&mut self, function: &str, t: VarType, vrs: &[u32], values: &[T], legal: impl Fn(T, bool) -> bool, write: impl Fn(&mut Io, usize, T)) -> FmiResult {
        let tuned = self.permit(function, t, vrs)?;
        let access = M::variables().access(t);
        for (&vr, &value) in vrs.iter().zip(values) {
            if !legal(value, access[vr as usize].accepts_nan) {
                let v = self.variable(function, t, vr)?;
                let what = if v.accepts_nan { "finite or NaN (unknown)" } else { "finite" };
                return Err(self.fail(&format!("{function}: {} must be {what}; the value was refused", v.name)));
            }
        }
        // Only a tunable parameter set between steps (rare) pays for the copy.
        let before = tuned.then(|| self.io.clone());
        for (&vr, &value) in vrs.iter().zip(values) {
            write(&mut self.io, vr as usize, value);
        }
        self.tune(function, before)
    }

    /// A step from another time than the FMU's own is refused and changes nothing, as
    /// the Reference FMUs do: the model cannot jump in time.
    pub fn do_step(&mut self, t: f64, h: f64) -> FmiResult<Stepped> {
        self.check("fmi2DoStep", State::StepComplete as u32)?;
        if !(h > 0.0 && h.is_finite() && t.is_finite()) {
            self.logger.error(&format!("fmi2DoStep: communication step {h} from {t} is not a positive finite step"));
            return Err(Logged);
        }
        if (t - self.time).abs() > 1e-9 * (1.0 + self.time.abs()) {
            self.logger.error(&format!("fmi2DoStep: communication point {t} differs from the FMU time {}; the step was refused", self.time));
            return Err(Logged);
        }
        // FMI 2.0, fmi2SetupExperiment: with a stop time defined, no step may end past it.
        if let Some(stop) = self.stop_time.filter(|&stop| t + h > stop + 1e-9 * (1.0 + stop.abs())) {
            self.logger.error(&format!("fmi2DoStep: the step from {t} by {h} ends past the stop time {stop} given to fmi2SetupExperiment; the step was refused"));
            return Err(Logged);
        }
        if let Err(e) = self.model.check_step(h) {
            self.logger.error(&format!("fmi2DoStep: {e}; the step was refused"));
            return Err(Logged);
        }
        let stepped = match self.model.do_step(&mut self.io, t, h) {
            Ok(s) => s,
            Err(e) => return Err(self.fail(&format!("fmi2DoStep at t = {t}: {e}"))),
        };
        if let Stepped::Warning(message) = stepped {
            self.logger.log(Fmi2Status::Warning, Category::Warning, &format!("fmi2DoStep at t = {t}: {message}"));
        }
        self.time = t + h;
        Ok(stepped)
    }

    pub fn snapshot(&mut self) -> FmiResult<Snapshot<M>> {
        self.check("fmi2GetFMUstate", STATE_OPS)?;
        Ok(Snapshot { state: self.state, time: self.time, io: self.io.clone(), model: self.model.clone() })
    }

    pub fn restore(&mut self, s: &Snapshot<M>) -> FmiResult {
        self.check("fmi2SetFMUstate", STATE_OPS)?;
        self.state = s.state;
        self.time = s.time;
        self.io.clone_from(&s.io);
        self.model = s.model.clone();
        Ok(())
    }

    pub fn serialize(&self, s: &Snapshot<M>) -> FmiResult<Vec<u8>> {
        let model = s.model.save().map_err(|e| {
            self.logger.error(&format!("fmi2SerializeFMUstate: {e}"));
            Logged
        })?;
        let wire = Wire { version: STATE_VERSION, guid: M::variables().guid.clone(), state: s.state, time: s.time, io: s.io.clone(), model };
        postcard::to_allocvec(&wire).map_err(|e| {
            self.logger.error(&format!("fmi2SerializeFMUstate: {e}"));
            Logged
        })
    }

    pub fn deserialize(&mut self, bytes: &[u8]) -> FmiResult<Snapshot<M>> {
        self.check("fmi2DeSerializeFMUstate", STATE_OPS)?;
        let wire: Wire = match postcard::take_from_bytes(bytes) {
            Ok((w, [])) => w,
            Ok((_, rest)) => {
                self.logger.error(&format!("fmi2DeSerializeFMUstate: {} bytes past the end of the state; not a state this FMU serialized", rest.len()));
                return Err(Logged);
            }
            Err(e) => {
                self.logger.error(&format!("fmi2DeSerializeFMUstate: not a serialized state of this FMU ({e})"));
                return Err(Logged);
            }
        };
        if wire.version != STATE_VERSION {
            self.logger.error(&format!("fmi2DeSerializeFMUstate: state layout version {}, this FMU reads {STATE_VERSION}", wire.version));
            return Err(Logged);
        }
        if wire.guid != M::variables().guid {
            self.logger.error(&format!("fmi2DeSerializeFMUstate: state is from another FMU (GUID {})", wire.guid));
            return Err(Logged);
        }
        let v = M::variables();
        if wire.io.real.len() != v.real.len() || wire.io.integer.len() != v.integer.len() || wire.io.boolean.len() != v.boolean.len() || wire.io.string.len() != v.string.len() {
            self.logger.error("fmi2DeSerializeFMUstate: state has the wrong number of variables");
            return Err(Logged);
        }
        // What fmi2SetReal and fmi2DoStep would refuse, a restored state may not bring in.
        if !wire.time.is_finite() {
            self.logger.error(&format!("fmi2DeSerializeFMUstate: the state's time {} is not finite", wire.time));
            return Err(Logged);
        }
        let access = v.access(VarType::Real);
        if let Some(vr) = (0..v.real.len()).find(|&vr| access[vr].causality != Causality::Output && !crate::real_accepted(wire.io.real[vr], access[vr].accepts_nan)) {
            self.logger.error(&format!("fmi2DeSerializeFMUstate: {} = {} in the state, which fmi2SetReal refuses", v.real[vr].name, wire.io.real[vr]));
            return Err(Logged);
        }
        for (vr, text) in wire.io.string.iter().enumerate() {
            if let Err(e) = M::check_string(vr as u32, text) {
                self.logger.error(&format!("fmi2DeSerializeFMUstate: {}: {e}", v.string[vr].name));
                return Err(Logged);
            }
        }
        match self.model.restore(&wire.model) {
            Ok(model) => Ok(Snapshot { state: wire.state, time: wire.time, io: wire.io, model }),
            Err(e) => {
                self.logger.error(&format!("fmi2DeSerializeFMUstate: {e}"));
                Err(Logged)
            }
        }
    }
}
