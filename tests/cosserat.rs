//! The `cosserat` rotation mode (docs/theory.md §3d, §4.3–4.5): its two limits and the
//! longitudinal micro-rotation waves against the exact lattice dispersion and the
//! micropolar cutoff ω0 and speed c4.

mod common;

use common::*;
use glam::DVec3;
use mdca::boundary::Constraints;
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Packing};
use mdca::rotation::RotationMode;
use mdca::system::System;

fn with_alpha(mut sys: System, alpha_c: f64) -> System {
    sys.rotation.alpha_c = alpha_c;
    sys
}

/// A block with the same random velocities (and own angular velocities where the mode has
/// them) in every mode.
fn agitated_block(
    mode: RotationMode,
    alpha_c: f64,
    faces: [[FaceTopology; 2]; 3],
    packing: Packing,
) -> Simulation {
    let n = 6;
    let mut sys = with_alpha(system(packing, mode, [n; 3], faces), alpha_c);
    for i in 0..sys.n_real {
        sys.vel.set(i, random_vec(i, 1) * 0.5);
        if mode.has_own_dof() {
            sys.omega.set(i, random_vec(i, 2) * (0.5 / D));
        }
    }
    Simulation::new(sys, Constraints::default(), Vec::new(), dt_default())
}

fn max_rel_diff(a: &[DVec3], b: &[DVec3]) -> f64 {
    let scale = a.iter().map(|x| x.length()).fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length())
        .fold(0.0, f64::max)
        / scale
}

const FREE: [[FaceTopology; 2]; 3] = [[FaceTopology::Open; 2]; 3];
const PERIODIC: [[FaceTopology; 2]; 3] = [[FaceTopology::Periodic; 2]; 3];

#[test]
fn alpha_c_equal_to_g_is_the_independent_mode() {
    let g = steel().shear_modulus;
    for (packing, faces) in [
        (Packing::Cubic, FREE),
        (Packing::Cubic, PERIODIC),
        (Packing::Fcc, FREE),
    ] {
        let mut a = agitated_block(RotationMode::Independent, g, faces, packing);
        let mut b = agitated_block(RotationMode::Cosserat, g, faces, packing);
        for _ in 0..300 {
            a.step().unwrap();
            b.step().unwrap();
        }
        // The Ω terms cancel algebraically; what remains is round-off of the split sum
        // (2G Δl_G + 2α Δl_c instead of 2G Δl), ~1e-16 per step relative to τ, grown
        // over 300 steps of a random (non-smooth) field to ~1e-10.
        let n = a.sys.n_real;
        let dv = max_rel_diff(&a.sys.vel.head(n), &b.sys.vel.head(n));
        let dw = max_rel_diff(&a.sys.omega.head(n), &b.sys.omega.head(n));
        let total = |s: &System| {
            (0..s.n_bonds())
                .map(|k| s.shear_stress(k))
                .collect::<Vec<_>>()
        };
        let dt = max_rel_diff(&total(&a.sys), &total(&b.sys));
        println!("{packing:?}: velocity {dv:e}, omega {dw:e}, tau {dt:e}");
        assert!(dv < 1e-8 && dw < 1e-8 && dt < 1e-8, "{packing:?} differs");
        let faces_name = if faces == PERIODIC {
            "periodic"
        } else {
            "free"
        };
        record(&Claim {
            key: &format!(
                "cosserat.alpha-c-g.{}",
                slug(&format!("{packing:?} {faces_name}"))
            ),
            claim: &format!(
                "Cosserat at α_c = G equals the independent mode ({packing:?}, {faces_name} block): max relative difference of v, ω, τ after 300 steps"
            ),
            measured: dv.max(dw).max(dt),
            reference: 0.0,
            reference_from: "identity of the equations at α_c = G",
            unit: "",
            tolerance: 1e-8,
            note: "round-off of the split sum 2G Δl_G + 2α_c Δl_c; α_c = G/2 differs by > 1e-4 (checked)",
            test: "tests/cosserat.rs::alpha_c_equal_to_g_is_the_independent_mode",
        });
        // And the modes do differ when α_c ≠ G: the comparison can fail.
        let mut c = agitated_block(RotationMode::Cosserat, 0.5 * g, faces, packing);
        for _ in 0..300 {
            c.step().unwrap();
        }
        assert!(max_rel_diff(&a.sys.vel.head(n), &c.sys.vel.head(n)) > 1e-4);
    }
}

