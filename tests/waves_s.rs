//! Plane S waves along [001] (sc and FCC, every rotation mode): measured centroid speed
//! against the lattice prediction (tests/waves_common/mod.rs).

mod common;
mod waves_common;

use mdca::rotation::RotationMode;
use std::f64::consts::SQRT_2;
use waves_common::*;

/// The paper's claim (docs/theory.md §2.6): without rotation the S wave travels at √2·vs.
#[test]
fn s_wave_without_rotation_is_root2_vs() {
    let vs = steel().vs();
    let o = check(&sc(
        "S, sc, none",
        RotationMode::None,
        Wave::S,
        SQRT_2 * vs,
        16.0,
    ));
    // Explicitly: not vs.
    assert!(o.c_meas > 1.3 * vs, "c_meas = {} m/s", o.c_meas);
}

/// Without rotation the FCC S wave also travels at √2·vs. The normal and the tangential
/// stiffness of a bond are both 2GS/r, so without rotation the lattice is a lattice of
/// isotropic springs; for a shear wave along z (εv = 0 by the ±n_x symmetry of the
/// neighbours) its long-wave limit is ρc² = (GSr/V) Σ n_z², and the isotropic fabric
/// (rS/2V) Σ n⊗n = 𝟙 makes that 2G on every packing (sc: 6/3 neighbours' worth of n_z²
/// with Sr/V = 1, FCC: 12/3 with Sr/V = 1/2).
#[test]
fn s_wave_fcc_without_rotation_is_root2_vs() {
    let vs = steel().vs();
    let o = check(&fcc(
        "S, fcc, none",
        RotationMode::None,
        Wave::S,
        SQRT_2 * vs,
        20.0,
    ));
    assert!(o.c_meas > 1.3 * vs, "c_meas = {} m/s", o.c_meas);
}

#[test]
fn s_wave_cubic_independent_rotation() {
    check(&sc(
        "S, sc, independent",
        RotationMode::Independent,
        Wave::S,
        steel().vs(),
        24.0,
    ));
}

#[test]
fn s_wave_cubic_averaged_rotation() {
    check(&sc(
        "S, sc, averaged",
        RotationMode::Averaged,
        Wave::S,
        steel().vs(),
        20.0,
    ));
}

#[test]
fn s_wave_fcc_independent_rotation() {
    check(&fcc(
        "S, fcc, independent",
        RotationMode::Independent,
        Wave::S,
        steel().vs(),
        28.0,
    ));
}

#[test]
fn s_wave_fcc_averaged_rotation() {
    check(&fcc(
        "S, fcc, averaged",
        RotationMode::Averaged,
        Wave::S,
        steel().vs(),
        20.0,
    ));
}

#[test]
fn s_wave_fcc_cosserat() {
    check(&fcc(
        "S, fcc, cosserat (alpha_c = G/4)",
        RotationMode::Cosserat,
        Wave::S,
        steel().vs(),
        28.0,
    ));
}

#[test]
fn s_wave_cubic_cosserat() {
    // α_c = G/4: the acoustic branch of the coupled (u_x, φ_y) problem, long-wave speed vs.
    check(&sc(
        "S, sc, cosserat (alpha_c = G/4)",
        RotationMode::Cosserat,
        Wave::S,
        steel().vs(),
        24.0,
    ));
}
