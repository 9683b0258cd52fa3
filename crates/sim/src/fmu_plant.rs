//! The closed loop against the plant FMU (`hyq_plant.fmu`) instead of the built-in plant:
//! two FMUs, connected by name, stepped in the built-in loop's order (map every map
//! period, state -> controller doStep -> torques -> plant doStep), so a trial gives the
//! same result through either plant.

use crate::closed_loop::{begin, initialized, state_names, torque_names, write_row, Diagnostics, Io, LoopConfig, Sample, Trace};
use crate::landing::SwingAudit;
use crate::perception::{map_names, MAP_PERIOD_STEPS};
use crate::plant::PlantState;
use anyhow::{Context, Result};
use fmi2_import::{Fmu, Instance, ScalarType};
use hyq_foothold::map::ElevationMap;
use hyq_robot::legs::{LEGS, N_JOINTS, N_LEGS};
use model_description::controller::{MAP_COLS, MAP_RESOLUTION, MAP_ROWS};
use std::io::Write;

/// The plant FMU's variables the loop reads and writes, found by name.
struct PlantIo {
    state: Vec<u32>,
    contact: Vec<u32>,
    map: Vec<u32>,
    torque: Vec<u32>,
    push: Vec<u32>,
    trunk_height: u32,
    feet: Vec<u32>,
}

impl PlantIo {
    fn find(plant: &Fmu) -> Result<Self> {
        let d = &plant.description;
        let (state, contact) = state_names();
        let feet: Vec<String> = LEGS.iter().flat_map(|l| ["x", "y", "z"].map(|a| format!("foot.{l}.{a}"))).collect();
        Ok(Self {
            state: d.vrs(&state, ScalarType::Real)?,
            contact: d.vrs(&contact, ScalarType::Boolean)?,
            map: d.vrs(&map_names(), ScalarType::Real)?,
            torque: d.vrs(&torque_names(), ScalarType::Real)?,
            push: d.vrs(&["push.force.x", "push.force.y", "push.force.z"], ScalarType::Real)?,
            trunk_height: d.vr("trial.trunk_height", ScalarType::Real)?,
            feet: d.vrs(&feet, ScalarType::Real)?,
        })
    }
}

/// The plant FMU's state outputs as a [`PlantState`] at `time`.
fn read_state(plant: &Instance, io: &PlantIo, time: f64, values: &mut [f64]) -> Result<PlantState> {
    plant.get_real(&io.state, values)?;
    let mut s = PlantState { time, ..Default::default() };
    s.position.copy_from_slice(&values[0..3]);
    s.orientation.copy_from_slice(&values[3..7]);
    s.velocity.copy_from_slice(&values[7..10]);
    s.angular_velocity.copy_from_slice(&values[10..13]);
    s.q.copy_from_slice(&values[13..13 + N_JOINTS]);
    s.qd.copy_from_slice(&values[13 + N_JOINTS..13 + 2 * N_JOINTS]);
    plant.get_boolean(&io.contact, &mut s.contact)?;
    Ok(s)
}

fn sample(plant: &Instance, io: &PlantIo, s: &PlantState) -> Result<Sample> {
    let mut height = [0.0];
    plant.get_real(&[io.trunk_height], &mut height)?;
    let mut f = [0.0; 3 * N_LEGS];
    plant.get_real(&io.feet, &mut f)?;
    Ok(Sample::new(s, height[0], std::array::from_fn(|l| [f[3 * l], f[3 * l + 1], f[3 * l + 2]])))
}

