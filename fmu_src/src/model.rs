//! The HyQ controller as an FMI model: reads the inputs, runs the controller,
//! writes the outputs. The only file that knows both the variables and the legs.

use fmi2_export::{Io, Model, Stepped, Variables};
use hyq_locomotion::gait::GaitParams;
use hyq_robot::kinematics::Kinematics;
use hyq_locomotion::controller::{Command, Locomotion, LocomotionParams, LocomotionState, NominalFootholds};
use hyq_robot::state::RobotState;
use hyq_locomotion::swing::SwingParams;
use hyq_foothold::clearance::ClearanceTable;
use hyq_foothold::cnn::{Cnn, CnnScratch};
use hyq_foothold::corrector::{CnnChooser, Correcting, CorrectorParams, CorrectorState, Mode};
use hyq_foothold::fast::FastHeuristic;
use hyq_foothold::heuristics::{Heuristic, HeuristicParams, JudgedSwing};
use hyq_foothold::map::ElevationMap;
use hyq_foothold::template::CELL_SIZE;
use hyq_robot::legs::{N_JOINTS, N_LEGS};
use model_description::controller::{boolean, integer, real, string, CNN_RESOURCE, MAP_COLS, MAP_RESOLUTION, MAP_ROWS, SAFETY_MARGIN_MAX, URDF_RESOURCE};
use model_description::packed;
use serde::{Deserialize, Serialize};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};
use crate::config;


#[derive(Clone)]
pub struct HyqModel {
    kinematics: Arc<Kinematics>,
    locomotion: Arc<Locomotion>,
    /// Built at the end of initialisation, from the parameters then set: the reference's
    /// verdicts from tables (`hyq_foothold::fast`).
    heuristic: Option<Arc<FastHeuristic>>,
    /// The URDF's text: with the parameters, what the shared tables are built from.
    urdf: Arc<[u8]>,
    cnn: Option<Arc<Cnn>>,
    /// The swing the network's labels judged (its weights say; arc without weights): the
    /// heuristics of mode 2 judge it too, so both modes answer the same question.
    judged_swing: JudgedSwing,
    cnn_scratch: CnnScratch,
    packed: PackedMap,
    state: ControllerState,
}

/// The last `map.packed` decoded and its values: a master sends the String every step,
/// the map changes every map period, so it is decoded only when its text changes (a pure
/// function of the text: a restored state keeps the cache).
#[derive(Clone, Debug)]
struct PackedMap {
    codec: packed::Codec,
    text: String,
    values: Vec<f64>,
}

impl PackedMap {
    fn new() -> Self {
        Self { codec: packed::Codec::default(), text: packed::text_buffer(), values: vec![0.0; packed::VALUES] }
    }

    /// The map inputs from `map.packed` (origin, yaw, heights), or None while it is empty
    /// and the Real inputs carry them.
    fn values(&mut self, io: &Io) -> Result<Option<&[f64]>, String> {
        let text = &io.string[string::MAP_PACKED as usize];
        if text.is_empty() {
            return Ok(None);
        }
        if *text != self.text {
            // Cleared first: a decode that fails leaves no text that would pass as decoded.
            self.text.clear();
            self.codec.decode(text, &mut self.values)?;
            self.text.push_str(text);
        }
        Ok(Some(&self.values))
    }
}

/// Everything dynamic, serialized with the FMU state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct ControllerState {
    locomotion: LocomotionState,
    corrector: CorrectorState,
    time: f64,
    /// What the heuristics were built from, so a restored state rebuilds the same ones.
    heuristic: Option<HeuristicParams>,
    /// The CNN's safety margin, cells (None before initialisation: the weights' own).
    cnn_margin: Option<f32>,
}

/// The correction's timing (config.rs) for a robot's foot radius.
const CORRECTOR: fn(f64) -> CorrectorParams =
    |foot_radius| CorrectorParams {
        period: config::CORRECTION_PERIOD,
        last_progress: config::CORRECTION_LAST_PROGRESS,
        foot_radius,
        hysteresis: config::CORRECTION_HYSTERESIS,
        landing_tolerance: config::CORRECTION_LANDING_TOLERANCE,
        preference_until: config::CORRECTION_PREFERENCE_UNTIL,
    };

fn vec3(io: &Io, vr: u32) -> Vector3<f64> {
    let i = vr as usize;
    Vector3::new(io.real[i], io.real[i + 1], io.real[i + 2])
}

