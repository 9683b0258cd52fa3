//! One trial of a study in one correction mode: the sample's scene and robot built in
//! memory, the closed loop run, and the row that records it. Whatever goes wrong (an
//! error, a diverging plant, even a panic) is the row's failure with its reason.

use super::{Cone, PerceptionKind, Sample, Study, SETTLE_S};
use crate::closed_loop::{self, LoopConfig};
use crate::perception::{CameraSetup, PerceptionMode};
use crate::plant::{set_constants, Plant};
use anyhow::{anyhow, Context, Result};
use fmi2_import::{Fmu, Instance};
use hyq_robot::legs::{joint_name, LEGS, N_JOINTS};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::MjtObjBase as mjtObj;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// How a trial ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The trunk passed the course's far end without falling: a success.
    Crossed,
    /// The trunk fell (below 0.3 m over the terrain, or tilted past 45 deg).
    Fell,
    /// Neither within the trial's time (stuck, or walked off the course's side).
    Stalled,
    /// The trial could not run to its end: error, divergence, crash or time-out (reason).
    Failed,
}

/// One row per trial and mode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub trial: u64,
    pub mode: String,
    pub family: String,
    pub outcome: Outcome,
    #[serde(default)]
    pub reason: Option<String>,
    /// The sampled factors by name.
    pub factors: BTreeMap<String, f64>,
    #[serde(deserialize_with = "nan_if_null")]
    pub duration: f64,
    /// Simulated time reached, s.
    #[serde(deserialize_with = "nan_if_null")]
    pub simulated: f64,
    /// Furthest trunk position along the course's axis, m (the end is `course_length`).
    #[serde(deserialize_with = "nan_if_null")]
    pub progress_m: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub course_length: f64,
    /// Mean forward speed in the heading frame after settling, m/s.
    #[serde(deserialize_with = "nan_if_null")]
    pub speed_mean: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub roll_max_deg: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub pitch_max_deg: f64,
    /// Wall time to build the scene and set up the loop (before the first step), s.
    #[serde(deserialize_with = "nan_if_null")]
    pub startup_s: f64,
    /// Of it, generating and compiling the scene with the sample's robot, s.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub scene_s: f64,
    /// Wall time per loop step, and of it in MuJoCo's physics step, us.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub loop_step_us: f64,
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub physics_step_us: f64,
    /// Wall time of the whole trial, s.
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_s: f64,
    /// With the camera: RMS height error of the swing legs' template cells, m.
    #[serde(default)]
    pub map_rmse_m: Option<f64>,
    /// After settling: a foot's mean and largest horizontal travel over one stance, mm
    /// ([`closed_loop::Trace::stance_slip`]), and the trunk's largest turn of heading, deg.
    #[serde(default)]
    pub slip_mean_mm: Option<f64>,
    #[serde(default)]
    pub slip_max_mm: Option<f64>,
    #[serde(default)]
    pub heading_drift_deg: Option<f64>,
}

/// JSON has no NaN: serde_json writes it as null, and this reads null back as NaN (a
/// failed row's metrics).
fn nan() -> f64 {
    f64::NAN
}

fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl Row {
    pub fn success(&self) -> bool {
        self.outcome == Outcome::Crossed
    }

    /// The row of a trial that produced none (crashed, killed, timed out).
    pub fn failed(study: &Study, trial: u64, mode: &str, reason: &str) -> Self {
        let s = study.sample(trial);
        Row {
            trial,
            mode: mode.to_string(),
            family: s.family.name().to_string(),
            outcome: Outcome::Failed,
            reason: Some(reason.to_string()),
            factors: s.factors,
            duration: s.duration,
            simulated: 0.0,
            progress_m: f64::NAN,
            course_length: s.course.length(),
            speed_mean: f64::NAN,
            roll_max_deg: f64::NAN,
            pitch_max_deg: f64::NAN,
            startup_s: f64::NAN,
            scene_s: f64::NAN,
            loop_step_us: f64::NAN,
            physics_step_us: f64::NAN,
            wall_s: f64::NAN,
            map_rmse_m: None,
            slip_mean_mm: None,
            slip_max_mm: None,
            heading_drift_deg: None,
        }
    }
}

/// Trials on one FMU instance, reset before each.
pub struct Runner<'a> {
    fmu: &'a Fmu,
    inst: Option<Instance<'a>>,
}

