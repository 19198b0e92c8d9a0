//! Two-dimensional packings (square, hexagonal; docs/theory.md §1.3, §2.5, §2.6, §3c): Voronoi
//! data, homogeneous deformations against plane-strain and plane-stress elasticity, rotation
//! modes, in-plane kinematics and the invariants of the 3D tests.
//!
//! Statics: interior automata of a free block under a kinematically imposed affine motion
//! (as tests/statics.rs). Strains are 1e-4, so geometric nonlinearity is O(1e-4) relative;
//! the tolerance 2e-3 leaves a margin of 20 while catching any modulus error above 0.2 %
//! (the smallest modulus difference tested here, λ* vs λ, is 43 %).
//!
//! Plane-stress expectations (λ* = 2Gλ/(λ + 2G), E/(1 − ν²) = λ* + 2G, ν = λ*/(λ* + 2G)):
//! * uniaxial strain (ε_xx = ε, ε_yy = 0): σxx = (λ* + 2G)ε = 4G(λ+G)/(λ+2G)·ε = E/(1−ν²)·ε,
//!   σyy = λ*ε = νE/(1−ν²)·ε (not zero: the lateral strain is held);
//! * uniaxial stress (ε_xx = ε, ε_yy = −νε): σxx = Eε, σyy = 0.
//!
//! Plane strain (λ unchanged): uniaxial strain σxx = (λ+2G)ε, σyy = λε, σzz = λε; uniaxial
//! stress (ε_yy = −ν/(1−ν)·ε): σxx = E/(1−ν²)·ε, σyy = 0, σzz = νσxx.

#![allow(clippy::needless_range_loop)]

mod common;

use common::{D, noise, steel};
use glam::{DMat3, DVec3};
use mdca::boundary::Constraints;
use mdca::integrator::{Simulation, stability_estimate};
use mdca::interaction::StepKernels;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::material::Plane;
use mdca::observables::{
    angular_momentum, automaton_stress, energies, linear_momentum, symmetric_stress,
};
use mdca::rotation::{Inertia, Rotation, RotationMode};
use mdca::system::System;

const TOL: f64 = 2e-3;
const STEPS: usize = 20;
const PACKINGS: [Packing; 2] = [Packing::Square, Packing::Hexagonal];
const MODES: [RotationMode; 3] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
];

