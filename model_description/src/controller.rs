//! `hyq_vfa.fmu`, the controller: its variables, value references and resources.
//!
//! The layout constants in [`real`], [`integer`] and [`boolean`] are the value
//! references; [`variables`] builds the full table (names, units, start values,
//! descriptions) from them, and [`description`] is what `fmi2::xml` writes as
//! modelDescription.xml. The FMU takes its value references and start values from here;
//! importers find variables by name in the XML.

use fmi2::{Causality, ModelDescription, Unit, VarType, Variability, Variable};
use hyq_robot::legs::{joint_name, stand_angle, JOINTS, LEGS, N_JOINTS, N_LEGS};

/// Model identifier: the shared library's name inside the .fmu.
pub const MODEL_IDENTIFIER: &str = "hyq_vfa";
pub const MODEL_NAME: &str = "hyq_vfa";
/// The torque (communication) period the FMU is designed for, in s.
pub const DEFAULT_STEP_SIZE: f64 = 0.001;
/// The URDF the kinematics are read from, inside the FMU's resources/.
pub const URDF_RESOURCE: &str = "hyq.urdf";
/// The CNN's weights, inside the FMU's resources/ (optional: without them mode 1 is refused).
pub const CNN_RESOURCE: &str = "cnn.safetensors";
/// correction.safety_margin's start value, m: 4 cm (2 cells), the heuristics' own margin
/// (`HeuristicParams::safety_margin`), which the CNN's weights and accuracy were measured
/// with, for an exact map and the feet's placement errors at a trot. A map with larger errors
/// asks for more: the camera's runs set 6 cm (`hyq_sim::perception::CAMERA_SAFETY_MARGIN`).
pub const SAFETY_MARGIN_START: f64 = 0.04;
/// correction.safety_margin's largest value, m: the CNN's min-pooling reaches 5 cells of
/// 2 cm (`hyq_foothold::cnn::MAX_MARGIN`, the padding of its planes; the FMU's tests check
/// the two agree).
pub const SAFETY_MARGIN_MAX: f64 = 0.10;