impl<'a> Runner<'a> {
    pub fn new(fmu: &'a Fmu) -> Self {
        Self { fmu, inst: None }
    }

    /// Run trial `k` of `study` in `mode` (a name of [`super::MODES`]).
    pub fn run(&mut self, study: &Study, k: u64, mode: &str) -> Row {
        let fmu = self.fmu;
        let attempt = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<Row> {
            if self.inst.is_none() {
                self.inst = Some(fmu.instantiate("study", false)?);
            }
            let inst = self.inst.as_mut().ok_or_else(|| anyhow!("no instance"))?;
            run_sample(&study.sample(k), fmu, inst, mode)
        }));
        match attempt {
            Ok(Ok(row)) => row,
            Ok(Err(e)) => Row::failed(study, k, mode, &format!("{e:#}")),
            Err(_) => {
                // The instance may be half-way through a call: the next trial gets a new one.
                self.inst = None;
                Row::failed(study, k, mode, "the trial panicked")
            }
        }
    }
}

/// The plant of a sample: its course, friction, payload and joint friction.
pub fn plant(sample: &Sample) -> Result<Plant> {
    let xml = sample.course.scene(&format!("hyq study trial {}", sample.trial), sample.yaw);
    let mut plant = Plant::from_xml_string(&xml, |m| edit_robot(m, sample))?;
    plant.perturb_start(sample.start[0], sample.start[1], sample.start[2].to_radians());
    Ok(plant)
}

fn run_sample(sample: &Sample, fmu: &Fmu, inst: &mut Instance, mode: &str) -> Result<Row> {
    let wall = Instant::now();
    let value = super::mode_value(mode).ok_or_else(|| anyhow!("unknown mode '{mode}'"))?;
    let mut plant = plant(sample)?;
    let scene_s = wall.elapsed().as_secs_f64();
    // Back to the state right after instantiation (fmi2Reset), which is what a fresh
    // instance would be, without redoing the FMU's set-up (its clearance table).
    inst.reset()?;
    let mut parameters = vec![("correction.mode".to_string(), value)];
    parameters.extend(sample.safety_margin.map(|m| (closed_loop::SAFETY_MARGIN.to_string(), m)));
    let mut cfg = LoopConfig {
        duration: sample.duration,
        push: None,
        command: sample.command,
        trot: true,
        stop_at: None,
        parameters: &parameters,
        csv: None,
        observer: None,
    };
    let perception = match sample.perception {
        PerceptionKind::Exact => PerceptionMode::Exact,
        PerceptionKind::Camera => PerceptionMode::Camera(CameraSetup::nominal(sample.noise, sample.drift, sample.perception_seed)),
    };
    let trace = closed_loop::run_with(fmu, inst, &mut plant, &mut cfg, &perception)?;
    let wall_s = wall.elapsed().as_secs_f64();
    let (c, s) = (sample.yaw.cos(), sample.yaw.sin());
    let progress = trace.samples.iter().map(|x| c * x.position[0] + s * x.position[1]).fold(f64::NEG_INFINITY, f64::max);
    let length = sample.course.length();
    let outcome = if trace.failure.is_some() {
        Outcome::Failed
    } else if trace.fell() {
        Outcome::Fell
    } else if progress > length {
        Outcome::Crossed
    } else {
        Outcome::Stalled
    };
    let settled: Vec<_> = trace.samples.iter().filter(|x| x.time >= SETTLE_S).collect();
    let slip = trace.stance_slip(SETTLE_S);
    let max_deg = |f: &dyn Fn(&closed_loop::Sample) -> f64| settled.iter().map(|x| f(x).abs()).fold(0.0, f64::max).to_degrees();
    Ok(Row {
        trial: sample.trial,
        mode: mode.to_string(),
        family: sample.family.name().to_string(),
        outcome,
        reason: trace.failure.clone(),
        factors: sample.factors.clone(),
        duration: sample.duration,
        simulated: trace.samples.last().map_or(0.0, |x| x.time),
        progress_m: progress,
        course_length: length,
        speed_mean: settled.iter().map(|x| x.velocity_h[0]).sum::<f64>() / settled.len().max(1) as f64,
        roll_max_deg: max_deg(&|x| x.roll),
        pitch_max_deg: max_deg(&|x| x.pitch),
        startup_s: wall_s - trace.wall_seconds,
        scene_s,
        loop_step_us: 1e6 * trace.wall_seconds / trace.samples.len().max(1) as f64,
        physics_step_us: 1e6 * trace.time.physics_s / trace.samples.len().max(1) as f64,
        wall_s,
        map_rmse_m: trace.map_quality(SETTLE_S).map(|q| q.rmse_m),
        slip_mean_mm: slip.map(|s| s.mean_m * 1000.0),
        slip_max_mm: slip.map(|s| s.max_m * 1000.0),
        heading_drift_deg: trace.heading_drift(SETTLE_S).map(f64::to_degrees),
    })
}

