//! The elevation map through FMI end to end: unknown (NaN) cells, and the map's own yaw
//! at a heading other than zero. The trunk glides over a gap with the inputs a plant would
//! send (see common/drive.rs); the corrector runs with the CNN and with the heuristics.

mod common;

use common::drive::{self, Glide};
use model_description::controller::{boolean, real};

const MODES: [f64; 2] = [1.0, 2.0];

fn unknown(_: f64) -> f64 {
    f64::NAN
}

/// The gap of `drive::gap`, never observed instead of deep.
fn unknown_gap(along: f64) -> f64 {
    if (0.6..0.72).contains(&along) { f64::NAN } else { 0.0 }
}

fn bits(v: [[f64; 2]; 4]) -> [[u64; 2]; 4] {
    v.map(|p| p.map(f64::to_bits))
}

fn nominal(i: &fmi2_import::Instance) -> [[f64; 2]; 4] {
    std::array::from_fn(|l| {
        let c = real::FOOTHOLD_NOMINAL + 3 * l as u32;
        [drive::real(i, c), drive::real(i, c + 1)]
    })
}

/// An instance trotting at 0.5 m/s over `profile`, correcting with `mode`.
fn over(profile: fn(f64) -> f64, mode: f64) -> (Glide, fmi2_import::Instance<'static>) {
    let g = Glide::trotting(0.5, profile);
    let i = drive::instance(common::load(), "map", &g, &[("correction.mode", mode)]);
    (g, i)
}

#[test]
fn an_unknown_map_keeps_the_nominal_footholds_and_says_unsafe() {
    for mode in MODES {
        let (g, mut i) = over(unknown, mode);
        let mut swung = [false; 4];
        for k in 0..700 {
            g.step(&mut i, k).unwrap();
            let stance = drive::booleans(&i, boolean::STANCE);
            let safe = drive::booleans(&i, boolean::SAFE);
            assert_eq!(bits(drive::corrected(&i)), bits(nominal(&i)), "mode {mode}, step {k}");
            assert_eq!(drive::corrections(&i), [0.0; 4], "mode {mode}, step {k}");
            for l in 0..4 {
                swung[l] |= !stance[l];
                assert!(!(swung[l] && safe[l]), "mode {mode}, step {k}: leg {l} safe on an unknown map");
            }
        }
        assert_eq!(swung, [true; 4], "mode {mode}: every leg swung");
    }
}

#[test]
fn unknown_cells_are_never_chosen() {
    for mode in MODES {
        let (g, mut i) = over(unknown_gap, mode);
        let mut moved = 0.0f64;
        for k in 0..700 {
            g.step(&mut i, k).unwrap();
            let stance = drive::booleans(&i, boolean::STANCE);
            let safe = drive::booleans(&i, boolean::SAFE);
            let c = drive::corrections(&i);
            for (l, p) in drive::corrected(&i).iter().enumerate() {
                if !stance[l] && safe[l] {
                    assert!(!(0.6..0.72).contains(&p[0]), "mode {mode}, step {k}: leg {l} aims at x = {} in the unknown strip", p[0]);
                    moved = moved.max(c[l]);
                }
            }
        }
        // The nominal footholds fell into the strip: they were moved out of it.
        assert!(moved > 0.04, "mode {mode}: largest correction {moved} m");
    }
}

/// Corrected footholds of every leg in swing, world x, y, for 0.7 s over the gap.
fn corrected_run(g: &Glide, mode: f64) -> (Vec<[Option<[f64; 2]>; 4]>, f64) {
    let mut i = drive::instance(common::load(), "yaw", g, &[("correction.mode", mode)]);
    let mut largest = 0.0f64;
    let run = (0..700)
        .map(|k| {
            g.step(&mut i, k).unwrap();
            let stance = drive::booleans(&i, boolean::STANCE);
            largest = drive::corrections(&i).into_iter().fold(largest, f64::max);
            let p = drive::corrected(&i);
            std::array::from_fn(|l| (!stance[l]).then_some(p[l]))
        })
        .collect();
    (run, largest)
}

