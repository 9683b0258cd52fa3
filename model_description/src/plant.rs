//! `hyq_plant.fmu`, the plant: MuJoCo HyQ in a scene, with the terrain and the
//! perception that makes the controller's map. Its outputs are the controller's inputs
//! (taken from [`crate::controller::variables`], so the names cannot drift apart) other
//! than the velocity command; its inputs are the controller's torques and a push. A
//! master connects them one to one by name.

use crate::controller::{self, Table, UNITS, XYZ};
use fmi2::{Causality, ModelDescription, VarType, Variability, Variable};
use hyq_robot::legs::{joint_name, LEGS, N_JOINTS, N_LEGS};

pub const MODEL_IDENTIFIER: &str = "hyq_plant";
pub const MODEL_NAME: &str = "hyq_plant";
/// MuJoCo's physics step in the shipped robot model, s: doStep takes whole multiples.
pub const PHYSICS_STEP: f64 = 0.001;
/// The robot's MJCF inside resources/; the scenes include it as `../hyq.xml`.
pub const ROBOT_RESOURCE: &str = "hyq.xml";
/// The folder of the shipped scenes inside resources/.
pub const SCENES_RESOURCE: &str = "scenes";
/// The shipped scenes, by the `scene` parameter's value (resources/scenes/NAME.xml).
pub const SCENES: [&str; 3] = ["flat", "step", "gap"];
/// The `scene` parameter's start value.
pub const DEFAULT_SCENE: &str = "gap";

/// Value references of Real variables.
pub mod real {
    use super::{MAP_VALUES, N_JOINTS, N_LEGS, STATE_VALUES};
    // Outputs: the controller's plant-state inputs, in the controller's order.
    /// base.position, base.orientation, base.velocity, base.angular_velocity,
    /// joint.*.position, joint.*.velocity: the order of the controller's inputs.
    pub const STATE: u32 = 0;
    /// map.origin.{x,y}, map.yaw, map.height[r,c]: the controller's map inputs.
    pub const MAP: u32 = STATE + STATE_VALUES as u32;
    // Inputs.
    /// joint.<leg>_<joint>.torque, N.m (the controller's outputs).
    pub const TORQUE: u32 = MAP + MAP_VALUES as u32;
    /// push.force.{x,y,z}: a force on the trunk's centre of mass, world frame, N.
    pub const PUSH: u32 = TORQUE + N_JOINTS as u32;
    // Parameters.
    /// start.offset.{x,y} (m), start.offset.yaw (rad): the start pose's perturbation.
    pub const START_OFFSET: u32 = PUSH + 3;
    /// perception.noise, perception.drift: multiples of the camera's nominal models.
    pub const PERCEPTION_NOISE: u32 = START_OFFSET + 3;
    pub const PERCEPTION_DRIFT: u32 = PERCEPTION_NOISE + 1;
    // Diagnostic outputs.
    /// trial.distance: horizontal distance of the trunk from its start, m.
    pub const DISTANCE: u32 = PERCEPTION_DRIFT + 1;
    /// trial.trunk_height: trunk above the terrain right below it, m.
    pub const TRUNK_HEIGHT: u32 = DISTANCE + 1;
    /// trial.fall_time: when the trunk first fell, s (NaN while it has not).
    pub const FALL_TIME: u32 = TRUNK_HEIGHT + 1;
    /// foot.<leg>.{x,y,z}: foot centres, world frame, m.
    pub const FEET: u32 = FALL_TIME + 1;
    pub const COUNT: u32 = FEET + 3 * N_LEGS as u32;
}

/// Value references of Integer variables.
pub mod integer {
    /// perception.mode: 0 the exact terrain, 1 the depth camera and the robot's own map.
    pub const PERCEPTION_MODE: u32 = 0;
    /// perception.seed: seed of the camera's noise and the pose drift.
    pub const PERCEPTION_SEED: u32 = 1;
    pub const COUNT: u32 = 2;
}

/// Value references of String variables.
pub mod string {
    /// scene: a shipped scene's name ([`super::SCENES`]) or the path of an MJCF scene file.
    pub const SCENE: u32 = 0;
    /// map.packed: the map outputs in one String ([`crate::packed`]), written with them.
    pub const MAP_PACKED: u32 = SCENE + 1;
    pub const COUNT: u32 = MAP_PACKED + 1;
}

