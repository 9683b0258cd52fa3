//! The heuristics' parameters: every threshold and assumption in one place, below both
//! the nominal motion and the evaluation, which read them.

use serde::{Deserialize, Serialize};

/// The swing the frontal-collision criterion judges (`nominal`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JudgedSwing {
    /// The paper's nominal swing: an arc with its apex over the reference at mid-swing. The
    /// default: the shipped labels, and so the shipped network, judged it.
    #[default]
    Arc,
    /// The swing the controller flies to a fixed target (`hyq_locomotion::swing`).
    Flown,
}

impl JudgedSwing {
    pub const ALL: [JudgedSwing; 2] = [JudgedSwing::Arc, JudgedSwing::Flown];

    pub fn name(self) -> &'static str {
        match self {
            JudgedSwing::Arc => "arc",
            JudgedSwing::Flown => "flown",
        }
    }
}

impl std::fmt::Display for JudgedSwing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for JudgedSwing {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|j| j.name() == s).ok_or_else(|| format!("judged swing '{s}': expected arc or flown"))
    }
}

/// Every threshold and assumption of the heuristics, in one place.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeuristicParams {
    /// m. Base height over the reference ground at touchdown: the FMU's `trunk_height` default.
    pub trunk_height: f64,
    /// m. Lift-off lies one stride behind the nominal foothold: 0.5 m/s over a 0.6 s trot period.
    pub stride_length: f64,
    /// m. The nominal foothold leads the standing foot position by v T_stance / 2 = 0.5 m/s x 0.36 s / 2.
    pub touchdown_lead: f64,
    /// m. Swing apex over the reference: clears the paper's 15 cm pallet and beam (flat-ground trots use 0.10).
    pub step_height: f64,
    /// m. Mean height difference to the neighbours beyond about the foot radius (0.022 m): a pit or a peak, no seat for the foot.
    pub roughness_mean_max: f64,
    /// m. Scatter of the differences this large is an edge of about 4 cm or more beside the cell (0.48 x its height).
    pub roughness_std_max: f64,
    /// m. Radius of the shin, the URDF's lower-leg collision cylinder.
    pub shin_radius: f64,
    /// m. Half a cell: columns put an edge up to that far from the true surface, so a smaller overlap is no evidence of contact.
    pub collision_tolerance: f64,
    /// m. Spacing of the samples along the swing and the shin: half a cell, finer than the terrain is known.
    pub path_step: f64,
    /// m. A foot this close to the cell's centre has reached it (1/20 of a cell).
    pub ik_tolerance: f64,
    /// m. Radius around a foothold that must pass every criterion: map drift and placement errors at a trot.
    pub safety_margin: f64,
    /// The swing the frontal collision is judged on: the paper's arc by default (what the
    /// shipped labels judged); absent in records made before it existed, so arc there too.
    #[serde(default)]
    pub swing: JudgedSwing,
}

impl Default for HeuristicParams {
    fn default() -> Self {
        Self {
            trunk_height: 0.59,
            stride_length: 0.30,
            touchdown_lead: 0.09,
            step_height: 0.15,
            roughness_mean_max: 0.02,
            roughness_std_max: 0.02,
            shin_radius: 0.02,
            collision_tolerance: 0.01,
            path_step: 0.01,
            ik_tolerance: 0.001,
            safety_margin: 0.04,
            swing: JudgedSwing::Arc,
        }
    }
}

impl HeuristicParams {
    /// Refuse values that make no geometric sense (or would make the sampling endless).
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("trunk_height", self.trunk_height),
            ("stride_length", self.stride_length),
            ("roughness_mean_max", self.roughness_mean_max),
            ("roughness_std_max", self.roughness_std_max),
            ("shin_radius", self.shin_radius),
            ("ik_tolerance", self.ik_tolerance),
        ];
        let non_negative = [
            ("touchdown_lead", self.touchdown_lead.abs()),
            ("step_height", self.step_height),
            ("collision_tolerance", self.collision_tolerance),
            ("safety_margin", self.safety_margin),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("heuristic parameter {name} must be finite and positive, got {v}"));
            }
        }
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("heuristic parameter {name} must be finite and not negative, got {v}"));
            }
        }
        // Below a millimetre the swing would take thousands of samples for no accuracy.
        if !(self.path_step.is_finite() && self.path_step >= 0.001) {
            return Err(format!("heuristic parameter path_step must be at least 0.001 m, got {}", self.path_step));
        }
        Ok(())
    }
}
