//! An FMU instance driven through the exported C functions, as an importer drives the
//! shipped library (shared by the allocation test and the doStep benchmark).
#![allow(dead_code)] // each user takes what it needs

use fmi2::types::*;
use hyq_vfa::fmi2_symbols as fmi;
use model_description::controller::{boolean, integer, real, MAP_CELLS, MAP_COLS, MAP_ROWS};
use std::ffi::CString;

/// The FMU's resources/ as packaged: the URDF and the CNN's weights, in a folder of `tag`.
pub fn resources(tag: &str) -> std::path::PathBuf {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = std::env::temp_dir().join(format!("hyq-vfa-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(root.join("models/hyq/hyq.urdf"), dir.join("hyq.urdf")).unwrap();
    std::fs::copy(root.join("models/cnn/cnn.safetensors"), dir.join("cnn.safetensors")).unwrap();
    dir
}

/// An initialised instance; `correction`: None stands, Some(mode) trots at 0.5 m/s towards a
/// mapped 15 cm step 30 cm ahead with that correction mode (1 CNN, 2 heuristics).
pub fn instance(tag: &str, correction: Option<i32>) -> Fmi2Component {
    let dir = resources(tag);
    let uri = CString::new(format!("file://{}", dir.display())).unwrap();
    let guid = CString::new(model_description::controller::guid()).unwrap();
    let name = CString::new(tag).unwrap();
    let callbacks = Box::leak(Box::new(Fmi2CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    }));
    // SAFETY: every pointer passed lives across the calls; the instance is ours alone.
    unsafe {
        let c = fmi::fmi2Instantiate(name.as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), uri.as_ptr(), callbacks, 0, 0);
        assert!(!c.is_null());
        // Everything in resources/ is read at fmi2Instantiate.
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(fmi::fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2EnterInitializationMode(c), Fmi2Status::Ok);
        if let Some(mode) = correction {
            let (t, m, vx) = (boolean::TROT, integer::CORRECTION_MODE, real::COMMAND);
            assert_eq!(fmi::fmi2SetBoolean(c, &t, 1, &1), Fmi2Status::Ok);
            assert_eq!(fmi::fmi2SetInteger(c, &m, 1, &mode), Fmi2Status::Ok);
            assert_eq!(fmi::fmi2SetReal(c, &vx, 1, &0.5), Fmi2Status::Ok);
            let vrs: Vec<u32> = (real::MAP_ORIGIN..real::MAP_HEIGHT + MAP_CELLS as u32).collect();
            let mut values = vec![-(MAP_ROWS as f64 - 1.0) * 0.01, -(MAP_COLS as f64 - 1.0) * 0.01, 0.0];
            for r in 0..MAP_ROWS {
                for _ in 0..MAP_COLS {
                    values.push(if values[0] + r as f64 * 0.02 > 0.3 { 0.15 } else { 0.0 });
                }
            }
            assert_eq!(fmi::fmi2SetReal(c, vrs.as_ptr(), vrs.len(), values.as_ptr()), Fmi2Status::Ok);
        }
        assert_eq!(fmi::fmi2ExitInitializationMode(c), Fmi2Status::Ok);
        c
    }
}

/// One closed-loop tick: a joint position in (changing, as in a closed loop), doStep, the
/// 12 torques out.
pub fn tick(c: Fmi2Component, k: usize, tau: &mut [f64; 12]) -> Fmi2Status {
    let vr = real::JOINT_POSITION + 1;
    let q = 0.75 + 0.01 * ((k % 100) as f64 / 100.0);
    let torque_vrs: [u32; 12] = std::array::from_fn(|j| real::JOINT_TORQUE + j as u32);
    // SAFETY: `c` is a live instance; the arrays outlive the calls.
    unsafe {
        fmi::fmi2SetReal(c, &vr, 1, &q);
        let s = fmi::fmi2DoStep(c, k as f64 * 1e-3, 1e-3, 1);
        fmi::fmi2GetReal(c, torque_vrs.as_ptr(), 12, tau.as_mut_ptr());
        s
    }
}

/// A Real output of the instance.
pub fn real(c: Fmi2Component, vr: u32) -> f64 {
    let mut v = 0.0;
    // SAFETY: as in [`tick`].
    unsafe { fmi::fmi2GetReal(c, &vr, 1, &mut v) };
    v
}
