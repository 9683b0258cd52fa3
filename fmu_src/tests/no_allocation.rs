//! The doStep path allocates nothing: trotting and correcting footholds (heuristics,
//! CNN) on a mapped step through the exported C functions, counted per thread by a
//! global allocator.

mod abi;

use fmi2::types::Fmi2Status;
use model_description::controller::real;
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

fn trot_over_a_step_without_allocating(mode: i32) {
    // Through the exported C functions (what an importer calls), CNN or heuristics correcting.
    let c = abi::instance(&format!("alloc{mode}"), Some(mode));
    let mut tau = [0.0; 12];
    // Let the gait start and the first swings begin (and anything lazy settle).
    for k in 0..50 {
        assert_eq!(abi::tick(c, k, &mut tau), Fmi2Status::Ok);
    }
    // Two tests run in parallel: count only this thread's allocations.
    let before = thread_allocations();
    let mut evaluated = 0.0f64;
    for k in 50..1050 {
        assert_eq!(abi::tick(c, k, &mut tau), Fmi2Status::Ok);
        evaluated = evaluated.max(abi::real(c, real::EVALUATION_TIME));
    }
    let during = thread_allocations() - before;
    // The counter does see allocations on this thread.
    let probe = thread_allocations();
    std::hint::black_box(vec![0u8; 64]);
    assert!(thread_allocations() > probe);
    assert_eq!(during, 0, "{during} allocations in 1000 doSteps");
    // The foothold evaluation did run on this path.
    assert!(evaluated > 0.0);
    // SAFETY: the instance is live and used no more.
    unsafe { hyq_vfa::fmi2_symbols::fmi2FreeInstance(c) };
}
