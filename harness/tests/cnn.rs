//! The CNN pipeline end to end on a tiny model (seconds): dataset from artificial and
//! "collected" files, training, the weights file the FMU loads, evaluation (the FMU's
//! forward pass against candle's), and reproducibility from the seed.

use hyq_training::cnn::{self, data, DatasetArgs, EvaluateArgs, TrainArgs};
use hyq_training::templates::dataset::TemplateSet;
use hyq_foothold::cnn::{Cnn, CnnScratch};
use std::collections::BTreeMap;
use std::path::Path;

fn train_args(dir: &Path, out: &str, seed: u64) -> TrainArgs {
    TrainArgs {
        data: Some(dir.join("data")),
        judged_swing: Default::default(),
        artificial: None,
        collected: vec![],
        seed,
        // The shipped kind of network in miniature: the clearance planes, 1 x 1 layers, a criteria head.
        arch: "g,4k1,4k1,c".into(),
        epochs: 2,
        batch: 64,
        lr: 5e-3,
        threshold: Some(0.0),
        unsafe_weight: 3.0,
        limit: None,
        out: Some(dir.join(out)),
        plot: None,
        json: false,
    }
}

/// A "collected" file with a terrain name the generator does not know and one it does.
fn collected(dir: &Path) -> std::path::PathBuf {
    let mut set = data::artificial(40, 77).unwrap();
    set.metadata = BTreeMap::from([("terrain_names".to_string(), "sim_pallet,bar".to_string())]);
    set.terrain = Some((0..40).map(|i| (i % 3) as u8).collect()); // id 2 is named nowhere
    let path = dir.join("collected.safetensors");
    set.write(&path).unwrap();
    path
}

