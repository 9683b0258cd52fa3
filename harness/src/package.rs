//! `hyq package`: builds the .fmu from the release library, the generated
//! modelDescription.xml, the resources (URDF, CNN weights) and the docs.

use anyhow::{Context, Result};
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
    build(&root.join(&args.lib), &root, &root.join(&args.out))?;
    if !args.quiet {
        println!("{}", root.join(&args.out).display());
    }
    Ok(())
}

pub fn build(lib: &Path, root: &Path, out: &Path) -> Result<()> {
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
        let data = std::fs::read(root.join(src)).with_context(|| format!("missing resource {src}"))?;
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
