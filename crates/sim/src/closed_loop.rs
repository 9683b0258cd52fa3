//! The closed loop: plant state -> FMU inputs -> doStep -> torques -> plant, one
//! physics step per FMU step, logged to CSV.

use fmi2_import::{Fmu, Instance, ScalarType};
use crate::perception::{CameraMapping, Perception, PerceptionMode, MAP_PERIOD_STEPS};
use hyq_foothold::map::ElevationMap;
use hyq_foothold::{Cell, Leg, Template};
use crate::landing::{SwingAudit, SwingRecord};
use crate::plant::{heading, roll_pitch, Plant, PlantState};
use anyhow::{Context, Result};
use hyq_robot::legs::{joint_name, LEGS, N_JOINTS};
use std::io::Write;
use std::path::Path;

/// A force on the trunk: from `start` for `duration` seconds, world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Push {
    pub start: f64,
    pub force: [f64; 3],
    pub duration: f64,
}

impl std::str::FromStr for Push {
    type Err = String;
    /// `T,FX,FY,FZ,DURATION`
    fn from_str(s: &str) -> Result<Self, String> {
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>().map_err(|e| format!("push '{s}': {e}")))
            .collect::<Result<_, _>>()?;
        if v.len() != 5 || v.iter().any(|x| !x.is_finite()) || v[4] <= 0.0 {
            return Err(format!("push '{s}' must be T,FX,FY,FZ,DURATION with DURATION > 0"));
        }
        Ok(Push { start: v[0], force: [v[1], v[2], v[3]], duration: v[4] })
    }
}

/// Value references of everything the loop exchanges, found by name.
pub struct Io {
    pub(crate) state: Vec<u32>,
    pub(crate) contact: Vec<u32>,
    pub(crate) torque: Vec<u32>,
    pub(crate) command: Vec<u32>,
    pub(crate) trot: u32,
    pub trunk_height: u32,
    pub(crate) diagnostics: Vec<u32>,
    pub diagnostic_names: Vec<String>,
}

impl Io {
    pub fn find(fmu: &Fmu) -> Result<Self> {
        let d = &fmu.description;
        let (state, contact) = state_names();
        let torque = torque_names();
        let command = ["command.velocity.x", "command.velocity.y", "command.yaw_rate"];
        let diagnostic_names: Vec<String> = d
            .variables
            .iter()
            .filter(|v| v.causality == "output" && v.scalar_type == ScalarType::Real && !v.name.starts_with("joint."))
            .map(|v| v.name.clone())
            .collect();
        Ok(Self {
            state: d.vrs(&state, ScalarType::Real)?,
            contact: d.vrs(&contact, ScalarType::Boolean)?,
            torque: d.vrs(&torque, ScalarType::Real)?,
            command: d.vrs(&command, ScalarType::Real)?,
            trot: d.vr("command.trot", ScalarType::Boolean)?,
            trunk_height: d.vr("trunk_height", ScalarType::Real)?,
            diagnostics: d.vrs(&diagnostic_names, ScalarType::Real)?,
            diagnostic_names,
        })
    }
}

/// The controller's plant-state inputs by name, in [`state_vector`]'s order, and its
/// contact inputs (the plant FMU's outputs of the same names).
pub fn state_names() -> (Vec<String>, Vec<String>) {
    let mut state: Vec<String> = Vec::new();
    for a in ["x", "y", "z"] {
        state.push(format!("base.position.{a}"));
    }
    for a in ["w", "x", "y", "z"] {
        state.push(format!("base.orientation.{a}"));
    }
    for a in ["x", "y", "z"] {
        state.push(format!("base.velocity.{a}"));
    }
    for a in ["x", "y", "z"] {
        state.push(format!("base.angular_velocity.{a}"));
    }
    for j in 0..N_JOINTS {
        state.push(format!("joint.{}.position", joint_name(j)));
    }
    for j in 0..N_JOINTS {
        state.push(format!("joint.{}.velocity", joint_name(j)));
    }
    (state, LEGS.iter().map(|l| format!("contact.{l}")).collect())
}

