//! What each swing did, from the FMU's outputs and the plant's feet: how often its target
//! switched and how far from its chosen cell it landed. Works on any controller FMU with
//! the stance flags, the phases and the foothold outputs; the switch count is read where
//! the FMU has it (`leg.<LEG>.correction.switches`). A leg is swinging while it is not in
//! stance and its phase lies in the swing part of the cycle (from the duty factor on);
//! out of stance before that it is reaching down for ground it has not found, and aims at
//! where its swing ended, so the swing's target is the one it had when the swing ended.

use anyhow::{Context, Result};
use fmi2_import::{Fmu, Instance, ScalarType};
use hyq_robot::legs::{LEGS, N_LEGS};

/// A change of a swing's correction (corrected minus nominal foothold) by more than this
/// in one step is a jump to another place, m: two 2 cm cells. Refining the same foothold
/// as the nominal one moves changes it by one cell (2.8 cm diagonally) at most, and the
/// nominal foothold itself moves a few millimetres per millisecond.
pub const JUMP: f64 = 0.04;

/// One swing that ended in a touchdown.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingRecord {
    pub leg: usize,
    /// Time of the touchdown (the FMU's stance flag rising), s.
    pub touchdown: f64,
    /// The FMU's count of target switches in the swing (None: the FMU has no such output).
    pub switches: Option<f64>,
    /// Jumps of the correction by more than [`JUMP`] in one step.
    pub jumps: u32,
    /// Horizontal distance from the foot at touchdown to the target the swing last had, m.
    pub landing_error: f64,
}

#[derive(Clone, Copy, Debug, Default)]
struct LegTrack {
    /// Out of stance since the last touchdown (swinging, then perhaps reaching).
    airborne: bool,
    swinging: bool,
    target: Option<[f64; 2]>,
    correction: Option<[f64; 2]>,
    jumps: u32,
    switches: Option<f64>,
}

/// Makes [`SwingRecord`]s step by step.
pub struct SwingAudit {
    stance: Vec<u32>,
    /// Per leg, indices into the Real outputs: corrected x, y; nominal x, y; switches.
    corrected: [[usize; 2]; N_LEGS],
    nominal: [[usize; 2]; N_LEGS],
    phase: [usize; N_LEGS],
    duty_factor: f64,
    switches: [Option<usize>; N_LEGS],
    legs: [LegTrack; N_LEGS],
    pub records: Vec<SwingRecord>,
}

impl SwingAudit {
    /// `names`: the Real outputs the loop reads after every step, in order; `duty_factor`:
    /// the gait's (the share of the cycle in stance).
    pub fn new(fmu: &Fmu, names: &[String], duty_factor: f64) -> Result<Self> {
        let find = |n: String| names.iter().position(|x| *x == n).with_context(|| format!("the FMU has no Real output {n}"));
        let stance: Vec<String> = LEGS.iter().map(|l| format!("leg.{l}.stance")).collect();
        let mut a = Self {
            stance: fmu.description.vrs(&stance, ScalarType::Boolean)?,
            corrected: [[0; 2]; N_LEGS],
            nominal: [[0; 2]; N_LEGS],
            phase: [0; N_LEGS],
            duty_factor,
            switches: [None; N_LEGS],
            legs: [LegTrack::default(); N_LEGS],
            records: Vec::new(),
        };
        for (l, leg) in LEGS.iter().enumerate() {
            a.corrected[l] = [find(format!("leg.{leg}.foothold.corrected.x"))?, find(format!("leg.{leg}.foothold.corrected.y"))?];
            a.nominal[l] = [find(format!("leg.{leg}.foothold.nominal.x"))?, find(format!("leg.{leg}.foothold.nominal.y"))?];
            a.phase[l] = find(format!("leg.{leg}.phase"))?;
            a.switches[l] = names.iter().position(|x| *x == format!("leg.{leg}.correction.switches"));
        }
        Ok(a)
    }

