//! 2D plane waves (square, hexagonal): measured centroid speeds against the lattice
//! prediction (tests/twod_waves_common/mod.rs).

#![allow(clippy::needless_range_loop)]

#[path = "common/record.rs"]
mod record;
mod twod_waves_common;

use mdca::lattice::Packing;
use mdca::material::Plane;
use mdca::rotation::RotationMode;
use std::f64::consts::SQRT_2;
use twod_waves_common::*;

#[test]
fn p_wave_hexagonal_no_rotation() {
    let c = steel().vp();
    check(&along_y(
        "P, hex, none",
        Packing::Hexagonal,
        RotationMode::None,
        Wave::P,
        c,
        20.0,
    ));
}

#[test]
fn p_wave_hexagonal_independent_rotation() {
    let c = steel().vp();
    check(&along_y(
        "P, hex, independent",
        Packing::Hexagonal,
        RotationMode::Independent,
        Wave::P,
        c,
        20.0,
    ));
}

#[test]
fn s_wave_hexagonal_independent_rotation() {
    let c = steel().vs();
    check(&along_y(
        "S, hex, independent",
        Packing::Hexagonal,
        RotationMode::Independent,
        Wave::S,
        c,
        24.0,
    ));
}

#[test]
fn s_wave_hexagonal_averaged_rotation() {
    // The paper's law: its lattice correction (+0.77 %) exceeds the tolerance at this
    // pulse. The conservative law is dispersion-free to O(s²) normal to the rows (Bloch
    // closed forms above): +0.03 % here, too small to tell from c; it is checked along the
    // square axis instead (s_wave_square_averaged_conservative).
    let c = steel().vs();
    check(&Case {
        papers_law: true,
        ..along_y(
            "S, hex, averaged (paper's law)",
            Packing::Hexagonal,
            RotationMode::Averaged,
            Wave::S,
            c,
            20.0,
        )
    });
}

#[test]
fn s_wave_square_averaged_conservative() {
    let c = steel().vs();
    check(&along_y(
        "S, square, averaged",
        Packing::Square,
        RotationMode::Averaged,
        Wave::S,
        c,
        8.0,
    ));
}

/// The paper's 2D close packing without rotation: S at √2·vs (docs/theory.md §2.6).
#[test]
fn s_wave_hexagonal_without_rotation_is_root2_vs() {
    let vs = steel().vs();
    let o = check(&along_y(
        "S, hex, none",
        Packing::Hexagonal,
        RotationMode::None,
        Wave::S,
        SQRT_2 * vs,
        16.0,
    ));
    assert!(o.c_meas > 1.3 * vs, "c_meas = {} m/s", o.c_meas);
}

#[test]
fn s_wave_square_without_rotation_is_root2_vs() {
    let vs = steel().vs();
    let o = check(&along_y(
        "S, square, none",
        Packing::Square,
        RotationMode::None,
        Wave::S,
        SQRT_2 * vs,
        16.0,
    ));
    assert!(o.c_meas > 1.3 * vs, "c_meas = {} m/s", o.c_meas);
}

#[test]
fn p_and_s_waves_square_independent_rotation() {
    let m = steel();
    check(&along_y(
        "P, square, independent",
        Packing::Square,
        RotationMode::Independent,
        Wave::P,
        m.vp(),
        20.0,
    ));
    check(&along_y(
        "S, square, independent",
        Packing::Square,
        RotationMode::Independent,
        Wave::S,
        m.vs(),
        24.0,
    ));
}

#[test]
fn p_wave_hexagonal_plane_stress() {
    // Plane stress: P at √((λ* + 2G)/ρ) = √(E/(ρ(1 − ν²))) = 5386 m/s, not vp.
    let m = steel();
    let c = (m.young_modulus() / (m.density * (1.0 - m.poisson_ratio().powi(2)))).sqrt();
    let mut case = along_y(
        "P, hex, independent, plane stress",
        Packing::Hexagonal,
        RotationMode::Independent,
        Wave::P,
        c,
        20.0,
    );
    case.plane = Plane::Stress;
    let o = check(&case);
    assert!(o.c_meas < 0.95 * m.vp());
}

/// Isotropy in the simulation: along the rows the hexagonal packing carries the same speeds.
#[test]
fn hexagonal_waves_along_the_rows() {
    let m = steel();
    check(&hex_along_x(
        "P, hex along x, none",
        RotationMode::None,
        Wave::P,
        m.vp(),
        40.0,
    ));
    let o = check(&hex_along_x(
        "S, hex along x, none",
        RotationMode::None,
        Wave::S,
        SQRT_2 * m.vs(),
        32.0,
    ));
    assert!(o.c_meas > 1.3 * m.vs());
    check(&hex_along_x(
        "S, hex along x, independent",
        RotationMode::Independent,
        Wave::S,
        m.vs(),
        48.0,
    ));
}
