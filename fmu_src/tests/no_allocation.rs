//! The doStep path allocates nothing: standing, trotting, and correcting footholds
//! with the heuristics on a mapped step, counted by a global allocator.

use hyq_vfa::fmi2::{Io, Model, Variables};
use hyq_vfa::HyqModel;
use model_description::{boolean, integer, real, MAP_COLS, MAP_RESOLUTION, MAP_ROWS};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn do_step_allocates_nothing() {
    let resources = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/hyq");
    let mut model = HyqModel::instantiate(&resources).unwrap();
    let mut io: Io = Variables::get().start_io();
    io.boolean[boolean::TROT as usize] = true;
    io.real[real::COMMAND as usize] = 0.5;
    io.integer[integer::CORRECTION_MODE as usize] = 2;
    // A map centred on the trunk with a 15 cm step 30 cm ahead.
    let (o, h) = (real::MAP_ORIGIN as usize, real::MAP_HEIGHT as usize);
    io.real[o] = -(MAP_ROWS as f64 - 1.0) * MAP_RESOLUTION / 2.0;
    io.real[o + 1] = -(MAP_COLS as f64 - 1.0) * MAP_RESOLUTION / 2.0;
    for r in 0..MAP_ROWS {
        for c in 0..MAP_COLS {
            let x = io.real[o] + r as f64 * MAP_RESOLUTION;
            io.real[h + r * MAP_COLS + c] = if x > 0.3 { 0.15 } else { 0.0 };
        }
    }
    model.initialize(&mut io).unwrap();
    // Let the gait start and the first swings begin (and anything lazy settle).
    for k in 0..50 {
        model.do_step(&mut io, k as f64 * 1e-3, 1e-3).unwrap();
    }
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut evaluated = 0.0f64;
    for k in 50..1050 {
        model.do_step(&mut io, k as f64 * 1e-3, 1e-3).unwrap();
        evaluated = evaluated.max(io.real[real::EVALUATION_TIME as usize]);
    }
    let during = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert_eq!(during, 0, "{during} allocations in 1000 doSteps");
    // The heuristics did run on this path.
    assert!(evaluated > 0.0);
}
