//! Locomotion after the Reactive Controller Framework, ignorant of FMI and terrain: the
//! CPG trot ([`gait`]), swing trajectories ([`swing`]), trunk stabilisation by virtual
//! model control ([`trunk`]), and the [`controller`] that joins them. Foothold
//! correction plugs in through [`controller::FootholdAdjuster`].

pub mod controller;
pub mod gait;
pub mod swing;
pub mod trunk;