#[test]
fn the_map_yaw_turns_the_map_not_the_terrain() {
    // The same gap across the path at heading 0.7 rad, sent as maps whose axes are turned
    // differently (heading-aligned as the harness sends it, world-aligned, and turned
    // further), and the course at heading 0 turned by 0.7 rad: the corrected footholds
    // agree, where the feet land within a map cell.
    const HEADING: f64 = 0.7;
    const CELL: f64 = 0.02;
    for mode in MODES {
        let aligned = Glide { heading: HEADING, ..Glide::trotting(0.5, drive::gap) };
        let (reference, largest) = corrected_run(&aligned, mode);
        assert!(largest > 0.04, "mode {mode}: the gap was not corrected for ({largest} m)");
        let (straight, _) = corrected_run(&Glide::trotting(0.5, drive::gap), mode);
        let (c, s) = (HEADING.cos(), HEADING.sin());
        let turned: Vec<[Option<[f64; 2]>; 4]> = straight.iter().map(|legs| legs.map(|p| p.map(|[x, y]| [c * x - s * y, s * x + c * y]))).collect();
        let world = corrected_run(&Glide { map_yaw_offset: -HEADING, ..aligned }, mode).0;
        let further = corrected_run(&Glide { map_yaw_offset: 0.4, ..aligned }, mode).0;
        for (what, run) in [("heading 0, turned", &turned), ("world-aligned map", &world), ("map turned 0.4 rad", &further)] {
            let (mut worst, mut landing) = (0.0f64, 0.0f64);
            for (k, (a, b)) in reference.iter().zip(run).enumerate() {
                for l in 0..4 {
                    match (a[l], b[l]) {
                        (Some(p), Some(q)) => {
                            let d = (p[0] - q[0]).hypot(p[1] - q[1]);
                            worst = worst.max(d);
                            if reference.get(k + 1).is_some_and(|next| next[l].is_none()) {
                                landing = landing.max(d);
                            }
                        }
                        (None, None) => {}
                        _ => panic!("mode {mode}, {what}, step {k}: leg {l} swings in one run only"),
                    }
                }
            }
            if what.starts_with("heading 0") {
                // Only rounding: the FMU turns the whole problem with the heading.
                assert!(worst < 1e-9, "mode {mode}, {what}: corrected footholds {worst} m apart");
            } else {
                // Another grid samples the gap's edges elsewhere (by up to a cell's diagonal),
                // which can flip a cell beside an edge: a judgement may then pick a cell up to
                // two away, and the landing one up to one away.
                assert!(worst < 2.5 * CELL, "mode {mode}, {what}: corrected footholds {worst} m apart");
                assert!(landing <= CELL + 1e-9, "mode {mode}, {what}: landing footholds {landing} m apart");
            }
        }
    }
}

/// `map.packed` carries the map as the Real inputs do: one instance is sent the Reals every
/// map period, the other only the packed String, every step (as a master sends a
/// connected input); their outputs agree bit for bit. A text that is not a packed map is
/// refused with the reason and changes nothing.
#[test]
fn the_packed_map_steers_as_the_real_inputs_do() {
    use model_description::controller::string;
    use model_description::packed;
    for mode in MODES {
        let (g, mut reals) = over(drive::gap, mode);
        let (mut codec, mut text) = (packed::Codec::default(), packed::text_buffer());
        codec.encode(&g.map(0.0), &mut text);
        // Its Real map inputs say nothing is known: only the String can steer it.
        let blind = Glide::trotting(0.5, unknown);
        let mut strings = drive::instance_with(common::load(), "packed", &blind, &[("correction.mode", mode)], |i| {
            i.set_string(&[string::MAP_PACKED], &[text.as_str()]).unwrap();
        });
        let mut corrected = false;
        for k in 0..700 {
            let t = k as f64 * drive::DT;
            if k % hyq_sim::perception::MAP_PERIOD_STEPS == 0 {
                codec.encode(&g.map(t), &mut text);
            }
            strings.set_string(&[string::MAP_PACKED], &[text.as_str()]).unwrap();
            strings.set_real(&drive::state_vrs(), &drive::state_vector(&g.state(t))).unwrap();
            strings.do_step(t, drive::DT).unwrap();
            g.step(&mut reals, k).unwrap();
            assert_eq!(drive::outputs(&strings), drive::outputs(&reals), "mode {mode}, step {k}");
            corrected |= drive::corrections(&reals).iter().any(|&c| c > 0.01);
        }
        assert!(corrected, "mode {mode}: the gap moved no foothold");
        let mut nan_origin = g.map(0.0);
        nan_origin[0] = f64::NAN;
        let mut bad = packed::text_buffer();
        codec.encode(&nan_origin, &mut bad);
        for (value, needle) in [("1.0", "not 'hyq-map-v1:'"), (bad.as_str(), "map.origin.x is NaN")] {
            let e = strings.set_string(&[string::MAP_PACKED], &[value]).unwrap_err();
            assert_eq!(e.status, fmi2::types::Fmi2Status::Error);
            let m = strings.messages();
            assert!(m.last().is_some_and(|m| m.message.contains(needle) && m.message.contains("map.packed")), "{:?}", m.last());
            assert_eq!(strings.get_string(&[string::MAP_PACKED]).unwrap(), [text.as_str()], "a refused text was set");
        }
    }
}
