//! The offline tools: template sets (generated, collected in simulation, labelled by the
//! heuristics) and the CNN's dataset, training (candle) and evaluation. No product crate
//! depends on this one; the FMU only reads the weights file it writes.

pub mod args;
pub mod cnn;
pub mod heuristic;
pub mod output;
pub mod templates;
