//! Plane waves in the 2D packings (docs/theory.md §1.3, §2.5, §2.6, §4.5, §7.2): exact lattice
//! dispersion, long-wave speeds in every direction, the stability bound against the exact
//! highest frequency, and simulated plane-wave speeds.
//!
//! Set-up of the simulations (as tests/waves.rs, one dimension lower): a steel strip along the
//! propagation axis, periodic along the wavefront, open at both ends. The outer layer at the
//! start is driven with `v0·sin²(πt/T)` (P: along the axis, S: across it). Two receiver
//! layers ≥ 40 d apart record the layer-averaged velocity every step; the arrival time is the
//! energy centroid `t_c = Σ t v² / Σ v²` over a window that holds the direct pulse and ends
//! before the reflection from the far end. Between the receivers the measured speed is
//! `c_lat = 1/⟨1/v_g⟩` over the power spectrum of the drive, with v_g the group velocity of
//! the lattice branch mapped through velocity Verlet, `ω = (2/Δt) asin(ω_lat Δt/2)` (the
//! theory and the error budget are those of tests/waves.rs: MEASUREMENT_TOL = 0.3 % is the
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

#![allow(clippy::needless_range_loop)]

#[path = "common/record.rs"]
mod record;

use glam::DVec3;
use mdca::boundary::{Constraints, PrescribedMotion};
use mdca::integrator::{Simulation, stability_estimate};
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::loading::TimeFunction;
use mdca::material::{self, Material, Plane};
use mdca::rotation::{Inertia, Rotation, RotationMode};
use mdca::system::System;
use std::f64::consts::{PI, SQRT_2};
use std::fmt::Write;
use std::ops::{Add, Mul, Sub};
use std::time::Instant;

use record::{Claim, record, slug};

const D: f64 = 2.5e-3;
const COURANT: f64 = 0.2;
const V0: f64 = 1e-3;
const MEASUREMENT_TOL: f64 = 3e-3;
const MODES: [RotationMode; 3] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
];

fn steel() -> Material {
    material::preset("steel").expect("steel preset")
}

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

// ---------------------------------------------------------------------------------------
// Complex numbers.

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct C {
    re: f64,
    im: f64,
}

impl C {
    const ONE: C = C { re: 1.0, im: 0.0 };
    fn cis(phi: f64) -> C {
        C {
            re: phi.cos(),
            im: phi.sin(),
        }
    }
    fn conj(self) -> C {
        C {
            re: self.re,
            im: -self.im,
        }
    }
    fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }
    fn norm2(self) -> f64 {
        self.re * self.re + self.im * self.im
    }
}

impl Add for C {
    type Output = C;
    fn add(self, o: C) -> C {
        C {
            re: self.re + o.re,
            im: self.im + o.im,
        }
    }
}

impl Sub for C {
    type Output = C;
    fn sub(self, o: C) -> C {
        C {
            re: self.re - o.re,
            im: self.im - o.im,
        }
    }
}

impl Mul for C {
    type Output = C;
    fn mul(self, o: C) -> C {
        C {
            re: self.re * o.re - self.im * o.im,
            im: self.re * o.im + self.im * o.re,
        }
    }
}

impl Mul<f64> for C {
    type Output = C;
    fn mul(self, f: f64) -> C {
        C {
            re: self.re * f,
            im: self.im * f,
        }
    }
}

// ---------------------------------------------------------------------------------------
// Exact linearised Bloch analysis of the 2D pair law (written from docs/theory.md §1.4–1.7,
// §2.4–2.5, §3, independently of the simulator): DOF (u_x, u_y, θ_z) per automaton.

struct Bloch2 {
    neighbours: Vec<DVec3>,
    d: f64,
    area: f64,
    volume: f64,
    mass: f64,
    inertia: f64,
    g: f64,
    /// λ of the normal law (λ* in plane stress).
    lambda: f64,
    c_b: f64,
    mode: RotationMode,
    /// The conservative averaged law: the Ω-reaction (gradient of the shear energy
    /// through Ω); false for the paper's law.
    reaction: bool,
}