/// The controller's torque outputs (the plant FMU's inputs) by name, in joint order.
pub fn torque_names() -> Vec<String> {
    (0..N_JOINTS).map(|j| format!("joint.{}.torque", joint_name(j))).collect()
}

/// The controller's plant-state inputs in their order: pose, twist, joint positions, velocities.
pub fn state_vector(s: &PlantState) -> [f64; 13 + 2 * N_JOINTS] {
    let mut v = [0.0; 13 + 2 * N_JOINTS];
    v[0..3].copy_from_slice(&s.position);
    v[3..7].copy_from_slice(&s.orientation);
    v[7..10].copy_from_slice(&s.velocity);
    v[10..13].copy_from_slice(&s.angular_velocity);
    v[13..25].copy_from_slice(&s.q);
    v[25..37].copy_from_slice(&s.qd);
    v
}

/// One sample of the run, for metrics and plots.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    pub time: f64,
    pub position: [f64; 3],
    /// Base height above the terrain directly below it.
    pub trunk_height: f64,
    pub roll: f64,
    pub pitch: f64,
    /// Forward and lateral velocity in the heading frame, m/s.
    pub velocity_h: [f64; 2],
    /// Foot centres, world frame.
    pub feet: [[f64; 3]; 4],
    /// The feet touching the terrain (the plant's contacts).
    pub contact: [bool; 4],
    /// Heading of the trunk, rad.
    pub heading: f64,
}

impl Sample {
    /// The sample of the plant in state `s` (its current state).
    pub fn of(plant: &Plant, s: &PlantState) -> Sample {
        let ground = plant.terrain_height_below(s.position).unwrap_or(0.0);
        Sample::new(s, s.position[2] - ground, plant.feet())
    }

    /// The sample of state `s` with the trunk `trunk_height` above the terrain and the
    /// feet at `feet` (world).
    pub fn new(s: &PlantState, trunk_height: f64, feet: [[f64; 3]; 4]) -> Sample {
        let (roll, pitch) = roll_pitch(&s.orientation);
        let yaw = heading(&s.orientation);
        let (c, sn) = (yaw.cos(), yaw.sin());
        let velocity_h = [c * s.velocity[0] + sn * s.velocity[1], -sn * s.velocity[0] + c * s.velocity[1]];
        Sample { time: s.time, position: s.position, trunk_height, roll, pitch, velocity_h, feet, contact: s.contact, heading: yaw }
    }

    /// A fall, the one definition every front end uses: the trunk below 0.3 m over the
    /// terrain or tilted past 45 degrees.
    pub fn fallen(&self) -> bool {
        self.trunk_height < FALL_HEIGHT || self.roll.abs() > FALL_TILT || self.pitch.abs() > FALL_TILT
    }
}

/// Trunk height over the terrain below which HyQ has fallen, m (standing: 0.59 m).
pub const FALL_HEIGHT: f64 = 0.3;
/// Roll or pitch past which HyQ has fallen, rad.
pub const FALL_TILT: f64 = std::f64::consts::FRAC_PI_4;

pub struct Trace {
    pub samples: Vec<Sample>,
    /// The run ended early: the FMU or the plant failed (message).
    pub failure: Option<String>,
    pub wall_seconds: f64,
    /// Where the wall time went.
    pub time: TimeSplit,
    pub trunk_height_target: f64,
    /// With the camera: how close the map was to the terrain where the FMU judged
    /// footholds, one record per map period ([`Trace::map_quality`] sums them).
    pub map_audit: Option<Vec<MapAudit>>,
    /// Every swing that touched down: its target switches and landing error.
    pub swings: Vec<SwingRecord>,
}

impl Trace {
    /// A fall ([`Sample::fallen`]) in any sample.
    pub fn fell(&self) -> bool {
        self.samples.iter().any(Sample::fallen)
    }