/// Value references of Real variables. Blocks are laid out one after another;
/// a block of n variables occupies `start .. start + n`.
pub mod real {
    use super::{N_JOINTS, N_LEGS};
    // Inputs: plant state.
    /// base.position.{x,y,z}, world frame, m.
    pub const BASE_POSITION: u32 = 0;
    /// base.orientation.{w,x,y,z}: unit quaternion, world from base.
    pub const BASE_ORIENTATION: u32 = BASE_POSITION + 3;
    /// base.velocity.{x,y,z}: linear velocity, world frame, m/s.
    pub const BASE_VELOCITY: u32 = BASE_ORIENTATION + 4;
    /// base.angular_velocity.{x,y,z}: body frame, rad/s.
    pub const BASE_ANGULAR_VELOCITY: u32 = BASE_VELOCITY + 3;
    /// joint.<leg>_<joint>.position, rad.
    pub const JOINT_POSITION: u32 = BASE_ANGULAR_VELOCITY + 3;
    /// joint.<leg>_<joint>.velocity, rad/s.
    pub const JOINT_VELOCITY: u32 = JOINT_POSITION + N_JOINTS as u32;
    /// command.velocity.{x,y} (m/s, horizontal frame) and command.yaw_rate (rad/s).
    pub const COMMAND: u32 = JOINT_VELOCITY + N_JOINTS as u32;
    /// map.origin.{x,y}: world position of the centre of map cell [1,1], m; map.yaw, rad.
    pub const MAP_ORIGIN: u32 = COMMAND + 3;
    pub const MAP_YAW: u32 = MAP_ORIGIN + 2;
    /// map.height[r,c]: terrain height (world z) of map cell r, c (1-based), m; NaN unknown.
    pub const MAP_HEIGHT: u32 = MAP_YAW + 1;
    // Parameters.
    /// trunk_height: base height above the ground under the stance feet, m.
    pub const TRUNK_HEIGHT: u32 = MAP_HEIGHT + super::MAP_CELLS as u32;
    /// gains.kp.{HAA,HFE,KFE}, N.m/rad.
    pub const KP: u32 = TRUNK_HEIGHT + 1;
    /// gains.kd.{HAA,HFE,KFE}, N.m.s/rad.
    pub const KD: u32 = KP + 3;
    /// torque_limit: clip on every joint torque, N.m (never above the URDF's effort).
    pub const TORQUE_LIMIT: u32 = KD + 3;
    /// gait.period (s), gait.duty_factor (1), gait.step_height (m), gait.coupling (1/s).
    pub const GAIT: u32 = TORQUE_LIMIT + 1;
    /// swing.kp (N/m), swing.kd (N.s/m): Cartesian PD of swing feet.
    pub const SWING_GAINS: u32 = GAIT + 4;
    /// foothold.velocity_gain (s): k in p = p_nominal + v t_remaining + v T_stance / 2 + k (v - v_cmd).
    pub const FOOTHOLD_GAIN: u32 = SWING_GAINS + 2;
    /// correction.safety_margin: radius around a foothold that must pass every criterion, m.
    pub const SAFETY_MARGIN: u32 = FOOTHOLD_GAIN + 1;
    // Outputs.
    /// joint.<leg>_<joint>.torque, N.m.
    pub const JOINT_TORQUE: u32 = SAFETY_MARGIN + 1;
    /// estimate.trunk_height: the controller's own estimate, m.
    pub const TRUNK_HEIGHT_ESTIMATE: u32 = JOINT_TORQUE + N_JOINTS as u32;
    /// leg.<leg>.foot.{x,y,z}: measured foot centre in the horizontal frame, m.
    pub const FOOT_POSITION: u32 = TRUNK_HEIGHT_ESTIMATE + 1;
    /// leg.<leg>.phase: CPG phase in cycles (0 touchdown, duty factor lift-off).
    pub const LEG_PHASE: u32 = FOOT_POSITION + 3 * N_LEGS as u32;
    /// leg.<leg>.foothold.nominal.{x,y,z}: predicted foothold (foot centre), world frame, m.
    pub const FOOTHOLD_NOMINAL: u32 = LEG_PHASE + N_LEGS as u32;
    /// leg.<leg>.foothold.corrected.{x,y,z}: the foothold the swing aims at, world frame, m.
    pub const FOOTHOLD_CORRECTED: u32 = FOOTHOLD_NOMINAL + 3 * N_LEGS as u32;
    /// leg.<leg>.correction.{x,y}: corrected minus nominal foothold, horizontal frame, m.
    pub const CORRECTION: u32 = FOOTHOLD_CORRECTED + 3 * N_LEGS as u32;
    /// correction.evaluation_time: time spent evaluating templates in the last doStep, s.
    pub const EVALUATION_TIME: u32 = CORRECTION + 2 * N_LEGS as u32;
    /// leg.<leg>.correction.switches: target switches in the current swing (a count).
    pub const SWITCHES: u32 = EVALUATION_TIME + 1;
    pub const COUNT: u32 = SWITCHES + N_LEGS as u32;
}

/// Value references of Integer variables.
pub mod integer {
    /// correction.mode: 0 off (nominal footholds), 1 CNN, 2 heuristics (reference, slow).
    pub const CORRECTION_MODE: u32 = 0;
    pub const COUNT: u32 = CORRECTION_MODE + 1;
}

/// Value references of String variables.
pub mod string {
    /// map.packed: the map inputs in one String ([`crate::packed`]); empty: the Reals carry them.
    pub const MAP_PACKED: u32 = 0;
    pub const COUNT: u32 = MAP_PACKED + 1;
}

/// The elevation-map input's grid (`crate::map`).
pub use crate::map::{MAP_CELLS, MAP_COLS, MAP_RESOLUTION, MAP_ROWS};

