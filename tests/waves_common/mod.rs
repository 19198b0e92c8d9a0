//! Plane-wave speeds of the MCA compared with theory (docs/theory.md §2.6, §4.5, §7).
//!
//! Set-up of every simulation test: a steel bar along z, periodic in x and y (so that a
//! uniformly driven face launches an exact plane wave: every (001) layer moves as a rigid
//! sheet and the bar is a one-dimensional chain of layers), open in z. The z_min layer gets
//! a prescribed velocity `v0·sin²(πt/T)` (P: along z, S: along x). Two receiver layers ≥ 40 d
//! apart record the layer-averaged velocity component at every step; the arrival time at a
//! receiver is the energy centroid `t_c = Σ t v² / Σ v²` over a window that holds the whole
//! direct pulse and ends before the reflection from the far end arrives.
//!
//! Theory. In a lossless linear chain a Bloch wave travels as `V(ω) e^{−i k(ω) z}`, so at a
//! receiver `t_c(z) = t_0 + z ⟨1/v_g⟩` (Parseval with `∂/∂ω` of the phase), the average being
//! over the power spectrum |V(ω)|² that arrives. Between two receivers, the boundary transfer
//! and any linear filter of the recording cancel, and the measured speed is
//! `Δz/Δt_c = c_lat ≡ 1/⟨1/v_g⟩`. The weights used here are |V(ω)|² of the sampled drive (a
//! nearest-neighbour chain with a prescribed end passes the drive spectrum unchanged; for the
//! chains with longer-range coupling the boundary transfer changes the weights at second order,
//! printed as `c_lat(rx)`, computed with the spectrum recorded at the first receiver).
//! `v_g(k)` is the exact group velocity of the lattice *and* of the velocity-Verlet
//! integrator: the central-difference scheme maps the lattice frequency ω_lat(k) to
//! `ω(k) = (2/Δt) asin(ω_lat Δt/2)` (docs/theory.md §7.1). At Δt = 0.2 d/vp this moves c_lat by
//! ≈ 2 % of its lattice dispersion correction; `c_lat(space)` without it is printed too.
//!
//! The lattice dispersion ω_lat(k) along [001] comes from an exact linearised Bloch analysis
//! of the pair law of docs/theory.md §1.4–§1.7, §2.4, §3 (`BlochModel`, written independently of
//! the simulator). For simple cubic (s = k d) it reproduces the closed forms of
//! docs/theory.md §4.5 (checked in `bloch_analysis_reproduces_theory_4_5`, tests/waves_bloch.rs):
//!
//! * P, EV form:               ρω²d² = 4G(1 − cos s) + λ sin² s           (all rotation modes)
//! * S, no rotation:           ρω²d² = 4G(1 − cos s)
//! * S, averaged rotation:     ρω²d² = G[4(1 − cos s) − (1 − cos 2s)/2]
//! * S, own rotation DOF:      acoustic root of the 2×2 problem of §4.5 in (u_x, θ_y),
//!   [a − mω², b; b*, c − Jω²] with a = 4Gd(1 − cos s), b = 2iGd² sin s,
//!   c = d³(G(3 + cos s) + 2c_b(1 − cos s)) (m = ρd³, J = m d²/6).
//!
//! FCC along [001] (derived here; the same algebra done symbolically and checked against
//! `BlochModel` in tests/waves_bloch.rs). The (001) layers are spaced h = d/√2; each automaton has
//! four bonds n = (±1,0,1)/√2, (0,±1,1)/√2 into each adjacent layer and four in-plane bonds;
//! S = d²/(2√2), V = d³/√2, m = ρV, qS/V = 1/4, hence εv_n = (u_{n+1} − u_{n−1})/(2h). With
//! s = k h:
//!
//! * P, any mode (the four inclined bonds of a layer pair exert no net lateral force or moment
//!   and Ω = 0): each bond gives the z-force S(Gδ/d + Gδ/d + λ ε̄v/√2), so
//!   ρω²h² = 4G(1 − cos s) + λ sin² s                                      (the sc law, d → h)
//! * S, no rotation: normal (Ga²δ/d) and tangential (2Gδ(1 − a²/2)/d) x-forces of a bond with
//!   n = (a, b, 1)/√2 add to 2Gδ/d for every bond, so ρω²h² = 4G(1 − cos s) (long wave √2 vs)
//! * S, averaged rotation:     ρω²h² = G[4(1 − cos s) − (1 − cos 2s)/2]   (the sc law, d → h)
//! * S, own rotation DOF: the in-plane bonds add rotational stiffness, and the twist modulus
//!   c_t enters because the inclined pair axes are not ⊥ y. In (u_x, θ_y) the 2×2 problem is
//!   [a − mω², b; b*, c − Jω²] with a = 4√2 Gd(1 − cos s), b = 2iGd² sin s,
//!   c = (√2d³/4)(G(5 + 3 cos s) + (6c_b + 2c_t)(1 − cos s)) (long wave: ω² → (a − |b|²/c)/m
//!   = Gk²/ρ, i.e. vs).
//!
//! Tolerances. `MEASUREMENT_TOL` covers only what the measurement itself can get wrong; the
//! physics (dispersion) is in c_lat. Error budget, every item checked or printed per run:
//! (1) time sampling: ≥ 70 samples per pulse duration; the Riemann sums of the smooth centroid
//!     integrals are spectrally accurate (using every 2nd sample changes c_meas by < 10⁻⁷);
//! (2) window: the last tenth of each window holds < 10⁻⁵ of its energy (asserted); energy
//!     fraction ε at most t_window from the centroid moves it by ≤ ε·t_window, i.e.
//!     ≤ 10⁻⁴ of Δt_c (asserted; ≤ 2.5·10⁻⁵ in practice);
//! (3) boundary transfer: the chains with second-neighbour coupling (EV P wave, averaged S)
//!     or two DOF (own rotation) do not pass the drive spectrum unchanged; a transfer A(ω)
//!     re-weights 1/v_g at second order, ≲ (|A|² − 1 over the band, ~10 %)·(spread of 1/v_g
//!     over the band, ~2 %) ≈ 0.2 %; the actual size is c_lat(rx) − c_lat (printed; ≤ 0.04 %);
//! (4) drive energy above the top of the branch (< 10⁻⁴, asserted) is evanescent, reaches
//!     neither receiver and is excluded from the prediction: it does not bias the result;
//! (5) near field and nonlinearity: receivers are ≥ 40 layers from the source (evanescent
//!     modes decay within a few layers); strain ~ v0/c ≈ 2·10⁻⁷.
//! The sum is dominated by (3): 0.3 %. The pulse durations are chosen so that the lattice
//! correction |c_lat − c|/c is 0.6–1.0 %, larger than the tolerance: a dispersion-free result
//! (c_meas = c) would fail (a). Sharper checks: (c) against c_lat(rx), which removes (3)
//! (`RX_TOL`), and (d) lossless propagation, ∫v²dt equal at both receivers (`ENERGY_TOL`).
//!
//! Sensitivity (checked by running these tests on mutated copies of the simulator): the
//! printed D = 1 − 2G/K (λ_eff = (K − 2G)/3 in the EV form) gives P at 4532 m/s (−23 %, all
//! four P tests fail); a doubled shear modulus in the tangential law gives S at 4.50 km/s
//! with rotation and 6.36 km/s without (+40 %) and an FCC P speed of 6.71 km/s (+14 %; the sc
//! P wave along an axis has no tangential part, so the sc P tests cannot see this one); a
//! one-step lag of the averaged rotation Ω (pass A after the bond update) damps the averaged
//! S wave (∫v² −13 % over 60 layers, c_meas −0.34 % from c_lat) and fails (a), (c) and (d).

#![allow(dead_code)]

mod bloch;
mod speed;

// Not every test file uses both.
#[allow(unused_imports)]
pub use bloch::*;
#[allow(unused_imports)]
pub use speed::*;

use crate::common::{Claim, record, slug};
use glam::{DMat3, DVec3};
use mdca::boundary::{Constraints, PrescribedMotion};
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::loading::TimeFunction;
use mdca::material::{self, Material};
use mdca::rotation::{Inertia, Rotation, RotationMode};
use mdca::system::System;
use std::f64::consts::{PI, SQRT_2};
use std::fmt::Write;
use std::ops::{Add, Mul, Sub};
use std::time::Instant;

/// Automaton size d (m).
pub const D: f64 = 2.5e-3;

/// Time step in units of d/vp (docs/theory.md §0.5, §7.2).
pub const COURANT: f64 = 0.2;

/// Drive amplitude (m/s): strain ~ v0/c ≈ 2e-7, linear.
pub const V0: f64 = 1e-3;

/// Relative measurement tolerance on the centroid speed (see the module comment).
pub const MEASUREMENT_TOL: f64 = 3e-3;

pub fn steel() -> Material {
    material::preset("steel").expect("steel preset")
}