impl Bloch2 {
    fn new(packing: Packing, m: Material, plane: Plane, rot: Rotation) -> Self {
        let d = D;
        let s3 = 3f64.sqrt();
        let (neighbours, volume, area): (Vec<DVec3>, f64, f64) = match packing {
            Packing::Square => (vec![DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y], d * d, d),
            Packing::Hexagonal => (
                [0.0f64, 60.0, 120.0, 180.0, 240.0, 300.0]
                    .iter()
                    .map(|a| DVec3::new(a.to_radians().cos(), a.to_radians().sin(), 0.0))
                    .collect(),
                0.5 * s3 * d * d,
                d / s3,
            ),
            _ => unreachable!("2D packings only"),
        };
        let mass = m.density * volume;
        let (g, lam) = (m.shear_modulus, m.lambda());
        Bloch2 {
            neighbours: neighbours.into_iter().map(|n| n * d).collect(),
            d,
            area,
            volume,
            mass,
            inertia: mass * d * d / 8.0,
            g,
            lambda: match plane {
                Plane::Strain => lam,
                Plane::Stress => 2.0 * g * lam / (lam + 2.0 * g),
            },
            c_b: rot.c_b,
            mode: rot.mode,
            reaction: rot.has_reaction(),
        }
    }

    /// Force (x, y) and moment (z) on the automaton at the origin for u_j = U e^{ik·R_j},
    /// θ_j = Θ e^{ik·R_j}.
    fn generalized_force(&self, k: DVec3, u: [C; 2], th: C) -> [C; 3] {
        let (d, s, g, lam) = (self.d, self.area, self.g, self.lambda);
        let q = 0.5 * d;
        let phases: Vec<C> = self.neighbours.iter().map(|r| C::cis(k.dot(*r))).collect();
        // εs_0 = (1/V) Σ q S ε_0j (areal strain) and Ω_0 = Σ (r × Δu)_z / Σ r².
        let mut ev = C::default();
        let mut ang = C::default();
        let mut r2 = 0.0;
        for (r, &p) in self.neighbours.iter().zip(&phases) {
            let du = [u[0] * (p - C::ONE), u[1] * (p - C::ONE)];
            let n = *r / d;
            ev = ev + (du[0] * n.x + du[1] * n.y) * (q * s / (self.volume * d));
            ang = ang + du[1] * r.x - du[0] * r.y;
            r2 += r.length_squared();
        }
        let omega_avg = ang * (1.0 / r2);
        let mut f = [C::default(); 3];
        // The moment of the tangential forces, which the energy owes to Ω_0.
        let mut m_omega = C::default();
        for (r, &p) in self.neighbours.iter().zip(&phases) {
            let n = *r / d;
            let du = [u[0] * (p - C::ONE), u[1] * (p - C::ONE)];
            let dn = du[0] * n.x + du[1] * n.y;
            let sigma = dn * (2.0 * g / d) + (ev + ev * p) * (0.5 * lam);
            // (θ_i + θ_j) ẑ: the rotations the mode assigns (§1.4, §3).
            let rot = match self.mode {
                RotationMode::None => C::default(),
                RotationMode::Independent => th + th * p,
                RotationMode::Averaged => omega_avg + omega_avg * p,
                RotationMode::Cosserat => unreachable!("cosserat waves: tests/cosserat.rs"),
            };
            // l = Δu⊥ − q (θ_i + θ_j) ẑ × n, with ẑ × n = (−n_y, n_x).
            let l = [
                du[0] - dn * n.x + rot * (q * n.y),
                du[1] - dn * n.y - rot * (q * n.x),
            ];
            let fx = (sigma * n.x + l[0] * (2.0 * g / d)) * s;
            let fy = (sigma * n.y + l[1] * (2.0 * g / d)) * s;
            f[0] = f[0] + fx;
            f[1] = f[1] + fy;
            m_omega = m_omega + (fy * n.x - fx * n.y) * q;
            if self.mode == RotationMode::Independent {
                // q (n × F)_z + K, K = −S r c_b (θ_i − θ_j).
                let k_rel = th * (C::ONE - p) * (-s * d * self.c_b);
                f[2] = f[2] + (fy * n.x - fx * n.y) * q + k_rel;
            }
        }
        if self.reaction && self.mode == RotationMode::Averaged {
            // Ω_i = Σ (r × Δu)_z / Σ r² enters every bond energy of i: its gradient is
            // W_i ẑ × r_ij on j and the opposite on i, W = M_Ω/Σ r². At the origin: −W_0 ẑ × r_j
            // (own Ω) and −p_j W_0 ẑ × r_j (each neighbour's); ẑ × r = (−r_y, r_x).
            let w = m_omega * (1.0 / r2);
            for (r, &p) in self.neighbours.iter().zip(&phases) {
                let wp = w + w * p;
                f[0] = f[0] + wp * r.y;
                f[1] = f[1] - wp * r.x;
            }
        }
        f
    }

