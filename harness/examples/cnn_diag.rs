//! Per-criterion, per-cell confusion of a criteria-head network on held-out templates
//! (development aid): `cargo run --release --example cnn_diag -- WEIGHTS DATA_DIR [N]`;
//! then why choices go wrong. `ORACLE=BITS` (criterion bits, e.g. 12 for frontal and shin)
//! puts the heuristics' verdicts of those criteria in place of the network's.
use anyhow::Result;
use candle_core::Device;
use hyq::cnn::model::{batch_inputs, HostBatch, Net};
use hyq::templates::dataset::TemplateSet;
use hyq_vfa::vfa::cnn::canonical_cell;
use hyq_vfa::vfa::{Cell, Template};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let (net, _) = Net::from_file(std::path::Path::new(&args[1]), &Device::Cpu)?;
    let set = TemplateSet::read(&std::path::Path::new(&args[2]).join("test.safetensors"))?;
    let n: usize = args.get(3).map_or(2000, |s| s.parse().unwrap());
    let labels = set.labels.as_ref().unwrap();
    let templates: Vec<&Template> = set.templates[..n].iter().collect();
    let (x, k) = batch_inputs(&templates, &Device::Cpu)?;
    let (f, kd) = (x.flatten_all()?.to_vec1::<f32>()?, k.to_vec1::<u32>()?);
    let head = net.forward_head(&x, &k, net.maxplus.as_ref().map(|_| HostBatch { features: &f, kinds: &kd }))?;
    let j = head.dim(1)?;
    let h = head.to_vec3::<f32>()?;
    let names = ["unknown", "roughness", "frontal", "shin", "reach"];
    // Only cells near the centre (radius 5): where choices are made.
    for c in 0..j {
        let (mut tp, mut fp, mut fnn, mut tn) = (0, 0, 0, 0);
        // Misses and failures per forward row of the left-leg frame and per height band.
        let (mut miss_row, mut fail_row) = ([0usize; 15], [0usize; 15]);
        let (mut miss_h, mut fail_h) = ([0usize; 8], [0usize; 8]);
        let (mut miss_col, mut fail_col, mut miss_kind, mut fail_kind) = ([0usize; 15], [0usize; 15], [0usize; 2], [0usize; 2]);
        for (b, t) in templates.iter().enumerate() {
            for canon in Cell::all() {
                let (fr, l) = canon.offset();
                if fr * fr + l * l > 25 {
                    continue;
                }
                let cell = canonical_cell(t.leg, canon);
                let bits = labels.rejected[b * 225 + cell.index()];
                let truth = if j == 1 { bits & 31 != 0 } else { (bits >> c) & 1 != 0 };
                let pred = if j == 1 { h[b][0][canon.index()] < 0.0 } else { h[b][c][canon.index()] > 0.0 };
                if truth {
                    let band = t.height(cell).map_or(0, |h| ((h + 0.2) / 0.05).clamp(0.0, 7.0) as usize);
                    fail_row[canon.row] += 1;
                    fail_h[band] += 1;
                    fail_col[canon.col] += 1;
                    fail_kind[kd[b] as usize] += 1;
                    if !pred {
                        miss_col[canon.col] += 1;
                        miss_kind[kd[b] as usize] += 1;
                        miss_row[canon.row] += 1;
                        miss_h[band] += 1;
                    }
                }
                match (truth, pred) {
                    (true, true) => tp += 1,
                    (false, true) => fp += 1,
                    (true, false) => fnn += 1,
                    (false, false) => tn += 1,
                }
            }
        }
        let pct = |m: &[usize], f: &[usize]| m.iter().zip(f).map(|(&a, &b)| format!("{:.0}", 100.0 * a as f64 / b.max(1) as f64)).collect::<Vec<_>>().join(" ");
        println!("  missed % per row {}   per height band of 5 cm from -20 cm {}", pct(&miss_row, &fail_row), pct(&miss_h, &fail_h));
        println!("  missed % per column {}   front, hind {}", pct(&miss_col, &fail_col), pct(&miss_kind, &fail_kind));
        println!("{:<10} fails {:>6}  missed {:>5} ({:.2} %)  false alarms {:>5} ({:.2} %) of {} passing", if j == 1 { "any" } else { names[c] }, tp + fnn, fnn, 100.0 * fnn as f64 / (tp + fnn).max(1) as f64, fp, 100.0 * fp as f64 / (tn + fp).max(1) as f64, tn + fp);
    }
    if j > 1 {
        decisions(&net, &templates, labels, &h);
    }
    Ok(())
}

