//! Shared by the integration tests: the FMU built from the current sources.
//!
//! `cargo test --release --workspace` builds `libhyq_vfa.so` with everything else, but
//! packaging is a separate step (`hyq package`). So the tests check the packaged FMU
//! against the library cargo just built (and that library against its sources, from
//! cargo's own dep-info) and, where the package is out of date, test a fresh package
//! made by the same code as `hyq package`.

#![allow(dead_code)]

pub mod drive;

use fmi2_import::Fmu;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The FMU under test: the packaged one if it holds exactly the current library,
/// description, resources and documentation; else a fresh package of them.
pub fn fmu_path() -> PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(current_fmu).clone()
}

/// The FMU under test, loaded once per test binary: unpacking it and building its
/// clearance tables takes a few tenths of a second.
pub fn load() -> &'static Fmu {
    static FMU: OnceLock<Fmu> = OnceLock::new();
    FMU.get_or_init(|| Fmu::load(&fmu_path()).expect("the FMU under test loads"))
}

/// target/release of this build: the test executable sits in its deps/ folder.
fn release_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    exe.parent().and_then(Path::parent).expect("the test executable lies in target/release/deps").to_path_buf()
}

const REBUILD: &str = "run `cargo build --release --workspace` (or scripts/test.sh)";

/// The plant FMU under test (as [`fmu_path`] for the controller).
pub fn plant_fmu_path() -> PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let root = hyq_sim::paths::root();
        current("libhyq_plant.so", &root.join(hyq_sim::paths::PLANT_FMU), &|lib| hyq::package::plant_contents(lib, root))
    })
    .clone()
}

/// The plant FMU under test, loaded once per test binary.
pub fn load_plant() -> &'static Fmu {
    static FMU: OnceLock<Fmu> = OnceLock::new();
    FMU.get_or_init(|| Fmu::load(&plant_fmu_path()).expect("the plant FMU under test loads"))
}

fn current_fmu() -> PathBuf {
    let root = hyq_sim::paths::root();
    current("libhyq_vfa.so", &root.join(hyq::package::DEFAULT_FMU), &|lib| hyq::package::controller_contents(lib, root, None))
}

type Contents<'a> = &'a dyn Fn(&Path) -> anyhow::Result<Vec<hyq::package::Entry>>;

/// `packaged` if it holds exactly what `contents` makes of the library cargo just built,
/// else a fresh package of it.
fn current(lib_name: &str, packaged: &Path, contents: Contents) -> PathBuf {
    let lib = release_dir().join(lib_name);
    assert!(lib.is_file(), "{} is missing: {REBUILD}", lib.display());
    if let Some(newer) = newer_source(&lib) {
        panic!("{} is older than its source {}: {REBUILD}", lib.display(), newer.display());
    }
    let expected = contents(&lib).expect("the FMU's contents");
    if let Err(why) = matches(packaged, &expected) {
        // The shared copy is renamed into place whole, so test binaries running at the same
        // time never read a half-written one.
        let name = packaged.file_name().expect("an FMU file name").to_string_lossy().into_owned();
        let fresh = release_dir().join("test-fmu").join(&name);
        if matches(&fresh, &expected).is_err() {
            let partial = fresh.with_file_name(format!("{name}.{}", std::process::id()));
            hyq::package::write_zip(&expected, &partial).expect("packaging the current library");
            std::fs::rename(&partial, &fresh).expect("moving the fresh FMU into place");
        }
        eprintln!("{} is out of date ({why}); testing {} instead (`hyq package` updates it)", packaged.display(), fresh.display());
        return fresh;
    }
    packaged.to_path_buf()
}

/// The first file cargo compiled `lib` from (its dep-info, `libhyq_vfa.d`) that changed
/// after it was built: cargo test -p hyq alone does not rebuild the FMU's library.
fn newer_source(lib: &Path) -> Option<PathBuf> {
    let built = modified(lib);
    let dep_info = lib.with_extension("d");
    let text = std::fs::read_to_string(&dep_info).unwrap_or_else(|e| panic!("{}: {e}: {REBUILD}", dep_info.display()));
    let (_, deps) = text.split_once(": ").unwrap_or_else(|| panic!("{} is not a dep-info file", dep_info.display()));
    // Spaces in paths are escaped as "\ ".
    let deps = deps.replace("\\ ", "\u{0}");
    deps.split_whitespace()
        .map(|d| PathBuf::from(d.replace('\u{0}', " ")))
        .find(|d| !d.exists() || modified(d) > built)
}

fn modified(p: &Path) -> std::time::SystemTime {
    std::fs::metadata(p).and_then(|m| m.modified()).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Ok if the .fmu at `fmu` holds exactly `expected`.
fn matches(fmu: &Path, expected: &[hyq::package::Entry]) -> Result<(), String> {
    let file = std::fs::File::open(fmu).map_err(|e| format!("{}: {e}", fmu.display()))?;
    let mut zip = zip::ZipArchive::new(file).map_err(|e| format!("{}: {e}", fmu.display()))?;
    if zip.len() != expected.len() {
        return Err(format!("it has {} files, a package has {}", zip.len(), expected.len()));
    }
    for (name, want) in expected {
        let mut entry = zip.by_name(name).map_err(|_| format!("it has no {name}"))?;
        let mut got = Vec::new();
        entry.read_to_end(&mut got).map_err(|e| format!("{name}: {e}"))?;
        if got != *want {
            return Err(format!("its {name} differs from the current one"));
        }
    }
    Ok(())
}
