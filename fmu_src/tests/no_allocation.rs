//! The doStep path allocates nothing: trotting and correcting footholds (heuristics,
//! CNN) on a mapped step, counted per thread by a global allocator.

use hyq_vfa::fmi2::{Io, Model, Variables};
use hyq_vfa::HyqModel;
use model_description::{boolean, integer, real, MAP_COLS, MAP_RESOLUTION, MAP_ROWS};
use std::alloc::{GlobalAlloc, Layout, System};

struct Counting;

thread_local! {
    static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

fn thread_allocations() -> usize {
    ALLOCATIONS.with(|a| a.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn do_step_allocates_nothing_with_heuristics() {
    trot_over_a_step_without_allocating(2);
}

#[test]
fn do_step_allocates_nothing_with_the_cnn() {
    trot_over_a_step_without_allocating(1);
}

/// The FMU's resources/: the URDF and the shipped CNN weights.
fn resources() -> tempfile_dir::Dir {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile_dir::Dir::new();
    std::fs::copy(root.join("models/hyq/hyq.urdf"), dir.0.join("hyq.urdf")).unwrap();
    std::fs::copy(root.join("models/cnn/cnn.safetensors"), dir.0.join("cnn.safetensors")).unwrap();
    dir
}

/// A folder removed on drop (no tempfile crate in this package).
mod tempfile_dir {
    pub struct Dir(pub std::path::PathBuf);
    impl Dir {
        pub fn new() -> Self {
            let p = std::env::temp_dir().join(format!("hyq-vfa-alloc-{}-{:?}", std::process::id(), std::thread::current().id()));
            std::fs::create_dir_all(&p).unwrap();
            Dir(p)
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn trot_over_a_step_without_allocating(mode: i32) {
    let dir = resources();
    let mut model = HyqModel::instantiate(&dir.0).unwrap();
    let mut io: Io = Variables::get().start_io();
    io.boolean[boolean::TROT as usize] = true;
    io.real[real::COMMAND as usize] = 0.5;
    io.integer[integer::CORRECTION_MODE as usize] = mode;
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
    // Two tests run in parallel: count only this thread's allocations.
    let before = thread_allocations();
    let mut evaluated = 0.0f64;
    for k in 50..1050 {
        model.do_step(&mut io, k as f64 * 1e-3, 1e-3).unwrap();
        evaluated = evaluated.max(io.real[real::EVALUATION_TIME as usize]);
    }
    let during = thread_allocations() - before;
    // The counter does see allocations on this thread.
    let probe = thread_allocations();
    std::hint::black_box(vec![0u8; 64]);
    assert!(thread_allocations() > probe);
    assert_eq!(during, 0, "{during} allocations in 1000 doSteps");
    // The heuristics did run on this path.
    assert!(evaluated > 0.0);
}