/// The payload's box, m (full sizes), and its height above the trunk's origin.
const PAYLOAD_BOX: [f64; 3] = [0.3, 0.2, 0.1];
const PAYLOAD_Z: f64 = 0.1;

/// The sample's robot and contact: sliding friction of the feet and of the terrain (MuJoCo
/// takes the larger of a contact's two geoms, so both are set), the feet's contact model
/// where the study sets one, dry friction in the leg joints, and the payload added to the
/// trunk's mass and inertia.
fn edit_robot(m: &mut MjModel, sample: &Sample) -> Result<()> {
    let id = |m: &MjModel, t: mjtObj, name: &str| m.name_to_id(t, name).with_context(|| format!("the scene has no {t:?} named {name}"));
    let terrain: Vec<usize> = (0..m.ngeom() as usize).filter(|&g| m.geom_bodyid()[g] == 0).collect();
    let feet = LEGS.iter().map(|leg| id(m, mjtObj::mjOBJ_GEOM, &format!("{leg}_foot"))).collect::<Result<Vec<usize>>>()?;
    for &g in terrain.iter().chain(&feet) {
        m.geom_friction_mut()[g][0] = sample.friction;
    }
    if let Some(condim) = sample.contact.condim {
        for &g in &feet {
            // SAFETY: MuJoCo reads a geom's condim afresh in every collision pass and
            // sizes each step's contact rows from it; nothing compiled depends on it.
            unsafe { m.geom_condim_mut()[g] = condim };
        }
    }
    if let Some(cone) = sample.contact.cone {
        let cone = match cone {
            Cone::Pyramidal => mujoco_rs::mujoco_c::mjtCone::mjCONE_PYRAMIDAL,
            Cone::Elliptic => mujoco_rs::mujoco_c::mjtCone::mjCONE_ELLIPTIC,
        };
        // SAFETY: a plain option field that mj_step reads on every step.
        unsafe { m.ffi_mut().opt.cone = cone as i32 };
    }
    if let Some(r) = sample.contact.impratio {
        // SAFETY: as the cone, a plain option field that mj_step reads on every step.
        unsafe { m.ffi_mut().opt.impratio = r };
    }
    for j in 0..N_JOINTS {
        let joint = id(m, mjtObj::mjOBJ_JOINT, &joint_name(j))?;
        let dof = m.jnt_dofadr()[joint] as usize;
        m.dof_frictionloss_mut()[dof] = sample.robot.joint_friction;
    }
    let mass = sample.robot.payload_kg;
    if mass > 0.0 {
        let trunk = id(m, mjtObj::mjOBJ_BODY, "trunk")?;
        let at = Vector3::new(sample.robot.payload_x, sample.robot.payload_y, PAYLOAD_Z);
        let [a, b, c] = PAYLOAD_BOX;
        let own = Matrix3::from_diagonal(&Vector3::new(b * b + c * c, a * a + c * c, a * a + b * b)) * (mass / 12.0);
        let q = m.body_iquat()[trunk];
        let body = Inertia {
            mass: m.body_mass()[trunk],
            com: Vector3::from(m.body_ipos()[trunk]),
            rotation: UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3])),
            principal: Vector3::from(m.body_inertia()[trunk]),
        };
        let sum = body.add(mass, at, own);
        m.body_mass_mut()[trunk] = sum.mass;
        m.body_ipos_mut()[trunk] = sum.com.into();
        let q = sum.rotation.quaternion();
        m.body_iquat_mut()[trunk] = [q.w, q.i, q.j, q.k];
        m.body_inertia_mut()[trunk] = sum.principal.into();
        set_constants(m)?;
    }
    Ok(())
}

/// A body's mass properties as MuJoCo keeps them: centre of mass, principal axes, moments.
#[derive(Clone, Copy, Debug)]
struct Inertia {
    mass: f64,
    com: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    principal: Vector3<f64>,
}