    /// How far the feet slid in stance from time `from` on: per stance of at least
    /// [`MIN_STANCE`], the horizontal distance the foot's centre moved between the first
    /// and the last sample in contact (a foot that rolls moves its centre too: about its
    /// radius times the angle it rolls through). None without such a stance.
    pub fn stance_slip(&self, from: f64) -> Option<StanceSlip> {
        let (mut n, mut sum, mut max) = (0usize, 0.0, 0.0f64);
        let settled = &self.samples[self.samples.partition_point(|x| x.time < from)..];
        for leg in 0..4 {
            // Runs of samples with the same contact flag; the stances are the runs in contact.
            for run in settled.chunk_by(|a, b| a.contact[leg] == b.contact[leg]).filter(|r| r[0].contact[leg]) {
                let (first, last) = (&run[0], &run[run.len() - 1]);
                if last.time - first.time >= MIN_STANCE {
                    let d = ((last.feet[leg][0] - first.feet[leg][0]).powi(2) + (last.feet[leg][1] - first.feet[leg][1]).powi(2)).sqrt();
                    n += 1;
                    sum += d;
                    max = max.max(d);
                }
            }
        }
        (n > 0).then(|| StanceSlip { stances: n, mean_m: sum / n as f64, max_m: max })
    }

    /// The largest turn of the trunk's heading from where it was at time `from`, rad
    /// (the command holds the heading unless it asks for a yaw rate).
    pub fn heading_drift(&self, from: f64) -> Option<f64> {
        let mut after = self.samples.iter().filter(|x| x.time >= from);
        let first = after.next()?.heading;
        let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        Some(after.map(|x| wrap(x.heading - first).abs()).fold(0.0, f64::max))
    }

    /// The map's quality over the templates judged from time `from` on (None without
    /// the camera).
    pub fn map_quality(&self, from: f64) -> Option<MapQuality> {
        let audit = self.map_audit.as_ref()?;
        let (mut squares, mut known, mut unknown) = (0.0, 0, 0);
        for a in audit.iter().filter(|a| a.time >= from) {
            squares += a.squares;
            known += a.known;
            unknown += a.unknown;
        }
        let cells = known + unknown;
        Some(MapQuality {
            rmse_m: if known > 0 { (squares / known as f64).sqrt() } else { f64::NAN },
            unknown_share: if cells > 0 { unknown as f64 / cells as f64 } else { f64::NAN },
            cells,
        })
    }
}

/// A stance shorter than this is a touch, not a step, s (the trot's stances last about 0.35 s).
pub const MIN_STANCE: f64 = 0.1;

/// How far the feet slid in stance ([`Trace::stance_slip`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StanceSlip {
    pub stances: usize,
    /// Mean and largest horizontal travel of a foot's centre over one stance, m.
    pub mean_m: f64,
    pub max_m: f64,
}

/// The loop's wall time by stage, s (what is left of `wall_seconds` is the loop's own
/// bookkeeping: the trace, the audit, the observer, the log).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct TimeSplit {
    /// The camera's rays and noise (zero with the exact map).
    pub camera_s: f64,
    /// Fusing and clearing the camera's returns in the elevation grid, with the pose
    /// estimate.
    pub mapping_s: f64,
    /// Filling and sending the FMU's map window.
    pub window_s: f64,
    /// The FMU: inputs, doStep, outputs.
    pub fmu_s: f64,
    /// MuJoCo's own step (mj_step and the check that it stayed finite).
    pub physics_s: f64,
}

/// The map's error in the templates of the swing legs' nominal footholds, against the
/// exact terrain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapQuality {
    /// RMS height error of the known template cells, m (NaN if none was known).
    pub rmse_m: f64,
    /// Share of template cells the map did not know (where the terrain is known).
    pub unknown_share: f64,
    /// Template cells compared.
    pub cells: usize,
}

/// One map period's comparison: every map period, for each leg in swing, the template
/// around its nominal foothold cut from the map the FMU was sent and from the exact
/// terrain, cell by cell. (The FMU judges every 4 ms; templates 20 ms apart barely
/// differ.)
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MapAudit {
    pub time: f64,
    /// Sum of squared height errors of the known cells, m^2.
    pub squares: f64,
    pub known: usize,
    /// Cells the map did not know where the terrain is known.
    pub unknown: usize,
}

