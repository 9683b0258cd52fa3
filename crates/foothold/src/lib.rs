//! Visual foothold adaptation: terrain templates, the heuristic evaluation, the CNN that
//! replaces it at run time, and the corrector that plugs both into locomotion.
//!
//! Lowest layer first (each file uses only those above it):
//! - [`template`]: the 15 x 15 template around a nominal foothold, its cells and legs;
//! - [`map`]: a borrowed elevation map and the extraction of templates from it;
//! - [`params`]: the heuristics' parameters;
//! - [`nominal`]: the nominal motion the heuristics assume (trunk pose, swing, touchdown);
//! - [`heuristics`]: the criteria and the optimal foothold;
//! - [`features`]: the input planes the CNN and the clearance planes read;
//! - [`clearance`]: the criteria tabulated as stencils: the CNN's four clearance planes;
//! - [`cnn`]: the network that replaces the heuristics at run time;
//! - [`corrector`]: the swing legs' templates every command period, through either evaluator;
//! - [`fast`]: the heuristics' exact verdicts from tables, the evaluator of mode 2 and the labels.
//!
//! Nothing here allocates after construction: the FMU runs the same code per template.

pub mod clearance;
pub mod cnn;
pub mod corrector;
pub mod fast;
pub mod features;
pub mod heuristics;
pub mod map;
pub mod nominal;
pub mod params;
pub mod template;

pub use fast::FastHeuristic;
pub use heuristics::{evaluate, Criterion, Evaluation, Heuristic, HeuristicParams, JudgedSwing};
pub use map::{ElevationMap, MapError};
pub use template::{Cell, Leg, Template, CELL_SIZE, TEMPLATE_CELLS, TEMPLATE_SIZE};
