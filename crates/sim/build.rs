// libmujoco comes from the `mujoco` Python wheel, linked into .mujoco/ by
// scripts/setup.sh. Stop at once with that remedy when it is missing, rather than at link
// time, and embed the folder as the run-time search path so `hyq` and the tests start
// without LD_LIBRARY_PATH. Shared by sim, training and cli (a link-arg reaches only the
// package's own binaries and tests).
fn main() {
    let manifest = std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let manifest = manifest.as_path();
    let root = manifest.ancestors().find(|d| d.join("Cargo.lock").is_file()).unwrap_or(manifest);
    let dir = root.join(".mujoco");
    println!("cargo:rerun-if-changed={}", dir.join("libmujoco.so").display());
    // The path from the root: cli and training use this script from crates/sim too.
    println!("cargo:rerun-if-changed={}", root.join("crates/sim/build.rs").display());
    if !dir.join("libmujoco.so").exists() {
        eprintln!("error: {} is missing.", dir.join("libmujoco.so").display());
        eprintln!("Run `bash scripts/setup.sh` once: it installs the mujoco wheel into .venv/ and links its library there.");
        std::process::exit(1);
    }
    let dir = dir.canonicalize().unwrap_or(dir);
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
