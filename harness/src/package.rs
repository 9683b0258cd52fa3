//! `hyq package`: builds the controller's .fmu from the release library, the generated
//! modelDescription.xml, the resources (URDF, CNN weights: the shipped ones or `--weights`)
//! and the docs, and the plant's .fmu beside it (its library, libmujoco, the robot and
//! the scenes).

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct PackageArgs {
    /// The FMU's shared library (cargo build --release -p hyq_vfa).
    #[arg(long, default_value = "target/release/libhyq_vfa.so")]
    pub lib: PathBuf,
    /// Where to write the .fmu.
    #[arg(long, default_value = DEFAULT_FMU)]
    pub out: PathBuf,
    /// CNN weights to ship instead of models/cnn/cnn.safetensors (the FMU's heuristics and
    /// clearance planes judge the swing their metadata records); needs another --out.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// The plant FMU's shared library (cargo build --release -p hyq_plant).
    #[arg(long, default_value = "target/release/libhyq_plant.so")]
    pub plant_lib: PathBuf,
    /// Where to write the plant's .fmu.
    #[arg(long, default_value = hyq_sim::paths::PLANT_FMU)]
    pub plant_out: PathBuf,
    /// Print nothing on success.
    #[arg(long)]
    pub quiet: bool,
}

pub const DEFAULT_FMU: &str = hyq_sim::paths::CONTROLLER_FMU;

/// Files shipped in resources/ (source path in the repository, name inside the FMU).
pub const RESOURCES: &[(&str, &str)] = &[
    ("models/hyq/hyq.urdf", model_description::controller::URDF_RESOURCE),
    ("models/cnn/cnn.safetensors", model_description::controller::CNN_RESOURCE),
];

pub fn run(args: PackageArgs) -> Result<()> {
    let root = hyq_sim::paths::root();
    let out = root.join(&args.out);
    let weights = args.weights.as_ref().map(|w| root.join(w));
    if let Some(w) = &weights {
        // The default FMU is the one runs, demos and tests use: it ships the shipped weights.
        if out == root.join(DEFAULT_FMU) && *w != root.join(hyq_training::cnn::WEIGHTS) {
            bail!("--weights {}: write the FMU with other weights to another --out than {DEFAULT_FMU}", w.display());
        }
        // A file the FMU would refuse at instantiation is refused here.
        let cnn = hyq_foothold::cnn::Cnn::load(w).map_err(|e| anyhow!("{e}"))?;
        cnn.judged_swing().map_err(|e| anyhow!("CNN weights {}: {e}", w.display()))?;
    }
    build_with(&root.join(&args.lib), &root, weights.as_deref(), &out)?;
    let plant = root.join(&args.plant_out);
    build_plant(&root.join(&args.plant_lib), &root, &plant)?;
    // The trial of the default FMUs (an FMU with other weights is not the trial's).
    use crate::trial::{MapWiring, TRIAL_SSP, TRIAL_SSP_PACKED};
    let ssps = [(root.join(TRIAL_SSP), MapWiring::Reals), (root.join(TRIAL_SSP_PACKED), MapWiring::Packed)];
    if out == root.join(DEFAULT_FMU) {
        for (ssp, wiring) in &ssps {
            write_zip(&crate::trial::ssp_contents(&out, &plant, *wiring)?, ssp)?;
        }
    }
    if !args.quiet {
        println!("{}\n{}", out.display(), plant.display());
        for (ssp, _) in &ssps {
            println!("{}", ssp.display());
        }
    }
    Ok(())
}

/// The .fmu with the shipped resources.
pub fn build(lib: &Path, root: &Path, out: &Path) -> Result<()> {
    build_with(lib, root, None, out)
}

/// The .fmu with the shipped resources, the CNN weights replaced by `weights` when given.
pub fn build_with(lib: &Path, root: &Path, weights: Option<&Path>, out: &Path) -> Result<()> {
    write_zip(&controller_contents(lib, root, weights)?, out)
}

/// The plant's .fmu.
pub fn build_plant(lib: &Path, root: &Path, out: &Path) -> Result<()> {
    write_zip(&plant_contents(lib, root)?, out)
}