/// Why a step with no state yet is passive.
const UNCONNECTED: &str = "base.orientation is all zero: no robot state has reached the controller yet (a master that \
     steps before passing any output on); the joint torques are zero for this step and the controller has not started";

/// The orientation exactly all zero: no state was ever set (a quaternion that is only far
/// from unit length is still refused as a bad input).
fn unconnected(io: &Io) -> bool {
    let o = real::BASE_ORIENTATION as usize;
    io.real[o..o + 4].iter().all(|&v| v == 0.0)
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

fn read_params(io: &Io) -> Result<LocomotionParams, String> {
    let r = |vr: u32| io.real[vr as usize];
    let duty_factor = r(real::GAIT + 1);
    // Above 0.5: with a duty factor of exactly 0.5 a trot never has all four feet down,
    // so it could never stop.
    if !(0.55..=0.9).contains(&duty_factor) || r(real::GAIT) <= 0.0 {
        return Err(format!("gait.period must be > 0 and gait.duty_factor in 0.55..0.9 (got {} s, {duty_factor})", r(real::GAIT)));
    }
    for (name, vr) in [("torque_limit", real::TORQUE_LIMIT), ("gait.step_height", real::GAIT + 2), ("swing.kp", real::SWING_GAINS), ("swing.kd", real::SWING_GAINS + 1)] {
        if r(vr) < 0.0 {
            return Err(format!("{name} must not be negative (got {})", r(vr)));
        }
    }
    Ok(LocomotionParams {
        trunk_height: r(real::TRUNK_HEIGHT),
        kp: std::array::from_fn(|k| r(real::KP + k as u32)),
        kd: std::array::from_fn(|k| r(real::KD + k as u32)),
        torque_limit: r(real::TORQUE_LIMIT),
        gait: GaitParams { period: r(real::GAIT), duty_factor, coupling: r(real::GAIT + 3) },
        swing: SwingParams { step_height: r(real::GAIT + 2), shape: config::SWING_SHAPE, target_bandwidth: config::TARGET_BANDWIDTH },
        swing_kp: r(real::SWING_GAINS),
        swing_kd: r(real::SWING_GAINS + 1),
        foothold_gain: r(real::FOOTHOLD_GAIN),
        reach_depth: config::REACH_DEPTH,
        reach_speed: config::REACH_SPEED,
        acceleration_limit: config::ACCELERATION_LIMIT,
        stumble_raise: config::STUMBLE_RAISE,
        stumble_raise_max: config::STUMBLE_RAISE_MAX,
        stumble_time_constant: config::STUMBLE_TIME_CONSTANT,
    })
}

/// correction.safety_margin, refused outside 0..SAFETY_MARGIN_MAX (checked in every step as
/// the gait is, so a restored state with another value is refused there too).
fn safety_margin(io: &Io) -> Result<f64, String> {
    let margin = io.real[real::SAFETY_MARGIN as usize];
    if !(0.0..=SAFETY_MARGIN_MAX).contains(&margin) {
        return Err(format!("correction.safety_margin must be within 0..{SAFETY_MARGIN_MAX} m, got {margin}"));
    }
    Ok(margin)
}

fn read_command(io: &Io) -> Command {
    let c = real::COMMAND as usize;
    Command { velocity: [io.real[c], io.real[c + 1]], yaw_rate: io.real[c + 2], trot: io.boolean[boolean::TROT as usize] }
}

/// The map from its inputs: `packed` (decoded `map.packed`) when set, else the Reals.
fn map<'a>(io: &'a Io, packed: Option<&'a [f64]>) -> Result<ElevationMap<'a, f64>, String> {
    let o = real::MAP_ORIGIN as usize;
    let v = packed.unwrap_or(&io.real[o..o + packed::VALUES]);
    ElevationMap::new([v[0], v[1]], v[2], MAP_RESOLUTION, MAP_ROWS, MAP_COLS, &v[3..]).map_err(|e| e.to_string())
}

impl HyqModel {
    /// The evaluators as the parameters ask, built or changed here, never in a step: the
    /// heuristics of mode 2 (about 0.6 s of tables, shared by the process's instances) once
    /// the mode asks for them, at the end of initialisation or when the mode is set to 2
    /// between steps, and again when the gait they judge or the margin is tuned; then the
    /// CNN's safety margin, last, so that a refusal leaves the model as it was.
    fn prepare_corrector(&mut self, io: &Io) -> Result<(), String> {
        let mode = Mode::from_parameter(io.integer[integer::CORRECTION_MODE as usize])?;
        let margin = safety_margin(io)?;
        let params = HeuristicParams {
            trunk_height: io.real[real::TRUNK_HEIGHT as usize],
            step_height: io.real[(real::GAIT + 2) as usize],
            swing: self.judged_swing,
            safety_margin: margin,
            ..HeuristicParams::default()
        };
        if mode == Mode::Heuristic && !(self.heuristic.is_some() && self.state.heuristic == Some(params)) {
            self.heuristic = Some(shared_heuristic(&self.urdf, &self.kinematics, params)?);
            self.state.heuristic = Some(params);
        }
        if let Some(cnn) = self.cnn.as_mut() {
            let cells = (margin / CELL_SIZE) as f32;
            // Within 0..SAFETY_MARGIN_MAX, the CNN's largest margin: cannot fail.
            set_cnn_margin(cnn, cells)?;
            self.state.cnn_margin = Some(cells);
        }
        Ok(())
    }

    fn compute(&mut self, io: &mut Io, dt: f64) -> Result<(), String> {
        let s = read_state(io)?;
        let p = read_params(io)?;
        safety_margin(io)?;
        let cmd = read_command(io);
        let mode = Mode::from_parameter(io.integer[integer::CORRECTION_MODE as usize])?;
        let packed = self.packed.values(io)?;
        let st = &mut self.state;
        st.time += dt;
        let (out, evaluation_seconds) = match (mode, self.heuristic.as_deref()) {
            (Mode::Heuristic, Some(h)) => {
                let mut c = Correcting { params: CORRECTOR(self.kinematics.foot_radius), map: Some(map(io, packed)?), chooser: h, state: &mut st.corrector, time: st.time, evaluation_seconds: 0.0 };
                let out = self.locomotion.update(&self.kinematics, &p, &mut st.locomotion, &s, &cmd, dt, &mut c);
                (out, c.evaluation_seconds)
            }
            (Mode::Cnn, _) => {
                let Some(cnn) = self.cnn.as_deref() else {
                    return Err(format!("correction.mode 1 (CNN): the FMU has no resources/{CNN_RESOURCE}"));
                };
                let chooser = CnnChooser { cnn, scratch: &mut self.cnn_scratch };
                let mut c = Correcting { params: CORRECTOR(self.kinematics.foot_radius), map: Some(map(io, packed)?), chooser, state: &mut st.corrector, time: st.time, evaluation_seconds: 0.0 };
                let out = self.locomotion.update(&self.kinematics, &p, &mut st.locomotion, &s, &cmd, dt, &mut c);
                (out, c.evaluation_seconds)
            }
            (Mode::Heuristic, None) => return Err("correction.mode 2: the heuristics were not built (they are when the mode is set)".into()),
            (Mode::Off, _) => (self.locomotion.update(&self.kinematics, &p, &mut st.locomotion, &s, &cmd, dt, &mut NominalFootholds), 0.0),
        };
        io.real[real::EVALUATION_TIME as usize] = evaluation_seconds;
        for leg in 0..N_LEGS {
            let i = real::FOOTHOLD_CORRECTED as usize + 3 * leg;
            io.real[i..i + 3].copy_from_slice(out.target[leg].as_slice());
            let c = real::CORRECTION as usize + 2 * leg;
            let shift = UnitQuaternion::from_euler_angles(0.0, 0.0, -s.yaw()) * (out.target[leg] - out.foothold[leg]);
            io.real[c] = shift.x;
            io.real[c + 1] = shift.y;
            io.boolean[boolean::SAFE as usize + leg] = mode == Mode::Off || st.corrector.legs[leg].safe;
            // Mode 0 never evaluates: its count stays at the last corrected swing's; report none.
            let switches = if mode == Mode::Off || out.stance[leg] { 0 } else { st.corrector.legs[leg].switches };
            io.real[real::SWITCHES as usize + leg] = switches as f64;
        }
        if let Some(j) = out.torque.iter().position(|t| !t.is_finite()) {
            return Err(format!("controller produced a non-finite torque on joint {}", hyq_robot::legs::joint_name(j)));
        }
        io.real[real::JOINT_TORQUE as usize..real::JOINT_TORQUE as usize + N_JOINTS].copy_from_slice(&out.torque);
        io.real[real::TRUNK_HEIGHT_ESTIMATE as usize] = out.trunk_height;
        for leg in 0..N_LEGS {
            let i = real::FOOT_POSITION as usize + 3 * leg;
            io.real[i..i + 3].copy_from_slice(out.feet[leg].as_slice());
            let i = real::FOOTHOLD_NOMINAL as usize + 3 * leg;
            io.real[i..i + 3].copy_from_slice(out.foothold[leg].as_slice());
            io.real[real::LEG_PHASE as usize + leg] = out.phase[leg];
            io.boolean[boolean::STANCE as usize + leg] = out.stance[leg];
        }
        Ok(())
    }
}

/// Give the CNN a margin of `cells`, copying it first if another instance or snapshot shares
/// it (nothing is copied when the margin is already that).
fn set_cnn_margin(cnn: &mut Arc<Cnn>, cells: f32) -> Result<(), String> {
    if cnn.margin() != cells {
        Arc::make_mut(cnn).set_margin(cells)?;
    }
    Ok(())
}

/// Tables built once per process and kept until it ends, shared by every instance whose
/// key (the URDF's text and what else the table depends on) is the same.
fn shared<K: PartialEq, V>(tables: &Mutex<Vec<(K, Arc<V>)>>, key: K, build: impl FnOnce() -> Result<V, String>) -> Result<Arc<V>, String> {
    // A poisoned lock only means another instance failed while building: the list is still sound.
    let mut tables = tables.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, t)) = tables.iter().find(|(k, _)| *k == key) {
        return Ok(t.clone());
    }
    let table = Arc::new(build()?);
    tables.push((key, table.clone()));
    Ok(table)
}

