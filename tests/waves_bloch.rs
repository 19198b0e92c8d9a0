//! Plane waves: the Bloch analysis of the pair law against the closed forms of
//! docs/theory.md §4.5 and the micropolar theory. Set-up, theory and tolerances of the wave
//! tests: tests/waves_common/mod.rs.

mod common;
mod waves_common;

use glam::DVec3;
use mdca::lattice::Packing;
use mdca::rotation::RotationMode;
use std::f64::consts::{PI, SQRT_2};
use waves_common::*;

#[test]
fn bloch_analysis_reproduces_theory_4_5() {
    let m = steel();
    let (g, lam, rho) = (m.shear_modulus, m.lambda(), m.density);
    let d = D;
    for mode in [
        RotationMode::None,
        RotationMode::Independent,
        RotationMode::Averaged,
    ] {
        // docs/theory.md §4.5 is the paper's force law of the averaged mode.
        let mut rot = rotation(Packing::Cubic, mode);
        rot.conservative = false;
        let model = BlochModel::new(Packing::Cubic, d, m, rot);
        for &s in &[0.2, 0.52, 0.98, PI / 2.0, 2.5] {
            let k = s / d;
            let p = model.omega2(k, 2) * rho * d * d;
            let p_exact = 4.0 * g * (1.0 - s.cos()) + lam * s.sin().powi(2);
            assert!((p / p_exact - 1.0).abs() < 1e-12, "{mode:?} P at s = {s}");
            let sw = model.omega2(k, 0) * rho * d * d;
            let s_exact = match mode {
                RotationMode::None => 4.0 * g * (1.0 - s.cos()),
                RotationMode::Averaged => {
                    g * (4.0 * (1.0 - s.cos()) - 0.5 * (1.0 - (2.0 * s).cos()))
                }
                RotationMode::Independent => {
                    // docs/theory.md §4.5, 2×2 Hermitian problem (S = d², q = d/2, m = ρd³,
                    // J = m d²/6, k_b = c_b S d).
                    let (area, q, mass) = (d * d, 0.5 * d, rho * d * d * d);
                    let j = mass * d * d / 6.0;
                    let kb = g * area * d;
                    let a = 4.0 * area * g / d * (1.0 - s.cos());
                    let b = 2.0 * area * g * s.sin();
                    let c = q * area * g * (6.0 + 2.0 * s.cos()) + 2.0 * kb * (1.0 - s.cos());
                    let tr = a * j + c * mass;
                    let det = a * c - b * b;
                    (tr - (tr * tr - 4.0 * mass * j * det).sqrt()) / (2.0 * mass * j) * rho * d * d
                }
                RotationMode::Cosserat => unreachable!(),
            };
            assert!(
                (sw / s_exact - 1.0).abs() < 1e-10,
                "{mode:?} S at s = {s}: {sw} vs {s_exact}"
            );
        }
        // Table of §4.5 (phase speeds, 4 digits).
        let table = [
            (0.20, 0.9962, 1.4119, 1.0033, 1.0049),
            (0.52, 0.9748, 1.3983, 1.0209, 1.0301),
            (0.98, 0.9141, 1.3583, 1.0615, 1.0816),
            (PI / 2.0, 0.7989, 1.2732, 1.1027, 1.1222),
        ];
        for (s, p, sa, sc_, sb) in table {
            let k = s / d;
            let cp = (model.omega2(k, 2)).sqrt() / k / m.vp();
            assert!((cp - p).abs() < 6e-5, "P at {s}: {cp}");
            let cs = (model.omega2(k, 0)).sqrt() / k / m.vs();
            let want = match mode {
                RotationMode::None => sa,
                RotationMode::Averaged => sc_,
                RotationMode::Independent => sb,
                RotationMode::Cosserat => unreachable!(),
            };
            assert!(
                (cs - want).abs() < 6e-5,
                "{mode:?} S at {s}: {cs} vs {want}"
            );
        }
    }
    // FCC: Hermitian matrix, decoupled (u_x, θ_y), u_z and (u_y, θ_x, θ_z) sectors along
    // [001], and the closed forms of the module comment (s = k h).
    let h = d / SQRT_2;
    let (ct, cb) = (g, g);
    for mode in [
        RotationMode::None,
        RotationMode::Independent,
        RotationMode::Averaged,
    ] {
        let mut rot = rotation(Packing::Fcc, mode);
        rot.conservative = false;
        let model = BlochModel::new(Packing::Fcc, d, m, rot);
        for &sh in &[0.1, 0.7, 2.0, 3.0] {
            let km = model.matrix(DVec3::new(0.0, 0.0, sh / h));
            let sector = |i: usize| match i {
                0 | 4 => 0,
                2 => 1,
                _ => 2,
            };
            for r in 0..6 {
                for c in 0..6 {
                    // Compare entries in consistent units (forces vs moments).
                    let scale = (km[r][r].abs() * km[c][c].abs()).sqrt().max(1e-300);
                    let herm = (km[r][c] - km[c][r].conj()).abs();
                    assert!(
                        herm < 1e-12 * scale,
                        "FCC {mode:?} not Hermitian at {r},{c}"
                    );
                    if sector(r) != sector(c) {
                        assert!(
                            km[r][c].abs() < 1e-12 * scale,
                            "FCC {mode:?} coupling {r},{c}"
                        );
                    }
                }
            }
            let (cs, sn) = (sh.cos(), sh.sin());
            let close = |x: f64, y: f64, what: &str| {
                assert!(
                    (x / y - 1.0).abs() < 1e-12,
                    "FCC {mode:?} {what} at {sh}: {x} vs {y}"
                )
            };
            close(
                km[2][2].re,
                SQRT_2 * d * (4.0 * g * (1.0 - cs) + lam * sn * sn),
                "k_zz",
            );
            let kxx = match mode {
                RotationMode::Averaged => {
                    SQRT_2 * g * d * (4.0 * (1.0 - cs) - 0.5 * (1.0 - (2.0 * sh).cos()))
                }
                _ => 4.0 * SQRT_2 * g * d * (1.0 - cs),
            };
            close(km[0][0].re, kxx, "k_xx");
            if mode == RotationMode::Independent {
                close(km[0][4].im, 2.0 * g * d * d * sn, "k_x,θy");
                assert!(km[0][4].re.abs() < 1e-12 * km[0][4].im.abs());
                let ktt = SQRT_2 * d.powi(3) / 4.0
                    * (g * (5.0 + 3.0 * cs) + (6.0 * cb + 2.0 * ct) * (1.0 - cs));
                close(km[4][4].re, ktt, "k_θyθy");
            }
            // The layer chains in the form ρω²h² = …
            let p = model.omega2(sh / h, 2) * rho * h * h;
            close(p, 4.0 * g * (1.0 - cs) + lam * sn * sn, "P chain");
        }
        // Long-wave limit: vs with rotation, √2 vs without.
        let k = 1e-3 / h;
        let cs = model.omega2(k, 0).sqrt() / k / m.vs();
        let want = if mode == RotationMode::None {
            SQRT_2
        } else {
            1.0
        };
        assert!((cs - want).abs() < 1e-5, "FCC {mode:?} long-wave S: {cs}");
    }
}