/// A file inside an FMU: its name there and its bytes.
pub type Entry = (String, Vec<u8>);

/// Everything in the controller's .fmu.
pub fn controller_contents(lib: &Path, root: &Path, weights: Option<&Path>) -> Result<Vec<Entry>> {
    let so = std::fs::read(lib).with_context(|| format!("cannot read {}; build it with cargo build --release -p hyq_vfa", lib.display()))?;
    let mut files = Vec::new();
    for (src, name) in RESOURCES {
        let path = weights.filter(|_| *name == model_description::controller::CNN_RESOURCE).map_or_else(|| root.join(src), Path::to_path_buf);
        let data = std::fs::read(&path).with_context(|| format!("missing resource {}", path.display()))?;
        files.push((format!("resources/{name}"), data));
    }
    Ok(fmu_contents(&model_description::controller::description(), so, files))
}

/// Everything in the plant's .fmu: its library with libmujoco beside it (under its
/// soname, which the library's $ORIGIN run path finds), the robot and the scenes in
/// resources/.
pub fn plant_contents(lib: &Path, root: &Path) -> Result<Vec<Entry>> {
    use model_description::plant::{ROBOT_RESOURCE, SCENES, SCENES_RESOURCE};
    let so = std::fs::read(lib).with_context(|| format!("cannot read {}; build it with cargo build --release -p hyq_plant", lib.display()))?;
    let mujoco = root.join(".mujoco/libmujoco.so");
    let real = mujoco.canonicalize().with_context(|| format!("{} is missing: run scripts/setup.sh", mujoco.display()))?;
    let soname = real.file_name().and_then(|n| n.to_str()).filter(|n| n.starts_with("libmujoco.so.")).ok_or_else(|| anyhow!("{} is not a versioned libmujoco", real.display()))?;
    let mut files = vec![(format!("binaries/linux64/{soname}"), std::fs::read(&real)?)];
    let robot = root.join("models/hyq").join(ROBOT_RESOURCE);
    files.push((format!("resources/{ROBOT_RESOURCE}"), std::fs::read(&robot).with_context(|| format!("missing {}", robot.display()))?));
    // Every scene file (the scenes and the world.xml they include), keeping their
    // relative paths: the scenes include ../hyq.xml.
    let scenes = root.join("models/hyq/scenes");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&scenes)?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "xml")).collect();
    names.sort();
    for scene in SCENES {
        if !names.iter().any(|p| p.file_stem().is_some_and(|s| s == scene)) {
            bail!("the plant's scene {scene} is missing from {}", scenes.display());
        }
    }
    for p in names {
        let name = p.file_name().and_then(|n| n.to_str()).ok_or_else(|| anyhow!("bad scene file name {}", p.display()))?;
        files.push((format!("resources/{SCENES_RESOURCE}/{name}"), std::fs::read(&p)?));
    }
    Ok(fmu_contents(&model_description::plant::description(), so, files))
}

/// modelDescription.xml, the library, `files`, the documentation.
fn fmu_contents(description: &fmi2::ModelDescription, so: Vec<u8>, files: Vec<Entry>) -> Vec<Entry> {
    let mut all = vec![
        ("modelDescription.xml".to_string(), fmi2::xml(description).into_bytes()),
        (format!("binaries/linux64/{}.so", description.model_identifier), so),
    ];
    all.extend(files);
    all.push(("documentation/index.html".into(), fmi2::documentation_html(description).into_bytes()));
    all
}

/// Zip `files` into the archive `out` (an .fmu or an .ssp).
pub fn write_zip(files: &[Entry], out: &Path) -> Result<()> {
    hyq_training::output::create_parent(out)?;
    // Written beside it and moved over it last: an interrupted or failed packaging leaves
    // no broken archive, and no partial file, behind.
    hyq_training::output::write_whole(out, |tmp| {
        let file = std::fs::File::create(tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut zip = zip::ZipWriter::new(file);
        let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        for (name, data) in files {
            zip.start_file(name.as_str(), opts)?;
            zip.write_all(data)?;
        }
        zip.finish()?;
        Ok(())
    })
}