/// The clearance stencils for a URDF and a judged swing (about 0.3 s and 7 MB). The network
/// learned the labels of the default heuristics judging that swing, so its stencils use them.
fn shared_clearance(urdf: &[u8], kinematics: &Kinematics, swing: JudgedSwing) -> Result<Arc<ClearanceTable>, String> {
    static TABLES: Mutex<Vec<((Vec<u8>, JudgedSwing), Arc<ClearanceTable>)>> = Mutex::new(Vec::new());
    shared(&TABLES, (urdf.to_vec(), swing), || Ok(ClearanceTable::new(&Heuristic::new(kinematics, HeuristicParams { swing, ..HeuristicParams::default() })?)))
}

/// The heuristics of mode 2 for a URDF and parameters (about 1 s and 6 MB of tables).
fn shared_heuristic(urdf: &[u8], kinematics: &Kinematics, params: HeuristicParams) -> Result<Arc<FastHeuristic>, String> {
    static TABLES: Mutex<Vec<((Vec<u8>, String), Arc<FastHeuristic>)>> = Mutex::new(Vec::new());
    // Parameters by their exact text (f64 fields have no Eq).
    shared(&TABLES, (urdf.to_vec(), format!("{params:?}")), || Ok(FastHeuristic::new(Heuristic::new(kinematics, params)?)))
}