/// Value references of Boolean variables.
pub mod boolean {
    use super::N_LEGS;
    /// contact.<leg>: the foot touches something (the controller's contact inputs).
    pub const CONTACT: u32 = 0;
    /// trial.fell: the trunk fell (below 0.3 m over the terrain, or tilted past 45 deg).
    pub const FELL: u32 = CONTACT + N_LEGS as u32;
    /// trial.crossed: the trunk passed the scene's last obstacle without a fall.
    pub const CROSSED: u32 = FELL + 1;
    pub const COUNT: u32 = CROSSED + 1;
}

/// Plant-state outputs: pose (7), twist (6), joint positions and velocities.
pub const STATE_VALUES: usize = 13 + 2 * N_JOINTS;
/// Map outputs: origin x, y, yaw, then the heights.
pub const MAP_VALUES: usize = 3 + controller::MAP_CELLS;

/// The controller's inputs the plant provides: every input but the command.
fn provided(v: &Variable) -> bool {
    v.causality == Causality::Input && !v.name.starts_with("command.")
}

/// The complete variable table, in value-reference order per type.
pub fn variables() -> Vec<Variable> {
    let mut t = Table { vars: Vec::new() };
    let from_controller = controller::variables();
    for v in from_controller.iter().filter(|v| v.var_type == VarType::Real && provided(v)) {
        let vr = t.next_vr(VarType::Real);
        t.real_output(vr, v.name.clone(), v.unit, v.description.clone());
    }
    assert_eq!(t.next_vr(VarType::Real), real::TORQUE, "the controller's plant inputs changed");
    for j in 0..N_JOINTS {
        t.real_input(real::TORQUE + j as u32, format!("joint.{}.torque", joint_name(j)), 0.0, Some("N.m"),
            format!("Torque applied at joint {} (the controller's output)", joint_name(j)));
    }
    for (i, a) in XYZ.iter().enumerate() {
        t.push(VarType::Real, real::PUSH + i as u32, format!("push.force.{a}"), Causality::Input, Variability::Continuous,
            Some(0.0), Some("N"), format!("Force on the trunk's centre of mass, {a}, world frame"));
    }
    for (i, (a, unit)) in [("x", "m"), ("y", "m"), ("yaw", "rad")].iter().enumerate() {
        t.real_parameter(real::START_OFFSET + i as u32, format!("start.offset.{a}"), 0.0, unit,
            format!("Offset of the start pose from the scene's keyframe, {a}"));
    }
    t.push(VarType::Real, real::PERCEPTION_NOISE, "perception.noise".into(), Causality::Parameter, Variability::Fixed, Some(1.0), None,
        "Camera noise, a multiple of the nominal sensor model (0: a perfect sensor); perception.mode 1".into());
    t.push(VarType::Real, real::PERCEPTION_DRIFT, "perception.drift".into(), Causality::Parameter, Variability::Fixed, Some(1.0), None,
        "Pose-estimate drift, a multiple of the nominal model (0: the exact pose); perception.mode 1".into());
    t.real_output(real::DISTANCE, "trial.distance".into(), Some("m"), "Horizontal distance of the trunk from its start".into());
    t.real_output(real::TRUNK_HEIGHT, "trial.trunk_height".into(), Some("m"), "Trunk (base origin) above the terrain right below it".into());
    t.real_output(real::FALL_TIME, "trial.fall_time".into(), Some("s"), "Time of the first fall (see trial.fell); NaN while HyQ has not fallen".into());
    for (l, leg) in LEGS.iter().enumerate() {
        for (i, a) in XYZ.iter().enumerate() {
            t.real_output(real::FEET + (3 * l + i) as u32, format!("foot.{leg}.{a}"), Some("m"), format!("Foot centre of {leg}, {a}, world frame"));
        }
    }
    assert_eq!(t.next_vr(VarType::Real), real::COUNT);
    t.push_text(string::SCENE, "scene", Causality::Parameter, Variability::Fixed, Some(DEFAULT_SCENE),
        &format!("The terrain: a shipped scene by name ({}, from resources/scenes/), or the path of an MJCF file \
            that includes HyQ (as resources/scenes/*.xml include ../hyq.xml; absolute, or relative to the working directory)", SCENES.join(", ")));
    t.push_text(string::MAP_PACKED, "map.packed", Causality::Output, Variability::Discrete, None, &crate::packed::description(true));
    t.push(VarType::Integer, integer::PERCEPTION_MODE, "perception.mode".into(), Causality::Parameter, Variability::Fixed, Some(0.0), None,
        "The map's source: 0 the exact terrain, 1 the depth camera on the trunk and the map HyQ builds from it (give the \
         controller correction.safety_margin = 0.06 with it: the map is off by the drift where the hind feet step)".into());
    t.push(VarType::Integer, integer::PERCEPTION_SEED, "perception.seed".into(), Causality::Parameter, Variability::Fixed, Some(0.0), None,
        "Seed of the camera's noise and the pose drift (perception.mode 1)".into());
    for v in from_controller.iter().filter(|v| v.var_type == VarType::Boolean && provided(v)) {
        let vr = t.next_vr(VarType::Boolean);
        t.push(VarType::Boolean, vr, v.name.clone(), Causality::Output, Variability::Discrete, None, None,
            format!("True while {}'s foot touches anything", &v.name["contact.".len()..]));
    }
    assert_eq!(t.next_vr(VarType::Boolean), boolean::FELL, "the controller's contact inputs changed");
    t.push(VarType::Boolean, boolean::FELL, "trial.fell".into(), Causality::Output, Variability::Discrete, None, None,
        "The trunk fell: below 0.3 m over the terrain or tilted past 45 deg (it stays true)".into());
    t.push(VarType::Boolean, boolean::CROSSED, "trial.crossed".into(), Causality::Output, Variability::Discrete, None, None,
        "The trunk passed the far end of the scene's last obstacle and has not fallen (false on flat ground)".into());
    assert_eq!(t.next_vr(VarType::Boolean), boolean::COUNT);
    t.vars
}

