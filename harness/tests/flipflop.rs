//! Continuous correction that does not flip-flop, in the closed loop: the gap-course run
//! that fell when the corrected foothold of its right front leg jumped between the pallet
//! and the beam six times in one swing (seed 1002 at 0.5 m/s, CNN) crosses with the CNN
//! and with the heuristics, its swings switch target rarely, and its feet land where their
//! swing was sent.

mod common;

use clap::Parser;
use hyq::run::{run_one, RunArgs, RunSummary};
use rayon::prelude::*;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    run: RunArgs,
}

fn gap_run(mode: u32, seed: u64) -> RunSummary {
    let mode = format!("correction.mode={mode}");
    let seed = seed.to_string();
    // The exact map, as the issue that found seed 1002 ran it.
    let args = Cli::parse_from(["hyq", "--scene", "gap", "--vx", "0.5", "--duration", "10", "--seed", &seed, "--set", &mode, "--perception", "exact"]).run;
    run_one(&args, common::load(), args.seed.unwrap_or(0), None).unwrap()
}

#[test]
fn seed_1002_crosses_the_gap_and_lands_where_it_was_sent() {
    // Before the hysteresis this run fell with the CNN (the foot landed on the gap's edge).
    // Measured since: both modes cross with roll 2.2 deg; 0.09 (CNN) and 0.06 (heuristics)
    // switches per swing, at most 3 and 1 (where a kept cell turned unsafe); feet land 12 mm
    // from their target on average, 27 mm at most.
    let runs: Vec<(u32, RunSummary)> = [1, 2].into_par_iter().map(|m| (m, gap_run(m, 1002))).collect();
    for (mode, r) in &runs {
        assert!(r.failure.is_none(), "mode {mode}: {:?}", r.failure);
        assert!(!r.fell && r.crossed == Some(true), "mode {mode}: did not cross: {r:?}");
        assert!(r.roll_max_deg < 10.0, "mode {mode}: roll {:.2} deg", r.roll_max_deg);
        let w = &r.swings;
        assert!(w.swings >= 40, "mode {mode}: only {} swings touched down in 8 s", w.swings);
        // A corrected swing lands within a few centimetres of the cell it was sent to.
        assert!(w.landing_error_max_m < 0.05, "mode {mode}: a foot landed {:.3} m from its target", w.landing_error_max_m);
        let (mean, max) = (w.switches_per_swing_mean.unwrap_or(f64::NAN), w.switches_per_swing_max.unwrap_or(f64::NAN));
        assert!(mean < 0.5 && max <= 4.0, "mode {mode}: switches per swing mean {mean}, max {max}");
        // The FMU's count and the outputs agree: no jump of the correction without a switch.
        assert!(w.jumps_per_swing_mean <= mean + 0.1, "mode {mode}: {} jumps per swing, {mean} switches", w.jumps_per_swing_mean);
    }
}
