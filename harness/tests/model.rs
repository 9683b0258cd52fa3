//! Our URDF and our MJCF describe the same robot: forward kinematics in Rust (from
//! the URDF) equals MuJoCo's foot positions, and every link's mass, centre of mass and
//! inertia, every joint's limits and damping, and every actuator's limits agree.

use hyq_sim::plant::{scene_path, Plant};
use hyq_robot::kinematics::Kinematics;
use hyq_robot::legs::{joint_name, LEGS, N_JOINTS};
use mujoco_rs::wrappers::mj_model::MjtObjBase;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};

fn kinematics() -> Kinematics {
    Kinematics::from_urdf_file(&hyq_sim::paths::root().join("models/hyq/hyq.urdf")).unwrap()
}

#[test]
fn urdf_forward_kinematics_equals_mujoco_over_1000_configurations() {
    let kin = kinematics();
    let mut plant = Plant::load(&scene_path("flat")).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        let mut q = [0.0; N_JOINTS];
        for (j, qj) in q.iter_mut().enumerate() {
            let joint = &kin.legs[j / 3].joints[j % 3];
            *qj = rng.gen_range(joint.lower..joint.upper);
        }
        plant.set_joint_angles(&q);
        for (l, leg) in LEGS.iter().enumerate() {
            let ours = kin.foot_position(l, &Vector3::new(q[3 * l], q[3 * l + 1], q[3 * l + 2]));
            let theirs = plant.site_position(&format!("{leg}_foot")).unwrap();
            worst = worst.max((ours - Vector3::from(theirs)).norm());
        }
    }
    assert!(worst < 1e-6, "largest foot position difference {worst} m");
}

#[test]
fn link_masses_agree() {
    let kin = kinematics();
    let plant = Plant::load(&scene_path("flat")).unwrap();
    assert!((plant.total_mass() - kin.total_mass).abs() < 1e-9, "{} vs {}", plant.total_mass(), kin.total_mass);
    let m = plant.model();
    for (l, leg) in LEGS.iter().enumerate() {
        for (k, link) in ["hipassembly", "upperleg", "lowerleg"].iter().enumerate() {
            let id = m.name_to_id(MjtObjBase::mjOBJ_BODY, &format!("{leg}_{link}")).unwrap();
            assert!((m.body_mass()[id] - kin.legs[l].links[k].mass).abs() < 1e-12, "{leg}_{link}");
        }
    }
}

#[test]
fn every_scene_loads() {
    for s in ["flat", "step", "gap"] {
        Plant::load(&scene_path(s)).unwrap_or_else(|e| panic!("{s}: {e}"));
    }
    assert!(Plant::load(&scene_path("no_such_scene")).is_err());
}

/// The URDF text from `open` to the `close` after it.
fn section<'a>(urdf: &'a str, open: &str, close: &str) -> &'a str {
    let at = urdf.find(open).unwrap_or_else(|| panic!("the URDF has no {open}"));
    &urdf[at..at + urdf[at..].find(close).unwrap_or_else(|| panic!("{open} is not closed"))]
}

/// The attribute `name` of the first `<tag ...>` element in `text`.
fn attribute<'a>(text: &'a str, tag: &str, name: &str) -> &'a str {
    let start = text.find(&format!("<{tag} ")).unwrap_or_else(|| panic!("no <{tag}> in {text}"));
    let element = &text[start..start + text[start..].find('>').unwrap()];
    let key = format!(" {name}=\"");
    let at = element.find(&key).unwrap_or_else(|| panic!("<{tag}> without {name}: {element}")) + key.len();
    &element[at..at + element[at..].find('"').unwrap()]
}

fn numbers(s: &str) -> Vec<f64> {
    s.split_whitespace().map(|x| x.parse().unwrap()).collect()
}

/// A URDF link's inertial: centre of mass (link frame) and inertia about it.
fn urdf_inertial(urdf: &str, link: &str) -> (Vector3<f64>, Matrix3<f64>) {
    let inertial = section(section(urdf, &format!("<link name=\"{link}\">"), "</link>"), "<inertial>", "</inertial>");
    assert_eq!(numbers(attribute(inertial, "origin", "rpy")), [0.0; 3], "{link}: the comparison assumes unrotated inertials");
    let c = numbers(attribute(inertial, "origin", "xyz"));
    let i = |n| attribute(inertial, "inertia", n).parse::<f64>().unwrap();
    let (xy, xz, yz) = (i("ixy"), i("ixz"), i("iyz"));
    (Vector3::new(c[0], c[1], c[2]), Matrix3::new(i("ixx"), xy, xz, xy, i("iyy"), yz, xz, yz, i("izz")))
}

