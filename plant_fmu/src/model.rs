//! The plant as an FMI model: torques and push in, MuJoCo steps, the controller's inputs
//! and the trial's diagnostics out. The simulation is `hyq_sim`'s (the same plant and
//! perception the harness runs), in the order the harness's closed loop uses: per
//! physics step the torques are applied and MuJoCo steps, the perception follows the new
//! state, and every map period the map window is refreshed.

use fmi2_export::{Io, Model, Stepped, Variables};
use hyq_robot::legs::N_LEGS;
use hyq_sim::closed_loop::{state_vector, Sample};
use hyq_sim::perception::{exact_scan, CameraSetup, Perception, PerceptionMode, TerrainScan, MAP_PERIOD_STEPS};
use hyq_sim::plant::{Plant, PlantState};
use model_description::packed;
use model_description::plant::{boolean, integer, real, string, MAP_VALUES, PHYSICS_STEP, ROBOT_RESOURCE, SCENES, SCENES_RESOURCE, STATE_VALUES};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

/// A loaded scene at its keyframe and its exact terrain, shared by every copy of a model
/// (loading parses the MJCF and scans the terrain: too slow to repeat for each copy the
/// FMI layer makes).
type Loaded = (Plant, Arc<TerrainScan>);

#[derive(Clone)]
pub struct PlantModel {
    resources: PathBuf,
    /// Loaded scenes by file.
    scenes: Arc<Mutex<Vec<(PathBuf, Loaded)>>>,
    /// Built at the end of initialisation, from the parameters then set.
    trial: Option<Box<Trial>>,
}

/// What the parameters chose: everything a trial is rebuilt from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Setup {
    /// The `scene` parameter as set: a shipped scene's name or an MJCF file.
    scene: String,
    offset: [f64; 3],
    perception: i32,
    noise: f64,
    drift: f64,
    seed: u64,
}

#[derive(Clone)]
struct Trial {
    setup: Setup,
    plant: Plant,
    perception: Perception,
    progress: Progress,
    /// The trunk's start (x, y) and the far end of the obstacles, for the diagnostics.
    start: [f64; 2],
    obstacle_end: Option<f64>,
    /// The map window was refreshed since the outputs were last written.
    map_changed: bool,
    codec: packed::Codec,
}

/// The dynamic state beyond MuJoCo's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Progress {
    /// Physics steps taken.
    steps: u64,
    fall_time: Option<f64>,
    passed: bool,
}

/// The serialized model state.
#[derive(Serialize, Deserialize)]
struct Saved {
    setup: Setup,
    progress: Progress,
    physics: Vec<f64>,
    /// Where the map window was placed (origin, yaw): it moves only every cell or so.
    window: Option<([f64; 2], f64)>,
}

fn read_setup(io: &Io) -> Result<Setup, String> {
    let scene = io.string[string::SCENE as usize].clone();
    let perception = io.integer[integer::PERCEPTION_MODE as usize];
    if !(0..=1).contains(&perception) {
        return Err(format!("perception.mode {perception} is not 0 (exact) or 1 (camera)"));
    }
    let r = |vr: u32| io.real[vr as usize];
    let (noise, drift) = (r(real::PERCEPTION_NOISE), r(real::PERCEPTION_DRIFT));
    if noise < 0.0 || drift < 0.0 {
        return Err(format!("perception.noise and perception.drift must not be negative (got {noise}, {drift})"));
    }
    let seed = io.integer[integer::PERCEPTION_SEED as usize];
    Ok(Setup {
        scene,
        offset: std::array::from_fn(|i| r(real::START_OFFSET + i as u32)),
        perception,
        noise,
        drift,
        // The seed's 32 bits as they are: -1 is another seed, not an error.
        seed: seed as u32 as u64,
    })
}

/// The MJCF file a `scene` value that is not a shipped scene's name names: a path, or a
/// file: URI.
fn named_scene_file(scene: &str) -> Result<PathBuf, String> {
    let path = if scene.starts_with("file:") { fmi2_export::uri::resource_dir(scene)? } else { PathBuf::from(scene) };
    if scene.is_empty() || !path.is_file() {
        return Err(format!("scene '{scene}' is neither a shipped scene ({}) nor an MJCF file", SCENES.join(", ")));
    }
    Ok(path)
}

impl PlantModel {
    /// The file of the `scene` parameter: a shipped scene (resources/scenes/NAME.xml), or
    /// the MJCF file it names.
    fn scene_file(&self, scene: &str) -> Result<PathBuf, String> {
        if SCENES.contains(&scene) {
            return Ok(self.resources.join(SCENES_RESOURCE).join(format!("{scene}.xml")));
        }
        named_scene_file(scene)
    }