    /// Stiffness matrix K(k) (−F = K X) over (u_x, u_y, θ_z).
    fn matrix(&self, k: DVec3) -> [[C; 3]; 3] {
        let mut out = [[C::default(); 3]; 3];
        for col in 0..3 {
            let mut u = [C::default(); 2];
            let mut th = C::default();
            if col < 2 {
                u[col] = C::ONE;
            } else {
                th = C::ONE;
            }
            let f = self.generalized_force(k, u, th);
            for row in 0..3 {
                out[row][col] = f[row] * -1.0;
            }
        }
        out
    }

    /// Mass-scaled dynamical matrix over the DOF of the mode (2 without an own rotation).
    fn dynamical(&self, k: DVec3) -> Vec<Vec<C>> {
        let km = self.matrix(k);
        let n = if self.mode == RotationMode::Independent {
            3
        } else {
            2
        };
        let mass = [self.mass, self.mass, self.inertia];
        (0..n)
            .map(|r| {
                (0..n)
                    .map(|c| km[r][c] * (1.0 / (mass[r] * mass[c]).sqrt()))
                    .collect()
            })
            .collect()
    }

    /// All ω² at wave vector k, ascending.
    fn branches(&self, k: DVec3) -> Vec<f64> {
        let a = self.dynamical(k);
        // Mass-scaled entries all have the unit of ω²: compare with the largest (round-off
        // of the cancelling phase sums is ~1e-16/(k d) relative at long wavelengths).
        let scale = a
            .iter()
            .flat_map(|row| row.iter().map(|x| x.abs()))
            .fold(0.0, f64::max);
        for r in 0..a.len() {
            for c in 0..a.len() {
                assert!(
                    (a[r][c] - a[c][r].conj()).abs() <= 1e-9 * scale,
                    "not Hermitian at {k}: {r}{c}"
                );
            }
        }
        let mut e = hermitian_eigenvalues(&a);
        e.sort_by(f64::total_cmp);
        e
    }

    /// ω_lat² of the plane wave along `axis` (0 = x, 1 = y) with displacement along `pol`:
    /// the acoustic root of the block that the mirror symmetry of the axis decouples
    /// (u along the axis alone; u across it with θ_z).
    fn omega2(&self, k: f64, axis: usize, pol: usize) -> f64 {
        let mut kv = DVec3::ZERO;
        kv[axis] = k;
        let km = self.matrix(kv);
        let a = km[pol][pol].re;
        if pol == axis || self.mode != RotationMode::Independent {
            return a / self.mass;
        }
        let (b, c) = (km[pol][2], km[2][2].re);
        let (m, j) = (self.mass, self.inertia);
        let tr = a * j + c * m;
        let det = a * c - b.norm2();
        (tr - (tr * tr - 4.0 * m * j * det).max(0.0).sqrt()) / (2.0 * m * j)
    }
}

