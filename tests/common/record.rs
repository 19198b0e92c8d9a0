//! The measured figures of the physics tests, written for docs/validation.md.
//!
//! Each `record` writes one JSON file `<dir>/<key>.json`, where `dir` is `MDCA_VALIDATION_DIR`
//! or `target/validation`. `python3 -m mdca_tools.validation rust-table` turns the files into
//! the table of docs/validation.md, and CI fails when the committed table differs from the one
//! the tests of the same commit produced. A figure is recorded only after its assertion has
//! passed, so the table never shows a figure that failed its test.

#![allow(dead_code)]

use std::path::PathBuf;

/// One claim checked by a test: `measured` against `reference` (derived from theory or an
/// independent model, named in `reference_from`), within `tolerance` (relative to
/// `reference`, or absolute when the reference is 0).
pub struct Claim<'a> {
    /// Unique, stable, and sorts the table: "group.case".
    pub key: &'a str,
    pub claim: &'a str,
    pub measured: f64,
    pub reference: f64,
    pub reference_from: &'a str,
    pub unit: &'a str,
    pub tolerance: f64,
    /// What else the reader needs (the continuum value next to a lattice reference, …).
    pub note: &'a str,
    /// "tests/file.rs::test_name".
    pub test: &'a str,
}

fn dir() -> PathBuf {
    std::env::var_os("MDCA_VALIDATION_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/validation"))
}

/// "S, sc, cosserat (alpha_c = G/4)" → "s-sc-cosserat-alpha_c-g-4": a key part from a name.
pub fn slug(name: &str) -> String {
    let mut out = String::new();
    for ch in name.chars() {
        if ch.is_ascii_alphanumeric() || ch == '_' {
            out.push(ch.to_ascii_lowercase());
        } else if !out.is_empty() && !out.ends_with('-') {
            out.push('-');
        }
    }
    out.trim_end_matches('-').to_string()
}

/// Write the claim (atomically: a reader never sees half a file).
pub fn record(c: &Claim) {
    assert!(
        c.key
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || "._-".contains(ch)),
        "record key {:?}: use [A-Za-z0-9._-]",
        c.key
    );
    assert!(c.measured.is_finite() && c.reference.is_finite());
    let within = if c.reference == 0.0 {
        c.measured.abs() <= c.tolerance
    } else {
        ((c.measured - c.reference) / c.reference).abs() <= c.tolerance
    };
    assert!(
        within,
        "{}: recorded {} against {} outside the tolerance {:e}: the test must assert before it records",
        c.key, c.measured, c.reference, c.tolerance
    );
    let json = serde_json::json!({
        "key": c.key,
        "claim": c.claim,
        "measured": c.measured,
        "reference": c.reference,
        "reference_from": c.reference_from,
        "unit": c.unit,
        "tolerance": c.tolerance,
        "note": c.note,
        "test": c.test,
    });
    let d = dir();
    std::fs::create_dir_all(&d).expect("create the validation results directory");
    let tmp = d.join(format!(".{}.json.tmp", c.key));
    std::fs::write(&tmp, serde_json::to_string_pretty(&json).unwrap() + "\n")
        .expect("write a validation result");
    std::fs::rename(&tmp, d.join(format!("{}.json", c.key))).expect("rename a validation result");
}
