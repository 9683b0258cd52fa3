//! Where the repository's files are: the robot model and scenes, the CNN's weights, the
//! packaged FMUs. A binary moved elsewhere (a Dask worker's copy, say) finds them
//! through `HYQ_ROOT` or the `hyq --root` flag; otherwise the folders above the running
//! executable are searched (target/release/hyq sits two below the root), and last the
//! checkout this crate was compiled from.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The packaged controller FMU, relative to the root.
pub const CONTROLLER_FMU: &str = "target/fmu/hyq_vfa.fmu";
/// The packaged plant FMU, relative to the root.
pub const PLANT_FMU: &str = "target/fmu/hyq_plant.fmu";
/// The folder that marks a repository root.
const MARKER: &str = "models/hyq/hyq.urdf";

static ROOT: OnceLock<PathBuf> = OnceLock::new();

/// Use `dir` as the root from now on (the CLI's `--root`). Errors if it holds no
/// `models/hyq/hyq.urdf`, or if the root was already fixed to another folder.
pub fn set_root(dir: &Path) -> Result<(), String> {
    if !dir.join(MARKER).is_file() {
        return Err(format!("{} is not a hyq-vfa checkout (no {MARKER})", dir.display()));
    }
    let dir = dir.canonicalize().map_err(|e| format!("{}: {e}", dir.display()))?;
    let now = ROOT.get_or_init(|| dir.clone());
    if *now != dir {
        return Err(format!("the root is already {}", now.display()));
    }
    Ok(())
}

/// The repository root.
pub fn root() -> &'static Path {
    ROOT.get_or_init(find_root)
}

fn find_root() -> PathBuf {
    if let Some(dir) = std::env::var_os("HYQ_ROOT") {
        return PathBuf::from(dir);
    }
    if let Ok(exe) = std::env::current_exe() {
        if let Some(found) = exe.ancestors().skip(1).find(|d| d.join(MARKER).is_file()) {
            return found.to_path_buf();
        }
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    built.canonicalize().unwrap_or(built)
}

/// The packaged controller FMU: `HYQ_FMU` if set, else [`CONTROLLER_FMU`] under the root.
pub fn controller_fmu() -> PathBuf {
    std::env::var_os("HYQ_FMU").map(PathBuf::from).unwrap_or_else(|| root().join(CONTROLLER_FMU))
}

/// The packaged plant FMU: `HYQ_PLANT_FMU` if set, else [`PLANT_FMU`] under the root.
pub fn plant_fmu() -> PathBuf {
    std::env::var_os("HYQ_PLANT_FMU").map(PathBuf::from).unwrap_or_else(|| root().join(PLANT_FMU))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_root_holds_the_robot() {
        assert!(super::root().join(super::MARKER).is_file(), "{}", super::root().display());
    }

    #[test]
    fn a_folder_without_the_robot_is_refused() {
        let e = super::set_root(&std::env::temp_dir()).unwrap_err();
        assert!(e.contains("not a hyq-vfa checkout"), "{e}");
    }
}