/// The URDF's text, its kinematics, and the MJCF robot.
fn both_models() -> (String, Kinematics, Plant) {
    let urdf = std::fs::read_to_string(hyq_sim::paths::root().join("models/hyq/hyq.urdf")).unwrap();
    (urdf, kinematics(), Plant::load(&scene_path("flat")).unwrap())
}

#[test]
fn centres_of_mass_and_inertias_agree() {
    let (urdf, kin, plant) = both_models();
    let m = plant.model();
    let mut bodies = vec![("trunk".to_string(), kin.trunk.com)];
    for (l, leg) in LEGS.iter().enumerate() {
        for (k, link) in ["hipassembly", "upperleg", "lowerleg"].iter().enumerate() {
            bodies.push((format!("{leg}_{link}"), kin.legs[l].links[k].com));
        }
    }
    for (name, com) in bodies {
        // MJCF body frames are the URDF link frames (the forward kinematics test checks that).
        let id = m.name_to_id(MjtObjBase::mjOBJ_BODY, &name).unwrap();
        let (urdf_com, urdf_inertia) = urdf_inertial(&urdf, &name);
        assert!((Vector3::from(m.body_ipos()[id]) - com).norm() < 1e-12, "{name}: the kinematics' centre of mass");
        assert!((Vector3::from(m.body_ipos()[id]) - urdf_com).norm() < 1e-12, "{name}: centre of mass {:?} vs {urdf_com:?}", m.body_ipos()[id]);
        // MuJoCo keeps the principal moments and axes: turn them back into the full tensor.
        let [w, x, y, z] = m.body_iquat()[id];
        let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)).to_rotation_matrix();
        let ours = r.matrix() * Matrix3::from_diagonal(&Vector3::from(m.body_inertia()[id])) * r.matrix().transpose();
        let scale = urdf_inertia.norm();
        assert!((ours - urdf_inertia).norm() < 1e-9 * scale, "{name}: inertia {ours} vs {urdf_inertia}");
    }
    assert!((kin.trunk_inertia - urdf_inertial(&urdf, "trunk").1).norm() < 1e-12, "the kinematics' trunk inertia");
}

#[test]
fn joint_limits_damping_and_actuators_agree() {
    let (urdf, kin, plant) = both_models();
    let m = plant.model();
    assert_eq!(m.ffi().nu as usize, N_JOINTS, "one motor per joint");
    for j in 0..N_JOINTS {
        let name = joint_name(j);
        let joint = &kin.legs[j / 3].joints[j % 3];
        let id = m.name_to_id(MjtObjBase::mjOBJ_JOINT, &name).unwrap();
        assert_eq!(m.jnt_range()[id], [joint.lower, joint.upper], "{name}: range");
        let damping: f64 = attribute(section(&urdf, &format!("<joint name=\"{name}\""), "</joint>"), "dynamics", "damping").parse().unwrap();
        assert_eq!(m.dof_damping()[m.jnt_dofadr()[id] as usize], damping, "{name}: damping");
        // The actuator of the same name drives this joint with the URDF's effort as its limits.
        let a = m.name_to_id(MjtObjBase::mjOBJ_ACTUATOR, &name).unwrap_or_else(|| panic!("no actuator {name}"));
        assert_eq!(m.actuator_trnid()[a][0] as usize, id, "{name}: actuator joint");
        assert_eq!(m.actuator_gear()[a][0], 1.0, "{name}: gear");
        assert_eq!(m.actuator_ctrlrange()[a], [-joint.effort, joint.effort], "{name}: control range");
        assert_eq!(m.actuator_forcerange()[a], [-joint.effort, joint.effort], "{name}: force range");
    }
    // The FMU's torque limit stays within what the motors can give.
    let limit = model_description::controller::variables().into_iter().find(|v| v.name == "torque_limit").unwrap().start.unwrap();
    assert!(kin.legs.iter().flat_map(|l| &l.joints).all(|j| limit <= j.effort), "torque_limit {limit}");
}
