//! Inference time of untrained networks of given architectures and max-plus budgets
//! (development aid; the time does not depend on the weights' values):
//! `cargo run --release --example cnn_speed -- DATA_DIR ARCH:BUDGET ...`.
use anyhow::Result;
use candle_core::Device;
use hyq::cnn::model::{batch_inputs, Net};
use hyq::templates::dataset::TemplateSet;
use hyq_vfa::vfa::cnn::{parse_arch, CnnScratch};
use std::collections::BTreeMap;
use std::time::Instant;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let set = TemplateSet::read(&std::path::Path::new(&args[1]).join("test.safetensors"))?;
    let templates: Vec<_> = set.templates[..2000].iter().collect();
    let (x, k) = batch_inputs(&templates, &Device::Cpu)?;
    let (f, kd) = (x.flatten_all()?.to_vec1::<f32>()?, k.to_vec1::<u32>()?);
    for spec in &args[2..] {
        let (arch, budget) = spec.split_once(':').unwrap_or((spec, "0"));
        let net = Net::init(&parse_arch(arch).map_err(anyhow::Error::msg)?, 2.0, 1, &Device::Cpu)?;
        if let Some(mp) = &net.maxplus {
            mp.prune(&f, &kd, budget.parse()?)?;
        }
        let path = std::env::temp_dir().join("cnn_speed.safetensors");
        net.save(&path, 0.0, &BTreeMap::new())?;
        let cnn = hyq::cnn::model::load_cnn(&path)?;
        let mut s = CnnScratch::new();
        let mut times = Vec::new();
        let reps: usize = std::env::var("REPS").ok().and_then(|r| r.parse().ok()).unwrap_or(5);
        for _ in 0..reps {
            for t in &templates {
                let t0 = Instant::now();
                std::hint::black_box(cnn.best(std::hint::black_box(t), &mut s));
                times.push(t0.elapsed().as_secs_f64() * 1e6);
            }
        }
        times.sort_by(f64::total_cmp);
        println!("{arch:<22} budget {budget:>3}: {:>8} MACs  median {:6.2} us  p99 {:6.2} us", cnn.macs(), times[times.len() / 2], times[times.len() * 99 / 100]);
    }
    Ok(())
}
