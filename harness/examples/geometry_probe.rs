//! Development aid: how often the clearance planes (`hyq_vfa::vfa::clearance`) give the
//! heuristics' verdicts on a labelled template set, whether the heuristics still give the
//! stored labels, and what the planes cost.
//! `cargo run --release --example geometry_probe -- DATA_DIR [N]` (`REPEAT=K`: timing passes
//! over one template, default 2000).
use anyhow::Result;
use hyq::templates::dataset::TemplateSet;
use hyq_vfa::vfa::clearance::{ClearanceTable, CLEARANCE_PLANES};
use hyq_vfa::vfa::cnn::{canonical_cell, input_features, LegKind, INPUT_CHANNELS};
use hyq_vfa::vfa::{Cell, Criterion, TEMPLATE_CELLS};
use std::time::Instant;

/// The planes in order, with the criterion each stands for.
const PLANES: [(usize, Criterion); CLEARANCE_PLANES] =
    [(0, Criterion::FrontalCollision), (1, Criterion::ShinCollision), (2, Criterion::Reachability), (3, Criterion::Roughness)];

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let set = TemplateSet::read(&std::path::Path::new(&args[1]).join("test.safetensors"))?;
    let n: usize = args.get(2).map_or(Ok(2000), |s| s.parse())?.min(set.len());
    let heuristic = hyq::templates::heuristic()?;
    let start = Instant::now();
    let table = ClearanceTable::new(&heuristic);
    println!("table built in {:.0} ms, {:.1} MB, {:.1} entries per stencil", start.elapsed().as_secs_f64() * 1e3, table.bytes() as f64 / 1e6, table.mean_columns());
    let labels = set.labels.as_ref().ok_or_else(|| anyhow::anyhow!("the set has no labels"))?;
    // Per plane: cells judged, missed failures, false failures. The collisions are judged
    // where the heuristics check them (reachable cells), the others on every known cell.
    let (mut judged, mut missed, mut false_) = ([0usize; CLEARANCE_PLANES], [0usize; CLEARANCE_PLANES], [0usize; CLEARANCE_PLANES]);
    let mut spent = 0.0;
    for (i, t) in set.templates[..n].iter().enumerate() {
        let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
        input_features(t, &mut f);
        let mut planes = [0.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
        let s = Instant::now();
        table.planes(LegKind::of(t.leg), &f, &mut planes);
        spent += s.elapsed().as_secs_f64();
        for cell in Cell::all().filter(|&c| t.height(c).is_some()) {
            let bits = labels.rejected[i * TEMPLATE_CELLS + cell.index()];
            let canon = canonical_cell(t.leg, cell).index();
            let reachable = bits & Criterion::Reachability.bit() == 0;
            for (p, c) in PLANES.into_iter().filter(|&(p, _)| p > 1 || reachable) {
                let (hit, truth) = (planes[p * TEMPLATE_CELLS + canon] > 0.0, bits & c.bit() != 0);
                judged[p] += 1;
                missed[p] += (truth && !hit) as usize;
                false_[p] += (hit && !truth) as usize;
            }
        }
    }
    for (p, c) in PLANES {
        println!("{:<18} {:>8} cells: {:>5} missed, {:>5} false", c.name(), judged[p], missed[p], false_[p]);
    }
    println!("planes {:.1} us per template over {n} templates", spent / n as f64 * 1e6);
    // The same template again and again: the cost without cache misses.
    let mut f = [0.0; INPUT_CHANNELS * TEMPLATE_CELLS];
    input_features(&set.templates[0], &mut f);
    let mut planes = [0.0; CLEARANCE_PLANES * TEMPLATE_CELLS];
    let repeats: usize = std::env::var("REPEAT").ok().and_then(|v| v.parse().ok()).unwrap_or(2000);
    let s = Instant::now();
    for _ in 0..repeats {
        table.planes(LegKind::of(set.templates[0].leg), std::hint::black_box(&f), &mut planes);
    }
    println!("one template repeated: {:.1} us", s.elapsed().as_secs_f64() / repeats.max(1) as f64 * 1e6);
    // The heuristics (whose sphere test is the contact heights' too) against the stored labels.
    let same = set.templates[..n].iter().enumerate().filter(|(i, t)| heuristic.evaluate(t).rejected[..] == labels.rejected[i * TEMPLATE_CELLS..(i + 1) * TEMPLATE_CELLS]).count();
    println!("the heuristics give the stored labels on {same} of {n} templates");
    Ok(())
}
