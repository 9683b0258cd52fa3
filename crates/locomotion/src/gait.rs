//! The trot's central pattern generator: one phase oscillator per leg, coupled so the
//! diagonal pairs (LF+RH, RF+LH) stay in phase and the pairs stay in antiphase. A
//! leg is in stance while its phase is below the duty factor.

use hyq_robot::legs::N_LEGS;
use serde::{Deserialize, Serialize};

/// Phase offsets of the trot, in cycles: LF, RF, LH, RH.
pub const TROT_OFFSETS: [f64; N_LEGS] = [0.0, 0.5, 0.5, 0.0];

#[derive(Clone, Copy, Debug)]
pub struct GaitParams {
    /// Gait cycle duration, s.
    pub period: f64,
    /// Share of the cycle a leg spends in stance, 0..1.
    pub duty_factor: f64,
    /// Coupling strength between oscillators, 1/s: pulls the phases to the trot pattern.
    pub coupling: f64,
}

/// Where the gait is: standing (all stance), trotting, or finishing the swings to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum GaitMode {
    #[default]
    Standing,
    Trotting,
    Stopping,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cpg {
    /// Phase of each leg in cycles, [0, 1): 0 is touchdown, duty factor is lift-off.
    pub phase: [f64; N_LEGS],
    pub mode: GaitMode,
}

impl Default for Cpg {
    fn default() -> Self {
        // Standing; `advance` places the phases when the trot starts.
        Self { phase: [0.0; N_LEGS], mode: GaitMode::Standing }
    }
}

impl Cpg {
    /// True while the gait schedules `leg` in stance.
    pub fn scheduled_stance(&self, p: &GaitParams, leg: usize) -> bool {
        self.mode == GaitMode::Standing || self.phase[leg] < p.duty_factor
    }

    /// Progress through the swing, 0 at lift-off to 1 at touchdown; None in stance.
    pub fn swing_progress(&self, p: &GaitParams, leg: usize) -> Option<f64> {
        if self.scheduled_stance(p, leg) {
            None
        } else {
            Some(((self.phase[leg] - p.duty_factor) / (1.0 - p.duty_factor)).clamp(0.0, 1.0))
        }
    }

    /// Advance by `dt`. `trot` asks to trot; when it goes false the legs in swing land
    /// and the gait stops with every leg in stance.
    pub fn advance(&mut self, p: &GaitParams, dt: f64, trot: bool) {
        match (self.mode, trot) {
            (GaitMode::Standing, true) => {
                // Start with the first diagonal pair just before lift-off, so standing
                // turns into trotting within a few milliseconds and without a jump.
                for (leg, ph) in self.phase.iter_mut().enumerate() {
                    *ph = (p.duty_factor - 1e-3 + TROT_OFFSETS[leg]).rem_euclid(1.0);
                }
                self.mode = GaitMode::Trotting;
            }
            (GaitMode::Trotting, false) => self.mode = GaitMode::Stopping,
            (GaitMode::Stopping, true) => self.mode = GaitMode::Trotting,
            _ => {}
        }
        if self.mode == GaitMode::Standing {
            return;
        }
        let omega = 1.0 / p.period;
        let old = self.phase;
        for i in 0..N_LEGS {
            // Kuramoto coupling towards the trot offsets.
            let mut pull = 0.0;
            for j in 0..N_LEGS {
                let desired = TROT_OFFSETS[i] - TROT_OFFSETS[j];
                pull += (std::f64::consts::TAU * (old[j] - old[i] + desired)).sin();
            }
            let rate = omega + p.coupling * pull / (std::f64::consts::TAU * N_LEGS as f64);
            self.phase[i] = (old[i] + rate.max(0.0) * dt).rem_euclid(1.0);
        }
        if self.mode == GaitMode::Stopping {
            // Once every leg is in stance, stay there.
            if (0..N_LEGS).all(|l| self.phase[l] < p.duty_factor) {
                self.mode = GaitMode::Standing;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: GaitParams = GaitParams { period: 0.6, duty_factor: 0.6, coupling: 4.0 };

    #[test]
    fn diagonals_in_phase_pairs_in_antiphase() {
        let mut c = Cpg::default();
        // Perturb the phases, then let the coupling pull them back.
        c.advance(&P, 0.001, true);
        c.phase[1] += 0.05;
        c.phase[3] -= 0.04;
        for _ in 0..6000 {
            c.advance(&P, 0.001, true);
        }
        let d = |a: f64, b: f64| ((a - b).rem_euclid(1.0) + 0.5).rem_euclid(1.0) - 0.5;
        assert!(d(c.phase[0], c.phase[3]).abs() < 1e-3, "{:?}", c.phase);
        assert!(d(c.phase[1], c.phase[2]).abs() < 1e-3, "{:?}", c.phase);
        assert!((d(c.phase[0], c.phase[1]).abs() - 0.5).abs() < 1e-3, "{:?}", c.phase);
    }

    #[test]
    fn never_more_than_one_pair_in_swing_and_stops_in_stance() {
        let mut c = Cpg::default();
        for k in 0..3000 {
            c.advance(&P, 0.001, k < 2000);
            let swinging = (0..4).filter(|&l| !c.scheduled_stance(&P, l)).count();
            assert!(swinging <= 2);
            if swinging == 2 {
                assert!(c.scheduled_stance(&P, 0) == c.scheduled_stance(&P, 3));
            }
        }
        assert_eq!(c.mode, GaitMode::Standing);
        assert!((0..4).all(|l| c.scheduled_stance(&P, l)));
    }
}
