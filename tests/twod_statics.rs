//! 2D statics: Voronoi data and homogeneous deformations against plane-strain and
//! plane-stress elasticity (expectations in tests/twod_common/mod.rs).

#![allow(clippy::needless_range_loop)]

mod common;
mod twod_common;

use common::{D, steel};
use glam::{DMat3, DVec3};
use mdca::interaction::StepKernels;
use mdca::lattice::Packing;
use mdca::material::Plane;
use mdca::observables::{automaton_stress, symmetric_stress};
use mdca::rotation::RotationMode;
use twod_common::*;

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
