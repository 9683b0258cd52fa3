// The harness links libmujoco from .mujoco/ (see scripts/setup.sh); embed that folder
// as the run-time search path so `hyq` and its tests start without LD_LIBRARY_PATH.
fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../.mujoco");
    let dir = dir.canonicalize().unwrap_or(dir);
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", dir.display());
    println!("cargo:rerun-if-changed=build.rs");
}
