//! Plane waves in the 2D packings (docs/theory.md §1.3, §2.5, §2.6, §4.5, §7.2): exact lattice
//! dispersion, long-wave speeds in every direction, the stability bound against the exact
//! highest frequency, and simulated plane-wave speeds.
//!
//! Set-up of the simulations (as tests/waves_common/mod.rs, one dimension lower): a steel strip along the
//! propagation axis, periodic along the wavefront, open at both ends. The outer layer at the
//! start is driven with `v0·sin²(πt/T)` (P: along the axis, S: across it). Two receiver
//! layers ≥ 40 d apart record the layer-averaged velocity every step; the arrival time is the
//! energy centroid `t_c = Σ t v² / Σ v²` over a window that holds the direct pulse and ends
//! before the reflection from the far end. Between the receivers the measured speed is
//! `c_lat = 1/⟨1/v_g⟩` over the power spectrum of the drive, with v_g the group velocity of
//! the lattice branch mapped through velocity Verlet, `ω = (2/Δt) asin(ω_lat Δt/2)` (the
//! theory and the error budget are those of tests/waves_common/mod.rs: MEASUREMENT_TOL = 0.3 % is the
//! measurement alone; the pulse lengths are chosen so that the lattice correction
//! |c_lat − c|/c exceeds it, so a dispersion-free result would fail).
//!
//! Lattice dispersion, derived by hand for propagation along y (normal to the rows, which
//! then move as rigid layers of spacing h) and checked against the general Bloch model
//! below (`closed_forms_along_y`). Hexagonal: h = (√3/2)d, each automaton has two in-row
//! bonds n = (±1, 0) and two bonds n = (±½, ±√3/2) into each adjacent row; S = d/√3,
//! V = (√3/2)d², qS/V = 1/3, so εs_n = (u_{n+1} − u_{n−1})/(2h). Square: h = d, S = d,
//! V = d². With s = k h:
//!
//! * P (u_y, every mode: θ = 0 by the x → −x mirror):   ρω²h² = 4G(1 − cos s) + λ sin² s
//!   (λ → λ* in plane stress). The normal and tangential 2G parts of a bond add to
//!   (2GS/d)Δu whatever its angle.
//! * S, no rotation:                                      ρω²h² = 4G(1 − cos s)  (long wave √2·vs)
//! * S, averaged rotation, Ω_n = Σ r×Δv/Σ r² = −(u_{n+1} − u_{n−1})/(4h) (the central spin):
//!   ρω²h² = G[4(1 − cos s) − sin² s]                                  (long wave vs)
//! * S, own rotation (u_x, θ_z), stiffness K with M = diag(m, J), m = ρV, J = m d²/8:
//!   hexagonal K_uu = (8G/√3)(1 − cos s), |K_uθ| = 2Gd sin s,
//!   K_θθ = (Gd²/√3)(4 + 2cos s) + (4c_b d²/√3)(1 − cos s);
//!   square K_uu = 4G(1 − cos s), |K_uθ| = 2Gd sin s,
//!   K_θθ = d²[G(3 + cos s) + 2c_b(1 − cos s)];
//!   long wave ω² → (K_uu − |K_uθ|²/K_θθ)/m = Gk²/ρ in both (vs).
//!
//! So without rotation the hexagonal packing carries S at √2·vs along y exactly as the
//! homogenised medium σ = λ tr(∇u)𝟙 + 2G(∇u)ᵀ of docs/theory.md §2.6 predicts; the long-wave
//! test checks that in every direction (the second-order fabric of both packings is
//! isotropic, so both are isotropic in the long-wave limit, with and without rotation).

#![allow(dead_code)]
#![allow(clippy::needless_range_loop)]

mod bloch;
mod speed;

// Not every test file uses both.
#[allow(unused_imports)]
pub use bloch::*;
#[allow(unused_imports)]
pub use speed::*;

use crate::record::{Claim, record, slug};
use glam::DVec3;
use mdca::boundary::{Constraints, PrescribedMotion};
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::loading::TimeFunction;
use mdca::material::{self, Material, Plane};
use mdca::rotation::{Inertia, Rotation, RotationMode};
use mdca::system::System;
use std::f64::consts::PI;
use std::fmt::Write;
use std::ops::{Add, Mul, Sub};
use std::time::Instant;

pub const D: f64 = 2.5e-3;

pub const COURANT: f64 = 0.2;

pub const V0: f64 = 1e-3;

pub const MEASUREMENT_TOL: f64 = 3e-3;

pub const MODES: [RotationMode; 3] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
];

pub fn steel() -> Material {
    material::preset("steel").expect("steel preset")
}

pub fn rotation(mode: RotationMode) -> Rotation {
    let g = steel().shear_modulus;
    Rotation {
        mode,
        c_t: g,
        c_b: g,
        inertia: Inertia::Disc,
        alpha_c: g,
        conservative: true,
    }
}