impl Inertia {
    /// This body with a rigid payload of `mass` at `at` (its own inertia `own` about its
    /// centre, body axes): the parallel-axis theorem about the joint centre of mass, then
    /// the principal axes again.
    fn add(&self, mass: f64, at: Vector3<f64>, own: Matrix3<f64>) -> Inertia {
        let total = self.mass + mass;
        let com = (self.com * self.mass + at * mass) / total;
        let shift = |m: f64, d: Vector3<f64>| (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * m;
        let r = self.rotation.to_rotation_matrix();
        let tensor = r.matrix() * Matrix3::from_diagonal(&self.principal) * r.matrix().transpose()
            + shift(self.mass, self.com - com)
            + own
            + shift(mass, at - com);
        let eig = nalgebra::SymmetricEigen::new(tensor);
        let mut axes = eig.eigenvectors;
        if axes.determinant() < 0.0 {
            axes.column_mut(2).neg_mut();
        }
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes));
        Inertia { mass: total, com, rotation, principal: eig.eigenvalues }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_row_survives_json() {
        let study = crate::study::Study::parse("name = \"t\"\nseed = 1\ntrials = 3\nmodes = [\"off\"]\n[course]\nfamily = \"stairs\"\n").unwrap();
        let row = Row::failed(&study, 2, "off", "timed out");
        let back: Row = serde_json::from_str(&serde_json::to_string(&row).unwrap()).unwrap();
        assert!(back.progress_m.is_nan() && back.wall_s.is_nan());
        assert_eq!((back.trial, back.outcome, back.reason.as_deref(), &back.factors), (2, Outcome::Failed, Some("timed out"), &row.factors));
    }

    #[test]
    fn the_feet_take_the_studys_contact_model() {
        let study = |contact: &str| crate::study::Study::parse(&format!("name = \"t\"\nseed = 1\ntrials = 1\nmodes = [\"off\"]\n[course]\nfamily = \"gap\"\n{contact}")).unwrap();
        let feet = |p: &Plant| LEGS.iter().map(|leg| p.model().geom_condim()[p.model().name_to_id(mjtObj::mjOBJ_GEOM, &format!("{leg}_foot")).unwrap()]).collect::<Vec<_>>();
        let shipped = plant(&study("").sample(0)).unwrap();
        assert_eq!(feet(&shipped), [3; 4]);
        assert_eq!(shipped.model().ffi().opt.cone, mujoco_rs::mujoco_c::mjtCone::mjCONE_ELLIPTIC as i32);
        let edited = plant(&study("[contact]\ncondim = 6\ncone = \"pyramidal\"\n").sample(0)).unwrap();
        assert_eq!(feet(&edited), [6; 4]);
        assert_eq!(edited.model().ffi().opt.cone, mujoco_rs::mujoco_c::mjtCone::mjCONE_PYRAMIDAL as i32);
        assert_eq!(shipped.model().ffi().opt.impratio, 100.0);
        assert_eq!(plant(&study("[contact]\nimpratio = 10\n").sample(0)).unwrap().model().ffi().opt.impratio, 10.0);
    }

    #[test]
    fn a_payload_moves_the_centre_of_mass_and_keeps_the_tensor() {
        let body = Inertia { mass: 60.0, com: Vector3::new(0.05, 0.02, 0.0), rotation: UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3), principal: Vector3::new(1.5, 8.5, 9.2) };
        let own = Matrix3::from_diagonal(&Vector3::new(0.1, 0.2, 0.3));
        let at = Vector3::new(-0.2, 0.1, 0.1);
        let sum = body.add(10.0, at, own);
        assert!((sum.mass - 70.0).abs() < 1e-12);
        assert!((sum.com - (body.com * 60.0 + at * 10.0) / 70.0).norm() < 1e-12);
        // The tensor about the world origin is additive; compare there.
        let about_origin = |i: &Inertia| {
            let r = i.rotation.to_rotation_matrix();
            r.matrix() * Matrix3::from_diagonal(&i.principal) * r.matrix().transpose()
                + (Matrix3::identity() * i.com.norm_squared() - i.com * i.com.transpose()) * i.mass
        };
        let payload = own + (Matrix3::identity() * at.norm_squared() - at * at.transpose()) * 10.0;
        assert!((about_origin(&sum) - about_origin(&body) - payload).norm() < 1e-9);
        assert!(sum.rotation.to_rotation_matrix().matrix().determinant() > 0.0);
    }
}
