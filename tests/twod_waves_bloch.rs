//! 2D lattice dispersion: the Bloch analysis against closed forms, long-wave isotropy and
//! the stability bound (tests/twod_waves_common/mod.rs).

#![allow(clippy::needless_range_loop)]

#[path = "common/record.rs"]
mod record;
mod twod_waves_common;

use glam::DVec3;
use mdca::integrator::stability_estimate;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::material::Plane;
use mdca::rotation::RotationMode;
use mdca::system::System;
use std::f64::consts::{PI, SQRT_2};
use twod_waves_common::*;

#[test]
fn closed_forms_along_y() {
    let m = steel();
    let (g, rho) = (m.shear_modulus, m.density);
    let s3 = 3f64.sqrt();
    for packing in [Packing::Square, Packing::Hexagonal] {
        let h = packing.layer_spacing_along(1, D);
        for plane in [Plane::Strain, Plane::Stress] {
            for mode in MODES {
                let model = Bloch2::new(packing, m, plane, rotation(mode));
                let lam = model.lambda;
                for &s in &[0.1, 0.5, 1.0, PI / 2.0, 2.5, 3.0] {
                    let k = s / h;
                    let close = |x: f64, y: f64, what: &str| {
                        assert!(
                            (x / y - 1.0).abs() < 1e-10,
                            "{packing:?} {plane:?} {mode:?} {what} at s = {s}: {x} vs {y}"
                        )
                    };
                    let (cs, sn) = (s.cos(), s.sin());
                    close(
                        model.omega2(k, 1, 1) * rho * h * h,
                        4.0 * g * (1.0 - cs) + lam * sn * sn,
                        "P",
                    );
                    let sw = model.omega2(k, 1, 0) * rho * h * h;
                    match mode {
                        RotationMode::None => close(sw, 4.0 * g * (1.0 - cs), "S none"),
                        RotationMode::Cosserat => unreachable!(),
                        RotationMode::Averaged => {
                            // The paper's law, and the Ω-reaction of the conservative law:
                            // −a G sin² s (1 − cos s), a = 1/4 square (as along a cubic
                            // axis, tests/waves_common/mod.rs), a = 1/3 hexagonal (fitted from the
                            // model, the same form to 1e-10 at every s). Hexagonal: the
                            // phase speed vs(1 + (1/12 − a/4)s² + …) has no s² term.
                            let mut paper = rotation(mode);
                            paper.conservative = false;
                            let pm = Bloch2::new(packing, m, plane, paper);
                            let sp = pm.omega2(k, 1, 0) * rho * h * h;
                            close(sp, g * (4.0 * (1.0 - cs) - sn * sn), "S averaged, paper");
                            let a = if packing == Packing::Hexagonal {
                                1.0 / 3.0
                            } else {
                                0.25
                            };
                            let want = g * (4.0 * (1.0 - cs) - sn * sn - a * sn * sn * (1.0 - cs));
                            close(sw, want, "S averaged, conservative");
                        }
                        RotationMode::Independent => {
                            let km = model.matrix(DVec3::new(0.0, k, 0.0));
                            let d = D;
                            let cb = g;
                            let (kuu, kut, ktt) = if packing == Packing::Hexagonal {
                                (
                                    8.0 * g / s3 * (1.0 - cs),
                                    2.0 * g * d * sn,
                                    g * d * d / s3 * (4.0 + 2.0 * cs)
                                        + 4.0 * cb * d * d / s3 * (1.0 - cs),
                                )
                            } else {
                                (
                                    4.0 * g * (1.0 - cs),
                                    2.0 * g * d * sn,
                                    d * d * (g * (3.0 + cs) + 2.0 * cb * (1.0 - cs)),
                                )
                            };
                            close(km[0][0].re, kuu, "K_uu");
                            close(km[0][2].abs(), kut, "|K_uθ|");
                            close(km[2][2].re, ktt, "K_θθ");
                            // Decoupled from u_y (mirror x → −x).
                            assert!(km[1][0].abs() < 1e-12 * kuu && km[1][2].abs() < 1e-12 * kut);
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn long_wave_speeds_are_isotropic() {
    // ka = 1e-3 in 12 directions: P at vp (plane strain) or √((λ*+2G)/ρ) (plane stress);
    // S at vs with rotation, at √2·vs without (docs/theory.md §2.6), for both packings.
    let m = steel();
    let (g, rho) = (m.shear_modulus, m.density);
    for packing in [Packing::Square, Packing::Hexagonal] {
        for plane in [Plane::Strain, Plane::Stress] {
            for mode in MODES {
                let model = Bloch2::new(packing, m, plane, rotation(mode));
                let vp = ((model.lambda + 2.0 * g) / rho).sqrt();
                let vs = if mode == RotationMode::None {
                    SQRT_2 * m.vs()
                } else {
                    m.vs()
                };
                let kk = 1e-3 / D;
                let mut worst: f64 = 0.0;
                for a in 0..12 {
                    let phi = a as f64 * PI / 12.0;
                    let k = DVec3::new(phi.cos(), phi.sin(), 0.0) * kk;
                    let e = model.branches(k);
                    let (cs, cp) = (e[0].sqrt() / kk, e[1].sqrt() / kk);
                    worst = worst.max((cs / vs - 1.0).abs()).max((cp / vp - 1.0).abs());
                    if mode == RotationMode::Independent {
                        // The optical branch starts at the cutoff ω0 > 0.
                        assert!(e[2].sqrt() / kk > 100.0 * vp);
                    }
                }
                println!(
                    "{packing:?} {plane:?} {mode:?}: long-wave P {vp:.1} m/s, S {vs:.1} m/s, max deviation over 12 directions {worst:.1e}"
                );
                assert!(worst < 1e-5, "{packing:?} {plane:?} {mode:?}: {worst:e}");
            }
        }
    }
}

#[test]
fn stability_bound_exceeds_the_exact_highest_frequency() {
    // The Gershgorin estimate of src/integrator.rs against ω_max of the exact dynamical
    // matrix over the Brillouin zone (a 90 × 90 grid over a quadrant covering the zone).
    let m = steel();
    let vp = m.vp();
    for packing in [Packing::Square, Packing::Hexagonal] {
        for plane in [Plane::Strain, Plane::Stress] {
            for mode in MODES {
                let model = Bloch2::new(packing, m, plane, rotation(mode));
                let (kx_max, ky_max) = match packing {
                    Packing::Square => (PI / D, PI / D),
                    _ => (4.0 * PI / (3.0 * D), 2.0 * PI / (3f64.sqrt() * D)),
                };
                let n = 90;
                let mut w2: f64 = 0.0;
                for i in 0..=n {
                    for j in 0..=n {
                        let k = DVec3::new(
                            kx_max * i as f64 / n as f64,
                            ky_max * j as f64 / n as f64,
                            0.0,
                        );
                        w2 = w2.max(*model.branches(k).last().unwrap());
                    }
                }
                let w_exact = w2.sqrt();
                let layers = if packing == Packing::Hexagonal {
                    [12, 8, 1]
                } else {
                    [6, 6, 1]
                };
                let lat = Lattice::build(&LatticeSpec {
                    packing,
                    size: D,
                    origin: DVec3::ZERO,
                    layers,
                    faces: [
                        [FaceTopology::Periodic; 2],
                        [FaceTopology::Periodic; 2],
                        [FaceTopology::Open; 2],
                    ],
                })
                .unwrap();
                let mut sys = System::from_lattice(&lat, m, rotation(mode));
                sys.plane = Some(plane);
                let est = stability_estimate(&sys);
                let w_bound = est.omega_translation.max(est.omega_rotation);
                println!(
                    "{packing:?} {plane:?} {mode:?}: exact ω_max d/vp = {:.4} (critical Δt = {:.4} d/vp), Gershgorin {:.4} (limit {:.4} d/vp)",
                    w_exact * D / vp,
                    2.0 / w_exact * vp / D,
                    w_bound * D / vp,
                    2.0 / w_bound * vp / D
                );
                if w_bound < w_exact {
                    let km = model.matrix(DVec3::ZERO);
                    println!("  K(0) θθ = {:?}", km[2][2]);
                }
                assert!(
                    w_bound >= w_exact,
                    "{packing:?} {plane:?} {mode:?}: bound {w_bound:e} < exact {w_exact:e}"
                );
                // The default Δt = 0.2 d/vp is below the exact critical step.
                assert!(0.2 * D / vp < 2.0 / w_exact);
            }
        }
    }
}