#[test]
fn alpha_c_zero_translation_is_the_averaged_mode() {
    // α_c = 0: the tangential force does not see φ, so the translation is mode (c),
    // whatever the micro-rotations do. Periodic: the averaged mode is conservative there.
    for packing in [Packing::Cubic, Packing::Fcc] {
        let mut a = agitated_block(RotationMode::Averaged, 0.0, PERIODIC, packing);
        let mut b = agitated_block(RotationMode::Cosserat, 0.0, PERIODIC, packing);
        for _ in 0..300 {
            a.step().unwrap();
            b.step().unwrap();
        }
        let n = a.sys.n_real;
        let dv = max_rel_diff(&a.sys.vel.head(n), &b.sys.vel.head(n));
        let dx = max_rel_diff(
            &a.sys
                .pos
                .head(n)
                .iter()
                .zip(a.sys.pos0.iter())
                .map(|(x, x0)| *x - x0)
                .collect::<Vec<_>>(),
            &b.sys
                .pos
                .head(n)
                .iter()
                .zip(b.sys.pos0.iter())
                .map(|(x, x0)| *x - x0)
                .collect::<Vec<_>>(),
        );
        println!("{packing:?}: velocity {dv:e}, displacement {dx:e}");
        assert!(
            dv < 1e-10 && dx < 1e-10,
            "{packing:?}: α_c = 0 is not mode (c)"
        );
        record(&Claim {
            key: &format!("cosserat.alpha-c-0.{}", slug(&format!("{packing:?}"))),
            claim: &format!(
                "Cosserat at α_c = 0: the translation equals the averaged mode ({packing:?}, periodic block): max relative difference of v and u after 300 steps"
            ),
            measured: dv.max(dx),
            reference: 0.0,
            reference_from: "identity of the translational equations at α_c = 0",
            unit: "",
            tolerance: 1e-10,
            note: "",
            test: "tests/cosserat.rs::alpha_c_zero_translation_is_the_averaged_mode",
        });
        // The micro-rotation is driven (by the moments of the tangential forces) but
        // does not drive back.
        assert!(b.sys.omega.head(n).iter().any(|w| w.length() > 0.0));
    }
}

/// Angular frequency of a standing longitudinal micro-rotation wave φ̇_x = A cos(k x).
/// The wave is an eigenmode of the lattice, so velocity Verlet samples it as an exact
/// sinusoid: w_{n+1} + w_{n−1} = 2 cos(ω_h Δt) w_n with cos(ω_h Δt) = 1 − ω²Δt²/2, where ω
/// is the eigenfrequency of the semi-discrete lattice. ω² comes from a least-squares fit of
/// that recurrence over many steps, which removes the time-step shift exactly.
fn longitudinal_rotation_frequency(
    mode: RotationMode,
    alpha_c: f64,
    layers_x: usize,
    m: usize,
) -> (f64, f64) {
    let faces = [[FaceTopology::Periodic; 2]; 3];
    let mut sys = with_alpha(
        system(Packing::Cubic, mode, [layers_x, 3, 3], faces),
        alpha_c,
    );
    let k = std::f64::consts::TAU * m as f64 / (layers_x as f64 * D);
    for i in 0..sys.n_real {
        sys.omega
            .set(i, DVec3::X * 1e3 * (k * (sys.pos.get(i).x - 0.5 * D)).cos());
    }
    let dt = dt_default();
    let mut sim = Simulation::new(sys, Constraints::default(), Vec::new(), dt);
    let probe = (0..sim.sys.n_real)
        .min_by(|&a, &b| sim.sys.pos.get(a).x.total_cmp(&sim.sys.pos.get(b).x))
        .unwrap();
    let mut w = vec![sim.sys.omega.get(probe).x];
    let mut max_v: f64 = 0.0;
    for _ in 0..3000 {
        sim.step().unwrap();
        w.push(sim.sys.omega.get(probe).x);
        max_v = sim
            .sys
            .vel
            .head(sim.sys.n_real)
            .iter()
            .map(|v| v.length())
            .fold(max_v, f64::max);
    }
    let (mut num, mut den) = (0.0, 0.0);
    for n in 1..w.len() - 1 {
        num += w[n] * (2.0 * w[n] - w[n + 1] - w[n - 1]);
        den += w[n] * w[n];
    }
    ((num / den).sqrt() / dt, max_v)
}

/// docs/theory.md §4.5, longitudinal rotation along [100] of the sc lattice:
/// J ω² = 4 α d³ + 2 k_t (1 − cos kd), k_t = c_t S r = c_t d³ (α = G in mode b).
fn exact_longitudinal(alpha: f64, s: f64) -> f64 {
    let m = steel();
    let d = D;
    let j = m.density * d.powi(3) * d * d / 6.0; // cube inertia
    ((4.0 * alpha * d.powi(3) + 2.0 * m.shear_modulus * d.powi(3) * (1.0 - s.cos())) / j).sqrt()
}

