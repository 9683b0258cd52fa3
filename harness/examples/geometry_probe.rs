//! Development aid: how often the clearance planes (`hyq_vfa::vfa::clearance`) give the
//! heuristics' frontal and shin collision verdicts on a template set, and what they cost.
//! `cargo run --release --example geometry_probe -- DATA_DIR [N]`.
use anyhow::Result;
use hyq::templates::dataset::TemplateSet;
use hyq_vfa::vfa::clearance::{ClearanceTable, CLEARANCE_PLANES};
use hyq_vfa::vfa::cnn::{canonical_cell, input_features, LegKind, INPUT_CHANNELS};
use hyq_vfa::vfa::{Cell, Criterion, TEMPLATE_CELLS};
use std::time::Instant;

fn heur_motion() -> hyq_vfa::vfa::Heuristic {
    hyq::templates::heuristic().unwrap()
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let set = TemplateSet::read(&std::path::Path::new(&args[1]).join("test.safetensors"))?;
    let n: usize = args.get(2).map_or(2000, |s| s.parse().unwrap()).min(set.len());
    let start = Instant::now();
    let table = ClearanceTable::new(&hyq::templates::heuristic()?);
    println!("table built in {:.0} ms, {:.1} columns per stencil", start.elapsed().as_secs_f64() * 1e3, table.mean_columns());
    let labels = set.labels.as_ref().unwrap();
    let (mut total, mut missed, mut false_) = (0usize, [0usize; 2], [0usize; 2]);
    let mut spent = 0.0;
    let mut reach_wrong = 0usize;
    for (i, t) in set.templates[..n].iter().enumerate() {
        let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
        input_features(t, &mut f);
        let mut planes = [0.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
        let s = Instant::now();
        table.planes(LegKind::of(t.leg), &f, &mut planes);
        spent += s.elapsed().as_secs_f64();
        for cell in Cell::all() {
            let bits = labels.rejected[i * TEMPLATE_CELLS + cell.index()];
            let canon = canonical_cell(t.leg, cell).index();
            if t.height(cell).is_none() {
                continue;
            }
            let (hit, truth) = (planes[2 * TEMPLATE_CELLS + canon] > 0.0, bits & Criterion::Reachability.bit() != 0);
            reach_wrong += (hit != truth) as usize;
            if truth {
                continue;
            }
            total += 1;
            for (p, c) in [(0, Criterion::FrontalCollision), (1, Criterion::ShinCollision)] {
                let (hit, truth) = (planes[p * TEMPLATE_CELLS + canon] > 0.0, bits & c.bit() != 0);
                missed[p] += (truth && !hit) as usize;
                false_[p] += (hit && !truth) as usize;
            }
        }
    }
    // The same template again and again: the cost without cache misses.
    let t = &set.templates[0];
    let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
    input_features(t, &mut f);
    let mut planes = [0.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
    let s = Instant::now();
    let repeats: usize = std::env::var("REPEAT").ok().and_then(|v| v.parse().ok()).unwrap_or(2000);
    for _ in 0..repeats {
        table.planes(LegKind::of(t.leg), std::hint::black_box(&f), &mut planes);
    }
    println!("one template repeated: {:.1} us", s.elapsed().as_secs_f64() / repeats as f64 * 1e6);
    // Reachability along the height, per leg kind and cell: one interval?
    {
        let (m, p) = (heur_motion(), ());
        let _ = p;
        let mut shapes = std::collections::BTreeMap::new();
        for leg in [hyq_vfa::vfa::Leg::LF, hyq_vfa::vfa::Leg::LH] {
            for c in Cell::all() {
                let reach: Vec<bool> = (-50..=60).map(|k| {
                    let td = m.motion().touchdown(leg, &m.motion().foot_on(c, k as f64 * 0.01));
                    td.error <= m.params().ik_tolerance && td.within_limits
                }).collect();
                let changes = reach.windows(2).filter(|w| w[0] != w[1]).count();
                *shapes.entry((reach[0], changes)).or_insert(0) += 1;
            }
        }
        println!("reachability along the height (reachable at -50 cm, changes): cells {shapes:?}");
    }
    // The heuristics (with the contact-height form of the sphere test) against the stored labels.
    let heur = hyq::templates::heuristic()?;
    let same = set.templates[..n].iter().enumerate().filter(|(i, t)| heur.evaluate(t).rejected[..] == labels.rejected[i * TEMPLATE_CELLS..(i + 1) * TEMPLATE_CELLS]).count();
    println!("heuristics now give the stored labels on {same} of {n} templates");
    println!("{n} templates, {total} reachable known cells: frontal {} missed {} false, shin {} missed {} false; reach {} wrong; planes {:.1} us per template", missed[0], false_[0], missed[1], false_[1], reach_wrong, spent / n as f64 * 1e6);
    Ok(())
}
