//! Shared by the integration tests: the packaged FMU (built by the test command).

#![allow(dead_code)]

use fmi2_import::Fmu;
use std::path::PathBuf;

pub fn fmu_path() -> PathBuf {
    let p = hyq_sim::paths::root().join(hyq::package::DEFAULT_FMU);
    assert!(p.is_file(), "{} is missing: run scripts/test.sh (it builds and packages the FMU first)", p.display());
    p
}

pub fn load() -> Fmu {
    Fmu::load(&fmu_path()).expect("the packaged FMU loads")
}
