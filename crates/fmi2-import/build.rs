//! Compiles the variadic FMI 2.0 logger (src/logger.c), which Rust cannot define.

fn main() {
    println!("cargo:rerun-if-changed=src/logger.c");
    cc::Build::new().file("src/logger.c").warnings(true).extra_warnings(true).compile("fmi2_import_logger");
}