/// Value references of Boolean variables.
pub mod boolean {
    use super::N_LEGS;
    /// contact.<leg>: optional foot-contact input (true while the foot touches).
    pub const CONTACT: u32 = 0;
    /// command.trot: true to trot, false to stand (legs in swing land first).
    pub const TROT: u32 = CONTACT + N_LEGS as u32;
    /// leg.<leg>.stance: the controller treats the leg as a stance leg.
    pub const STANCE: u32 = TROT + 1;
    /// leg.<leg>.safe: the last template of this leg had a safe cell.
    pub const SAFE: u32 = STANCE + N_LEGS as u32;
    pub const COUNT: u32 = SAFE + N_LEGS as u32;
}

/// Units used by the variables, with their SI base-unit exponents (kg, m, s, rad).
pub const UNITS: &[Unit] = &[
    ("m", [0, 1, 0, 0]),
    ("m/s", [0, 1, -1, 0]),
    ("1/s", [0, 0, -1, 0]),
    ("N/m", [1, 0, -2, 0]),
    ("N.s/m", [1, 0, -1, 0]),
    ("rad", [0, 0, 0, 1]),
    ("rad/s", [0, 0, -1, 1]),
    ("s", [0, 0, 1, 0]),
    ("N.m", [1, 2, -2, 0]),
    ("N.m/rad", [1, 2, -2, -1]),
    ("N.m.s/rad", [1, 2, -1, -1]),
];

pub(crate) struct Table {
    pub(crate) vars: Vec<Variable>,
}

