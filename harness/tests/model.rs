//! Our URDF and our MJCF describe the same robot: forward kinematics in Rust (from
//! the URDF) equals MuJoCo's foot positions, and the link masses agree.

use hyq_sim::plant::{scene_path, Plant};
use hyq_robot::kinematics::Kinematics;
use hyq_robot::legs::{LEGS, N_JOINTS};
use nalgebra::Vector3;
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
            let id = m.name_to_id(mujoco_rs::wrappers::mj_model::MjtObjBase::mjOBJ_BODY, &format!("{leg}_{link}")).unwrap();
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
