//! fmi2DoStep cost through the C ABI (the same code as the shipped .so): criterion's
//! estimate, then median and p99 over 100,000 single calls with inputs changing
//! every step as they do in a closed loop; standing, and trotting with the CNN
//! correcting footholds on a mapped step (templates every 4 ms).
//!
//!     cargo bench -p hyq_vfa --bench do_step

use criterion::{black_box, Criterion};
use hyq_vfa::fmi2_symbols as fmi;
use std::time::Instant;

#[path = "../tests/abi/mod.rs"]
mod abi;
use abi::tick;

fn measure(crit: &mut Criterion, name: &str, trot: bool) {
    let c = abi::instance("bench", trot.then_some(1));
    let mut tau = [0.0; 12];
    let mut k = 0;
    crit.bench_function(name, |b| {
        b.iter(|| {
            k += 1;
            black_box(tick(c, k, &mut tau));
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