#[test]
fn dataset_train_evaluate_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let coll = collected(dir.path());
    // The dataset: 600 artificial + 40 collected, one of them a duplicate of another file's.
    let dup = data::artificial(600, 5).unwrap();
    let mut one = dup.clone();
    one.templates.truncate(1);
    one.terrain.as_mut().unwrap().truncate(1);
    let dup_path = dir.path().join("dup.safetensors");
    one.write(&dup_path).unwrap();
    cnn::dataset(DatasetArgs {
        artificial: 600,
        judged_swing: Default::default(),
        collected: vec![coll.clone(), dup_path],
        seed: 5,
        out: Some(dir.path().join("data")),
        json: true,
    })
    .unwrap();
    let manifest: data::Manifest =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("data/manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest.read, 641);
    assert_eq!(manifest.duplicates, 1);
    assert_eq!(manifest.train.total + manifest.test.total, 640);
    assert_eq!(manifest.train.total, 320);
    assert!(manifest.terrain_names.contains(&"sim_pallet".to_string()));
    let sum = |c: &data::Counts| c.per_terrain.values().sum::<usize>();
    assert_eq!(sum(&manifest.train) + sum(&manifest.test), 640);
    assert!(manifest.train.per_terrain.contains_key("unknown") || manifest.test.per_terrain.contains_key("unknown"));
    let train = TemplateSet::read(&dir.path().join("data/train.safetensors")).unwrap();
    assert!(train.labels.is_some());

    // A tiny model, trained twice with the same seed: the same weights, bit for bit.
    let a = cnn::train_run(&train_args(dir.path(), "a.safetensors", 3)).unwrap();
    // The second run chooses per-criterion offsets on the training half (the default for a
    // criteria head): the same weights but the head's biases, which carry the offsets.
    let mut b = train_args(dir.path(), "b.safetensors", 3);
    b.threshold = None;
    let sb_run = cnn::train_run(&b).unwrap();
    let fmu_b = Cnn::load(&dir.path().join("b.safetensors")).unwrap();
    // The search's own selection (host arithmetic on the head's logits) is the FMU's with the
    // offsets folded in: the same scores on the training half (to a template, for ties at 0).
    let (o, s) = sb_run.calibration.expect("a criteria head is calibrated");
    let on_train = cnn::evaluate_run(&EvaluateArgs {
        weights: Some(dir.path().join("b.safetensors")),
        data: None,
        templates: vec![dir.path().join("data/train.safetensors")],
        threshold: None,
        json: true,
    })
    .unwrap();
    let r = &on_train.sets[0].report;
    let one = 100.0 / r.count as f64 + 1e-9;
    assert!((r.optimal_pct - o).abs() <= one && (r.safe_pct - s).abs() <= one, "search {o} / {s}, FMU {} / {}", r.optimal_pct, r.safe_pct);
    assert_eq!(fmu_b.threshold(), 0.0, "the offsets are in the head's biases");
    let offsets: Vec<f32> = serde_json::from_str(fmu_b.metadata("criterion_offsets").expect("offsets recorded")).unwrap();
    assert_eq!(offsets.len(), hyq_foothold::cnn::CRITERIA);
    assert!(offsets.iter().all(|o| (o * 4.0).fract() == 0.0 && o.abs() <= 10.0), "offsets {offsets:?} on the 0.25 grid");
    assert_eq!(a.epochs.len(), 2);
    assert_eq!(a.epochs.iter().map(|e| e.loss).collect::<Vec<_>>(), sb_run.epochs.iter().map(|e| e.loss).collect::<Vec<_>>());
    assert!(dir.path().join("a_training.png").exists() && dir.path().join("a_training_loss.png").exists());
    let (fa, fb) = (std::fs::read(dir.path().join("a.safetensors")).unwrap(), std::fs::read(dir.path().join("b.safetensors")).unwrap());
    let (sa, sb) = (safetensors::SafeTensors::deserialize(&fa).unwrap(), safetensors::SafeTensors::deserialize(&fb).unwrap());
    // Three layers' weights and biases.
    assert_eq!(sa.len(), 6);
    let floats = |d: &[u8]| d.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect::<Vec<f32>>();
    for (name, t) in sa.tensors() {
        let other = sb.tensor(&name).unwrap();
        if name == "layer2.bias" {
            let shifted: Vec<f32> = floats(t.data()).iter().zip(&offsets).map(|(x, o)| x + o).collect();
            assert_eq!(floats(other.data()), shifted, "the head's biases plus the offsets");
        } else {
            assert!(t.data() == other.data(), "training is reproducible from its seed: {name} differs");
        }
    }

    // The FMU loads the file; its forward pass agrees with candle's on the held-out half.
    let fmu = hyq_training::cnn::model::load_cnn(&dir.path().join("a.safetensors")).unwrap();
    assert_eq!(fmu.metadata("seed"), Some("3"));
    let mut scratch = CnnScratch::new();
    let _ = fmu.best(&train.templates[0], &mut scratch);
    let e = cnn::evaluate_run(&EvaluateArgs {
        weights: Some(dir.path().join("a.safetensors")),
        data: Some(dir.path().join("data")),
        templates: vec![coll.clone()],
        threshold: None,
        json: true,
    })
    .unwrap();
    assert_eq!(e.sets.len(), 1);
    let s = &e.sets[0];
    assert_eq!(s.report.count, 40);
    assert!(s.fmu_vs_candle.max_abs_diff <= 1e-4, "{:?}", s.fmu_vs_candle);
    assert!(s.fmu_vs_candle.same_choice_pct >= 99.9);
    assert!((0.0..=100.0).contains(&s.report.optimal_pct) && s.report.safe_pct >= s.report.optimal_pct - 1e-9);
    // Without --templates: the held-out half of the weights' dataset; rebuilt when missing.
    std::fs::remove_dir_all(dir.path().join("data")).unwrap();
    let e = cnn::evaluate_run(&EvaluateArgs {
        weights: Some(dir.path().join("a.safetensors")),
        data: Some(dir.path().join("data")),
        templates: vec![],
        threshold: None,
        json: true,
    })
    .unwrap();
    assert_eq!(e.sets[0].report.count, 320);
    assert!(e.sets[0].fmu_vs_candle.max_abs_diff <= 1e-4);
    let json = serde_json::to_value(&e).unwrap();
    assert!(json["optimal_pct"].is_number() && json["safe_pct"].is_number());
    assert!(json["sets"][0]["per_terrain"].is_object() && json["sets"][0]["unsafe_by_reason_pct"].is_object());
}