#[test]
fn bloch_analysis_of_the_conservative_averaged_mode() {
    // The Ω-reaction adds, along [001] (s = k h, h = d sc, d/√2 FCC), to the S branch of
    // the paper's law ρω²h² = G[4(1 − cos s) − sin² s] the term −a G sin² s (1 − cos s),
    // a = 1/4 sc (derived by hand: the moment of a shear wave is M_Ω = G S sin s (1 − cos s)/2
    // per unit amplitude, W = M/(4d²), F = −2i d sin s W) and 3/8 FCC (fitted from the
    // model to 1e-12, the same form). The long-wave phase speed is then vs(1 + s²/48) sc and
    // vs(1 − s²/96) FCC, against vs(1 + s²/12) for the paper's law. P is unchanged (no
    // tangential slip, M_Ω = 0).
    let m = steel();
    let (g, lam, rho) = (m.shear_modulus, m.lambda(), m.density);
    for (p, h, a) in [(Packing::Cubic, D, 0.25), (Packing::Fcc, D / SQRT_2, 0.375)] {
        let model = BlochModel::new(p, D, m, rotation(p, RotationMode::Averaged));
        for &s in &[0.05, 0.2, 0.52, 0.98, PI / 2.0, 2.5] {
            let k = s / h;
            let (c, sn) = (s.cos(), s.sin());
            let sw = model.omega2(k, 0) * rho * h * h;
            let want = g * (4.0 * (1.0 - c) - sn * sn - a * sn * sn * (1.0 - c));
            assert!(
                (sw / want - 1.0).abs() < 1e-10,
                "{p:?} S at s = {s}: {sw} vs {want}"
            );
            let pw = model.omega2(k, 2) * rho * h * h;
            let p_exact = 4.0 * g * (1.0 - c) + lam * sn * sn;
            assert!((pw / p_exact - 1.0).abs() < 1e-12, "{p:?} P at s = {s}");
        }
    }
}