    /// The audit of an instance just initialised: the gait's duty factor read from it.
    pub fn of_instance(fmu: &Fmu, inst: &mut Instance, names: &[String]) -> Result<Self> {
        let mut duty_factor = [0.0];
        inst.get_real(&[fmu.description.vr("gait.duty_factor", ScalarType::Real)?], &mut duty_factor)?;
        Self::new(fmu, names, duty_factor[0])
    }

    /// The value references of the stance flags, to read after each step.
    pub fn stance_vrs(&self) -> &[u32] {
        &self.stance
    }

    /// After a step at `time`: the FMU's stance flags and Real outputs, and the feet
    /// (world foot centres) of the state the step was given.
    pub fn observe(&mut self, time: f64, stance: &[bool], feet: &[[f64; 3]; N_LEGS], diag: &[f64]) {
        for l in 0..N_LEGS {
            let t = &mut self.legs[l];
            let standing = stance.get(l).copied().unwrap_or(true);
            if standing {
                if t.airborne {
                    if let Some(target) = t.target {
                        let e = (feet[l][0] - target[0]).hypot(feet[l][1] - target[1]);
                        self.records.push(SwingRecord { leg: l, touchdown: time, switches: t.switches, jumps: t.jumps, landing_error: e });
                    }
                }
                *t = LegTrack::default();
                continue;
            }
            let swinging = diag[self.phase[l]] >= self.duty_factor;
            if !swinging {
                // Reaching: the swing's target stays the one it ended with.
                t.airborne = true;
                t.swinging = false;
                continue;
            }
            if t.airborne && !t.swinging {
                // A new swing after reaching that never found ground: not a landing.
                *t = LegTrack::default();
            }
            let target = [diag[self.corrected[l][0]], diag[self.corrected[l][1]]];
            let correction = [target[0] - diag[self.nominal[l][0]], target[1] - diag[self.nominal[l][1]]];
            if let Some(c) = t.correction {
                if (correction[0] - c[0]).hypot(correction[1] - c[1]) > JUMP {
                    t.jumps += 1;
                }
            }
            t.airborne = true;
            t.swinging = true;
            t.target = Some(target);
            t.correction = Some(correction);
            t.switches = self.switches[l].map(|i| diag[i]);
        }
    }
}

/// Per-swing statistics of the swings that touched down from time `from` on.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SwingStats {
    pub swings: usize,
    /// Sums and maxima, so that batches can pool them.
    pub switches_sum: Option<f64>,
    pub switches_max: Option<f64>,
    pub jumps_sum: u64,
    pub jumps_max: u32,
    pub landing_error_sum: f64,
    pub landing_error_max: f64,
}

impl SwingStats {
    pub fn of(records: &[SwingRecord], from: f64) -> Self {
        let mut s = SwingStats::default();
        for r in records.iter().filter(|r| r.touchdown >= from) {
            s.swings += 1;
            if let Some(k) = r.switches {
                s.switches_sum = Some(s.switches_sum.unwrap_or(0.0) + k);
                s.switches_max = Some(s.switches_max.unwrap_or(0.0).max(k));
            }
            s.jumps_sum += r.jumps as u64;
            s.jumps_max = s.jumps_max.max(r.jumps);
            s.landing_error_sum += r.landing_error;
            s.landing_error_max = s.landing_error_max.max(r.landing_error);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_pool_only_settled_swings() {
        let r = |touchdown: f64, switches: f64, jumps: u32, landing_error: f64| SwingRecord { leg: 0, touchdown, switches: Some(switches), jumps, landing_error };
        let s = SwingStats::of(&[r(1.0, 9.0, 9, 0.9), r(2.5, 1.0, 2, 0.01), r(3.0, 0.0, 0, 0.03)], 2.0);
        assert_eq!(s.swings, 2);
        assert_eq!((s.switches_sum, s.switches_max), (Some(1.0), Some(1.0)));
        assert_eq!((s.jumps_sum, s.jumps_max), (2, 2));
        assert!((s.landing_error_sum - 0.04).abs() < 1e-12 && s.landing_error_max == 0.03);
    }
}
