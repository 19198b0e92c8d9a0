//! The completed surface (`boundary.surface = "completed"`, mdca::surface) against the
//! continuum: homogeneous uniaxial stress of bars with free lateral faces is an exact
//! equilibrium at any cross-section, and the bar modulus is E (2D: the in-plane Young's
//! modulus) without the 1/N term of the paper's surface. Strains are 1e-4, so geometric
//! nonlinearity is O(1e-4) relative (the small-strain τ too); the tolerances 1e-3 leave a margin of 10.

mod common;

use common::*;
use glam::{DMat3, DVec3};
use mdca::interaction::StepKernels;
use mdca::lattice::{FaceTopology, Packing};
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
    let mut sys = system(packing, mode, layers, [[open; 2], [per; 2], [z; 2]]);
    if packing.is_2d() {
        sys.plane = Some(mdca::material::Plane::Stress);
    }
    if surface == SurfaceTreatment::Completed {
        let incomplete = mdca::surface::complete(&mut sys);
        assert_eq!(
            incomplete, 0,
            "{packing:?} n = {n}: every direction completable"
        );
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

#[test]
fn fcc_edges_are_the_automata_that_cannot_be_completed() {
    // An FCC automaton on an edge of a block lacks a bond direction on both sides (for
    // example (+x, −z) and (−x, +z) on the edge x = max, z = max); cubic blocks have none.
    let open = [[FaceTopology::Open; 2]; 3];
    let n = 4;
    let mut fcc = system(Packing::Fcc, RotationMode::Independent, [n; 3], open);
    let fcc_incomplete = mdca::surface::complete(&mut fcc);
    let lat = lattice(Packing::Fcc, [n; 3], open);
    let on_edge = lat
        .grid
        .iter()
        .filter(|g| g.iter().filter(|&&c| c == 0 || c as usize == n - 1).count() >= 2)
        .count();
    assert_eq!(fcc_incomplete, on_edge);
    let mut sc = system(Packing::Cubic, RotationMode::Independent, [n; 3], open);
    assert_eq!(mdca::surface::complete(&mut sc), 0);
}

/// A free block with random velocities and the completed surface.
fn agitated_completed(packing: Packing, mode: RotationMode) -> mdca::integrator::Simulation {
    let layers = if packing.is_2d() { [8, 8, 1] } else { [6; 3] };
    let mut sys = system(packing, mode, layers, [[FaceTopology::Open; 2]; 3]);
    mdca::surface::complete(&mut sys);
    assert!(!sys.completion.is_empty());
    for i in 0..sys.n_real {
        let mut v = random_vec(i, 1) * 2.0;
        let mut w = random_vec(i, 2) * (2.0 / D);
        if packing.is_2d() {
            v.z = 0.0;
            w = DVec3::new(0.0, 0.0, w.z);
        }
        sys.vel.set(i, v);
        if mode.has_own_dof() {
            sys.omega.set(i, w);
        }
    }
    mdca::integrator::Simulation::new(
        sys,
        mdca::boundary::Constraints::default(),
        Vec::new(),
        dt_default(),
    )
}

#[test]
fn completed_free_blocks_conserve_momentum_and_angular_momentum() {
    use mdca::observables::{angular_momentum, linear_momentum};
    for packing in PACKINGS {
        for mode in MODES {
            let mut sim = agitated_completed(packing, mode);
            let s = &sim.sys;
            let scale_p: f64 = (0..s.n_real)
                .map(|i| s.vel.get(i).length() / s.inv_mass[i])
                .sum();
            let scale_l: f64 = (0..s.n_real)
                .map(|i| s.pos.get(i).length() * s.vel.get(i).length() / s.inv_mass[i])
                .sum();
            let (p0, l0) = (linear_momentum(s), angular_momentum(s));
            for _ in 0..500 {
                sim.step().unwrap();
            }
            let dp = (linear_momentum(&sim.sys) - p0).length();
            assert!(dp < 1e-12 * scale_p, "{packing:?} {mode:?}: Δp = {dp:e}");
            if mode != RotationMode::None {
                // The added λ forces lie along the bond: no moment about the centres.
                let dl = (angular_momentum(&sim.sys) - l0).length();
                assert!(dl < 1e-11 * scale_l, "{packing:?} {mode:?}: ΔL = {dl:e}");
            }
        }
    }
}

#[test]
fn completed_surface_runs_do_not_depend_on_the_thread_count() {
    let run = |threads: usize, packing: Packing, mode: RotationMode| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = agitated_completed(packing, mode);
            for _ in 0..100 {
                sim.step().unwrap();
            }
            let bits = |v: Vec<DVec3>| {
                v.iter()
                    .flat_map(|x| x.to_array().map(f64::to_bits))
                    .collect::<Vec<_>>()
            };
            (
                bits(sim.sys.pos.to_vecs()),
                bits(sim.sys.vel.to_vecs()),
                bits(sim.sys.omega.to_vecs()),
                sim.sys
                    .eps_v
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>(),
            )
        })
    };
    for packing in [Packing::Cubic, Packing::Hexagonal] {
        for mode in [RotationMode::Independent, RotationMode::Averaged] {
            assert!(
                run(1, packing, mode) == run(2, packing, mode),
                "{packing:?} {mode:?}: 1 and 2 threads differ"
            );
        }
    }
}

