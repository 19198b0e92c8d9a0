//! Homogeneous deformations against continuum theory (docs/theory.md §2.2, §2.6, §3, §6):
//! the automaton stress (Love–Weber, §1.8) of interior automata under a kinematically
//! imposed affine motion. Strains are ~1e-4, so geometric nonlinearity is O(1e-4) relative;
//! the tolerance 2e-3 leaves a margin of 20 while catching any modulus error above 0.2 %.

#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use glam::{DMat3, DQuat, DVec3};
use mdca::interaction::StepKernels;
use mdca::lattice::{FaceTopology, Lattice, Packing};
use mdca::observables::automaton_stress;
use mdca::rotation::RotationMode;
use mdca::system::System;

const TOL: f64 = 2e-3;
const STEPS: usize = 20;

struct Block {
    sys: System,
    interior: Vec<usize>,
}

/// A free block; `interior` holds automata two layers or more from every face, whose
/// neighbours all have complete shells (so their εv is exact too).
fn block(packing: Packing, mode: RotationMode) -> Block {
    let n = 8;
    let lat: Lattice = lattice(packing, [n; 3], [[FaceTopology::Open; 2]; 3]);
    let sys = System::from_lattice(&lat, steel(), rotation(mode, packing));
    let interior = lat
        .grid
        .iter()
        .enumerate()
        .filter(|(_, g)| g.iter().all(|&c| c >= 2 && c as usize <= n - 3))
        .map(|(i, _)| i)
        .collect::<Vec<_>>();
    assert!(!interior.is_empty());
    Block { sys, interior }
}

fn forces(sys: &mut System) {
    StepKernels::strain_and_average(sys);
    StepKernels::gather_forces(sys);
}

/// Impose v = L (x − c) (and ω = spin where the automata have an own DOF) for `STEPS`
/// steps of Δt, so that the total displacement gradient is L·STEPS·Δt.
fn drive_affine(sys: &mut System, l: DMat3, spin: DVec3) {
    let dt = dt_default();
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
    forces(sys);
}

/// σ^{αβ} (face normal α, force component β) of automaton i.
fn sigma(sys: &System, i: usize, a: usize, b: usize) -> f64 {
    automaton_stress(sys, i).col(b)[a]
}

fn check_stress(blk: &Block, expected: [[f64; 3]; 3], scale: f64, what: &str) {
    for &i in &blk.interior {
        for a in 0..3 {
            for b in 0..3 {
                let s = sigma(&blk.sys, i, a, b);
                assert!(
                    (s - expected[a][b]).abs() <= TOL * scale,
                    "{what}: automaton {i} σ[{a}][{b}] = {s:.6e}, expected {:.6e} (scale {scale:.3e})",
                    expected[a][b]
                );
            }
        }
    }
}

/// The mean of f over the interior automata.
fn mean_over(blk: &Block, f: impl Fn(usize) -> f64) -> f64 {
    blk.interior.iter().map(|&i| f(i)).sum::<f64>() / blk.interior.len() as f64
}

fn gradient(rate: f64, entries: &[(usize, usize)]) -> DMat3 {
    // DMat3 is column-major: L[(row α, col β)] = ∂v_α/∂x_β lives in col(β)[α].
    let mut cols = [[0.0; 3]; 3];
    for &(a, b) in entries {
        cols[b][a] = rate;
    }
    DMat3::from_cols_array_2d(&cols)
}

const MODES: [RotationMode; 3] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
];