#[test]
fn cosserat_bloch_branches_against_the_micropolar_theory() {
    // docs/theory.md §4.3–4.4 for the sc lattice along [100]: μ = G, α = α_c, J = ρd²/6,
    // γ + ε = c_b d² − α_c d²/2 (lattice correction of the tangential coupling).
    let m = steel();
    let (g, rho, d) = (m.shear_modulus, m.density, D);
    let j = rho * d * d / 6.0;
    let transverse = |alpha: f64, k: f64| {
        // Roots ω² of (ρω² − (μ+α)k²)(Jω² − (γ+ε)k² − 4α) − 4α²k² = 0.
        let ge = g * d * d - 0.5 * alpha * d * d;
        let (a1, b1) = (rho, (g + alpha) * k * k);
        let (a2, b2) = (j, ge * k * k + 4.0 * alpha);
        let (qa, qb, qc) = (
            a1 * a2,
            -(a1 * b2 + a2 * b1),
            b1 * b2 - 4.0 * alpha * alpha * k * k,
        );
        let disc = (qb * qb - 4.0 * qa * qc).sqrt();
        ((-qb - disc) / (2.0 * qa), (-qb + disc) / (2.0 * qa))
    };
    for alpha in [0.05 * g, 0.25 * g, g] {
        let mut rot = rotation(Packing::Cubic, RotationMode::Cosserat);
        rot.alpha_c = alpha;
        let model = BlochModel::new(Packing::Cubic, d, m, rot);
        let mut errs = Vec::new();
        for s in [0.02, 0.04] {
            let k = s / d;
            let (acoustic, _) = transverse(alpha, k);
            let lat = model.omega2(k, 0);
            errs.push((lat / acoustic - 1.0).abs());
            println!(
                "alpha_c/G = {:.2}, s = {s}: lattice c = {:.3} m/s, micropolar {:.3} m/s",
                alpha / g,
                lat.sqrt() / k,
                acoustic.sqrt() / k
            );
        }
        // Long-wave agreement, with the O(s²) error of a lattice against its continuum
        // limit: below 1e-3 at s = 0.04 and falling about fourfold at half the s.
        assert!(errs[1] < 1e-3, "alpha_c/G = {}: {errs:?}", alpha / g);
        assert!(errs[0] < 0.35 * errs[1] + 1e-9, "not O(s²): {errs:?}");
        // The optical cutoff at k → 0: J ω0² = 4α_c.
        let km = model.matrix(DVec3::new(0.0, 0.0, 1e-9 / d));
        let w0 = km[4][4].re / model.inertia;
        assert!(
            (w0 / (4.0 * alpha / j) - 1.0).abs() < 1e-9,
            "cutoff {w0:e} vs {:e}",
            4.0 * alpha / j
        );
    }
    // α_c = G is mode (b), branch for branch.
    let ind = BlochModel::new(
        Packing::Cubic,
        d,
        m,
        rotation(Packing::Cubic, RotationMode::Independent),
    );
    let mut rot = rotation(Packing::Cubic, RotationMode::Cosserat);
    rot.alpha_c = g;
    let cos = BlochModel::new(Packing::Cubic, d, m, rot);
    for s in [0.2, 0.98, 2.5] {
        let k = s / d;
        let (a, b) = (ind.omega2(k, 0), cos.omega2(k, 0));
        assert!((a / b - 1.0).abs() < 1e-12, "s = {s}: {a} vs {b}");
    }
}
