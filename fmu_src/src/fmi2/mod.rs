//! A generic FMI 2.0 Co-Simulation layer: the C ABI, the state machine, logging,
//! instances and FMU states. It knows variables (from model_description) but nothing
//! about legs; a model plugs in through [`Model`] and [`export_fmi2!`](crate::export_fmi2).

pub mod exports;
pub mod instance;
pub mod logger;
pub mod types;
pub mod uri;

use model_description::{VarType, Variable};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::OnceLock;

/// Values of every variable, indexed by value reference within each type.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Io {
    pub real: Vec<f64>,
    pub integer: Vec<i32>,
    pub boolean: Vec<bool>,
}

/// The variable table split by type, each indexed by value reference.
pub struct Variables {
    pub guid: String,
    pub real: Vec<Variable>,
    pub integer: Vec<Variable>,
    pub boolean: Vec<Variable>,
}

impl Variables {
    pub fn get() -> &'static Variables {
        static TABLE: OnceLock<Variables> = OnceLock::new();
        TABLE.get_or_init(|| {
            let all = model_description::variables();
            let of = |t: VarType| {
                let mut v: Vec<Variable> = all.iter().filter(|v| v.var_type == t).cloned().collect();
                v.sort_by_key(|v| v.vr);
                v
            };
            Variables {
                guid: model_description::guid(),
                real: of(VarType::Real),
                integer: of(VarType::Integer),
                boolean: of(VarType::Boolean),
            }
        })
    }

    pub fn of_type(&self, t: VarType) -> &[Variable] {
        match t {
            VarType::Real => &self.real,
            VarType::Integer => &self.integer,
            VarType::Boolean => &self.boolean,
        }
    }

    /// Start values of every variable (calculated outputs start at zero).
    pub fn start_io(&self) -> Io {
        Io {
            real: self.real.iter().map(|v| v.start.unwrap_or(0.0)).collect(),
            integer: self.integer.iter().map(|v| v.start.unwrap_or(0.0) as i32).collect(),
            boolean: self.boolean.iter().map(|v| v.start.unwrap_or(0.0) != 0.0).collect(),
        }
    }
}

/// What a model provides to the FMI layer.
pub trait Model: Clone + Send + Sized + 'static {
    /// Build the model from the FMU's unpacked resources/ folder.
    fn instantiate(resources: &Path) -> Result<Self, String>;
    /// Compute the outputs from the inputs and parameters at the end of initialisation.
    fn initialize(&mut self, io: &mut Io) -> Result<(), String>;
    /// Advance from `t` by `h` seconds: read inputs from `io`, write outputs to it.
    /// Must not allocate.
    fn do_step(&mut self, io: &mut Io, t: f64, h: f64) -> Result<(), String>;
    /// The model's own dynamic state, for fmi2SerializeFMUstate.
    fn save(&self) -> Vec<u8>;
    /// A copy of this model with the dynamic state from [`Model::save`].
    fn restore(&self, bytes: &[u8]) -> Result<Self, String>;
}