#[test]
fn shear_of_thin_plates_is_exact_with_the_completed_surface() {
    // Pure shear e_xz = γ/2 of a plate periodic in x and z with free faces normal to y (the
    // only faces a shear in x–z leaves traction-free). FCC: the diagonal bonds across the
    // faces carry part of σ_xz, so the paper's surface automata miss it (a 1/N term in the
    // plate's shear modulus); cubic: σ_xz lies on bonds the faces do not cut, so both are
    // exact there.
    let gamma = 1e-4;
    for packing in [Packing::Cubic, Packing::Fcc] {
        for mode in MODES {
            for n in [2, 3, 5] {
                let mut out = Vec::new();
                for s in [SurfaceTreatment::Completed, SurfaceTreatment::Paper] {
                    let (open, per) = (FaceTopology::Open, FaceTopology::Periodic);
                    let faces = [[per; 2], [open; 2], [per; 2]];
                    let mut sys = system(packing, mode, [4, n, 4], faces);
                    if s == SurfaceTreatment::Completed {
                        assert_eq!(mdca::surface::complete(&mut sys), 0);
                    }
                    let e = DMat3::from_cols(
                        DVec3::new(0.0, 0.0, 0.5 * gamma),
                        DVec3::ZERO,
                        DVec3::new(0.5 * gamma, 0.0, 0.0),
                    );
                    impose(&mut sys, e);
                    let g = sys.material.shear_modulus;
                    let scale = g * gamma * packing.contact_area(D);
                    let max_force = (0..sys.n_real)
                        .map(|i| sys.force.get(i).length())
                        .fold(0.0, f64::max)
                        / scale;
                    let mean = (0..sys.n_real)
                        .map(|i| automaton_stress(&sys, i).col(2)[0])
                        .sum::<f64>()
                        / sys.n_real as f64;
                    out.push((max_force, mean / (g * gamma) - 1.0));
                }
                let ((cf, cm), (pf, pm)) = (out[0], out[1]);
                println!(
                    "{packing:?} {mode:?} n = {n}: completed max|F|/(GγS) {cf:.2e}, G_plate/G − 1 {cm:+.2e}; paper {pf:.2e}, {pm:+.2e}"
                );
                assert!(
                    cf < TOL,
                    "{packing:?} {mode:?} n = {n}: net force {cf:.2e} G γ S"
                );
                assert!(
                    cm.abs() < TOL,
                    "{packing:?} {mode:?} n = {n}: G_plate/G − 1 = {cm:.2e}"
                );
                if packing == Packing::Fcc {
                    assert!(
                        pm.abs() > 10.0 * TOL,
                        "{packing:?} {mode:?} n = {n}: paper {pm:.2e}"
                    );
                }
            }
        }
    }
}
