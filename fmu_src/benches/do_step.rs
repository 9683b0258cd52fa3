//! fmi2DoStep cost through the C ABI (the same code as the shipped .so): criterion's
//! estimate, then median and p99 over 100,000 single calls with inputs changing
//! every step as they do in a closed loop; standing, and trotting with the CNN
//! correcting footholds on a mapped step (templates every 4 ms).
//!
//!     cargo bench -p hyq_vfa --bench do_step

use criterion::{black_box, Criterion};
use hyq_vfa::fmi2::types::*;
use hyq_vfa::fmi2_symbols as fmi;
use model_description::{boolean, integer, real, MAP_CELLS, MAP_COLS, MAP_ROWS};
use std::ffi::CString;
use std::time::Instant;

/// The FMU's resources/ as packaged: the URDF and the CNN's weights.
fn resources() -> std::path::PathBuf {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = std::env::temp_dir().join(format!("hyq-vfa-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(root.join("models/hyq/hyq.urdf"), dir.join("hyq.urdf")).unwrap();
    std::fs::copy(root.join("models/cnn/cnn.safetensors"), dir.join("cnn.safetensors")).unwrap();
    dir
}

fn instance(trot: bool) -> Fmi2Component {
    let dir = resources();
    let uri = CString::new(format!("file://{}", dir.display())).unwrap();
    let guid = CString::new(model_description::guid()).unwrap();
    let name = CString::new("bench").unwrap();
    let callbacks = Box::leak(Box::new(Fmi2CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    }));
    unsafe {
        let c = fmi::fmi2Instantiate(name.as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), uri.as_ptr(), callbacks, 0, 0);
        assert!(!c.is_null());
        assert_eq!(fmi::fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), Fmi2Status::Ok);
        assert_eq!(fmi::fmi2EnterInitializationMode(c), Fmi2Status::Ok);
        if trot {
            let (t, mode, vx) = (boolean::TROT, integer::CORRECTION_MODE, real::COMMAND);
            assert_eq!(fmi::fmi2SetBoolean(c, &t, 1, &1), Fmi2Status::Ok);
            assert_eq!(fmi::fmi2SetInteger(c, &mode, 1, &1), Fmi2Status::Ok);
            assert_eq!(fmi::fmi2SetReal(c, &vx, 1, &0.5), Fmi2Status::Ok);
            // A map around the trunk with a 15 cm step 30 cm ahead.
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

/// One closed-loop tick: inputs in, doStep, torques out.
fn tick(c: Fmi2Component, k: usize, tau: &mut [f64; 12]) {
    let vr = real::JOINT_POSITION + 1;
    let q = 0.75 + 0.01 * ((k % 100) as f64 / 100.0);
    let torque_vrs: [u32; 12] = std::array::from_fn(|j| real::JOINT_TORQUE + j as u32);
    unsafe {
        fmi::fmi2SetReal(c, &vr, 1, &q);
        fmi::fmi2DoStep(c, k as f64 * 1e-3, 1e-3, 1);
        fmi::fmi2GetReal(c, torque_vrs.as_ptr(), 12, tau.as_mut_ptr());
    }
}

fn measure(crit: &mut Criterion, name: &str, trot: bool) {
    let c = instance(trot);
    let mut tau = [0.0; 12];
    let mut k = 0;
    crit.bench_function(name, |b| {
        b.iter(|| {
            k += 1;
            tick(c, k, &mut tau);
            black_box(&tau);
        })
    });
    let mut samples: Vec<f64> = (0..100_000)
        .map(|i| {
            let t = Instant::now();
            tick(c, k + i, &mut tau);
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    samples.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| samples[((samples.len() as f64 - 1.0) * q) as usize];
    println!("{name}: do_step_us median {:.2} p99 {:.2} max {:.2} (100000 calls)", at(0.5), at(0.99), at(1.0));
    unsafe { fmi::fmi2FreeInstance(c) };
}

fn main() {
    let mut crit = Criterion::default().configure_from_args();
    measure(&mut crit, "standing", false);
    measure(&mut crit, "trotting with CNN correction", true);
    crit.final_summary();
}
