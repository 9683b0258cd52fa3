//! The fast heuristics (`hyq_foothold::fast`: the FMU's mode 2 and the labels) give the
//! reference's verdict on every cell, criterion by criterion, with the same safe cells,
//! optimum and nearest-first choice, on a few thousand templates: generated (each terrain
//! kind alone and the default mix) and collected in MuJoCo by the FMU under test. The full
//! check (over 100,000 templates) is `hyq templates check` (scripts/results.sh heuristics).

mod common;

use hyq_training::templates::check::{check_cmd, CheckArgs};
use hyq_training::templates::collect::{collect_cmd, CollectArgs, Collection};
use hyq_foothold::JudgedSwing;

#[test]
fn the_fast_heuristics_judge_every_cell_as_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim.safetensors");
    let collection = Collection { duration: 8.0, ..Collection::new(500, 3) };
    collect_cmd(&CollectArgs { collection, out: sim.clone(), fmu: common::fmu_path() }).unwrap();
    for (swing, per_kind) in [(JudgedSwing::Arc, 400), (JudgedSwing::Flown, 40)] {
        let s = check_cmd(&CheckArgs { files: vec![sim.clone()], per_kind, seed: 9, judged_swing: swing, json: true }).unwrap();
        assert_eq!(s.templates, 7 * per_kind as usize + 500, "{swing}");
        assert_eq!((s.differing_cells, s.differing_optimal, s.differing_choice), (0, 0, 0), "{swing}: {s:?}");
        assert!(s.sources.iter().all(|x| x.differing_per_criterion.len() == hyq_foothold::Criterion::ALL.len()), "every criterion compared");
    }
}