/// Eigenvalues of a Hermitian n×n matrix: cyclic Jacobi on the real symmetric embedding
/// [[Re, −Im], [Im, Re]] (each eigenvalue appears twice). Jacobi is accurate to ~1e-16 of
/// the largest eigenvalue, so the acoustic roots next to an optical one stay exact at long
/// wavelengths (a closed-form cubic loses them to cancellation).
fn hermitian_eigenvalues(a: &[Vec<C>]) -> Vec<f64> {
    let n = a.len();
    let m = 2 * n;
    let mut s = vec![vec![0.0; m]; m];
    for r in 0..n {
        for c in 0..n {
            s[r][c] = a[r][c].re;
            s[r + n][c + n] = a[r][c].re;
            s[r][c + n] = -a[r][c].im;
            s[r + n][c] = a[r][c].im;
        }
    }
    for _ in 0..100 {
        let mut off = 0.0;
        let mut diag = 0.0;
        for p in 0..m {
            for q in 0..m {
                if p == q {
                    diag += s[p][q] * s[p][q];
                } else {
                    off += s[p][q] * s[p][q];
                }
            }
        }
        if off <= 1e-32 * diag {
            break;
        }
        for p in 0..m {
            for q in p + 1..m {
                if s[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (s[q][q] - s[p][p]) / (2.0 * s[p][q]);
                let t = if theta == 0.0 {
                    1.0
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let sn = t * c;
                for row in s.iter_mut() {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - sn * kq;
                    row[q] = sn * kp + c * kq;
                }
                for k in 0..m {
                    let (pk, qk) = (s[p][k], s[q][k]);
                    s[p][k] = c * pk - sn * qk;
                    s[q][k] = sn * pk + c * qk;
                }
            }
        }
    }
    let mut e: Vec<f64> = (0..m).map(|p| s[p][p]).collect();
    e.sort_by(f64::total_cmp);
    // Each eigenvalue of the Hermitian matrix appears twice in the embedding.
    e.chunks(2).map(|x| 0.5 * (x[0] + x[1])).collect()
}

// ---------------------------------------------------------------------------------------
// Bloch tests.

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
                            // axis, tests/waves.rs), a = 1/3 hexagonal (fitted from the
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

// ---------------------------------------------------------------------------------------
// Spectral theory of the centroid speed (tests/waves.rs).

/// Power spectrum |Σ f_n e^{−iω t_n}|² of a sampled signal (direct DTFT).
fn power(samples: &[f64], dt: f64, omega: f64) -> f64 {
    let mut acc = C::default();
    for (n, &f) in samples.iter().enumerate() {
        if f != 0.0 {
            acc = acc + C::cis(-omega * n as f64 * dt) * f;
        }
    }
    acc.norm2()
}

struct Prediction {
    /// 1/⟨1/v_g⟩ with the integrator's dispersion (the prediction that is tested).
    c_lat: f64,
    /// The same without the integrator correction (lattice only).
    c_lat_space: f64,
    /// Weighted with the spectrum recorded at the first receiver (diagnostic).
    c_lat_rx: f64,
    /// Fraction of the drive's spectral energy above the top of the branch.
    above_band: f64,
    /// Fraction of the in-band drive energy with v_g < v_slow (too slow for the window).
    slow: f64,
}

fn predict(
    omega_lat: &dyn Fn(f64) -> f64,
    h: f64,
    dt: f64,
    drive: &[f64],
    received: &[f64],
    v_slow: f64,
) -> Prediction {
    let num_of = |k: f64| (2.0 / dt) * (0.5 * dt * omega_lat(k)).asin();
    // The branch is used up to its first maximum k_top (π/h for a monotonic branch; along
    // the hexagonal rows it folds back beyond the zone corner K, k h = 2π/3). Above
    // ω_fold = min ω(k ≥ k_top) a frequency has several (or no) wave numbers: the drive
    // energy there is counted as `above_band` and must be negligible.
    let zone = PI / h;
    let scan = 6000;
    let mut k_top = zone;
    for i in 1..=scan {
        let k = zone * i as f64 / scan as f64;
        if num_of(k) <= num_of(zone * (i - 1) as f64 / scan as f64) {
            k_top = zone * (i - 1) as f64 / scan as f64;
            break;
        }
    }
    let fold = (0..=scan)
        .map(|i| k_top + (zone - k_top) * i as f64 / scan as f64)
        .map(num_of)
        .fold(f64::INFINITY, f64::min);
    let k_max = k_top;
    let n = 3000;
    let dk = k_max / n as f64;
    let centroid_speed = |w: &dyn Fn(f64) -> f64, samples: &[f64]| {
        let (mut a, mut b) = (0.0, 0.0);
        for i in 0..n {
            let k = (i as f64 + 0.5) * dk;
            let e = 1e-4 * dk;
            let vg = (w(k + e) - w(k - e)) / (2.0 * e);
            assert!(vg > 0.0, "branch not monotonic at k h = {}", k * h);
            let p = power(samples, dt, w(k));
            a += p;
            b += p * vg;
        }
        b / a
    };
    let c_lat = centroid_speed(&num_of, drive);
    let (mut all, mut slow) = (0.0, 0.0);
    for i in 0..n {
        let k = (i as f64 + 0.5) * dk;
        let e = 1e-4 * dk;
        let vg = (num_of(k + e) - num_of(k - e)) / (2.0 * e);
        let p = power(drive, dt, num_of(k)) * vg;
        all += p;
        if vg < v_slow {
            slow += p;
        }
    }
    let c_lat_space = centroid_speed(omega_lat, drive);
    let c_lat_rx = centroid_speed(&num_of, received);
    let top = fold;
    let nyq = PI / dt;
    let m = 20000;
    let (mut inside, mut outside) = (0.0, 0.0);
    for i in 0..m {
        let w = (i as f64 + 0.5) * nyq / m as f64;
        let p = power(drive, dt, w);
        if w < top {
            inside += p;
        } else {
            outside += p;
        }
    }
    Prediction {
        c_lat,
        c_lat_space,
        c_lat_rx,
        above_band: outside / (inside + outside),
        slow: slow / all,
    }
}

fn centroid(samples: &[f64], dt: f64, stride: usize) -> f64 {
    let (mut a, mut b) = (0.0, 0.0);
    for (n, v) in samples.iter().enumerate().step_by(stride) {
        a += n as f64 * dt * v * v;
        b += v * v;
    }
    a / b
}

// ---------------------------------------------------------------------------------------
// Simulation.

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Wave {
    P,
    S,
}

struct Case {
    name: &'static str,
    packing: Packing,
    mode: RotationMode,
    /// The paper's force law of the averaged mode instead of the conservative one.
    papers_law: bool,
    plane: Plane,
    wave: Wave,
    /// Propagation axis: 0 = x (along the rows), 1 = y (normal to the rows).
    axis: usize,
    /// Continuum speed the test expects (m/s).
    c: f64,
    /// Pulse duration in units of (layer spacing)/c.
    pulse_layers: f64,
    receivers: [usize; 2],
    n_layers: usize,
}

const ENERGY_TOL: f64 = 5e-5;
const RX_TOL: f64 = 4e-4;

struct Outcome {
    c_meas: f64,
}

fn check(case: &Case) -> Outcome {
    let start = Instant::now();
    let m = steel();
    let mut rot = rotation(case.mode);
    rot.conservative = !case.papers_law;
    let axis = case.axis;
    let across = 1 - axis;
    let h = case.packing.layer_spacing_along(axis, D);
    // Periodic across the strip: 4 grid layers (hexagonal along y: 2 automata per row;
    // along x: 4 rows).
    let mut layers = [0, 0, 1];
    layers[axis] = case.n_layers;
    layers[across] = 4;
    let mut faces = [[FaceTopology::Open; 2]; 3];
    faces[across] = [FaceTopology::Periodic; 2];
    let lat = Lattice::build(&LatticeSpec {
        packing: case.packing,
        size: D,
        origin: DVec3::ZERO,
        layers,
        faces,
    })
    .expect("lattice");
    let mut sys = System::from_lattice(&lat, m, rot);
    sys.plane = Some(case.plane);
    let dt = COURANT * D / m.vp();
    let duration = case.pulse_layers * h / case.c;
    let pulse = TimeFunction::Bell { duration };
    let mut pol = DVec3::ZERO;
    let pol_axis = if case.wave == Wave::P { axis } else { across };
    pol[pol_axis] = 1.0;
    let constraints = Constraints {
        prescribed: vec![PrescribedMotion {
            automata: lat.face_layer(axis, 0),
            value: pol * V0,
            function: pulse,
            start: 0.0,
            angular: false,
            components: [true; 3],
        }],
        ..Constraints::default()
    };
    let receivers: Vec<Vec<usize>> = case
        .receivers
        .iter()
        .map(|&l| {
            (0..lat.n_real)
                .filter(|&i| lat.grid[i][axis] as usize == l)
                .collect()
        })
        .collect();
    assert!(receivers.iter().all(|r| r.len() >= 2));
    let length = (case.n_layers - 1) as f64 * h;
    let t_window = length / case.c + 0.5 * duration;
    let steps = (t_window / dt).ceil() as usize;
    let mut sim = Simulation::new(sys, constraints, vec![], dt);
    let mut rec = vec![vec![0.0]; 2];
    for _ in 0..steps {
        sim.step().expect("stable run");
        for (r, list) in receivers.iter().enumerate() {
            let v = list
                .iter()
                .map(|&i| sim.sys.vel.get(i)[pol_axis])
                .sum::<f64>();
            rec[r].push(v / list.len() as f64);
        }
    }
    let drive: Vec<f64> = (0..=(duration / dt).ceil() as usize)
        .map(|n| pulse.value(n as f64 * dt))
        .collect();
    let dz = (case.receivers[1] - case.receivers[0]) as f64 * h;
    assert!(dz >= 40.0 * D - 1e-12, "path shorter than 40 d");
    let t1 = centroid(&rec[0], dt, 1);
    let t2 = centroid(&rec[1], dt, 1);
    let c_meas = dz / (t2 - t1);
    let c_meas_half = dz / (centroid(&rec[1], dt, 2) - centroid(&rec[0], dt, 2));
    let e1: f64 = rec[0].iter().map(|v| v * v).sum();
    let e2: f64 = rec[1].iter().map(|v| v * v).sum();
    let mut truncation = 0.0;
    let mut tails = [0.0; 2];
    for (r, s) in rec.iter().enumerate() {
        let total: f64 = s.iter().map(|v| v * v).sum();
        let tail: f64 = s[s.len() - s.len() / 10..].iter().map(|v| v * v).sum();
        tails[r] = tail / total;
        truncation += tails[r] * t_window / (t2 - t1);
    }
    let model = Bloch2::new(case.packing, m, case.plane, rot);
    let omega_lat = |k: f64| model.omega2(k, axis, pol_axis).sqrt();
    let pred = predict(
        &omega_lat,
        h,
        dt,
        &drive,
        &rec[0],
        case.receivers[1] as f64 * h / t_window,
    );
    let (c, c_lat) = (case.c, pred.c_lat);
    let err_lat = (c_meas - c_lat).abs() / c_lat;
    let err_cont = (c_meas - c).abs() / c;
    let disp = (c_lat - c).abs() / c;
    let err_rx = (c_meas - pred.c_lat_rx).abs() / pred.c_lat_rx;
    let mut log = String::new();
    writeln!(
        log,
        "{}: {} automata, {steps} steps, T = {:.3} µs, Δ = {:.1} d, tails {:.1e}/{:.1e}, above band {:.1e}, slow {:.1e}, every-2nd-sample change {:.1e}, ∫v² rx2/rx1 − 1 = {:.1e}",
        case.name,
        lat.n_real,
        duration * 1e6,
        dz / D,
        tails[0],
        tails[1],
        pred.above_band,
        pred.slow,
        c_meas_half / c_meas - 1.0,
        e2 / e1 - 1.0
    )
    .unwrap();
    write!(
        log,
        "  c = {c:.3} m/s, c_lat = {c_lat:.3} m/s (space only {:.3}, rx spectrum {:.3}), c_meas = {c_meas:.3} m/s | \
         |c_meas−c_lat|/c_lat = {:.4} %, |c_meas−c|/c = {:.4} %, |c_lat−c|/c = {:.4} %, rx {:.1e} | {:.2} s",
        pred.c_lat_space,
        pred.c_lat_rx,
        100.0 * err_lat,
        100.0 * err_cont,
        100.0 * disp,
        err_rx,
        start.elapsed().as_secs_f64()
    )
    .unwrap();
    println!("{log}");
    for (r, &t) in tails.iter().enumerate() {
        assert!(
            t < 1e-5,
            "{}: window not quiet at receiver {r} ({t:.2e})",
            case.name
        );
    }
    assert!(pred.above_band < 1e-4, "{}: pulse too short", case.name);
    assert!(truncation < 1e-4, "{}: window truncation", case.name);
    assert!(pred.slow < 2e-5, "{}: too slow for the window", case.name);
    assert!(
        disp > MEASUREMENT_TOL,
        "{}: the lattice correction {:.3} % does not exceed the tolerance: shorten the pulse",
        case.name,
        100.0 * disp
    );
    assert!(
        err_lat < MEASUREMENT_TOL,
        "{}: c_meas = {c_meas} vs lattice prediction {c_lat} ({:.3} %)",
        case.name,
        100.0 * err_lat
    );
    // (|c_meas − c| ≤ |c_meas − c_lat| + |c_lat − c| follows from the two checks above, so it
    // is not asserted; the check on `disp` is what makes the lattice check able to fail.)
    assert!(
        err_rx < RX_TOL,
        "{}: vs received spectrum {err_rx:e}",
        case.name
    );
    assert!(
        (e2 / e1 - 1.0).abs() < ENERGY_TOL,
        "{}: ∫v²dt changes by {:.2e}",
        case.name,
        e2 / e1 - 1.0
    );
    record(&Claim {
        key: &format!("twod-waves.{}", slug(case.name)),
        claim: &format!("2D plane wave {}: centroid speed", case.name),
        measured: c_meas,
        reference: c_lat,
        reference_from: "Bloch model of the 2D lattice, spectrum-weighted group velocity",
        unit: "m/s",
        tolerance: MEASUREMENT_TOL,
        note: &format!(
            "continuum {c:.2} m/s ({:+.2} %); lattice correction at the pulse {:.2} %",
            100.0 * (c_meas - c) / c,
            100.0 * disp
        ),
        test: "tests/twod_waves.rs::check",
    });
    Outcome { c_meas }
}

fn along_y(
    name: &'static str,
    packing: Packing,
    mode: RotationMode,
    wave: Wave,
    c: f64,
    pulse_layers: f64,
) -> Case {
    // Hexagonal rows are (√3/2)d apart: 60 rows = 52 d, 200 rows = 173 d.
    Case {
        name,
        packing,
        mode,
        papers_law: false,
        plane: Plane::Strain,
        wave,
        axis: 1,
        c,
        pulse_layers,
        receivers: [40, 100],
        n_layers: 200,
    }
}

#[test]
fn p_wave_hexagonal_no_rotation() {
    let c = steel().vp();
    check(&along_y(
        "P, hex, none",
        Packing::Hexagonal,
        RotationMode::None,
        Wave::P,
        c,
        20.0,
    ));
}

#[test]
fn p_wave_hexagonal_independent_rotation() {
    let c = steel().vp();
    check(&along_y(
        "P, hex, independent",
        Packing::Hexagonal,
        RotationMode::Independent,
        Wave::P,
        c,
        20.0,
    ));
}

#[test]
fn s_wave_hexagonal_independent_rotation() {
    let c = steel().vs();
    check(&along_y(
        "S, hex, independent",
        Packing::Hexagonal,
        RotationMode::Independent,
        Wave::S,
        c,
        24.0,
    ));
}

#[test]
fn s_wave_hexagonal_averaged_rotation() {
    // The paper's law: its lattice correction (+0.77 %) exceeds the tolerance at this
    // pulse. The conservative law is dispersion-free to O(s²) normal to the rows (Bloch
    // closed forms above): +0.03 % here, too small to tell from c; it is checked along the
    // square axis instead (s_wave_square_averaged_conservative).
    let c = steel().vs();
    check(&Case {
        papers_law: true,
        ..along_y(
            "S, hex, averaged (paper's law)",
            Packing::Hexagonal,
            RotationMode::Averaged,
            Wave::S,
            c,
            20.0,
        )
    });
}

#[test]
fn s_wave_square_averaged_conservative() {
    let c = steel().vs();
    check(&along_y(
        "S, square, averaged",
        Packing::Square,
        RotationMode::Averaged,
        Wave::S,
        c,
        8.0,
    ));
}

/// The paper's 2D close packing without rotation: S at √2·vs (docs/theory.md §2.6).
#[test]
fn s_wave_hexagonal_without_rotation_is_root2_vs() {
    let vs = steel().vs();
    let o = check(&along_y(
        "S, hex, none",
        Packing::Hexagonal,
        RotationMode::None,
        Wave::S,
        SQRT_2 * vs,
        16.0,
    ));
    assert!(o.c_meas > 1.3 * vs, "c_meas = {} m/s", o.c_meas);
}

#[test]
fn s_wave_square_without_rotation_is_root2_vs() {
    let vs = steel().vs();
    let o = check(&along_y(
        "S, square, none",
        Packing::Square,
        RotationMode::None,
        Wave::S,
        SQRT_2 * vs,
        16.0,
    ));
    assert!(o.c_meas > 1.3 * vs, "c_meas = {} m/s", o.c_meas);
}

#[test]
fn p_and_s_waves_square_independent_rotation() {
    let m = steel();
    check(&along_y(
        "P, square, independent",
        Packing::Square,
        RotationMode::Independent,
        Wave::P,
        m.vp(),
        20.0,
    ));
    check(&along_y(
        "S, square, independent",
        Packing::Square,
        RotationMode::Independent,
        Wave::S,
        m.vs(),
        24.0,
    ));
}

#[test]
fn p_wave_hexagonal_plane_stress() {
    // Plane stress: P at √((λ* + 2G)/ρ) = √(E/(ρ(1 − ν²))) = 5386 m/s, not vp.
    let m = steel();
    let c = (m.young_modulus() / (m.density * (1.0 - m.poisson_ratio().powi(2)))).sqrt();
    let mut case = along_y(
        "P, hex, independent, plane stress",
        Packing::Hexagonal,
        RotationMode::Independent,
        Wave::P,
        c,
        20.0,
    );
    case.plane = Plane::Stress;
    let o = check(&case);
    assert!(o.c_meas < 0.95 * m.vp());
}

fn hex_along_x(name: &'static str, mode: RotationMode, wave: Wave, c: f64, pulse: f64) -> Case {
    // Along the rows the layers are the grid columns, d/2 apart (each holds alternate rows;
    // the driven face takes the outermost automaton of every row, columns 0 and 1): 100
    // columns = 50 d between the receivers.
    Case {
        name,
        packing: Packing::Hexagonal,
        mode,
        papers_law: false,
        plane: Plane::Strain,
        wave,
        axis: 0,
        c,
        pulse_layers: pulse,
        receivers: [60, 160],
        n_layers: 360,
    }
}

/// Isotropy in the simulation: along the rows the hexagonal packing carries the same speeds.
#[test]
fn hexagonal_waves_along_the_rows() {
    let m = steel();
    check(&hex_along_x(
        "P, hex along x, none",
        RotationMode::None,
        Wave::P,
        m.vp(),
        40.0,
    ));
    let o = check(&hex_along_x(
        "S, hex along x, none",
        RotationMode::None,
        Wave::S,
        SQRT_2 * m.vs(),
        32.0,
    ));
    assert!(o.c_meas > 1.3 * m.vs());
    check(&hex_along_x(
        "S, hex along x, independent",
        RotationMode::Independent,
        Wave::S,
        m.vs(),
        48.0,
    ));
}