    /// The scene at its keyframe and its terrain, loaded once per instance family.
    fn loaded(&self, scene: &str) -> Result<Loaded, String> {
        let file = self.scene_file(scene)?;
        let mut scenes = self.scenes.lock().map_err(|_| "a thread loading a scene panicked".to_string())?;
        if let Some((_, (plant, scan))) = scenes.iter().find(|(f, _)| *f == file) {
            return Ok((plant.clone(), scan.clone()));
        }
        let plant = Plant::load(&file).map_err(|e| format!("scene '{scene}' ({}): {e:#}", file.display()))?;
        let scan = Arc::new(exact_scan(&plant));
        scenes.push((file, (plant.clone(), scan.clone())));
        Ok((plant, scan))
    }

    fn build(&self, setup: Setup) -> Result<Trial, String> {
        let (mut plant, scan) = self.loaded(&setup.scene)?;
        if (plant.timestep() - PHYSICS_STEP).abs() > 1e-12 {
            return Err(format!("the scene {} steps MuJoCo at {} s; the plant steps it at {PHYSICS_STEP} s (its robot's <option timestep>)", setup.scene, plant.timestep()));
        }
        if setup.offset != [0.0; 3] {
            plant.perturb_start(setup.offset[0], setup.offset[1], setup.offset[2]);
        }
        let mode = match setup.perception {
            0 => PerceptionMode::Exact,
            _ => PerceptionMode::Camera(CameraSetup::nominal(setup.noise, setup.drift, setup.seed)),
        };
        let perception = Perception::standalone(scan, &mode).map_err(|e| format!("{e:#}"))?;
        let s = plant.state();
        let obstacle_end = plant.obstacle_end_x();
        Ok(Trial {
            setup,
            plant,
            perception,
            progress: Progress::default(),
            start: [s.position[0], s.position[1]],
            obstacle_end,
            map_changed: false,
            codec: packed::Codec::default(),
        })
    }
}

impl Trial {
    /// The perception's work for the state `s` of physics step `steps`, as the harness's
    /// loop does it before the controller's step.
    fn perceive(&mut self, s: &PlantState) -> Result<(), String> {
        self.perception.sense(&mut self.plant, s).map_err(|e| format!("{e:#}"))?;
        if self.progress.steps % MAP_PERIOD_STEPS as u64 == 0 {
            self.map_changed |= self.perception.refresh(s);
        }
        Ok(())
    }

    /// Write every output for the plant's current state `s`.
    fn write(&mut self, io: &mut Io, s: &PlantState) {
        io.real[real::STATE as usize..real::STATE as usize + STATE_VALUES].copy_from_slice(&state_vector(s));
        if std::mem::take(&mut self.map_changed) {
            let values = self.perception.values();
            io.real[real::MAP as usize..real::MAP as usize + MAP_VALUES].copy_from_slice(values);
            // The String keeps its capacity from the first encoding on.
            self.codec.encode(values, &mut io.string[string::MAP_PACKED as usize]);
        }
        io.boolean[boolean::CONTACT as usize..boolean::CONTACT as usize + N_LEGS].copy_from_slice(&s.contact);
        let sample = Sample::of(&self.plant, s);
        io.real[real::DISTANCE as usize] = (s.position[0] - self.start[0]).hypot(s.position[1] - self.start[1]);
        io.real[real::TRUNK_HEIGHT as usize] = sample.trunk_height;
        io.real[real::FALL_TIME as usize] = self.progress.fall_time.unwrap_or(f64::NAN);
        for (l, foot) in sample.feet.iter().enumerate() {
            io.real[real::FEET as usize + 3 * l..real::FEET as usize + 3 * l + 3].copy_from_slice(foot);
        }
        io.boolean[boolean::FELL as usize] = self.progress.fall_time.is_some();
        io.boolean[boolean::CROSSED as usize] = self.progress.passed && self.progress.fall_time.is_none();
    }

    /// One physics step with the torques and push of `io`, ending at FMU time `time` (the
    /// experiment's start time plus the physics' own clock).
    fn step(&mut self, io: &Io, time: f64) -> Result<PlantState, String> {
        let tau = std::array::from_fn(|j| io.real[real::TORQUE as usize + j]);
        self.plant.set_torques(&tau);
        self.plant.set_push(std::array::from_fn(|i| io.real[real::PUSH as usize + i]));
        self.plant.step().map_err(|e| format!("{e:#}"))?;
        self.progress.steps += 1;
        let s = self.plant.state();
        // The trial's verdicts, judged on every physics step as the harness judges its samples.
        let sample = Sample::of(&self.plant, &s);
        if self.progress.fall_time.is_none() && sample.fallen() {
            self.progress.fall_time = Some(time);
        }
        if self.obstacle_end.is_some_and(|end| s.position[0] > end) {
            self.progress.passed = true;
        }
        self.perceive(&s)?;
        Ok(s)
    }
}