#[test]
fn uniaxial_strain_slope_is_lambda_plus_2g() {
    // D = λ/K: C11 = λ + 2G = 276.1 GPa, C12 = λ = 117.4 GPa (the printed 1 − 2G/K gives 2.056 G).
    let m = steel();
    for p in [Packing::Cubic, Packing::Fcc] {
        for mode in MODES {
            let mut blk = block(p, mode);
            let eps = 1e-4;
            let rate = eps / (STEPS as f64 * dt_default());
            drive_affine(&mut blk.sys, gradient(rate, &[(0, 0)]), DVec3::ZERO);
            let (c11, c12) = (m.p_wave_modulus() * eps, m.lambda() * eps);
            let expected = [[c11, 0.0, 0.0], [0.0, c12, 0.0], [0.0, 0.0, c12]];
            check_stress(
                &blk,
                expected,
                c11,
                &format!("{p:?} {mode:?} uniaxial strain"),
            );
            record(&Claim {
                key: &format!(
                    "statics.uniaxial-strain.{}",
                    slug(&format!("{p:?} {mode:?}"))
                ),
                claim: &format!(
                    "uniaxial strain, {p:?}, rotation {mode:?}: slope σxx/εxx of the interior automata (mean)"
                ),
                measured: mean_over(&blk, |i| sigma(&blk.sys, i, 0, 0) / eps),
                reference: m.p_wave_modulus(),
                reference_from: "λ + 2G of the material",
                unit: "Pa",
                tolerance: TOL,
                note: "every stress component of every interior automaton within 2e-3 of (λ+2G, λ, λ)ε",
                test: "tests/statics.rs::uniaxial_strain_slope_is_lambda_plus_2g",
            });
            let i = blk.interior[0];
            println!(
                "{p:?} {mode:?}: σxx/ε = {:.4} GPa (λ+2G = {:.4}), σyy/ε = {:.4} GPa (λ = {:.4})",
                sigma(&blk.sys, i, 0, 0) / eps / 1e9,
                m.p_wave_modulus() / 1e9,
                sigma(&blk.sys, i, 1, 1) / eps / 1e9,
                m.lambda() / 1e9
            );
        }
    }
}

#[test]
fn hydrostatic_strain_gives_the_bulk_modulus() {
    let m = steel();
    for p in [Packing::Cubic, Packing::Fcc] {
        let mut blk = block(p, RotationMode::Independent);
        let ev = 3e-4;
        let rate = ev / 3.0 / (STEPS as f64 * dt_default());
        drive_affine(
            &mut blk.sys,
            gradient(rate, &[(0, 0), (1, 1), (2, 2)]),
            DVec3::ZERO,
        );
        let s = m.bulk_modulus * ev;
        check_stress(
            &blk,
            [[s, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s]],
            s,
            &format!("{p:?} hydrostatic"),
        );
        // The trace identity σm = K εv of docs/theory.md §2.3 holds automaton by automaton.
        let i = blk.interior[0];
        assert!(
            (blk.sys.eps_v[i] - ev).abs() < 1e-3 * ev,
            "εv = {}",
            blk.sys.eps_v[i]
        );
    }
}

#[test]
fn simple_shear_slope_is_g_with_rotation_and_2g_without() {
    // u_x = γ y. Without rotation σ_yx = 2Gγ and σ_xy = 0 (§2.6); with rotation σ_xy = σ_yx = Gγ,
    // the automata turning by the continuum spin −γ/2 about z (imposed in independent mode,
    // computed from the neighbours in averaged mode).
    let g = steel().shear_modulus;
    for p in [Packing::Cubic, Packing::Fcc] {
        for mode in MODES {
            let mut blk = block(p, mode);
            let gamma = 1e-4;
            let rate = gamma / (STEPS as f64 * dt_default());
            drive_affine(
                &mut blk.sys,
                gradient(rate, &[(0, 1)]),
                DVec3::new(0.0, 0.0, -0.5 * rate),
            );
            let expected = if mode == RotationMode::None {
                [[0.0, 0.0, 0.0], [2.0 * g * gamma, 0.0, 0.0], [0.0; 3]]
            } else {
                [[0.0, g * gamma, 0.0], [g * gamma, 0.0, 0.0], [0.0; 3]]
            };
            check_stress(
                &blk,
                expected,
                g * gamma,
                &format!("{p:?} {mode:?} simple shear"),
            );
            let (reference, reference_from) = if mode == RotationMode::None {
                (
                    2.0 * g,
                    "2G: without rotation the bonds carry the whole shear (docs/physics-notes.md)",
                )
            } else {
                (g, "G of the material")
            };
            record(&Claim {
                key: &format!("statics.simple-shear.{}", slug(&format!("{p:?} {mode:?}"))),
                claim: &format!(
                    "simple shear, {p:?}, rotation {mode:?}: slope σyx/γ of the interior automata (mean)"
                ),
                measured: mean_over(&blk, |i| sigma(&blk.sys, i, 1, 0) / gamma),
                reference,
                reference_from,
                unit: "Pa",
                tolerance: TOL,
                note: "every stress component of every interior automaton within 2e-3 of the expected tensor",
                test: "tests/statics.rs::simple_shear_slope_is_g_with_rotation_and_2g_without",
            });
            let i = blk.interior[0];
            println!(
                "{p:?} {mode:?}: σyx/γ = {:.4} GPa, σxy/γ = {:.4} GPa (G = {:.4} GPa)",
                sigma(&blk.sys, i, 1, 0) / gamma / 1e9,
                sigma(&blk.sys, i, 0, 1) / gamma / 1e9,
                g / 1e9
            );
        }
    }
}