impl Model for HyqModel {
    fn variables() -> &'static Variables {
        static TABLE: OnceLock<Variables> = OnceLock::new();
        TABLE.get_or_init(|| Variables::new(&model_description::controller::description()))
    }

    fn instantiate(resources: &Path) -> Result<Self, String> {
        let urdf = resources.join(URDF_RESOURCE);
        if !urdf.is_file() {
            return Err(format!("missing resource file {}", urdf.display()));
        }
        let kinematics = Kinematics::from_urdf_file(&urdf)?;
        let urdf: Arc<[u8]> = std::fs::read(&urdf).map_err(|e| format!("cannot read {}: {e}", urdf.display()))?.into();
        let locomotion = Locomotion::new(&kinematics, config::TRUNK_GAINS);
        let weights = resources.join(CNN_RESOURCE);
        // Shipped but unreadable weights are an error; absent weights only disable mode 1.
        let (cnn, judged_swing) = if weights.exists() {
            let mut cnn = Cnn::load(&weights)?;
            let swing = cnn.judged_swing().map_err(|e| format!("CNN weights {}: {e}", weights.display()))?;
            if cnn.arch().clearance {
                cnn.set_clearance(shared_clearance(&urdf, &kinematics, swing)?);
            }
            (Some(Arc::new(cnn)), swing)
        } else {
            (None, JudgedSwing::Arc)
        };
        Ok(Self {
            kinematics: Arc::new(kinematics),
            locomotion: Arc::new(locomotion),
            heuristic: None,
            urdf,
            cnn,
            judged_swing,
            cnn_scratch: CnnScratch::new(),
            packed: PackedMap::new(),
            state: ControllerState::default(),
        })
    }

    fn initialize(&mut self, io: &mut Io) -> Result<(), String> {
        self.prepare_corrector(io)?;
        // Outputs at t0 without advancing the gait.
        self.compute(io, 0.0)
    }

    fn do_step(&mut self, io: &mut Io, _t: f64, h: f64) -> Result<Stepped, String> {
        if unconnected(io) {
            io.real[real::JOINT_TORQUE as usize..real::JOINT_TORQUE as usize + N_JOINTS].fill(0.0);
            return Ok(Stepped::Warning(UNCONNECTED));
        }
        // Long communication steps are cut into ticks the filters are stable with.
        let n = (h / config::MAX_TICK).ceil().max(1.0) as usize;
        let mut evaluation = 0.0;
        for _ in 0..n {
            self.compute(io, h / n as f64)?;
            evaluation += io.real[real::EVALUATION_TIME as usize];
        }
        io.real[real::EVALUATION_TIME as usize] = evaluation;
        Ok(Stepped::Done)
    }

    fn tuned(&mut self, io: &Io) -> Result<(), String> {
        // What the next step would refuse is refused now, while the call can still be undone.
        read_params(io)?;
        self.prepare_corrector(io)
    }

    fn check_string(vr: u32, text: &str) -> Result<(), String> {
        match vr {
            string::MAP_PACKED if !text.is_empty() => packed::check(text),
            _ => Ok(()),
        }
    }

    fn save(&self) -> Result<Vec<u8>, String> {
        postcard::to_allocvec(&self.state).map_err(|e| format!("controller state does not encode: {e}"))
    }

    fn restore(&self, bytes: &[u8]) -> Result<Self, String> {
        let state: ControllerState = postcard::from_bytes(bytes).map_err(|e| format!("controller state does not decode: {e}"))?;
        let heuristic = match state.heuristic {
            Some(p) if Some(p) == self.state.heuristic => self.heuristic.clone(),
            Some(p) => Some(shared_heuristic(&self.urdf, &self.kinematics, p)?),
            None => None,
        };
        let mut cnn = self.cnn.clone();
        if let (Some(cells), Some(c)) = (state.cnn_margin, cnn.as_mut()) {
            set_cnn_margin(c, cells)?;
        }
        Ok(Self { state, heuristic, cnn, ..self.clone() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A resources folder with the repository's URDF and the shipped weights, their metadata
    /// given one more entry when asked (edited by hand: this crate writes no safetensors).
    fn resources(name: &str, entry: Option<(&str, &str)>) -> PathBuf {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let dir = std::env::temp_dir().join(format!("hyq_vfa-model-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(root.join("models/hyq/hyq.urdf"), dir.join(URDF_RESOURCE)).unwrap();
        let mut bytes = std::fs::read(root.join("models/cnn/cnn.safetensors")).unwrap();
        if let Some((key, value)) = entry {
            let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
            let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
            let mut edited = header.replacen("\"__metadata__\":{", &format!("\"__metadata__\":{{\"{key}\":\"{value}\","), 1);
            assert_ne!(edited, header, "the shipped weights have metadata");
            // The tensors' data stay 8-byte aligned.
            while edited.len() % 8 != 0 {
                edited.push(' ');
            }
            bytes = [&(edited.len() as u64).to_le_bytes()[..], edited.as_bytes(), &bytes[8 + n..]].concat();
        }
        std::fs::write(dir.join(CNN_RESOURCE), bytes).unwrap();
        dir
    }

    /// The judged swing of an initialised model's heuristics and of its CNN's clearance planes.
    fn judged(dir: &Path) -> (JudgedSwing, JudgedSwing) {
        let mut model = HyqModel::instantiate(dir).unwrap();
        let mut io = HyqModel::variables().start_io();
        io.integer[integer::CORRECTION_MODE as usize] = 2;
        model.initialize(&mut io).unwrap();
        let heuristic = model.heuristic.as_ref().expect("built at initialisation in mode 2").params().swing;
        let table = model.cnn.as_ref().and_then(|c| c.clearance()).expect("the shipped network reads the planes").judged_swing();
        // A restored state keeps the heuristics it was built with.
        let restored = model.restore(&model.save().unwrap()).unwrap();
        assert_eq!(restored.heuristic.as_ref().map(|h| h.params().swing), Some(heuristic));
        (heuristic, table)
    }

    #[test]
    fn the_heuristics_are_built_when_mode_2_asks_for_them_and_not_in_a_step() {
        let dir = resources("lazy", None);
        let mut model = HyqModel::instantiate(&dir).unwrap();
        let mut io = HyqModel::variables().start_io();
        io.integer[integer::CORRECTION_MODE as usize] = 1;
        model.initialize(&mut io).unwrap();
        assert!(model.heuristic.is_none(), "the CNN's mode needs no heuristic tables");
        io.integer[integer::CORRECTION_MODE as usize] = 2;
        model.tuned(&io).unwrap();
        let built = model.heuristic.clone().expect("built when the mode was set");
        model.tuned(&io).unwrap();
        assert!(Arc::ptr_eq(&built, model.heuristic.as_ref().unwrap()), "built once");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn the_safety_margin_reaches_both_evaluators_and_a_restored_state() {
        let dir = resources("margin", None);
        let mut model = HyqModel::instantiate(&dir).unwrap();
        let mut io = HyqModel::variables().start_io();
        io.integer[integer::CORRECTION_MODE as usize] = 2;
        model.initialize(&mut io).unwrap();
        let start = model_description::controller::SAFETY_MARGIN_START;
        assert_eq!(start, HeuristicParams::default().safety_margin, "the start value is the heuristics' own margin");
        assert_eq!(model.heuristic.as_ref().unwrap().params().safety_margin, start);
        assert_eq!(model.cnn.as_ref().unwrap().margin() as f64 * CELL_SIZE, start);
        let saved = model.save().unwrap();
        io.real[real::SAFETY_MARGIN as usize] = 0.08;
        model.tuned(&io).unwrap();
        assert_eq!(model.heuristic.as_ref().unwrap().params().safety_margin, 0.08);
        assert_eq!(model.cnn.as_ref().unwrap().margin(), 4.0);
        // A state saved at the start margin restores it in both; one saved now keeps 8 cm.
        let back = model.restore(&saved).unwrap();
        assert_eq!(back.cnn.as_ref().unwrap().margin() as f64 * CELL_SIZE, start);
        assert_eq!(back.heuristic.as_ref().unwrap().params().safety_margin, start);
        let again = back.restore(&model.save().unwrap()).unwrap();
        assert_eq!(again.cnn.as_ref().unwrap().margin(), 4.0);
        // The largest margin is the CNN's largest disk.
        assert_eq!((SAFETY_MARGIN_MAX / CELL_SIZE).round() as usize, hyq_foothold::cnn::MAX_MARGIN);
        io.real[real::SAFETY_MARGIN as usize] = SAFETY_MARGIN_MAX;
        model.tuned(&io).unwrap();
        for bad in [-0.01, 0.12, f64::NAN] {
            io.real[real::SAFETY_MARGIN as usize] = bad;
            let err = model.tuned(&io).unwrap_err();
            assert!(err.contains("correction.safety_margin"), "{err}");
        }
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn the_weights_metadata_picks_the_judged_swing_of_both_modes() {
        let shipped = resources("shipped", None);
        let flown = resources("flown", Some((hyq_foothold::cnn::JUDGED_SWING, "flown")));
        let arc = resources("arc", Some((hyq_foothold::cnn::JUDGED_SWING, "arc")));
        let unknown = resources("unknown", Some((hyq_foothold::cnn::JUDGED_SWING, "ellipse")));
        // The shipped weights record none: the arc, as before the choice existed.
        assert_eq!(judged(&shipped), (JudgedSwing::Arc, JudgedSwing::Arc));
        assert_eq!(judged(&arc), (JudgedSwing::Arc, JudgedSwing::Arc));
        assert_eq!(judged(&flown), (JudgedSwing::Flown, JudgedSwing::Flown));
        let err = HyqModel::instantiate(&unknown).err().expect("an unknown swing is refused");
        assert!(err.contains("'ellipse'") && err.contains(CNN_RESOURCE), "{err}");
        // Without weights the heuristics judge the arc.
        std::fs::remove_file(shipped.join(CNN_RESOURCE)).unwrap();
        let mut model = HyqModel::instantiate(&shipped).unwrap();
        let mut io = HyqModel::variables().start_io();
        io.integer[integer::CORRECTION_MODE as usize] = 2;
        model.initialize(&mut io).unwrap();
        assert_eq!(model.heuristic.as_ref().map(|h| h.params().swing), Some(JudgedSwing::Arc));
        for dir in [shipped, flown, arc, unknown] {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}