/// The physics steps in a communication step of `h` s: a whole number of them, to a
/// billionth (so the FMU's clock and MuJoCo's stay together), or the step is refused.
fn physics_steps(h: f64) -> Result<u64, String> {
    let n = h / PHYSICS_STEP;
    if (n - n.round()).abs() > 1e-9 * n.max(1.0) || n.round() < 1.0 {
        return Err(format!("a communication step of {h} s is not a whole number of the plant's {PHYSICS_STEP} s physics steps"));
    }
    Ok(n.round() as u64)
}

impl Model for PlantModel {
    fn variables() -> &'static Variables {
        static TABLE: OnceLock<Variables> = OnceLock::new();
        TABLE.get_or_init(|| Variables::new(&model_description::plant::description()))
    }

    fn instantiate(resources: &Path) -> Result<Self, String> {
        let robot = resources.join(ROBOT_RESOURCE);
        if !robot.is_file() {
            return Err(format!("the robot {} is missing from the FMU's resources", robot.display()));
        }
        let model = Self { resources: resources.to_path_buf(), scenes: Arc::new(Mutex::new(Vec::new())), trial: None };
        // Every shipped scene must be there; the default one is loaded now, so a broken
        // resource is refused at instantiation rather than at the end of initialisation.
        for scene in SCENES {
            let file = model.resources.join(SCENES_RESOURCE).join(format!("{scene}.xml"));
            if !file.is_file() {
                return Err(format!("the scene {} is missing from the FMU's resources", file.display()));
            }
        }
        let default = Self::variables().start_io();
        model.loaded(&read_setup(&default)?.scene)?;
        Ok(model)
    }

    /// A scene that names nothing is refused when it is set (one that does not parse, at
    /// the end of initialisation, when it is loaded).
    fn check_string(vr: u32, text: &str) -> Result<(), String> {
        match vr {
            string::SCENE if !SCENES.contains(&text) => named_scene_file(text).map(|_| ()),
            _ => Ok(()),
        }
    }

    fn initialize(&mut self, io: &mut Io) -> Result<(), String> {
        let mut trial = Box::new(self.build(read_setup(io)?)?);
        let s = trial.plant.state();
        trial.perceive(&s)?;
        trial.write(io, &s);
        self.trial = Some(trial);
        Ok(())
    }

    fn check_step(&self, h: f64) -> Result<(), String> {
        physics_steps(h).map(|_| ())
    }

    fn do_step(&mut self, io: &mut Io, t: f64, h: f64) -> Result<Stepped, String> {
        let Some(trial) = self.trial.as_mut() else {
            return Err("the plant was not initialised".into());
        };
        let n = physics_steps(h)?;
        let mut s = trial.plant.state();
        for k in 1..=n {
            s = trial.step(io, t + k as f64 * PHYSICS_STEP)?;
        }
        trial.write(io, &s);
        Ok(Stepped::Done)
    }

    fn save(&self) -> Result<Vec<u8>, String> {
        let Some(trial) = self.trial.as_ref() else {
            return postcard::to_allocvec(&None::<Saved>).map_err(|e| e.to_string());
        };
        if trial.setup.perception != 0 {
            // The camera's map, estimator and noise streams have no serialized form yet
            // (fmi2GetFMUstate / fmi2SetFMUstate copy them and work).
            return Err("the camera's map (perception.mode 1) cannot be serialized; fmi2GetFMUstate and fmi2SetFMUstate can copy it".into());
        }
        let mut physics = Vec::new();
        trial.plant.physics_state(&mut physics);
        let window = trial.perception.placement().map(|(o, yaw)| ([o.x, o.y], yaw));
        postcard::to_allocvec(&Some(Saved { setup: trial.setup.clone(), progress: trial.progress, physics, window })).map_err(|e| e.to_string())
    }

    fn restore(&self, bytes: &[u8]) -> Result<Self, String> {
        let saved: Option<Saved> = postcard::from_bytes(bytes).map_err(|e| format!("plant state does not decode: {e}"))?;
        let Some(saved) = saved else {
            return Ok(Self { trial: None, ..self.clone() });
        };
        if saved.setup.perception != 0 {
            return Err("the plant state names the camera (perception.mode 1), which has no serialized form".into());
        }
        let mut trial = self.build(saved.setup)?;
        trial.plant.set_physics_state(&saved.physics).map_err(|e| format!("{e:#}"))?;
        trial.progress = saved.progress;
        if let Some((origin, yaw)) = saved.window {
            trial.perception.place(origin.into(), yaw);
        }
        Ok(Self { trial: Some(Box::new(trial)), ..self.clone() })
    }
}