#[test]
fn rotation_by_half_the_shear_angle_is_the_equilibrium() {
    // docs/theory.md §3b: rotational balance in simple shear gives θ = −γ/2. With that spin the
    // interior moments vanish; without any rotation they do not (so this test can fail).
    let g = steel().shear_modulus;
    for p in [Packing::Cubic, Packing::Fcc] {
        let gamma = 1e-4;
        let rate = gamma / (STEPS as f64 * dt_default());
        let scale = g * gamma * D * D * D;
        let mut turned = block(p, RotationMode::Independent);
        drive_affine(
            &mut turned.sys,
            gradient(rate, &[(0, 1)]),
            DVec3::new(0.0, 0.0, -0.5 * rate),
        );
        let mut fixed = block(p, RotationMode::Independent);
        drive_affine(&mut fixed.sys, gradient(rate, &[(0, 1)]), DVec3::ZERO);
        for &i in &turned.interior {
            let m = turned.sys.moment.get(i).length();
            assert!(
                m < TOL * scale,
                "{p:?}: |M| = {m:e} at θ = −γ/2 (scale {scale:e})"
            );
        }
        let m0 = fixed.sys.moment.get(fixed.interior[0]).z;
        assert!(
            m0 < -0.1 * scale,
            "{p:?}: without rotation the moment should turn the automaton negatively, M_z = {m0:e}"
        );
    }
}

#[test]
fn rigid_rotation_is_stress_free_except_without_rotation() {
    // Objectivity (docs/theory.md §1.6): a rigid rotation by 0.05 rad leaves no stress in modes
    // with rotation; without rotation it produces the spurious stress 2G·angle (§2.6).
    let g = steel().shear_modulus;
    let angle = 0.05;
    let axis = DVec3::new(0.3, -0.5, 0.8).normalize();
    for p in [Packing::Cubic, Packing::Fcc] {
        for mode in MODES {
            let mut blk = block(p, mode);
            let sys = &mut blk.sys;
            let dt = dt_default();
            let steps = 500;
            let x0: Vec<DVec3> = sys.pos.head(sys.n_real);
            let c = x0.iter().sum::<DVec3>() / x0.len() as f64;
            let rate = angle / (steps as f64 * dt);
            for k in 1..=steps {
                let q = DQuat::from_axis_angle(axis, angle * k as f64 / steps as f64);
                for i in 0..sys.n_real {
                    let x = c + q * (x0[i] - c);
                    sys.vel.set(i, (x - sys.pos.get(i)) / dt);
                    sys.pos.set(i, x);
                    if mode.has_own_dof() {
                        sys.omega.set(i, axis * rate);
                    }
                }
                StepKernels::strain_and_average(sys);
                StepKernels::update_bonds(sys, dt);
            }
            forces(sys);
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
                assert!(
                    worst > 0.5 * g * angle,
                    "{p:?}: no spurious stress without rotation? {worst:e}"
                );
            } else {
                assert!(
                    worst < 1e-6 * g * angle,
                    "{p:?} {mode:?}: stress {worst:e} after a rigid rotation"
                );
            }
        }
    }
}