/// Makes the [`MapAudit`] records from the FMU's outputs.
struct TemplateAudit {
    stance: Vec<u32>,
    foothold: [[usize; 2]; 4],
    records: Vec<MapAudit>,
}

impl TemplateAudit {
    fn new(fmu: &Fmu, names: &[String]) -> Result<Self> {
        let find = |n: String| names.iter().position(|x| *x == n).with_context(|| format!("the FMU has no Real output {n}"));
        let stance: Vec<String> = LEGS.iter().map(|l| format!("leg.{l}.stance")).collect();
        let mut a = Self { stance: fmu.description.vrs(&stance, ScalarType::Boolean)?, foothold: [[0; 2]; 4], records: Vec::new() };
        for (l, leg) in LEGS.iter().enumerate() {
            a.foothold[l] = [find(format!("leg.{leg}.foothold.nominal.x"))?, find(format!("leg.{leg}.foothold.nominal.y"))?];
        }
        Ok(a)
    }

    fn observe(&mut self, inst: &Instance, s: &PlantState, diag: &[f64], map: &ElevationMap<f64>, terrain: &ElevationMap<f64>) -> Result<()> {
        let mut stance = [true; 4];
        inst.get_boolean(&self.stance, &mut stance)?;
        let yaw = heading(&s.orientation);
        let mut record = MapAudit { time: s.time, ..Default::default() };
        for l in 0..LEGS.len() {
            let Some(leg) = Leg::from_index(l) else { continue };
            if stance[l] {
                continue;
            }
            let foothold = [diag[self.foothold[l][0]], diag[self.foothold[l][1]]];
            let seen = Template::extract(map, leg, foothold, yaw, 0.0);
            let truth = Template::extract(terrain, leg, foothold, yaw, 0.0);
            for cell in Cell::all() {
                match (seen.height(cell), truth.height(cell)) {
                    (Some(h), Some(t)) => {
                        record.squares += (h - t) * (h - t);
                        record.known += 1;
                    }
                    (None, Some(_)) => record.unknown += 1,
                    _ => {}
                }
            }
        }
        self.records.push(record);
        Ok(())
    }
}

/// The FMU's Real outputs (other than torques) after a step, by name, and the map it has.
pub struct Diagnostics<'a> {
    pub names: &'a [String],
    pub values: &'a [f64],
    pub map: ElevationMap<'a, f64>,
    /// The camera and the robot's own map, when the camera makes the map.
    pub camera: Option<&'a CameraMapping>,
}

impl Diagnostics<'_> {
    pub fn get(&self, name: &str) -> Option<f64> {
        self.names.iter().position(|n| n == name).map(|i| self.values[i])
    }
}

/// Called after every FMU step with the plant state the step used.
pub type Observer<'a> = &'a mut dyn FnMut(&PlantState, &Diagnostics);

pub struct LoopConfig<'a> {
    pub duration: f64,
    pub push: Option<Push>,
    pub command: [f64; 3],
    /// Trot (true) or stand.
    pub trot: bool,
    /// From this time on: stand (command.trot false, zero velocity command).
    pub stop_at: Option<f64>,
    /// Parameters set by name before initialisation.
    pub parameters: &'a [(String, f64)],
    pub csv: Option<&'a Path>,
    pub observer: Option<Observer<'a>>,
}

impl LoopConfig<'_> {
    /// The run's steps of `dt` seconds.
    pub fn steps(&self, dt: f64) -> usize {
        (self.duration / dt).round() as usize
    }

    /// The stop time given to the FMUs: where the last of those steps ends. The steps are the
    /// duration rounded to whole steps, so a duration that is not whole steps (a study's,
    /// from its course and speed) may have its last step end past it, which an FMU refuses.
    pub fn stop_time(&self, dt: f64) -> f64 {
        self.steps(dt) as f64 * dt
    }
}