/// The plant FMU's modelDescription, as data.
pub fn description() -> ModelDescription {
    ModelDescription {
        model_name: MODEL_NAME,
        model_identifier: MODEL_IDENTIFIER,
        description: "MuJoCo HyQ in a terrain course, with the perception that makes the controller's elevation map",
        documentation: "Inputs: the 12 joint torques named as hyq_vfa's outputs, a push on the trunk. Outputs: everything hyq_vfa \
            takes but the velocity command, named as its inputs (connect them by name), and trial diagnostics. Frames: world z up; \
            joint order LF, RF, LH, RH, each HAA, HFE, KFE. The physics step is 1 ms; a communication step is a whole number \
            of physics steps. The map is refreshed every 20 ms.",
        step_size: PHYSICS_STEP,
        stop_time: 15.0,
        units: UNITS_WITH_FORCE,
        variables: variables(),
    }
}

/// The controller's units and the push force's.
const UNITS_WITH_FORCE: &[fmi2::Unit] = &{
    let mut u = [("N", [1, 1, -2, 0]); UNITS.len() + 1];
    let mut i = 0;
    while i < UNITS.len() {
        u[i] = UNITS[i];
        i += 1;
    }
    u
};

/// The GUID the FMU checks at fmi2Instantiate.
pub fn guid() -> String {
    fmi2::guid_of(&variables())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_dense_and_unique() {
        description().check().unwrap();
        let d = description();
        assert_eq!(d.of_type(VarType::Real).len() as u32, real::COUNT);
        assert_eq!(d.of_type(VarType::Integer).len() as u32, integer::COUNT);
        assert_eq!(d.of_type(VarType::Boolean).len() as u32, boolean::COUNT);
        assert_eq!(d.of_type(VarType::String).len() as u32, string::COUNT);
        assert_eq!(d.lookup(VarType::Real, real::TORQUE + 4).unwrap().name, "joint.RF_HFE.torque");
        assert_eq!(d.lookup(VarType::Real, real::MAP + 3).unwrap().name, "map.height[1,1]");
    }

    /// Every controller input but the command is a plant output of the same name and
    /// type, and every controller torque a plant input: a master connects them by name.
    #[test]
    fn the_plant_answers_every_controller_variable_by_name() {
        let plant = variables();
        let find = |name: &str, c: Causality| plant.iter().find(|p| p.name == name && p.causality == c);
        for v in controller::variables() {
            match v.causality {
                Causality::Input if !v.name.starts_with("command.") => {
                    let p = find(&v.name, Causality::Output).unwrap_or_else(|| panic!("no plant output {}", v.name));
                    assert_eq!((p.var_type, p.unit), (v.var_type, v.unit), "{}", v.name);
                }
                Causality::Output if v.name.ends_with(".torque") => {
                    let p = find(&v.name, Causality::Input).unwrap_or_else(|| panic!("no plant input {}", v.name));
                    assert_eq!((p.var_type, p.unit), (v.var_type, v.unit), "{}", v.name);
                }
                _ => {}
            }
        }
    }

    #[test]
    fn inputs_and_parameters_have_starts_outputs_do_not() {
        for v in variables() {
            assert_eq!(v.start.is_some() || v.start_text.is_some(), v.causality != Causality::Output, "{}", v.name);
        }
    }
}