#[test]
fn longitudinal_rotation_wave_matches_the_micropolar_dispersion() {
    let m = steel();
    let g = m.shear_modulus;
    let n = 24;
    // Micropolar constants of the sc lattice (docs/theory.md §4.4): J = ρ d²/6 (cube),
    // β + 2γ = c_t d².
    let j_density = m.density * D * D / 6.0;
    let c4 = (g * D * D / j_density).sqrt();
    for (mode, alpha) in [
        (RotationMode::Cosserat, 0.01 * g),
        (RotationMode::Cosserat, 0.2 * g),
        (RotationMode::Independent, g),
    ] {
        let omega0 = (4.0 * alpha / j_density).sqrt();
        for mm in [0usize, 1, 2, 6, 12] {
            let s = std::f64::consts::TAU * mm as f64 / n as f64;
            let (w, max_v) = longitudinal_rotation_frequency(mode, alpha, n, mm);
            let exact = exact_longitudinal(alpha, s);
            let err = w / exact - 1.0;
            println!(
                "{} alpha_c/G = {:.2} s = {s:.3}: omega {w:.6e}, exact {exact:.6e}, error {err:.2e}",
                mode.name(),
                alpha / g,
            );
            // The fit is exact for an eigenmode; what is left is the round-off of the
            // recurrence. A longitudinal micro-rotation along [100] turns every automaton
            // about the bond axis of its chain, so the rotations of the stored Δφ and τ are
            // trivial and the wave is linear at any amplitude: measured ≤ 2.4e-15, so 1e-12
            // (a 1e-6 error of c_t or α_c would fail).
            assert!(err.abs() < 1e-12, "dispersion off by {err:e}");
            // The longitudinal micro-rotation does not couple to the displacement.
            assert!(max_v < 1e-9, "translation excited: {max_v:e} m/s");
            let case = format!("{} α_c = {:.2} G", mode.name(), alpha / g);
            if mm == 12 {
                record(&Claim {
                    key: &format!("cosserat.longitudinal-rotation.{}.kd-pi", slug(&case)),
                    claim: &format!(
                        "longitudinal micro-rotation wave at kd = π, {case}: frequency (sc, cube inertia)"
                    ),
                    measured: w,
                    reference: exact,
                    reference_from: "Jω² = 4α_c d³ + 2c_t d³(1 − cos kd) of the sc lattice",
                    unit: "s-1",
                    tolerance: 1e-12,
                    note: "fit of the Verlet recurrence, which removes the time-step shift exactly",
                    test: "tests/cosserat.rs::longitudinal_rotation_wave_matches_the_micropolar_dispersion",
                });
            }
            if mm == 0 {
                // The cutoff of the micropolar theory, ω0² = 4α/J.
                assert!((w / omega0 - 1.0).abs() < 1e-6);
                record(&Claim {
                    key: &format!("cosserat.longitudinal-rotation.{}.cutoff", slug(&case)),
                    claim: &format!("longitudinal micro-rotation, {case}: cutoff frequency ω0"),
                    measured: w,
                    reference: omega0,
                    reference_from: "micropolar theory: ω0² = 4α_c/J",
                    unit: "s-1",
                    tolerance: 1e-6,
                    note: "",
                    test: "tests/cosserat.rs::longitudinal_rotation_wave_matches_the_micropolar_dispersion",
                });
            }
            if mm == 1 {
                // Long-wave speed: (ω² − ω0²)/k² → c4², lattice correction −s²/12.
                let k = s / D;
                let c = ((w * w - omega0 * omega0) / (k * k)).sqrt();
                let predicted = c4 * (1.0 - s * s / 24.0);
                println!(
                    "  c4 from the lowest wave {c:.2} m/s, micropolar c4 {c4:.2}, with the lattice correction {predicted:.2}"
                );
                // Next term of the expansion: s⁴/1440 relative, 3e-6 at s = 0.26.
                assert!((c / predicted - 1.0).abs() < 2e-5);
                record(&Claim {
                    key: &format!("cosserat.longitudinal-rotation.{}.c4", slug(&case)),
                    claim: &format!(
                        "longitudinal micro-rotation, {case}: speed c4 from the lowest standing wave"
                    ),
                    measured: c,
                    reference: predicted,
                    reference_from: "micropolar c4 = √(c_t d²/J) with the lattice correction (1 − s²/24)",
                    unit: "m/s",
                    tolerance: 2e-5,
                    note: &format!("micropolar c4 without the lattice correction: {c4:.2} m/s"),
                    test: "tests/cosserat.rs::longitudinal_rotation_wave_matches_the_micropolar_dispersion",
                });
            }
        }
    }
}
