//! Per-criterion, per-cell confusion of a criteria-head network on held-out templates
//! (development aid): `cargo run --release --example cnn_diag -- WEIGHTS DATA_DIR [N]`.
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
    Ok(())
}
