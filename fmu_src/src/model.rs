//! The HyQ controller as an FMI model: reads the inputs, runs the controller,
//! writes the outputs. The only file that knows both the variables and the legs.

use crate::fmi2::{Io, Model};
use crate::rcf::kinematics::Kinematics;
use crate::rcf::stand::{Stand, StandParams};
use crate::rcf::trunk::TrunkGains;
use crate::rcf::state::RobotState;
use model_description::{boolean, real, N_JOINTS, N_LEGS};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::path::Path;
use std::sync::Arc;

/// The URDF the kinematics are read from, inside the FMU's resources/.
pub const URDF_RESOURCE: &str = "hyq.urdf";

#[derive(Clone)]
pub struct HyqModel {
    kinematics: Arc<Kinematics>,
    stand: Arc<Stand>,
    state: ControllerState,
}

/// The controller's dynamic state, serialized with the FMU state. Standing keeps
/// none yet; the gait's oscillators will live here.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct ControllerState {
    pub steps: u64,
}

fn vec3(io: &Io, vr: u32) -> Vector3<f64> {
    let i = vr as usize;
    Vector3::new(io.real[i], io.real[i + 1], io.real[i + 2])
}

fn read_state(io: &Io) -> Result<RobotState, String> {
    let o = real::BASE_ORIENTATION as usize;
    let quat = Quaternion::new(io.real[o], io.real[o + 1], io.real[o + 2], io.real[o + 3]);
    let norm = quat.norm();
    if !(0.5..=1.5).contains(&norm) {
        return Err(format!("base.orientation has norm {norm}, not a unit quaternion"));
    }
    Ok(RobotState {
        position: vec3(io, real::BASE_POSITION),
        orientation: UnitQuaternion::from_quaternion(quat),
        velocity: vec3(io, real::BASE_VELOCITY),
        angular_velocity: vec3(io, real::BASE_ANGULAR_VELOCITY),
        q: std::array::from_fn(|j| io.real[real::JOINT_POSITION as usize + j]),
        qd: std::array::from_fn(|j| io.real[real::JOINT_VELOCITY as usize + j]),
        contact: std::array::from_fn(|l| io.boolean[boolean::CONTACT as usize + l]),
    })
}

fn read_params(io: &Io) -> StandParams {
    let r = |vr: u32| io.real[vr as usize];
    StandParams {
        trunk_height: r(real::TRUNK_HEIGHT),
        kp: std::array::from_fn(|k| r(real::KP + k as u32)),
        kd: std::array::from_fn(|k| r(real::KD + k as u32)),
        torque_limit: r(real::TORQUE_LIMIT),
    }
}

impl HyqModel {
    fn compute(&mut self, io: &mut Io) -> Result<(), String> {
        let s = read_state(io)?;
        let p = read_params(io);
        let out = self.stand.update(&self.kinematics, &p, &s);
        self.state.steps += 1;
        if let Some(j) = out.torque.iter().position(|t| !t.is_finite()) {
            return Err(format!("controller produced a non-finite torque on joint {}", model_description::joint_name(j)));
        }
        io.real[real::JOINT_TORQUE as usize..real::JOINT_TORQUE as usize + N_JOINTS].copy_from_slice(&out.torque);
        io.real[real::TRUNK_HEIGHT_ESTIMATE as usize] = out.trunk_height;
        for leg in 0..N_LEGS {
            let i = real::FOOT_POSITION as usize + 3 * leg;
            io.real[i..i + 3].copy_from_slice(out.feet[leg].as_slice());
            io.boolean[boolean::STANCE as usize + leg] = out.stance[leg];
        }
        Ok(())
    }
}

impl Model for HyqModel {
    fn instantiate(resources: &Path) -> Result<Self, String> {
        let urdf = resources.join(URDF_RESOURCE);
        if !urdf.is_file() {
            return Err(format!("missing resource file {}", urdf.display()));
        }
        let kinematics = Kinematics::from_urdf_file(&urdf)?;
        let stand = Stand::new(TrunkGains::default());
        Ok(Self { kinematics: Arc::new(kinematics), stand: Arc::new(stand), state: ControllerState::default() })
    }

    fn initialize(&mut self, io: &mut Io) -> Result<(), String> {
        self.compute(io)
    }

    fn do_step(&mut self, io: &mut Io, _t: f64, _h: f64) -> Result<(), String> {
        self.compute(io)
    }

    fn save(&self) -> Vec<u8> {
        postcard::to_allocvec(&self.state).unwrap_or_default()
    }

    fn restore(&self, bytes: &[u8]) -> Result<Self, String> {
        let state = postcard::from_bytes(bytes).map_err(|e| format!("controller state does not decode: {e}"))?;
        Ok(Self { state, ..self.clone() })
    }
}