/// Set up `inst`, run the loop with the exact terrain's map, and return the trace. An FMU
/// error or a diverging plant ends the run with `failure` set; it is not an Err.
pub fn run(fmu: &Fmu, inst: &mut Instance, plant: &mut Plant, cfg: &mut LoopConfig) -> Result<Trace> {
    run_with(fmu, inst, plant, cfg, &PerceptionMode::Exact)
}

/// [`run`] with the map from `perception`.
pub fn run_with(fmu: &Fmu, inst: &mut Instance, plant: &mut Plant, cfg: &mut LoopConfig, perception: &PerceptionMode) -> Result<Trace> {
    let io = Io::find(fmu)?;
    let dt = plant.timestep();
    let mut csv = begin(inst, &io, cfg, dt, perception.safety_margin())?;
    let mut perception = Perception::with_mode(fmu, plant, perception)?;
    let mut audit = match perception.camera() {
        Some(_) => Some(TemplateAudit::new(fmu, &io.diagnostic_names)?),
        None => None,
    };
    let mut s = plant.state();
    let mut trace = initialized(inst, &io, cfg, &state_vector(&s), &s.contact, dt)?;
    let mut swings = SwingAudit::of_instance(fmu, inst, &io.diagnostic_names)?;
    let mut stance = [true; LEGS.len()];
    let mut tau = [0.0; N_JOINTS];
    let mut diag = vec![0.0; io.diagnostics.len()];
    // The swing audit, the trace, the log: the rest of the wall time (not kept).
    let mut bookkeeping_s = 0.0;
    let wall = std::time::Instant::now();
    for k in 0..cfg.steps(dt) {
        let t = k as f64 * dt;
        if let Some(p) = cfg.push {
            let on = t >= p.start && t < p.start + p.duration;
            plant.set_push(if on { p.force } else { [0.0; 3] });
        }
        if cfg.stop_at.is_some_and(|ts| (t - ts).abs() < dt / 2.0) {
            inst.set_real(&io.command, &[0.0; 3]).and_then(|_| inst.set_boolean(&[io.trot], &[false]))?;
        }
        if let Err(e) = perception.sense(plant, &s) {
            trace.failure = Some(e.to_string());
            break;
        }
        let mut clock = std::time::Instant::now();
        let mut lap = |slot: &mut f64| {
            let now = std::time::Instant::now();
            *slot += (now - clock).as_secs_f64();
            clock = now;
        };
        if k % MAP_PERIOD_STEPS == 0 {
            if let Err(e) = perception.update(inst, &s) {
                trace.failure = Some(e.to_string());
                break;
            }
        }
        lap(&mut trace.time.window_s);
        let stepped = inst
            .set_real(&io.state, &state_vector(&s))
            .and_then(|_| inst.set_boolean(&io.contact, &s.contact))
            .and_then(|_| inst.do_step(t, dt))
            .and_then(|_| inst.get_real(&io.torque, &mut tau))
            .and_then(|_| inst.get_real(&io.diagnostics, &mut diag))
            .and_then(|_| inst.get_boolean(swings.stance_vrs(), &mut stance));
        lap(&mut trace.time.fmu_s);
        if let Err(e) = stepped {
            trace.failure = Some(e.to_string());
            break;
        }
        swings.observe(t, &stance, &plant.feet(), &diag);
        plant.set_torques(&tau);
        if let Some(a) = audit.as_mut().filter(|_| k % MAP_PERIOD_STEPS == 0) {
            if let Err(e) = a.observe(inst, &s, &diag, &perception.map(), &perception.terrain()) {
                trace.failure = Some(e.to_string());
                break;
            }
        }
        if let Some(obs) = cfg.observer.as_mut() {
            obs(&s, &Diagnostics { names: &io.diagnostic_names, values: &diag, map: perception.map(), camera: perception.camera() });
        }
        if let Some(w) = csv.as_mut() {
            write_row(w, &s, &tau, &diag)?;
        }
        lap(&mut bookkeeping_s);
        let stepped = plant.step();
        lap(&mut trace.time.physics_s);
        s = plant.state();
        if let Err(e) = stepped {
            trace.failure = Some(e.to_string());
            break;
        }
        trace.samples.push(Sample::of(plant, &s));
    }
    trace.wall_seconds = wall.elapsed().as_secs_f64();
    if let Some(c) = perception.camera() {
        (trace.time.camera_s, trace.time.mapping_s) = c.seconds();
    }
    trace.map_audit = audit.map(|a| a.records);
    trace.swings = swings.records;
    if let Some(mut w) = csv {
        w.flush()?;
    }
    Ok(trace)
}