impl Table {
    /// The value reference the next variable of type `t` gets.
    pub(crate) fn next_vr(&self, t: VarType) -> u32 {
        self.vars.iter().filter(|v| v.var_type == t).count() as u32
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn push(
        &mut self,
        var_type: VarType,
        vr: u32,
        name: String,
        causality: Causality,
        variability: Variability,
        start: Option<f64>,
        unit: Option<&'static str>,
        description: String,
    ) {
        let next = self.next_vr(var_type);
        assert_eq!(vr, next, "layout constant out of order at {name}");
        self.vars.push(Variable { name, var_type, vr, causality, variability, start, start_text: None, unit, description, accepts_nan: false });
    }

    /// A String variable; `start` for inputs and parameters (outputs have none).
    pub(crate) fn push_text(&mut self, vr: u32, name: &str, causality: Causality, variability: Variability, start: Option<&str>, description: &str) {
        self.push(VarType::String, vr, name.into(), causality, variability, None, None, description.into());
        if let Some(v) = self.vars.last_mut() {
            v.start_text = start.map(Into::into);
        }
    }

    pub(crate) fn real_input(&mut self, vr: u32, name: String, start: f64, unit: Option<&'static str>, desc: String) {
        self.push(VarType::Real, vr, name, Causality::Input, Variability::Continuous, Some(start), unit, desc);
    }

    pub(crate) fn real_parameter(&mut self, vr: u32, name: String, start: f64, unit: &'static str, desc: String) {
        self.push(VarType::Real, vr, name, Causality::Parameter, Variability::Fixed, Some(start), Some(unit), desc);
    }

    /// A parameter a master may change between steps.
    fn real_tunable(&mut self, vr: u32, name: &str, start: f64, unit: Option<&'static str>, desc: &str) {
        self.push(VarType::Real, vr, name.into(), Causality::Parameter, Variability::Tunable, Some(start), unit, desc.into());
    }

    pub(crate) fn real_output(&mut self, vr: u32, name: String, unit: Option<&'static str>, desc: String) {
        self.push(VarType::Real, vr, name, Causality::Output, Variability::Continuous, None, unit, desc);
    }
}

pub(crate) const XYZ: [&str; 3] = ["x", "y", "z"];

/// The complete variable table, in value-reference order per type.
pub fn variables() -> Vec<Variable> {
    use real::*;
    let mut t = Table { vars: Vec::new() };
    for (i, a) in XYZ.iter().enumerate() {
        t.real_input(BASE_POSITION + i as u32, format!("base.position.{a}"), if i == 2 { 0.6 } else { 0.0 },
            Some("m"), format!("Trunk (base frame origin) position {a}, world frame"));
    }
    for (i, a) in ["w", "x", "y", "z"].iter().enumerate() {
        t.real_input(BASE_ORIENTATION + i as u32, format!("base.orientation.{a}"), if i == 0 { 1.0 } else { 0.0 },
            None, format!("Trunk orientation quaternion component {a} (world from base)"));
    }
    for (i, a) in XYZ.iter().enumerate() {
        t.real_input(BASE_VELOCITY + i as u32, format!("base.velocity.{a}"), 0.0, Some("m/s"),
            format!("Trunk linear velocity {a}, world frame"));
    }
    for (i, a) in XYZ.iter().enumerate() {
        t.real_input(BASE_ANGULAR_VELOCITY + i as u32, format!("base.angular_velocity.{a}"), 0.0, Some("rad/s"),
            format!("Trunk angular velocity {a}, base frame"));
    }
    for j in 0..N_JOINTS {
        t.real_input(JOINT_POSITION + j as u32, format!("joint.{}.position", joint_name(j)), stand_angle(j),
            Some("rad"), format!("Measured angle of joint {}", joint_name(j)));
    }
    for j in 0..N_JOINTS {
        t.real_input(JOINT_VELOCITY + j as u32, format!("joint.{}.velocity", joint_name(j)), 0.0,
            Some("rad/s"), format!("Measured velocity of joint {}", joint_name(j)));
    }
    t.real_input(COMMAND, "command.velocity.x".into(), 0.0, Some("m/s"),
        "Commanded forward velocity, horizontal frame".into());
    t.real_input(COMMAND + 1, "command.velocity.y".into(), 0.0, Some("m/s"),
        "Commanded lateral velocity, horizontal frame".into());
    t.real_input(COMMAND + 2, "command.yaw_rate".into(), 0.0, Some("rad/s"), "Commanded yaw rate".into());
    t.real_input(MAP_ORIGIN, "map.origin.x".into(), 0.0, Some("m"), "World x of the centre of map cell [1,1]".into());
    t.real_input(MAP_ORIGIN + 1, "map.origin.y".into(), 0.0, Some("m"), "World y of the centre of map cell [1,1]".into());
    t.real_input(MAP_YAW, "map.yaw".into(), 0.0, Some("rad"),
        "Rotation of the map's axes about world z (rows run along the map's x axis)".into());
    for r in 0..MAP_ROWS {
        for c in 0..MAP_COLS {
            t.real_input(MAP_HEIGHT + (r * MAP_COLS + c) as u32, format!("map.height[{},{}]", r + 1, c + 1), f64::NAN,
                Some("m"), format!("Terrain height (world z) of map cell row {} column {} (2 cm cells); NaN if never observed", r + 1, c + 1));
            t.vars.last_mut().expect("just pushed").accepts_nan = true;
        }
    }
    t.push_text(string::MAP_PACKED, "map.packed", Causality::Input, Variability::Discrete, Some(""), &crate::packed::description(false));
    t.real_parameter(TRUNK_HEIGHT, "trunk_height".into(), 0.59, "m",
        "Target height of the base frame origin above the ground under the stance feet \
         (the nominal pose puts the foot centres 0.574 m below the base; feet have r = 0.02175 m)".into());
    // HyQ's published simulation gains (FACTS.md).
    for (k, kp) in [300.0, 300.0, 200.0].iter().enumerate() {
        t.real_parameter(KP + k as u32, format!("gains.kp.{}", JOINTS[k]), *kp, "N.m/rad",
            format!("Joint position gain of every {} joint", JOINTS[k]));
    }
    for (k, kd) in [10.0, 10.0, 6.0].iter().enumerate() {
        t.real_parameter(KD + k as u32, format!("gains.kd.{}", JOINTS[k]), *kd, "N.m.s/rad",
            format!("Joint velocity gain of every {} joint", JOINTS[k]));
    }
    t.real_parameter(TORQUE_LIMIT, "torque_limit".into(), 150.0, "N.m",
        "Clip on every joint torque (the URDF's effort limit applies as well)".into());
    t.real_tunable(GAIT, "gait.period", 0.6, Some("s"), "Trot cycle duration");
    t.real_tunable(GAIT + 1, "gait.duty_factor", 0.6, None, "Share of the cycle each leg is in stance (0.55..0.9)");
    t.real_tunable(GAIT + 2, "gait.step_height", 0.15, Some("m"), "Swing apex above the higher of lift-off and foothold");
    t.real_tunable(GAIT + 3, "gait.coupling", 4.0, Some("1/s"), "CPG coupling strength towards the trot phase pattern");
    t.real_tunable(SWING_GAINS, "swing.kp", 1500.0, Some("N/m"), "Cartesian stiffness of swing feet");
    t.real_tunable(SWING_GAINS + 1, "swing.kd", 40.0, Some("N.s/m"), "Cartesian damping of swing feet");
    t.real_tunable(FOOTHOLD_GAIN, "foothold.velocity_gain", 0.05, Some("s"),
        "Foothold shift per velocity error, k in p = p_nominal + v t_remaining + v T_stance/2 + k (v - v_cmd)");
    t.real_tunable(SAFETY_MARGIN, "correction.safety_margin", SAFETY_MARGIN_START, Some("m"),
        &format!("Radius around a foothold whose cells must all pass every criterion (the paper's safety margin, for the map's \
         errors), 0..{SAFETY_MARGIN_MAX} m, in either correction mode"));
    for j in 0..N_JOINTS {
        t.real_output(JOINT_TORQUE + j as u32, format!("joint.{}.torque", joint_name(j)), Some("N.m"),
            format!("Commanded torque of joint {}", joint_name(j)));
    }
    t.real_output(TRUNK_HEIGHT_ESTIMATE, "estimate.trunk_height".into(), Some("m"),
        "Controller's estimate of the base height above the stance feet' ground".into());
    for (l, leg) in LEGS.iter().enumerate() {
        for (i, a) in XYZ.iter().enumerate() {
            t.real_output(FOOT_POSITION + (3 * l + i) as u32, format!("leg.{leg}.foot.{a}"), Some("m"),
                format!("Measured foot centre of {leg}, {a}, horizontal frame (at the trunk, yaw-aligned)"));
        }
    }
    for (l, leg) in LEGS.iter().enumerate() {
        t.real_output(LEG_PHASE + l as u32, format!("leg.{leg}.phase"), None,
            format!("CPG phase of {leg} in cycles: 0 at touchdown, gait.duty_factor at lift-off"));
    }
    for (l, leg) in LEGS.iter().enumerate() {
        for (i, a) in XYZ.iter().enumerate() {
            t.real_output(FOOTHOLD_NOMINAL + (3 * l + i) as u32, format!("leg.{leg}.foothold.nominal.{a}"), Some("m"),
                format!("Nominal foothold of {leg} (foot centre at touchdown), {a}, world frame; the foot itself in stance"));
        }
    }
    for (l, leg) in LEGS.iter().enumerate() {
        for (i, a) in XYZ.iter().enumerate() {
            t.real_output(FOOTHOLD_CORRECTED + (3 * l + i) as u32, format!("leg.{leg}.foothold.corrected.{a}"), Some("m"),
                format!("Corrected foothold of {leg} (where the swing aims), {a}, world frame"));
        }
    }
    for (l, leg) in LEGS.iter().enumerate() {
        for (i, a) in XYZ.iter().take(2).enumerate() {
            t.real_output(CORRECTION + (2 * l + i) as u32, format!("leg.{leg}.correction.{a}"), Some("m"),
                format!("Correction of {leg}'s foothold (corrected - nominal), {a}, horizontal frame"));
        }
    }
    t.real_output(EVALUATION_TIME, "correction.evaluation_time".into(), Some("s"),
        "Wall-clock time spent evaluating templates (CNN or heuristics) in the last doStep".into());
    for (l, leg) in LEGS.iter().enumerate() {
        t.real_output(SWITCHES + l as u32, format!("leg.{leg}.correction.switches"), None,
            format!("Target switches of {leg}'s current swing: the corrector left the cell it aimed at for another (0 in stance and with correction off)"));
    }
    assert_eq!(t.vars.iter().filter(|v| v.var_type == VarType::Real).count() as u32, real::COUNT);
    t.push(VarType::Integer, integer::CORRECTION_MODE, "correction.mode".into(), Causality::Parameter, Variability::Tunable,
        Some(1.0), None, "Foothold correction: 0 off (nominal footholds), 1 CNN, 2 heuristics (the reference, slower)".into());

    for (l, leg) in LEGS.iter().enumerate() {
        t.push(VarType::Boolean, boolean::CONTACT + l as u32, format!("contact.{leg}"), Causality::Input,
            Variability::Discrete, Some(1.0), None,
            format!("Optional foot-contact flag of {leg} (true: touching); leave true if unknown"));
    }
    t.push(VarType::Boolean, boolean::TROT, "command.trot".into(), Causality::Input, Variability::Discrete, Some(0.0),
        None, "True: trot at the commanded velocity; false: stand (swinging legs land first)".into());
    for (l, leg) in LEGS.iter().enumerate() {
        t.push(VarType::Boolean, boolean::STANCE + l as u32, format!("leg.{leg}.stance"), Causality::Output,
            Variability::Discrete, None, None, format!("True while {leg} is controlled as a stance leg"));
    }
    for (l, leg) in LEGS.iter().enumerate() {
        t.push(VarType::Boolean, boolean::SAFE + l as u32, format!("leg.{leg}.safe"), Causality::Output,
            Variability::Discrete, None, None, format!("True if {leg}'s last evaluated template had a safe cell"));
    }
    assert_eq!(t.vars.iter().filter(|v| v.var_type == VarType::Boolean).count() as u32, boolean::COUNT);
    t.vars
}

/// The controller FMU's modelDescription, as data.
pub fn description() -> ModelDescription {
    ModelDescription {
        model_name: MODEL_NAME,
        model_identifier: MODEL_IDENTIFIER,
        description: "HyQ trotting controller with vision-based foothold correction (RCF trot, templates evaluated by heuristics or a CNN)",
        documentation: "Frames: world z up; base x forward, y left; joint order LF, RF, LH, RH, each HAA, HFE, KFE. \
            Designed for 1 ms steps (the torque period).",
        step_size: DEFAULT_STEP_SIZE,
        stop_time: 10.0,
        units: UNITS,
        variables: variables(),
    }
}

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
        assert_eq!(d.lookup(VarType::Real, real::JOINT_TORQUE + 4).unwrap().name, "joint.RF_HFE.torque");
        assert_eq!(d.lookup(VarType::Real, real::TRUNK_HEIGHT).unwrap().name, "trunk_height");
        assert_eq!(d.of_type(VarType::Real).len() as u32, real::COUNT);
        assert_eq!(d.of_type(VarType::Integer).len() as u32, integer::COUNT);
        assert_eq!(d.of_type(VarType::Boolean).len() as u32, boolean::COUNT);
        assert_eq!(d.of_type(VarType::String).len() as u32, string::COUNT);
    }

    #[test]
    fn inputs_and_parameters_have_starts_outputs_do_not() {
        for v in variables() {
            assert_eq!(v.start.is_some() || v.start_text.is_some(), v.causality != Causality::Output, "{}", v.name);
        }
    }

    /// An XML attribute of `element`.
    fn attribute<'a>(element: &'a str, name: &str) -> &'a str {
        let key = format!(" {name}=\"");
        let at = element.find(&key).unwrap_or_else(|| panic!("no {name} in {element}")) + key.len();
        &element[at..at + element[at..].find('"').unwrap()]
    }

    /// The XML's variables in order: name, type element, value reference.
    fn xml_variables(xml: &str) -> Vec<(String, String, u32)> {
        xml.split("<ScalarVariable")
            .skip(1)
            .map(|v| {
                let element = &v[..v.find("</ScalarVariable>").unwrap()];
                let ty = element[element.find("><").unwrap() + 2..].split(['/', ' ']).next().unwrap();
                (attribute(element, "name").to_string(), ty.to_string(), attribute(element, "valueReference").parse().unwrap())
            })
            .collect()
    }

    #[test]
    fn the_xml_carries_the_guid_the_fmu_checks_and_dense_references() {
        let d = description();
        let xml = fmi2::xml(&d);
        let root = &xml[xml.find("<fmiModelDescription ").unwrap()..];
        assert_eq!(attribute(&root[..root.find('>').unwrap()], "guid"), guid());
        assert_eq!(guid(), d.guid());
        let vars = xml_variables(&xml);
        assert_eq!(vars.len(), variables().len());
        for (ty, count) in [("Real", real::COUNT), ("Integer", integer::COUNT), ("Boolean", boolean::COUNT), ("String", string::COUNT)] {
            let mut vrs: Vec<u32> = vars.iter().filter(|v| v.1 == ty).map(|v| v.2).collect();
            vrs.sort_unstable();
            assert_eq!(vrs, (0..count).collect::<Vec<_>>(), "{ty} value references in the XML");
        }
        // Each name with the value reference and type the FMU's layout constants give it.
        let find = |name: &str| vars.iter().find(|v| v.0 == name).unwrap_or_else(|| panic!("{name} is not in the XML"));
        assert_eq!(find("map.height[80,64]").2, real::MAP_HEIGHT + MAP_CELLS as u32 - 1);
        assert_eq!(find("joint.RH_KFE.torque").2, real::JOINT_TORQUE + N_JOINTS as u32 - 1);
        assert_eq!(find("leg.RH.safe"), &("leg.RH.safe".to_string(), "Boolean".to_string(), boolean::COUNT - 1));
        assert_eq!(find("correction.mode"), &("correction.mode".to_string(), "Integer".to_string(), integer::CORRECTION_MODE));
    }

    #[test]
    fn a_changed_interface_gets_a_new_guid() {
        let base = variables();
        let g = guid();
        let changed = |f: &dyn Fn(&mut Vec<Variable>)| {
            let mut v = base.clone();
            f(&mut v);
            fmi2::guid_of(&v)
        };
        let torque = base.iter().position(|v| v.name == "joint.LF_HAA.torque").unwrap();
        let cases: [(&str, &dyn Fn(&mut Vec<Variable>)); 5] = [
            ("a renamed variable", &|v| v[torque].name = "joint.LF_HAA.effort".into()),
            ("two value references swapped", &|v| {
                v[torque].vr += 1;
                v[torque + 1].vr -= 1;
            }),
            ("an output made an input", &|v| v[torque].causality = Causality::Input),
            ("a parameter made tunable", &|v| {
                let i = v.iter().position(|x| x.name == "trunk_height").unwrap();
                v[i].variability = Variability::Tunable;
            }),
            ("a variable added", &|v| {
                let mut extra = v[torque].clone();
                extra.name = "joint.extra.torque".into();
                extra.vr = real::COUNT;
                v.push(extra);
            }),
        ];
        for (what, f) in cases {
            assert_ne!(changed(f), g, "{what}");
        }
        // Documentation is not the interface.
        assert_eq!(changed(&|v| v[torque].description = "other words".into()), g);
    }

    #[test]
    fn only_map_heights_accept_nan() {
        for v in variables() {
            assert_eq!(v.accepts_nan, v.name.starts_with("map.height["), "{}", v.name);
        }
    }
}