fn rotation(mode: RotationMode) -> Rotation {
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

/// Grid layers of a 2D block about `rows` automata high and as wide (hexagonal: two grid
/// columns of d/2 per automaton of a row).
fn layers(p: Packing, rows: usize) -> [usize; 3] {
    match p {
        // Even counts (periodic hexagonal axes need them), rows·(2/√3) rows for a square block.
        Packing::Hexagonal => [
            2 * rows,
            2 * (rows as f64 / 3f64.sqrt()).round() as usize,
            1,
        ],
        _ => [rows, rows, 1],
    }
}

fn lattice(p: Packing, l: [usize; 3], faces: FaceTopology) -> Lattice {
    Lattice::build(&LatticeSpec {
        packing: p,
        size: D,
        origin: DVec3::ZERO,
        layers: l,
        faces: [[faces; 2], [faces; 2], [FaceTopology::Open; 2]],
    })
    .unwrap()
}

fn system(p: Packing, mode: RotationMode, l: [usize; 3], faces: FaceTopology) -> System {
    System::from_lattice(&lattice(p, l, faces), steel(), rotation(mode))
}

struct Block {
    sys: System,
    interior: Vec<usize>,
}

/// A free block; `interior` holds automata whose neighbours all have complete shells (two
/// automaton layers from every face: 4 grid columns of d/2 for hexagonal along x).
fn block(p: Packing, mode: RotationMode, plane: Plane) -> Block {
    let l = layers(p, 10);
    let lat = lattice(p, l, FaceTopology::Open);
    let mut sys = System::from_lattice(&lat, steel(), rotation(mode));
    assert_eq!(sys.plane, Some(Plane::Strain), "2D default");
    sys.plane = Some(plane);
    let mx = if p == Packing::Hexagonal { 4 } else { 2 };
    let interior: Vec<usize> = lat
        .grid
        .iter()
        .enumerate()
        .filter(|(_, g)| {
            g[0] as usize >= mx
                && g[0] as usize + mx < l[0]
                && g[1] >= 2
                && g[1] as usize + 2 < l[1]
        })
        .map(|(i, _)| i)
        .collect();
    assert!(interior.len() >= 20, "{p:?}: {}", interior.len());
    Block { sys, interior }
}

fn dt() -> f64 {
    0.2 * D / steel().vp()
}

/// Impose v = L (x − c) and, with an own rotational DOF, ω = spin, for `STEPS` steps.
fn drive_affine(sys: &mut System, l: DMat3, spin: DVec3) {
    let dt = dt();
    let c = sys.pos.head(sys.n_real).iter().sum::<DVec3>() / sys.n_real as f64;
    for _ in 0..STEPS {
        for i in 0..sys.n_real {
            sys.vel.set(i, l * (sys.pos.get(i) - c));
            if sys.rotation.mode.has_own_dof() {
                sys.omega.set(i, spin);
            }
            sys.pos.add(i, sys.vel.get(i) * dt);
        }
        StepKernels::strain_and_average(sys);
        StepKernels::update_bonds(sys, dt);
    }
    StepKernels::strain_and_average(sys);
    StepKernels::gather_forces(sys);
}

/// Velocity gradient with entries (row α, col β) = ∂v_α/∂x_β.
fn gradient(entries: &[(usize, usize, f64)]) -> DMat3 {
    let mut cols = [[0.0; 3]; 3];
    for &(a, b, v) in entries {
        cols[b][a] = v;
    }
    DMat3::from_cols_array_2d(&cols)
}

/// σ^{αβ} (face normal α, force component β) of automaton i.
fn sigma(sys: &System, i: usize, a: usize, b: usize) -> f64 {
    automaton_stress(sys, i).col(b)[a]
}

/// Every in-plane component (and the zero out-of-plane ones) of the Love–Weber tensor, and
/// the σzz of the stress output.
fn check_stress(blk: &Block, expected: [[f64; 2]; 2], zz: f64, scale: f64, what: &str) {
    for &i in &blk.interior {
        for a in 0..3 {
            for b in 0..3 {
                let want = if a < 2 && b < 2 { expected[a][b] } else { 0.0 };
                let s = sigma(&blk.sys, i, a, b);
                assert!(
                    (s - want).abs() <= TOL * scale,
                    "{what}: automaton {i} σ[{a}][{b}] = {s:.6e}, expected {want:.6e}"
                );
            }
        }
        let s = symmetric_stress(&blk.sys, i)[2];
        assert!(
            (s - zz).abs() <= TOL * scale,
            "{what}: automaton {i} σzz = {s:.6e}, expected {zz:.6e}"
        );
    }
}

fn rate(strain: f64) -> f64 {
    strain / (STEPS as f64 * dt())
}

#[test]
fn voronoi_identity_of_the_built_system() {
    // (1/V) Σ q S n⊗n = 𝟙₂ with the system's own V, S and bond vectors (q = r/2).
    for p in PACKINGS {
        let blk = block(p, RotationMode::None, Plane::Strain);
        let s = &blk.sys;
        assert!((1.0 / s.inv_volume[0] - p.cell_volume(D)).abs() < 1e-18);
        let (v_want, s_want) = match p {
            Packing::Square => (D * D, D),
            _ => (0.75f64.sqrt() * D * D, D / 3f64.sqrt()),
        };
        assert!((p.cell_volume(D) / v_want - 1.0).abs() < 1e-15);
        assert!((p.contact_area(D) / s_want - 1.0).abs() < 1e-15);
        assert!((1.0 / s.inv_mass[0] - steel().density * v_want).abs() < 1e-12);
        assert!(
            (1.0 / s.inv_inertia[0] - steel().density * v_want * D * D / 8.0).abs() < 1e-18,
            "disc inertia"
        );
        for &i in &blk.interior {
            let mut t = DMat3::ZERO;
            for (b, _) in s.bonds_of(i) {
                let r = s.pair_vector(b);
                let n = r / r.length();
                t += DMat3::from_cols(n * n.x, n * n.y, n * n.z) * (0.5 * r.length() * s.area[b]);
            }
            t *= s.inv_volume[i];
            let want = DMat3::from_diagonal(DVec3::new(1.0, 1.0, 0.0));
            assert!(
                (t - want).abs().to_cols_array().iter().all(|&e| e < 1e-12),
                "{p:?} {i}: {t}"
            );
        }
    }
}

#[test]
fn uniaxial_strain_plane_strain_and_plane_stress() {
    let m = steel();
    let (g, lam) = (m.shear_modulus, m.lambda());
    let lam_star = 2.0 * g * lam / (lam + 2.0 * g);
    let eps = 1e-4;
    for p in PACKINGS {
        for mode in MODES {
            for plane in [Plane::Strain, Plane::Stress] {
                let mut blk = block(p, mode, plane);
                drive_affine(&mut blk.sys, gradient(&[(0, 0, rate(eps))]), DVec3::ZERO);
                let (l, zz) = match plane {
                    Plane::Strain => (lam, lam * eps),
                    Plane::Stress => (lam_star, 0.0),
                };
                let c11 = (l + 2.0 * g) * eps;
                check_stress(
                    &blk,
                    [[c11, 0.0], [0.0, l * eps]],
                    zz,
                    c11,
                    &format!("{p:?} {mode:?} plane {plane:?} uniaxial strain"),
                );
                let i = blk.interior[0];
                println!(
                    "{p:?} {mode:?} plane {plane:?}: σxx/ε = {:.4} GPa (expected {:.4}), σyy/ε = {:.4} GPa (expected {:.4}), σzz/ε = {:.4} GPa",
                    sigma(&blk.sys, i, 0, 0) / eps / 1e9,
                    (l + 2.0 * g) / 1e9,
                    sigma(&blk.sys, i, 1, 1) / eps / 1e9,
                    l / 1e9,
                    symmetric_stress(&blk.sys, i)[2] / eps / 1e9
                );
            }
        }
    }
}

#[test]
fn uniaxial_stress_gives_zero_lateral_stress() {
    // ε_yy = −ν'ε with ν' = ν (plane stress) or ν/(1 − ν) (plane strain): σyy = 0 and
    // σxx = E'ε with E' = E (plane stress) or E/(1 − ν²) (plane strain).
    let m = steel();
    let (e, nu) = (m.young_modulus(), m.poisson_ratio());
    let eps = 1e-4;
    for p in PACKINGS {
        for plane in [Plane::Strain, Plane::Stress] {
            let (nu2, e2, zz) = match plane {
                Plane::Strain => (nu / (1.0 - nu), e / (1.0 - nu * nu), nu),
                Plane::Stress => (nu, e, 0.0),
            };
            let mut blk = block(p, RotationMode::Independent, plane);
            drive_affine(
                &mut blk.sys,
                gradient(&[(0, 0, rate(eps)), (1, 1, -nu2 * rate(eps))]),
                DVec3::ZERO,
            );
            check_stress(
                &blk,
                [[e2 * eps, 0.0], [0.0, 0.0]],
                zz * e2 * eps,
                e2 * eps,
                &format!("{p:?} plane {plane:?} uniaxial stress"),
            );
            let i = blk.interior[0];
            println!(
                "{p:?} plane {plane:?} uniaxial stress: σxx/ε = {:.4} GPa (E' = {:.4}), σyy/σxx = {:.2e}",
                sigma(&blk.sys, i, 0, 0) / eps / 1e9,
                e2 / 1e9,
                sigma(&blk.sys, i, 1, 1) / sigma(&blk.sys, i, 0, 0)
            );
        }
    }
}

#[test]
fn areal_strain_gives_the_2d_bulk_modulus() {
    // ε_xx = ε_yy = ε: σ = 2(λ + G)ε (plane strain), 2(λ* + G)ε (plane stress); εs = 2ε.
    let m = steel();
    let eps = 1e-4;
    for p in PACKINGS {
        for plane in [Plane::Strain, Plane::Stress] {
            let mut blk = block(p, RotationMode::Averaged, plane);
            let (g, lam) = (m.shear_modulus, m.lambda());
            let l = match plane {
                Plane::Strain => lam,
                Plane::Stress => 2.0 * g * lam / (lam + 2.0 * g),
            };
            drive_affine(
                &mut blk.sys,
                gradient(&[(0, 0, rate(eps)), (1, 1, rate(eps))]),
                DVec3::ZERO,
            );
            let s = 2.0 * (l + m.shear_modulus) * eps;
            let zz = if plane == Plane::Strain {
                2.0 * m.lambda() * eps
            } else {
                0.0
            };
            check_stress(
                &blk,
                [[s, 0.0], [0.0, s]],
                zz,
                s,
                &format!("{p:?} {plane:?} areal"),
            );
            let i = blk.interior[0];
            assert!(
                (blk.sys.eps_v[i] - 2.0 * eps).abs() < 1e-3 * eps,
                "εs = {}",
                blk.sys.eps_v[i]
            );
        }
    }
}

#[test]
fn simple_shear_slope_is_g_with_rotation_and_2g_without() {
    // u_x = γ y: without rotation σ_yx = 2Gγ, σ_xy = 0 (docs/theory.md §2.6); with rotation
    // σ_xy = σ_yx = Gγ (automata turned by −γ/2 about z: imposed in mode independent,
    // computed from the neighbours in mode averaged).
    let g = steel().shear_modulus;
    let gamma = 1e-4;
    for p in PACKINGS {
        for mode in MODES {
            let mut blk = block(p, mode, Plane::Strain);
            drive_affine(
                &mut blk.sys,
                gradient(&[(0, 1, rate(gamma))]),
                DVec3::new(0.0, 0.0, -0.5 * rate(gamma)),
            );
            let expected = if mode == RotationMode::None {
                [[0.0, 0.0], [2.0 * g * gamma, 0.0]]
            } else {
                [[0.0, g * gamma], [g * gamma, 0.0]]
            };
            check_stress(
                &blk,
                expected,
                0.0,
                g * gamma,
                &format!("{p:?} {mode:?} simple shear"),
            );
            let i = blk.interior[0];
            println!(
                "{p:?} {mode:?}: σyx/γ = {:.4} GPa, σxy/γ = {:.4} GPa (G = {:.4} GPa)",
                sigma(&blk.sys, i, 1, 0) / gamma / 1e9,
                sigma(&blk.sys, i, 0, 1) / gamma / 1e9,
                g / 1e9
            );
            if mode == RotationMode::Averaged {
                // Ω = Σ r² ω_ij / Σ r² reproduces the continuum spin −γ̇/2.
                let w = blk.sys.omega.get(i);
                assert!(
                    (w.z + 0.5 * rate(gamma)).abs() < 1e-6 * rate(gamma)
                        && w.x == 0.0
                        && w.y == 0.0,
                    "Ω = {w}"
                );
            }
        }
    }
}

#[test]
fn rotation_by_half_the_shear_angle_is_the_equilibrium() {
    // With θ = −γ/2 the interior moments vanish; without rotation they turn the automaton
    // negatively (so this test can fail).
    let g = steel().shear_modulus;
    let gamma = 1e-4;
    for p in PACKINGS {
        let scale = g * gamma * D * D;
        let mut turned = block(p, RotationMode::Independent, Plane::Strain);
        drive_affine(
            &mut turned.sys,
            gradient(&[(0, 1, rate(gamma))]),
            DVec3::new(0.0, 0.0, -0.5 * rate(gamma)),
        );
        let mut fixed = block(p, RotationMode::Independent, Plane::Strain);
        drive_affine(
            &mut fixed.sys,
            gradient(&[(0, 1, rate(gamma))]),
            DVec3::ZERO,
        );
        for &i in &turned.interior {
            let m = turned.sys.moment.get(i).length();
            assert!(m < TOL * scale, "{p:?}: |M| = {m:e} at θ = −γ/2");
        }
        let m0 = fixed.sys.moment.get(fixed.interior[0]).z;
        assert!(m0 < -0.1 * scale, "{p:?}: M_z = {m0:e} at θ = 0");
    }
}

#[test]
fn rigid_rotation_is_stress_free_except_without_rotation() {
    let g = steel().shear_modulus;
    let angle = 0.05;
    for p in PACKINGS {
        for mode in MODES {
            let mut blk = block(p, mode, Plane::Strain);
            let sys = &mut blk.sys;
            let dt = dt();
            let steps = 500;
            let x0: Vec<DVec3> = sys.pos.head(sys.n_real);
            let c = x0.iter().sum::<DVec3>() / x0.len() as f64;
            let w = angle / (steps as f64 * dt);
            for k in 1..=steps {
                let q = glam::DQuat::from_rotation_z(angle * k as f64 / steps as f64);
                for i in 0..sys.n_real {
                    let x = c + q * (x0[i] - c);
                    sys.vel.set(i, (x - sys.pos.get(i)) / dt);
                    sys.pos.set(i, x);
                    if mode.has_own_dof() {
                        sys.omega.set(i, DVec3::Z * w);
                    }
                }
                StepKernels::strain_and_average(sys);
                StepKernels::update_bonds(sys, dt);
            }
            StepKernels::strain_and_average(sys);
            StepKernels::gather_forces(sys);
            let worst = blk
                .interior
                .iter()
                .map(|&i| {
                    let s = automaton_stress(&blk.sys, i);
                    (0..3)
                        .map(|b| s.col(b).abs().max_element())
                        .fold(0.0, f64::max)
                })
                .fold(0.0, f64::max);
            println!(
                "{p:?} {mode:?}: max |σ| after a rigid rotation of {angle} rad = {worst:.3e} Pa (2G·angle = {:.3e})",
                2.0 * g * angle
            );
            if mode == RotationMode::None {
                assert!(worst > 0.5 * g * angle, "{p:?}: {worst:e}");
            } else {
                assert!(worst < 1e-6 * g * angle, "{p:?} {mode:?}: {worst:e}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Dynamics: in-plane motion and invariants.

/// A 2D block with random in-plane velocities (m/s) and, with an own DOF, random ω_z.
fn agitated(
    p: Packing,
    mode: RotationMode,
    rows: usize,
    faces: FaceTopology,
    v: f64,
) -> Simulation {
    let mut sys = system(p, mode, layers(p, rows), faces);
    for i in 0..sys.n_real {
        sys.vel
            .set(i, DVec3::new(noise(i, 1), noise(i, 2), 0.0) * v);
        if mode.has_own_dof() {
            sys.omega.set(i, DVec3::new(0.0, 0.0, noise(i, 3) * v / D));
        }
    }
    Simulation::new(sys, Constraints::default(), Vec::new(), dt())
}

#[test]
fn motion_stays_in_the_plane() {
    // Forces in the plane and moments along z exactly (the z components are products with
    // exact zeros), for every mode and both plane models.
    for p in PACKINGS {
        for mode in MODES {
            for plane in [Plane::Strain, Plane::Stress] {
                let mut sim = agitated(p, mode, 8, FaceTopology::Open, 2.0);
                sim.sys.plane = Some(plane);
                for _ in 0..200 {
                    sim.step().unwrap();
                }
                let s = &sim.sys;
                assert!(s.force.iter().any(|f| f.length() > 0.0));
                for i in 0..s.n_real {
                    assert_eq!(s.force.get(i).z, 0.0, "{p:?} {mode:?}");
                    assert_eq!(s.pos.get(i).z, 0.0);
                    assert_eq!(s.vel.get(i).z, 0.0);
                    assert_eq!(s.moment.get(i).x, 0.0);
                    assert_eq!(s.moment.get(i).y, 0.0);
                    assert_eq!(s.omega.get(i).x, 0.0);
                    assert_eq!(s.omega.get(i).y, 0.0);
                }
                for b in 0..s.n_bonds() {
                    assert_eq!(s.tau.get(b).z, 0.0);
                }
                if mode == RotationMode::Independent {
                    assert!(s.moment.iter().any(|m| m.z != 0.0));
                }
            }
        }
    }
}

#[test]
fn momentum_and_angular_momentum_are_conserved() {
    for p in PACKINGS {
        for mode in MODES {
            let mut sim = agitated(p, mode, 10, FaceTopology::Open, 2.0);
            let p0 = linear_momentum(&sim.sys);
            let l0 = angular_momentum(&sim.sys);
            let n = sim.sys.n_real;
            let scale_p: f64 = (0..n)
                .map(|i| sim.sys.vel.get(i).length() / sim.sys.inv_mass[i])
                .sum();
            let scale_l: f64 = (0..n)
                .map(|i| {
                    sim.sys.pos.get(i).length() * sim.sys.vel.get(i).length() / sim.sys.inv_mass[i]
                })
                .sum();
            for _ in 0..500 {
                sim.step().unwrap();
            }
            let dp = (linear_momentum(&sim.sys) - p0).length();
            let dl = (angular_momentum(&sim.sys) - l0).length();
            println!(
                "{p:?} {mode:?}: |Δp|/Σ|p| = {:.2e}, |ΔL|/Σ|L| = {:.2e}",
                dp / scale_p,
                dl / scale_l
            );
            assert!(dp < 1e-12 * scale_p, "{p:?} {mode:?}: Δp = {dp:e}");
            if mode != RotationMode::None {
                // Averaged: the Ω-reaction carries the moments of the tangential forces.
                assert!(dl < 1e-11 * scale_l, "{p:?} {mode:?}: ΔL = {dl:e}");
            }
        }
        // The paper's law of the averaged mode discards those moments (docs/theory.md §3c): L
        // is not exactly conserved, which guards the test above against being vacuous.
        let mut sim = agitated(p, RotationMode::Averaged, 10, FaceTopology::Open, 2.0);
        sim.sys.set_conservative(false);
        let mut sim = Simulation::new(sim.sys, sim.constraints, sim.loads, sim.dt);
        let l0 = angular_momentum(&sim.sys);
        for _ in 0..500 {
            sim.step().unwrap();
        }
        let dl = (angular_momentum(&sim.sys) - l0).length();
        assert!(
            dl > 1e-9 * l0.length().max(1e-30),
            "{p:?} paper's law: ΔL = {dl:e}"
        );
    }
}

#[test]
fn energy_drift_of_an_undamped_2d_block() {
    // docs/theory.md §7.2: drift < 1 % over 10⁴ steps at Δt = 0.2 d/vp, measured as the change
    // of the mean over the first and the last 1000 steps (the full-step energy of velocity
    // Verlet oscillates about the shadow energy). Free faces in every mode (10⁵ steps in
    // tests/energy_free.rs).
    for p in PACKINGS {
        for mode in MODES {
            for plane in [Plane::Strain, Plane::Stress] {
                if plane == Plane::Stress && mode != RotationMode::Independent {
                    continue;
                }
                let mut sim = agitated(p, mode, 10, FaceTopology::Open, 1.0);
                sim.sys.plane = Some(plane);
                let e0 = energies(&sim.sys).total();
                let mut samples = Vec::new();
                for k in 0..10_000 {
                    sim.step().unwrap();
                    if k % 10 == 0 {
                        samples.push(energies(&sim.sys).total());
                    }
                }
                let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
                let (first, last) = (mean(&samples[..100]), mean(&samples[samples.len() - 100..]));
                let drift = (last - first) / first;
                let max_dev = samples
                    .iter()
                    .map(|e| ((e - e0) / e0).abs())
                    .fold(0.0, f64::max);
                println!(
                    "{p:?} {mode:?} {plane:?}: E0 = {e0:.6e} J/m, drift {drift:.3e}, max deviation {max_dev:.3e}"
                );
                assert!(drift.abs() < 0.01, "{p:?} {mode:?}: drift {drift}");
                assert!(max_dev < 0.05, "{p:?} {mode:?}: max deviation {max_dev}");
            }
        }
    }
}

#[test]
fn one_and_two_threads_give_bit_identical_results() {
    let run = |threads: usize, p: Packing, m: RotationMode| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = agitated(p, m, 80, FaceTopology::Periodic, 2.0);
            assert!(sim.sys.n_real >= 6000);
            for _ in 0..100 {
                sim.step().unwrap();
            }
            let e = energies(&sim.sys).total();
            (
                sim.sys.pos.to_vecs(),
                sim.sys.vel.to_vecs(),
                sim.sys.omega.to_vecs(),
                sim.sys.tau.to_vecs(),
                e,
            )
        })
    };
    let bits = |v: &[DVec3]| {
        v.iter()
            .flat_map(|x| x.to_array().map(f64::to_bits))
            .collect::<Vec<_>>()
    };
    for p in PACKINGS {
        for m in MODES {
            let a = run(1, p, m);
            let b = run(2, p, m);
            assert!(bits(&a.0) == bits(&b.0), "{p:?} {m:?}: positions differ");
            assert!(bits(&a.1) == bits(&b.1), "{p:?} {m:?}: velocities differ");
            assert!(bits(&a.2) == bits(&b.2), "{p:?} {m:?}: ω differ");
            assert!(bits(&a.3) == bits(&b.3), "{p:?} {m:?}: τ differ");
            assert_eq!(a.4.to_bits(), b.4.to_bits(), "{p:?} {m:?}: energies differ");
        }
    }
}

#[test]
fn stability_estimate_counts_2d_neighbours() {
    // The Gershgorin row sums use the bonds of each automaton: 4 (square) or 6 (hexagonal)
    // in-plane neighbours, the 2D cell mass, the disc inertia, and λ* in plane stress.
    let m = steel();
    let (g, lam) = (m.shear_modulus, m.lambda());
    for p in PACKINGS {
        let mut sys = system(
            p,
            RotationMode::Independent,
            layers(p, 8),
            FaceTopology::Periodic,
        );
        let (s, v) = (p.contact_area(D), p.cell_volume(D));
        let mass = m.density * v;
        let z = p.coordination() as f64;
        let est = stability_estimate(&sys);
        let wt = (2.0 * z * s * (lam + 2.0 * g) / D / mass).sqrt();
        let kt = 2.0 * g * s / D;
        let wr = (2.0 * z * (0.25 * D * D * kt + s * D * g) / (mass * D * D / 8.0)).sqrt();
        assert!((est.omega_translation / wt - 1.0).abs() < 1e-12, "{p:?}");
        assert!((est.omega_rotation / wr - 1.0).abs() < 1e-12, "{p:?}");
        println!(
            "{p:?}: Gershgorin limit {:.4} d/vp (translation {:.4}, rotation {:.4})",
            2.0 / wt.max(wr) * m.vp() / D,
            2.0 / wt * m.vp() / D,
            2.0 / wr * m.vp() / D
        );
        sys.plane = Some(Plane::Stress);
        let ls = 2.0 * g * lam / (lam + 2.0 * g);
        let est = stability_estimate(&sys);
        let wt = (2.0 * z * s * (ls + 2.0 * g) / D / mass).sqrt();
        assert!(
            (est.omega_translation / wt - 1.0).abs() < 1e-12,
            "{p:?} stress"
        );
    }
}

#[test]
fn fast_kernels_match_the_reference_in_2d() {
    // The fast kernels against the plain reference of docs/theory.md
    // (src/interaction/reference.rs)
    // on 2D blocks with symmetry ghosts at x_min and y_min, in plane strain and plane stress.
    use mdca::interaction::reference;
    let max_len = |v: &[DVec3]| v.iter().map(|x| x.length()).fold(0.0, f64::max);
    let max_diff = |a: &[DVec3], b: &[DVec3]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (*x - *y).length())
            .fold(0.0, f64::max)
    };
    for p in PACKINGS {
        for mode in MODES {
            for plane in [Plane::Strain, Plane::Stress] {
                let lat = Lattice::build(&LatticeSpec {
                    packing: p,
                    size: D,
                    origin: DVec3::ZERO,
                    layers: layers(p, 6),
                    faces: [
                        [FaceTopology::Symmetry, FaceTopology::Open],
                        [FaceTopology::Symmetry, FaceTopology::Open],
                        [FaceTopology::Open; 2],
                    ],
                })
                .unwrap();
                assert!(!lat.ghosts.is_empty());
                let mut sys = System::from_lattice(&lat, steel(), rotation(mode));
                sys.plane = Some(plane);
                for i in 0..sys.n_real {
                    sys.vel
                        .set(i, DVec3::new(noise(i, 1), noise(i, 2), 0.0) * 5.0);
                    if mode.has_own_dof() {
                        sys.omega
                            .set(i, DVec3::new(0.0, 0.0, noise(i, 3) * 5.0 / D));
                    }
                }
                let cons = Constraints {
                    on_plane: lat.on_plane.clone(),
                    ..Default::default()
                };
                let mut sim = Simulation::new(sys, cons, Vec::new(), dt());
                for _ in 0..30 {
                    sim.step().unwrap();
                }
                let dt = sim.dt;
                let mut fast = sim.sys.clone();
                for i in 0..fast.n_real {
                    let v = fast.vel.get(i);
                    fast.pos.add(i, v * dt);
                }
                mdca::boundary::refresh_ghost_kinematics(&mut fast);
                StepKernels::strain_and_average(&mut fast);
                mdca::boundary::refresh_ghost_strain(&mut fast);
                let mut slow = fast.clone();
                StepKernels::update_bonds(&mut fast, dt);
                reference::update_bonds(&mut slow, dt);
                let scale = max_len(&slow.tau.to_vecs());
                let d_tau = max_diff(&fast.tau.to_vecs(), &slow.tau.to_vecs());
                assert!(
                    scale > 0.0 && d_tau < 1e-10 * scale,
                    "{p:?} {mode:?}: τ differs by {d_tau:e} of {scale:e}"
                );
                StepKernels::gather_forces(&mut fast);
                let (f_ref, m_ref) = reference::forces(&fast);
                let n = fast.n_real;
                let df = max_diff(&fast.force.head(n), &f_ref);
                assert!(
                    df < 1e-10 * max_len(&f_ref),
                    "{p:?} {mode:?} {plane:?}: forces"
                );
                if mode.has_own_dof() {
                    let dm = max_diff(&fast.moment.head(n), &m_ref);
                    assert!(dm < 1e-10 * max_len(&m_ref), "{p:?} {plane:?}: moments");
                }
            }
        }
    }
}

#[test]
fn square_packing_equals_a_z_invariant_cubic_slab() {
    // A 3D simple-cubic slab, periodic in z, moving identically in every z layer is a plane-
    // strain square packing: the z bonds are unstrained and unsheared, εv = εxx + εyy, and per
    // unit thickness S = d²/d, V = d³/d, m = ρd³/d. So the 2D model (its own lattice, cell
    // data, free faces, symmetry ghosts, point load, modes) must reproduce the validated 3D
    // engine to round-off. Lamb-like set-up: mirror at x_min, a sine-dome line load at the
    // corner, 300 steps.
    use mdca::loading::{ForceLoad, TimeFunction};
    use std::collections::HashMap;
    let m = steel();
    let (nx, ny) = (14, 10);
    for mode in MODES {
        let build = |p: Packing, l: [usize; 3], z: FaceTopology| {
            Lattice::build(&LatticeSpec {
                packing: p,
                size: D,
                origin: DVec3::ZERO,
                layers: l,
                faces: [
                    [FaceTopology::Symmetry, FaceTopology::Open],
                    [FaceTopology::Open; 2],
                    [z; 2],
                ],
            })
            .unwrap()
        };
        let lat2 = build(Packing::Square, [nx, ny, 1], FaceTopology::Open);
        let lat3 = build(Packing::Cubic, [nx, ny, 3], FaceTopology::Periodic);
        let mut rot3 = rotation(mode);
        rot3.inertia = Inertia::Value(m.density * D * D * D * D * D / 8.0);
        let sys2 = System::from_lattice(&lat2, m, rotation(mode));
        let sys3 = System::from_lattice(&lat3, m, rot3);
        let f2 = 4e6; // N/m
        let pulse = TimeFunction::SineDome { duration: 5e-6 };
        let load2 = ForceLoad {
            automata: vec![0],
            force: DVec3::Y * f2,
            function: pulse,
            start: 0.0,
        };
        let column: Vec<u32> = (0..lat3.n_real as u32)
            .filter(|&i| lat3.grid[i as usize][0] == 0 && lat3.grid[i as usize][1] == 0)
            .collect();
        assert_eq!(column.len(), 3);
        let load3 = ForceLoad {
            automata: column,
            force: DVec3::Y * (f2 * D),
            function: pulse,
            start: 0.0,
        };
        let mut a = Simulation::new(sys2, Constraints::default(), vec![load2], dt());
        let mut b = Simulation::new(sys3, Constraints::default(), vec![load3], dt());
        for _ in 0..300 {
            a.step().unwrap();
            b.step().unwrap();
        }
        let index2: HashMap<[u32; 2], usize> = lat2
            .grid
            .iter()
            .enumerate()
            .map(|(i, g)| ([g[0], g[1]], i))
            .collect();
        let vmax = a.sys.vel.iter().map(|v| v.length()).fold(0.0, f64::max);
        let wmax = a.sys.omega.iter().map(|v| v.length()).fold(0.0, f64::max);
        let (mut dv, mut dw): (f64, f64) = (0.0, 0.0);
        for (i3, g) in lat3.grid.iter().enumerate() {
            let i2 = index2[&[g[0], g[1]]];
            dv = dv.max((a.sys.vel.get(i2) - b.sys.vel.get(i3)).length());
            dw = dw.max((a.sys.omega.get(i2) - b.sys.omega.get(i3)).length());
            let dx = a.sys.pos.get(i2) - b.sys.pos.get(i3);
            assert!(dx.x.abs() + dx.y.abs() < 1e-12 * D, "{mode:?}: positions");
        }
        let (e2, e3) = (
            energies(&a.sys).total(),
            energies(&b.sys).total() / (3.0 * D),
        );
        println!(
            "{mode:?}: max |v| = {vmax:.3e} m/s, max |Δv| = {dv:.1e}, max |ω| = {wmax:.3e}, max |Δω| = {dw:.1e}, energy per unit thickness 2D {e2:.6e} / 3D {e3:.6e} J/m"
        );
        assert!(vmax > 0.1, "the load moved nothing");
        assert!(dv < 1e-9 * vmax, "{mode:?}: velocities differ by {dv:e}");
        if mode != RotationMode::None {
            assert!(
                wmax > 0.0 && dw < 1e-9 * wmax,
                "{mode:?}: ω differ by {dw:e}"
            );
        }
        assert!(
            (e2 / e3 - 1.0).abs() < 1e-9,
            "{mode:?}: energies {e2} vs {e3}"
        );
    }
}