#[test]
fn tau_points_along_the_motion_of_j_relative_to_i() {
    // docs/theory.md §1.6 sign test: translate j by +t ⊥ n relative to i; the shear force on i
    // is along +t.
    let mut sys = system(
        Packing::Cubic,
        RotationMode::None,
        [2, 1 + 1, 2],
        [[FaceTopology::Open; 2]; 3],
    );
    let dt = dt_default();
    let t = DVec3::Y * 1e-3;
    // Bond 0 joins automaton 0 and 1 along x.
    let [i, j] = sys.ends()[0];
    assert!(
        (sys.pos.get(j as usize) - sys.pos.get(i as usize))
            .normalize()
            .abs_diff_eq(DVec3::X, 1e-12)
    );
    sys.vel.set(j as usize, t);
    sys.pos.add(j as usize, t * dt);
    StepKernels::strain_and_average(&mut sys);
    StepKernels::update_bonds(&mut sys, dt);
    assert!(
        sys.tau.get(0).y > 0.0 && sys.tau.get(0).x.abs() < 1e-6 * sys.tau.get(0).y,
        "τ = {}",
        sys.tau.get(0)
    );
    StepKernels::gather_forces(&mut sys);
    assert!(
        sys.force.get(i as usize).y > 0.0,
        "force on i = {}",
        sys.force.get(i as usize)
    );
    assert!(sys.force.get(j as usize).y < 0.0);
}

#[test]
fn cosserat_simple_shear_carries_the_skew_stress_of_the_relative_rotation() {
    // u_x = γ y in mode cosserat (α_c = G/4). Micropolar theory with μ = G, α = α_c
    // (docs/theory.md §4.4), σ = 2μ ε + 2α (skew ∇u − φ): with the micro-rotation φ held at 0
    // while the macro-rotation is Ω = −γ/2, σ^{yx} = (G + α_c) γ and σ^{xy} = (G − α_c) γ
    // (face normal first), a skew stress α_c γ from φ − Ω = γ/2; with φ = Ω it is
    // symmetric, G γ.
    // A 10 % error in α_c moves the skew part by 0.025 G γ, 12 times the tolerance.
    let g = steel().shear_modulus;
    for p in [Packing::Cubic, Packing::Fcc] {
        for (spin_share, label) in [(0.0, "φ held at 0"), (1.0, "φ = Ω")] {
            let mut blk = block(p, RotationMode::Cosserat);
            let alpha = blk.sys.rotation.alpha_c;
            assert!(alpha > 0.1 * g && alpha < 0.9 * g);
            let gamma = 1e-4;
            let rate = gamma / (STEPS as f64 * dt_default());
            drive_affine(
                &mut blk.sys,
                gradient(rate, &[(0, 1)]),
                DVec3::new(0.0, 0.0, -0.5 * rate * spin_share),
            );
            let skew = alpha * gamma * (1.0 - spin_share);
            let expected = [
                [0.0, g * gamma - skew, 0.0],
                [g * gamma + skew, 0.0, 0.0],
                [0.0; 3],
            ];
            check_stress(
                &blk,
                expected,
                g * gamma,
                &format!("{p:?} cosserat simple shear, {label}"),
            );
            for (key, (a, b), reference, what) in [
                ("yx", (1, 0), g + alpha * (1.0 - spin_share), "σyx/γ"),
                ("xy", (0, 1), g - alpha * (1.0 - spin_share), "σxy/γ"),
            ] {
                let share = if spin_share == 0.0 {
                    "phi-0"
                } else {
                    "phi-omega"
                };
                record(&Claim {
                    key: &format!(
                        "statics.cosserat-simple-shear.{}.{share}.{key}",
                        slug(&format!("{p:?}"))
                    ),
                    claim: &format!(
                        "cosserat simple shear (α_c = G/4), {p:?}, {label}: {what} of the interior automata (mean)"
                    ),
                    measured: mean_over(&blk, |i| sigma(&blk.sys, i, a, b) / gamma),
                    reference,
                    reference_from: "micropolar elasticity: σ = 2μ ε + 2α (skew ∇u − φ)",
                    unit: "Pa",
                    // check_stress: within TOL of G γ
                    tolerance: TOL * g / reference,
                    note: "every stress component of every interior automaton within 2e-3 of G γ of the expected tensor",
                    test: "tests/statics.rs::cosserat_simple_shear_carries_the_skew_stress_of_the_relative_rotation",
                });
            }
            let i = blk.interior[0];
            println!(
                "{p:?} cosserat, {label}: σyx/γ = {:.4} GPa, σxy/γ = {:.4} GPa (G ± α_c = {:.4} / {:.4} GPa)",
                sigma(&blk.sys, i, 1, 0) / gamma / 1e9,
                sigma(&blk.sys, i, 0, 1) / gamma / 1e9,
                (g + alpha) / 1e9,
                (g - alpha) / 1e9
            );
        }
    }
}
