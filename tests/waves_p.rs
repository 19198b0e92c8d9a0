//! Plane P waves along [001] (sc and FCC): measured centroid speed against the lattice
//! prediction (tests/waves_common/mod.rs).

mod common;
mod waves_common;

use mdca::rotation::RotationMode;
use waves_common::*;

#[test]
fn p_wave_cubic_no_rotation() {
    check(&sc(
        "P, sc, none",
        RotationMode::None,
        Wave::P,
        steel().vp(),
        20.0,
    ));
}

#[test]
fn p_wave_cubic_independent_rotation() {
    check(&sc(
        "P, sc, independent",
        RotationMode::Independent,
        Wave::P,
        steel().vp(),
        20.0,
    ));
}

#[test]
fn p_wave_cubic_averaged_rotation() {
    check(&sc(
        "P, sc, averaged",
        RotationMode::Averaged,
        Wave::P,
        steel().vp(),
        20.0,
    ));
}

#[test]
fn p_wave_fcc_independent_rotation() {
    check(&fcc(
        "P, fcc, independent",
        RotationMode::Independent,
        Wave::P,
        steel().vp(),
        20.0,
    ));
}
