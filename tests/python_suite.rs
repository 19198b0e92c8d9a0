//! Runs the Python test suite (`python3 -m pytest -q python/tests`) from the repository root,
//! so that `cargo test --release` also runs the analytical Lamb tests and the reduced Lamb
//! simulation checked against theory (python/tests/test_lamb_simulation.py). The binary under
//! test is handed over in MDCA_BIN.
//!
//! Needs python3 with numpy, scipy, h5py, pytest, matplotlib, vtk and MDAnalysis
//! (`scripts/install-deps --python` puts them in the repository's .venv); without them the
//! test fails saying so.

use std::process::Command;

const INSTALL: &str = "pip install h5py numpy scipy pytest matplotlib vtk MDAnalysis";

#[test]
fn python_tests_pass() {
    let root = env!("CARGO_MANIFEST_DIR");
    let probe = Command::new("python3")
        .args([
            "-c",
            "import h5py, numpy, scipy, pytest, matplotlib, vtk, MDAnalysis",
        ])
        .output()
        .unwrap_or_else(|e| {
            panic!("python3 is needed for the Python tests but cannot be started ({e}); install Python 3 and run `{INSTALL}`")
        });
    assert!(
        probe.status.success(),
        "python3 cannot import the packages the Python tests need; run `{INSTALL}`\n{}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let out = Command::new("python3")
        .args(["-m", "pytest", "-q", "python/tests"])
        .current_dir(root)
        .env("MDCA_BIN", env!("CARGO_BIN_EXE_mdca"))
        .output()
        .expect("cannot start python3 -m pytest");
    assert!(
        out.status.success(),
        "the Python tests failed (exit {:?})\n--- pytest stdout ---\n{}\n--- pytest stderr ---\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