/// The controller's parameter that the map's safety margin sets.
pub const SAFETY_MARGIN: &str = "correction.safety_margin";

/// Set up the controller and enter its initialisation with the safety margin the map asks
/// for (None: the FMU's own) and `cfg`'s parameters, which may set it otherwise; the CSV
/// log, its header written, when `cfg` asks for one.
pub(crate) fn begin(inst: &mut Instance, io: &Io, cfg: &LoopConfig, dt: f64, safety_margin: Option<f64>) -> Result<Option<std::io::BufWriter<std::fs::File>>> {
    inst.setup_experiment(0.0, Some(cfg.stop_time(dt)))?;
    inst.enter_initialization_mode()?;
    if let Some(m) = safety_margin {
        inst.set_parameter(SAFETY_MARGIN, m)?;
    }
    for (name, value) in cfg.parameters {
        inst.set_parameter(name, *value)?;
    }
    let mut csv = match cfg.csv {
        Some(p) => Some(std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("cannot write {}", p.display()))?)),
        None => None,
    };
    if let Some(w) = csv.as_mut() {
        write_header(w, io)?;
    }
    Ok(csv)
}

/// End the controller's initialisation at the plant's first state and command; the
/// empty trace of a run of `cfg.duration` in steps of `dt`.
pub(crate) fn initialized(inst: &mut Instance, io: &Io, cfg: &LoopConfig, state: &[f64], contact: &[bool], dt: f64) -> Result<Trace> {
    inst.set_real(&io.state, state)?;
    inst.set_boolean(&io.contact, contact)?;
    inst.set_real(&io.command, &cfg.command)?;
    inst.set_boolean(&[io.trot], &[cfg.trot])?;
    inst.exit_initialization_mode()?;
    let mut target = [0.0];
    inst.get_real(&[io.trunk_height], &mut target)?;
    Ok(Trace {
        samples: Vec::with_capacity(cfg.steps(dt)),
        failure: None,
        wall_seconds: 0.0,
        time: TimeSplit::default(),
        trunk_height_target: target[0],
        map_audit: None,
        swings: Vec::new(),
    })
}

pub(crate) fn write_header(w: &mut impl Write, io: &Io) -> Result<()> {
    let mut cols: Vec<String> = vec!["time".into()];
    for n in ["x", "y", "z"] {
        cols.push(format!("base_{n}"));
    }
    for n in ["qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz"] {
        cols.push(format!("base_{n}"));
    }
    for kind in ["q", "qd", "tau"] {
        for j in 0..N_JOINTS {
            cols.push(format!("{kind}_{}", joint_name(j)));
        }
    }
    for l in LEGS {
        cols.push(format!("contact_{l}"));
    }
    cols.extend(io.diagnostic_names.iter().cloned());
    writeln!(w, "{}", cols.join(","))?;
    Ok(())
}

pub(crate) fn write_row(w: &mut impl Write, s: &PlantState, tau: &[f64; N_JOINTS], diag: &[f64]) -> Result<()> {
    write!(w, "{:.4}", s.time)?;
    for x in state_vector(s).iter().chain(tau) {
        write!(w, ",{x:.6}")?;
    }
    for c in &s.contact {
        write!(w, ",{}", *c as u8)?;
    }
    for x in diag {
        write!(w, ",{x:.6}")?;
    }
    writeln!(w)?;
    Ok(())
}