/// Set up both instances (the plant's `scene`, a shipped name or an MJCF file, and its
/// other parameters by name; the controller's safety margin for the map the plant's
/// `perception.mode` makes, as [`crate::perception::PerceptionMode::safety_margin`] gives it),
/// run the loop and return the trace. An FMU error ends the run with `failure` set; it is not an Err. The camera's
/// map audit needs the exact terrain, which the plant FMU keeps to itself: it is None.
pub fn run(fmu: &Fmu, inst: &mut Instance, plant_fmu: &Fmu, plant: &mut Instance, scene: &str, plant_parameters: &[(String, f64)], safety_margin: Option<f64>, cfg: &mut LoopConfig) -> Result<Trace> {
    let io = Io::find(fmu)?;
    let pio = PlantIo::find(plant_fmu)?;
    let dt = plant_fmu.description.default_step.context("the plant FMU declares no step size")?;
    plant.setup_experiment(0.0, Some(cfg.stop_time(dt)))?;
    plant.enter_initialization_mode()?;
    plant.set_string(&[plant_fmu.description.vr("scene", ScalarType::String)?], &[scene])?;
    for (name, value) in plant_parameters {
        plant.set_parameter(name, *value)?;
    }
    plant.exit_initialization_mode()?;
    let mut csv = begin(inst, &io, cfg, dt, safety_margin)?;
    let mut values = vec![0.0; pio.state.len()];
    let mut s = read_state(plant, &pio, 0.0, &mut values)?;
    let mut trace = initialized(inst, &io, cfg, &values, &s.contact, dt)?;
    let mut swings = SwingAudit::of_instance(fmu, inst, &io.diagnostic_names)?;
    let mut stance = [true; N_LEGS];
    let mut feet = sample(plant, &pio, &s)?.feet;
    let map_vrs = fmu.description.vrs(&map_names(), ScalarType::Real)?;
    let mut tau = [0.0; N_JOINTS];
    let mut diag = vec![0.0; io.diagnostics.len()];
    let mut map = vec![0.0; pio.map.len()];
    let mut time = 0.0;
    let wall = std::time::Instant::now();
    for k in 0..cfg.steps(dt) {
        let t = k as f64 * dt;
        let stepped = (|| -> Result<()> {
            if let Some(p) = cfg.push {
                let on = t >= p.start && t < p.start + p.duration;
                plant.set_real(&pio.push, &if on { p.force } else { [0.0; 3] })?;
            }
            if cfg.stop_at.is_some_and(|ts| (t - ts).abs() < dt / 2.0) {
                inst.set_real(&io.command, &[0.0; 3])?;
                inst.set_boolean(&[io.trot], &[false])?;
            }
            if k % MAP_PERIOD_STEPS == 0 {
                plant.get_real(&pio.map, &mut map)?;
                inst.set_real(&map_vrs, &map)?;
            }
            inst.set_real(&io.state, &values)?;
            inst.set_boolean(&io.contact, &s.contact)?;
            inst.do_step(t, dt)?;
            inst.get_real(&io.torque, &mut tau)?;
            inst.get_real(&io.diagnostics, &mut diag)?;
            inst.get_boolean(swings.stance_vrs(), &mut stance)?;
            Ok(())
        })();
        if let Err(e) = stepped {
            trace.failure = Some(e.to_string());
            break;
        }
        swings.observe(t, &stance, &feet, &diag);
        if let Some(obs) = cfg.observer.as_mut() {
            let m = ElevationMap::new([map[0], map[1]], map[2], MAP_RESOLUTION, MAP_ROWS, MAP_COLS, &map[3..])
                .expect("the map's size matches its grid by construction");
            obs(&s, &Diagnostics { names: &io.diagnostic_names, values: &diag, map: m, camera: None });
        }
        if let Some(w) = csv.as_mut() {
            write_row(w, &s, &tau, &diag)?;
        }
        let advanced = plant.set_real(&pio.torque, &tau).and_then(|_| plant.do_step(t, dt));
        if let Err(e) = advanced {
            trace.failure = Some(e.to_string());
            break;
        }
        // MuJoCo's clock, summed step by step as MuJoCo sums it, so both plants' samples
        // fall on the same side of the settling time.
        time += dt;
        s = read_state(plant, &pio, time, &mut values)?;
        let now = sample(plant, &pio, &s)?;
        feet = now.feet;
        trace.samples.push(now);
    }
    trace.wall_seconds = wall.elapsed().as_secs_f64();
    trace.swings = swings.records;
    if let Some(mut w) = csv {
        w.flush()?;
    }
    Ok(trace)
}

