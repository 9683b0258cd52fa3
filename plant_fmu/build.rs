// libmujoco ships beside the plant's .so in the FMU's binaries/linux64: the library finds
// it there, wherever the FMU is unpacked, through an $ORIGIN run-time path.
fn main() {
    println!("cargo:rustc-link-arg-cdylib=-Wl,-rpath,$ORIGIN");
    println!("cargo:rerun-if-changed=build.rs");
}
