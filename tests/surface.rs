//! The completed surface (`boundary.surface = "completed"`, mdca::surface) against the
//! continuum: homogeneous uniaxial stress of bars with free lateral faces is an exact
//! equilibrium at any cross-section, and the bar modulus is E (2D: the in-plane Young's
//! modulus) without the 1/N term of the paper's surface. Strains are 1e-4, so geometric
//! nonlinearity is O(1e-4) relative (the small-strain τ too); the tolerances 1e-3 leave a margin of 10.

mod common;

use common::*;
use glam::{DMat3, DVec3};
use mdca::interaction::StepKernels;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::observables::automaton_stress;
use mdca::rotation::RotationMode;
use mdca::surface::SurfaceTreatment;
use mdca::system::System;

const EPS: f64 = 1e-4;
const TOL: f64 = 1e-3;

const MODES: [RotationMode; 4] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
    RotationMode::Cosserat,
];

/// A bar along y (periodic), free in x (and z in 3D), `n` automata across. FCC: a plate
/// (periodic in z too), because at an FCC edge some bond directions are missing on both
/// sides, which no copy can complete (the paper's law stays there; `mdca::surface`).
fn bar(packing: Packing, mode: RotationMode, n: usize, surface: SurfaceTreatment) -> System {
    let (open, per) = (FaceTopology::Open, FaceTopology::Periodic);
    let (layers, z) = match packing {
        Packing::Hexagonal | Packing::Square => ([n, 4, 1], open),
        Packing::Fcc => ([n, 4, 4], per),
        Packing::Cubic => ([n, 4, n], open),
    };
    let lat = Lattice::build(&LatticeSpec {
        packing,
        size: D,
        origin: DVec3::ZERO,
        layers,
        faces: [[open; 2], [per; 2], [z; 2]],
    })
    .unwrap();
    let mut sys = System::from_lattice(&lat, steel(), rotation(mode, packing));
    if packing.is_2d() {
        sys.plane = Some(mdca::material::Plane::Stress);
    }
    if surface == SurfaceTreatment::Completed {
        mdca::surface::complete(&mut sys);
    }
    sys
}

/// Impose the small homogeneous strain e (symmetric) on the bar and its periodic box, with
/// the tangential stress τ = 2G (e n)⊥ of that strain in every bond (no rotation), and
/// compute the forces.
fn impose(sys: &mut System, e: DMat3) {
    let g = sys.material.shear_modulus;
    for i in 0..sys.n_real {
        let x = sys.pos.get(i);
        sys.pos.set(i, x + e * x);
    }
    for s in sys.image_shifts.iter_mut() {
        *s += e * *s;
    }
    mdca::boundary::refresh_ghost_kinematics(sys);
    for b in 0..sys.n_bonds() {
        let n = sys.pair_vector(b).normalize();
        let en = e * n;
        sys.tau.set(b, (en - n * n.dot(en)) * (2.0 * g));
    }
    StepKernels::strain_and_average(sys);
    mdca::boundary::refresh_ghost_strain(sys);
    StepKernels::gather_forces(sys);
}

struct Outcome {
    /// Largest net force on an automaton, over E ε S.
    max_force: f64,
    /// Mean σ_yy over the automata, over E ε (2D: the in-plane modulus).
    modulus_ratio: f64,
}

/// Uniaxial stress along y: the lateral strain −ν' ε that makes σ_xx (and σ_zz) vanish
/// in the interior law.
fn uniaxial_stress(packing: Packing, mode: RotationMode, n: usize, s: SurfaceTreatment) -> Outcome {
    let mut sys = bar(packing, mode, n, s);
    let g = sys.material.shear_modulus;
    let lam = sys.normal_law_lambda();
    let two_d = packing.is_2d();
    // 3D: (2λ + 2G) e + λ ε = 0; 2D: (λ + 2G) e + λ ε = 0.
    let (lateral, modulus) = if two_d {
        (
            -lam / (lam + 2.0 * g),
            4.0 * g * (lam + g) / (lam + 2.0 * g),
        )
    } else {
        (
            -lam / (2.0 * (lam + g)),
            g * (3.0 * lam + 2.0 * g) / (lam + g),
        )
    };
    let e = DMat3::from_diagonal(DVec3::new(
        lateral * EPS,
        EPS,
        if two_d { 0.0 } else { lateral * EPS },
    ));
    impose(&mut sys, e);
    let area = packing.contact_area(D);
    let max_force = (0..sys.n_real)
        .map(|i| sys.force.get(i).length())
        .fold(0.0, f64::max)
        / (modulus * EPS * area);
    let mean_syy = (0..sys.n_real)
        .map(|i| automaton_stress(&sys, i).col(1)[1])
        .sum::<f64>()
        / sys.n_real as f64;
    Outcome {
        max_force,
        modulus_ratio: mean_syy / (modulus * EPS),
    }
}

const PACKINGS: [Packing; 4] = [
    Packing::Cubic,
    Packing::Fcc,
    Packing::Square,
    Packing::Hexagonal,
];

#[test]
fn uniaxial_stress_of_thin_bars_is_exact_with_the_completed_surface() {
    for packing in PACKINGS {
        for mode in MODES {
            // Hexagonal strips narrower than 4 have directions missing on both sides.
            let widths: &[usize] = if packing == Packing::Hexagonal {
                &[4, 5, 6]
            } else {
                &[2, 3, 5]
            };
            for &n in widths {
                let c = uniaxial_stress(packing, mode, n, SurfaceTreatment::Completed);
                let p = uniaxial_stress(packing, mode, n, SurfaceTreatment::Paper);
                println!(
                    "{packing:?} {mode:?} n = {n}: completed max|F|/(EεS) {:.2e}, E_bar/E − 1 {:+.2e}; paper {:.2e}, {:+.2e}",
                    c.max_force,
                    c.modulus_ratio - 1.0,
                    p.max_force,
                    p.modulus_ratio - 1.0
                );
                assert!(
                    c.max_force < TOL,
                    "{packing:?} {mode:?} n = {n}: a net force of {:.2e} E ε S in homogeneous plane stress",
                    c.max_force
                );
                assert!(
                    (c.modulus_ratio - 1.0).abs() < TOL,
                    "{packing:?} {mode:?} n = {n}: bar modulus {:.6} E",
                    c.modulus_ratio
                );
                // Negative control: the paper's surface is not traction-free.
                assert!(p.max_force > 10.0 * TOL, "{packing:?} {mode:?} n = {n}");
            }
        }
    }
}