/// Why choices go wrong: for an unsafe choice, the criteria that really fail within its
/// margin disk; for a safe but not optimal one, the criteria the network wrongly fails
/// within the optimal cell's disk, by distance to the nearest really failing cell.
fn decisions(net: &Net, templates: &[&Template], labels: &hyq::templates::dataset::Labels, head: &[Vec<Vec<f32>>]) {
    let disk = hyq_vfa::vfa::cnn::margin_disk(net.margin);
    let names = ["unknown", "roughness", "frontal", "shin", "reach"];
    let (mut right, mut unsafe_, mut conservative) = (0usize, 0usize, 0usize);
    let (mut missed, mut false_alarm) = ([0usize; 5], [0usize; 5]);
    let mut alarm_distance = [0usize; 6];
    let oracle: u8 = std::env::var("ORACLE").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    for (b, t) in templates.iter().enumerate() {
        let fails = |canon: Cell| labels.rejected[b * 225 + canonical_cell(t.leg, canon).index()] & 31;
        // ORACLE=bits: those criteria taken from the labels (what exact ones would give).
        let predicted = |canon: Cell| (0..5).filter(|&c| head[b][c][canon.index()] > 0.0).fold(0u8, |m, c| m | 1 << c) & !oracle | fails(canon) & oracle;
        let within = |centre: Cell| disk.iter().filter_map(move |&(dr, dc)| Cell::new((centre.row as i32 + dr).try_into().ok()?, (centre.col as i32 + dc).try_into().ok()?));
        let safe_pred = |canon: Cell| within(canon).all(|c| predicted(c) == 0);
        // The network's choice: the first predicted-safe cell in the heuristics' order of preference.
        let mut order: Vec<Cell> = Cell::all().collect();
        order.sort_by_key(|&c| hyq_vfa::vfa::heuristics::preference(t.leg, c));
        let choice = order.iter().map(|&c| canonical_cell(t.leg, c)).find(|&c| safe_pred(c));
        let optimal = labels.label[b];
        let optimal = (optimal >= 0).then(|| canonical_cell(t.leg, Cell::from_index(optimal as usize).unwrap()));
        if choice == optimal {
            right += 1;
            continue;
        }
        let truly_safe = |canon: Cell| within(canon).all(|c| fails(c) == 0);
        match choice {
            Some(c) if !truly_safe(c) => {
                unsafe_ += 1;
                for n in within(c) {
                    for k in 0..5 {
                        if fails(n) >> k & 1 != 0 {
                            missed[k] += 1;
                        }
                    }
                }
            }
            _ => {
                conservative += 1;
                let Some(o) = optimal else { continue };
                for n in within(o) {
                    let wrong = predicted(n) & !fails(n);
                    for k in 0..5 {
                        if wrong >> k & 1 != 0 {
                            false_alarm[k] += 1;
                            let d = Cell::all().filter(|&m| fails(m) != 0).map(|m| (m.row as i32 - n.row as i32).abs().max((m.col as i32 - n.col as i32).abs())).min().unwrap_or(5);
                            alarm_distance[(d as usize).min(5)] += 1;
                        }
                    }
                }
            }
        }
    }
    let n = templates.len() as f64;
    println!("choices: right {:.2} %, unsafe {:.2} %, safe but not optimal {:.2} %", 100.0 * right as f64 / n, 100.0 * unsafe_ as f64 / n, 100.0 * conservative as f64 / n);
    for k in 0..5 {
        println!("  {:<10} really failing cells in an unsafe choice's disk {:>5}   wrongly failed cells in the optimal's disk {:>5}", names[k], missed[k], false_alarm[k]);
    }
    println!("  wrongly failed cells by Chebyshev distance to the nearest really failing cell (0..5+): {alarm_distance:?}");
}
