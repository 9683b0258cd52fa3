//! A generic FMI 2.0 Co-Simulation exporter: the C ABI, the state machine, logging,
//! instances and FMU states. It knows variables (a [`fmi2::ModelDescription`]) but
//! nothing about the model behind them; a model plugs in through [`Model`] and
//! [`export_fmi2!`](crate::export_fmi2).

pub mod exports;
pub mod instance;
pub mod logger;
pub mod uri;

pub use fmi2::types;
use fmi2::{Causality, ModelDescription, VarType, Variability, Variable};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Values of every variable, indexed by value reference within each type.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Io {
    pub real: Vec<f64>,
    pub integer: Vec<i32>,
    pub boolean: Vec<bool>,
    pub string: Vec<String>,
}

/// The variable table split by type, each indexed by value reference.
pub struct Variables {
    pub guid: String,
    pub real: Vec<Variable>,
    pub integer: Vec<Variable>,
    pub boolean: Vec<Variable>,
    pub string: Vec<Variable>,
    /// What fmi2Set* checks of each variable, per type, in the same order: a few bytes
    /// each, so a call that sets the map's 5,123 inputs does not walk the full records.
    access: [Vec<Access>; 4],
}

/// The part of a [`Variable`] that decides whether a value may be set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Access {
    pub causality: Causality,
    pub variability: Variability,
    pub accepts_nan: bool,
}

impl Access {
    fn of(v: &Variable) -> Self {
        Self { causality: v.causality, variability: v.variability, accepts_nan: v.accepts_nan }
    }
}

/// Whether a Real may take `x`: finite, or NaN (unknown) where the variable says so.
pub fn real_accepted(x: f64, accepts_nan: bool) -> bool {
    x.is_finite() || (accepts_nan && x.is_nan())
}

fn type_index(t: VarType) -> usize {
    match t {
        VarType::Real => 0,
        VarType::Integer => 1,
        VarType::Boolean => 2,
        VarType::String => 3,
    }
}

impl Variables {
    /// The table of `d`, split by type; for a model's [`Model::variables`], built once.
    pub fn new(d: &ModelDescription) -> Variables {
        let [real, integer, boolean, string] = VarType::ALL.map(|t| d.of_type(t));
        let access = [&real, &integer, &boolean, &string].map(|vs| vs.iter().map(Access::of).collect());
        Variables { guid: d.guid(), real, integer, boolean, string, access }
    }

    /// [`Variables::of_type`]'s access checks, indexed by value reference.
    pub fn access(&self, t: VarType) -> &[Access] {
        &self.access[type_index(t)]
    }

    pub fn of_type(&self, t: VarType) -> &[Variable] {
        match t {
            VarType::Real => &self.real,
            VarType::Integer => &self.integer,
            VarType::Boolean => &self.boolean,
            VarType::String => &self.string,
        }
    }

    /// Start values of every variable (calculated outputs start at zero).
    pub fn start_io(&self) -> Io {
        Io {
            real: self.real.iter().map(|v| v.start.unwrap_or(0.0)).collect(),
            integer: self.integer.iter().map(|v| v.start.unwrap_or(0.0) as i32).collect(),
            boolean: self.boolean.iter().map(|v| v.start.unwrap_or(0.0) != 0.0).collect(),
            string: self.string.iter().map(|v| v.start_text.clone().unwrap_or_default()).collect(),
        }
    }
}

/// A step that went through: plainly, or with something the importer should know
/// (fmi2Warning, the message logged under the warning category).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stepped {
    Done,
    Warning(&'static str),
}

/// What a model provides to the FMI layer.
pub trait Model: Clone + Send + Sized + 'static {
    /// The model's variables (one table per process: keep it in a `OnceLock`).
    fn variables() -> &'static Variables;
    /// Build the model from the FMU's unpacked resources/ folder.
    fn instantiate(resources: &Path) -> Result<Self, String>;
    /// Compute the outputs from the inputs and parameters at the end of initialisation.
    fn initialize(&mut self, io: &mut Io) -> Result<(), String>;
    /// Advance from `t` by `h` seconds: read inputs from `io`, write outputs to it.
    /// Must not allocate.
    fn do_step(&mut self, io: &mut Io, t: f64, h: f64) -> Result<Stepped, String>;
    /// Whether the model can take a communication step of `h` s (checked before the step;
    /// an error refuses it with the reason and changes nothing, as a step from the wrong
    /// time is refused).
    fn check_step(&self, h: f64) -> Result<(), String> {
        let _ = h;
        Ok(())
    }
    /// A tunable parameter was set between steps (its new value is in `io`): prepare
    /// what the value needs here, so fmi2DoStep does not have to. An error refuses the
    /// call and puts the instance in the Error state.
    fn tuned(&mut self, io: &Io) -> Result<(), String> {
        let _ = io;
        Ok(())
    }
    /// Whether String variable `vr` may take `text` (an input or a parameter): checked in
    /// fmi2SetString before anything is set; an error refuses the call with the reason.
    fn check_string(vr: u32, text: &str) -> Result<(), String> {
        let _ = (vr, text);
        Ok(())
    }
    /// The model's own dynamic state, for fmi2SerializeFMUstate (an error if this
    /// state cannot be serialized).
    fn save(&self) -> Result<Vec<u8>, String>;
    /// A copy of this model with the dynamic state from [`Model::save`].
    fn restore(&self, bytes: &[u8]) -> Result<Self, String>;
}