#[test]
fn bad_inputs_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let mut a = train_args(dir.path(), "x.safetensors", 1);
    a.arch = "8k4".into();
    assert!(cnn::train_run(&a).is_err());
    a.arch = "4k1,m8".into();
    assert!(format!("{:#}", cnn::train_run(&a).unwrap_err()).contains("'m8'"));
    let corrupt = dir.path().join("corrupt.safetensors");
    std::fs::write(&corrupt, b"garbage").unwrap();
    let err = cnn::evaluate_run(&EvaluateArgs { weights: Some(corrupt), data: None, templates: vec![], threshold: None, json: true }).unwrap_err();
    assert!(format!("{err:#}").contains("not a safetensors"), "{err:#}");
    assert!(data::build(&data::Recipe::new(0, 1, vec![]), dir.path()).is_err());
}

/// The shipped network's cell-by-cell choice (`Cnn::best`) is the full pass's on templates
/// of every terrain type: its bookkeeping (which cells it computes, when it stops) is only
/// exercised in full by trained weights on real terrain.
#[test]
fn the_shipped_networks_choice_is_its_full_passs() {
    use hyq_training::templates::generate::{Generator, GeneratorConfig};
    let cnn = hyq_training::cnn::model::load_cnn(&hyq_sim::paths::root().join(cnn::WEIGHTS)).unwrap();
    // Else `best` would be the full pass itself.
    assert!(cnn.chooses_cell_by_cell());
    let g = Generator::new(1, GeneratorConfig::default()).unwrap();
    let mut scratch = CnnScratch::new();
    let (mut chosen, n) = (0, 3000);
    for i in 0..n {
        let t = g.template(i).unwrap().template;
        let best = cnn.best(&t, &mut scratch);
        assert_eq!(best, cnn.best_of_all(&t, &mut scratch), "template {i}");
        chosen += best.is_some() as usize;
    }
    // Both outcomes occur.
    assert!(chosen > 0 && chosen < n as usize, "{chosen} of {n} chosen");
}

/// The shipped weights keep their accuracy: on 3,000 fresh artificial templates (a seed the
/// dataset did not use) they choose the heuristics' optimal cell and a safe cell within a
/// point of the published held-out figures (99.13 % and 99.77 % measured on this set), and
/// the FMU's own forward pass equals candle's on every template.
#[test]
fn the_shipped_weights_are_accurate_and_match_candle() {
    use hyq_training::templates::generate::{Generator, GeneratorConfig};
    use hyq_training::templates::label;
    let weights = hyq_sim::paths::root().join(cnn::WEIGHTS);
    let (net, fmu_cnn) = hyq_training::cnn::model::Net::from_file(&weights, &candle_core::Device::Cpu).unwrap();
    let g = Generator::new(5, GeneratorConfig::default()).unwrap();
    let templates = (0..3000).map(|i| g.template(i).unwrap().template).collect();
    let mut set = TemplateSet::new(templates, None, Default::default());
    let heuristic = hyq_training::heuristic::fast(hyq_foothold::JudgedSwing::Arc).unwrap();
    let evaluations = label::evaluate_all(&set, &heuristic);
    label::attach(&mut set, heuristic.reference(), &evaluations).unwrap();
    let e = cnn::evaluate_set("fresh artificial, seed 5", &net, &fmu_cnn, &set).unwrap();
    assert!(e.report.optimal_pct >= 98.0, "optimal {:.2} %", e.report.optimal_pct);
    assert!(e.report.safe_pct >= 98.7, "safe {:.2} %", e.report.safe_pct);
    assert!(e.fmu_vs_candle.max_abs_diff < 1e-4, "FMU vs candle {:e}", e.fmu_vs_candle.max_abs_diff);
    assert_eq!(e.fmu_vs_candle.same_choice_pct, 100.0);
    assert_eq!(e.fmu_vs_candle.best_same_pct, 100.0);
}
