//! `hyq package`: builds the .fmu from the release library, the generated
//! modelDescription.xml, the resources (URDF, CNN weights: the shipped ones or `--weights`)
//! and the docs.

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
    if !args.quiet {
        println!("{}", out.display());
    }
    Ok(())
}

/// The .fmu with the shipped resources.
pub fn build(lib: &Path, root: &Path, out: &Path) -> Result<()> {
    build_with(lib, root, None, out)
}

/// The .fmu with the shipped resources, the CNN weights replaced by `weights` when given.
pub fn build_with(lib: &Path, root: &Path, weights: Option<&Path>, out: &Path) -> Result<()> {
    let so = std::fs::read(lib).with_context(|| format!("cannot read {}; build it with cargo build --release -p hyq_vfa", lib.display()))?;
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = out.with_extension("fmu.partial");
    let file = std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    zip.start_file("modelDescription.xml", opts)?;
    let description = model_description::controller::description();
    zip.write_all(fmi2::xml(&description).as_bytes())?;
    zip.start_file(format!("binaries/linux64/{}.so", description.model_identifier), opts)?;
    zip.write_all(&so)?;
    for (src, name) in RESOURCES {
        let path = weights.filter(|_| *name == model_description::controller::CNN_RESOURCE).map_or_else(|| root.join(src), Path::to_path_buf);
        let data = std::fs::read(&path).with_context(|| format!("missing resource {}", path.display()))?;
        zip.start_file(format!("resources/{name}"), opts)?;
        zip.write_all(&data)?;
    }
    zip.start_file("documentation/index.html", opts)?;
    zip.write_all(fmi2::documentation_html(&description).as_bytes())?;
    zip.finish()?;
    // Rename last: an interrupted packaging never leaves a broken .fmu behind.
    std::fs::rename(&tmp, out)?;
    Ok(())
}
