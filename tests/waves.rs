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
//! docs/theory.md §4.5 (checked in `bloch_analysis_reproduces_theory_4_5`):
//!
//! * P, EV form:               ρω²d² = 4G(1 − cos s) + λ sin² s           (all rotation modes)
//! * S, no rotation:           ρω²d² = 4G(1 − cos s)
//! * S, averaged rotation:     ρω²d² = G[4(1 − cos s) − (1 − cos 2s)/2]
//! * S, own rotation DOF:      acoustic root of the 2×2 problem of §4.5 in (u_x, θ_y),
//!   [a − mω², b; b*, c − Jω²] with a = 4Gd(1 − cos s), b = 2iGd² sin s,
//!   c = d³(G(3 + cos s) + 2c_b(1 − cos s)) (m = ρd³, J = m d²/6).
//!
//! FCC along [001] (derived here; the same algebra done symbolically and checked against
//! `BlochModel` in the test above). The (001) layers are spaced h = d/√2; each automaton has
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

mod common;

use common::{Claim, record, slug};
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
const D: f64 = 2.5e-3;
/// Time step in units of d/vp (docs/theory.md §0.5, §7.2).
const COURANT: f64 = 0.2;
/// Drive amplitude (m/s): strain ~ v0/c ≈ 2e-7, linear.
const V0: f64 = 1e-3;
/// Relative measurement tolerance on the centroid speed (see the module comment).
const MEASUREMENT_TOL: f64 = 3e-3;

fn steel() -> Material {
    material::preset("steel").expect("steel preset")
}

// ---------------------------------------------------------------------------------------
// Minimal complex arithmetic for the Bloch analysis.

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

/// A complex 3-vector `re + i·im`.
#[derive(Clone, Copy, Debug, Default)]
struct CV {
    re: DVec3,
    im: DVec3,
}

impl CV {
    const ZERO: CV = CV {
        re: DVec3::ZERO,
        im: DVec3::ZERO,
    };
    fn real(v: DVec3) -> CV {
        CV {
            re: v,
            im: DVec3::ZERO,
        }
    }
    fn scale(self, c: C) -> CV {
        CV {
            re: self.re * c.re - self.im * c.im,
            im: self.im * c.re + self.re * c.im,
        }
    }
    fn dot(self, n: DVec3) -> C {
        C {
            re: self.re.dot(n),
            im: self.im.dot(n),
        }
    }
    /// self × n
    fn cross(self, n: DVec3) -> CV {
        CV {
            re: self.re.cross(n),
            im: self.im.cross(n),
        }
    }
    fn transform(self, m: DMat3) -> CV {
        CV {
            re: m * self.re,
            im: m * self.im,
        }
    }
    fn component(self, a: usize) -> C {
        C {
            re: self.re[a],
            im: self.im[a],
        }
    }
}

impl Add for CV {
    type Output = CV;
    fn add(self, o: CV) -> CV {
        CV {
            re: self.re + o.re,
            im: self.im + o.im,
        }
    }
}

impl Sub for CV {
    type Output = CV;
    fn sub(self, o: CV) -> CV {
        CV {
            re: self.re - o.re,
            im: self.im - o.im,
        }
    }
}

impl Mul<f64> for CV {
    type Output = CV;
    fn mul(self, f: f64) -> CV {
        CV {
            re: self.re * f,
            im: self.im * f,
        }
    }
}

// ---------------------------------------------------------------------------------------
// Exact linearised Bloch analysis of the pair law (independent of the simulator's code).

/// The linearised MCA law of identical automata on a perfect lattice (docs/theory.md §1.4–1.7,
/// §2.4 EV form, §3 modes a–c), for Bloch waves `u_j = U e^{ik·R_j}`, `θ_j = Θ e^{ik·R_j}`.
struct BlochModel {
    /// Neighbour vectors r (|r| = d).
    neighbours: Vec<DVec3>,
    d: f64,
    area: f64,
    volume: f64,
    mass: f64,
    inertia: f64,
    g: f64,
    lambda: f64,
    c_t: f64,
    c_b: f64,
    /// Cosserat couple modulus α_c (docs/theory.md §3d).
    alpha: f64,
    mode: RotationMode,
    /// A⁻¹ with A = Σ (r²𝟙 − r⊗r) (docs/theory.md §3c).
    a_inv: DMat3,
    /// The share of the G part of τ whose moment acts back through Ω (the gradient of the
    /// shear energy; 0 for the paper's law): 1 averaged, 1 − α_c/G cosserat.
    reaction: f64,
}

impl BlochModel {
    fn new(packing: Packing, d: f64, m: Material, rot: Rotation) -> Self {
        let neighbours: Vec<DVec3> = match packing {
            Packing::Cubic => vec![
                DVec3::X,
                -DVec3::X,
                DVec3::Y,
                -DVec3::Y,
                DVec3::Z,
                -DVec3::Z,
            ]
            .into_iter()
            .map(|v| v * d)
            .collect(),
            Packing::Fcc => {
                let mut v = Vec::new();
                for a in [-1.0, 1.0] {
                    for b in [-1.0, 1.0] {
                        v.push(DVec3::new(a, b, 0.0));
                        v.push(DVec3::new(a, 0.0, b));
                        v.push(DVec3::new(0.0, a, b));
                    }
                }
                v.into_iter().map(|x| x * (d / SQRT_2)).collect()
            }
            _ => unreachable!("3D packings only (2D: tests/twod_waves.rs)"),
        };
        let (volume, area) = match packing {
            Packing::Cubic => (d * d * d, d * d),
            Packing::Fcc => (d * d * d / SQRT_2, d * d / (2.0 * SQRT_2)),
            _ => unreachable!("3D packings only"),
        };
        let mut a = DMat3::ZERO;
        for r in &neighbours {
            a += DMat3::IDENTITY * r.length_squared()
                - DMat3::from_cols(*r * r.x, *r * r.y, *r * r.z);
        }
        let mass = m.density * volume;
        let inertia = match rot.inertia {
            Inertia::Cube => mass * d * d / 6.0,
            Inertia::Sphere => mass * d * d / 10.0,
            Inertia::Disc => mass * d * d / 8.0,
            Inertia::Value(j) => j,
        };
        BlochModel {
            neighbours,
            d,
            area,
            volume,
            mass,
            inertia,
            g: m.shear_modulus,
            lambda: m.bulk_modulus - 2.0 / 3.0 * m.shear_modulus,
            c_t: rot.c_t,
            c_b: rot.c_b,
            alpha: rot.alpha_c,
            mode: rot.mode,
            a_inv: a.inverse(),
            reaction: rot.reaction_share(m.shear_modulus),
        }
    }

    /// Force and moment on the automaton at the origin for the Bloch amplitudes (U, Θ).
    fn generalized_force(&self, k: DVec3, u: CV, th: CV) -> [C; 6] {
        let (d, s, g, lam) = (self.d, self.area, self.g, self.lambda);
        let q = 0.5 * d;
        let phases: Vec<C> = self.neighbours.iter().map(|r| C::cis(k.dot(*r))).collect();
        // εv_0 = (1/V) Σ_j q S ε_0j  (docs/theory.md §2.4); εv_j = p_j εv_0.
        let mut ev = C::default();
        // Σ_j r × (u_j − u_0) for the averaged rotation Ω_0 (docs/theory.md §3c).
        let mut ang = CV::ZERO;
        for (r, &p) in self.neighbours.iter().zip(&phases) {
            let du = u.scale(p - C::ONE);
            ev = ev + du.dot(*r / d) * (q * s / (self.volume * d));
            ang = ang + cross_real(*r, du);
        }
        let omega_avg = ang.transform(self.a_inv);
        let mut f = CV::ZERO;
        let mut m = CV::ZERO;
        // Moment that the shear energy owes to Ω_0 (it depends on Ω_0 through the slips).
        let mut m_omega = CV::ZERO;
        for (r, &p) in self.neighbours.iter().zip(&phases) {
            let n = *r / d;
            let du = u.scale(p - C::ONE);
            let eps = du.dot(n) * (1.0 / d);
            let sigma = eps * (2.0 * g) + (ev + ev * p) * (0.5 * lam);
            // ω̃_i + ω̃_j integrated: the rotations that the mode assigns (§1.4, §3).
            let rot = match self.mode {
                RotationMode::None => CV::ZERO,
                RotationMode::Independent => th + th.scale(p),
                RotationMode::Averaged | RotationMode::Cosserat => omega_avg + omega_avg.scale(p),
            };
            let du_perp = du - CV::real(n).scale(du.dot(n));
            // Tangential displacement at the contact (§1.4): l = (Δu)⊥ − q(θ_i + θ_j) × n.
            let l = du_perp - rot.cross(n) * q;
            let mut tau = l * (2.0 * g / d);
            m_omega = m_omega + cross_real(n, tau * (s * self.reaction)) * q;
            if self.mode == RotationMode::Cosserat {
                // Couple part (§3d): −q[(θ_i − Ω_i) + (θ_j − Ω_j)] × n with modulus α_c.
                let rel = (th - omega_avg) + (th - omega_avg).scale(p);
                tau = tau - rel.cross(n) * (q * 2.0 * self.alpha / d);
            }
            let force = (CV::real(n).scale(sigma) + tau) * s;
            f = f + force;
            if self.mode.has_own_dof() {
                // q n × F + K, K = −S r [c_t P_n + c_b(𝟙 − P_n)](θ_i − θ_j) (§1.7, §3b); the
                // part of F that acts through Ω moves to the reaction below.
                let phi = th.scale(C::ONE - p);
                let twist = CV::real(n).scale(phi.dot(n));
                let k_rel = (twist * self.c_t + (phi - twist) * self.c_b) * (-s * d);
                m = m + cross_real(n, force) * q + k_rel;
            }
        }
        if self.reaction != 0.0 {
            m = m - m_omega;
            // Ω_i = A⁻¹ Σ_j r_ij × (u_j − u_i) (integrated) enters the energy of every bond
            // of i; its gradient is W_i × r_ij on j and −W_i × r_ij on i, W = A⁻¹ M_Ω. On
            // the automaton at the origin: −W_0 × r_j from its own Ω and W_j × r_j0 =
            // −p_j W_0 × r_j from each neighbour's.
            let w = m_omega.transform(self.a_inv);
            for (r, &p) in self.neighbours.iter().zip(&phases) {
                f = f - (w + w.scale(p)).cross(*r);
            }
        }
        [
            f.component(0),
            f.component(1),
            f.component(2),
            m.component(0),
            m.component(1),
            m.component(2),
        ]
    }

    /// Stiffness (dynamical) matrix K(k): ω² M X = K X with M = diag(m, m, m, J, J, J).
    fn matrix(&self, k: DVec3) -> [[C; 6]; 6] {
        let mut out = [[C::default(); 6]; 6];
        for col in 0..6 {
            let mut e = [DVec3::ZERO; 2];
            e[col / 3][col % 3] = 1.0;
            let f = self.generalized_force(k, CV::real(e[0]), CV::real(e[1]));
            for row in 0..6 {
                out[row][col] = f[row] * -1.0;
            }
        }
        out
    }

    /// ω_lat² of the plane wave along z with polarisation axis `pol` (2: P, 0: S along x),
    /// acoustic branch. In the own-rotation mode the S wave couples u_x with θ_y.
    fn omega2(&self, k: f64, pol: usize) -> f64 {
        let km = self.matrix(DVec3::new(0.0, 0.0, k));
        let a = km[pol][pol].re;
        if pol == 2 || !self.mode.has_own_dof() {
            return a / self.mass;
        }
        // (u_x, θ_y): rows/cols 0 and 4 (K_04 K_40 = |K_04|² where K is Hermitian).
        let (b2, c) = ((km[0][4] * km[4][0]).re, km[4][4].re);
        let (m, j) = (self.mass, self.inertia);
        let tr = a * j + c * m;
        let det = a * c - b2;
        (tr - (tr * tr - 4.0 * m * j * det).max(0.0).sqrt()) / (2.0 * m * j)
    }
}

/// a × v for a real vector a.
fn cross_real(a: DVec3, v: CV) -> CV {
    CV {
        re: a.cross(v.re),
        im: a.cross(v.im),
    }
}

// ---------------------------------------------------------------------------------------
// Spectral theory of the centroid speed.

/// Power spectrum |Σ f_n e^{−iω t_n}|² of a sampled signal (direct DTFT).
fn power(samples: &[f64], dt: f64, omega: f64) -> f64 {
    let mut acc = C::default();
    for (n, &f) in samples.iter().enumerate() {
        if f != 0.0 {
            acc = acc + C::cis(-omega * n as f64 * dt) * f;
        }
    }
    acc.re * acc.re + acc.im * acc.im
}

/// Centroid speed predictions for a branch ω_lat(k), k ∈ (0, π/h].
struct Prediction {
    /// 1/⟨1/v_g⟩ with the integrator's dispersion (the prediction that is tested).
    c_lat: f64,
    /// The same without the integrator correction (lattice only).
    c_lat_space: f64,
    /// 1/⟨1/v_g⟩ weighted with the spectrum recorded at the first receiver (diagnostic).
    c_lat_rx: f64,
    /// Fraction of the drive's spectral energy above the top of the branch (not carried).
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
    let k_max = PI / h;
    let n = 3000;
    let dk = k_max / n as f64;
    let num_of = |k: f64| (2.0 / dt) * (0.5 * dt * omega_lat(k)).asin();
    // Σ P(ω(k)) dk / Σ P(ω(k)) v_g(k) dk = ⟨1/v_g⟩ over the power spectrum (dω = v_g dk).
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
    // Spectral energy of the drive above the branch top, up to the Nyquist frequency.
    let top = num_of(k_max);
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
    wave: Wave,
    /// Continuum speed the test expects (m/s).
    c: f64,
    /// Pulse duration in units of (layer spacing)/c.
    pulse_layers: f64,
    /// Receiver layers and the number of layers.
    receivers: [usize; 2],
    nz: usize,
}

struct Outcome {
    c_meas: f64,
    /// The same from every second sample (sampling check).
    c_meas_half: f64,
    /// ∫v² dt at the second receiver over that at the first (1 if lossless, by Parseval).
    energy_ratio: f64,
    /// Bound on the relative centroid-speed error from the window (see `run`).
    truncation: f64,
    /// Energy fraction in the last tenth of each window.
    tails: [f64; 2],
    pred: Prediction,
    elapsed: f64,
    /// Per-run details, printed with the result.
    log: String,
}

fn rotation(packing: Packing, mode: RotationMode) -> Rotation {
    let g = steel().shear_modulus;
    Rotation {
        mode,
        c_t: g,
        c_b: g,
        inertia: Inertia::default_for(packing),
        // Cosserat: a couple modulus well away from both limits (0 and G).
        alpha_c: if mode == RotationMode::Cosserat {
            0.25 * g
        } else {
            g
        },
        conservative: true,
    }
}

/// Energy centroid Σ t v² / Σ v² (every `stride`-th sample).
fn centroid(samples: &[f64], dt: f64, stride: usize) -> f64 {
    let (mut a, mut b) = (0.0, 0.0);
    for (n, v) in samples.iter().enumerate().step_by(stride) {
        a += n as f64 * dt * v * v;
        b += v * v;
    }
    a / b
}

fn run(case: &Case) -> Outcome {
    let start = Instant::now();
    let steel = steel();
    let rot = rotation(case.packing, case.mode);
    let h = case.packing.layer_spacing(D);
    let spec = LatticeSpec {
        packing: case.packing,
        size: D,
        origin: DVec3::ZERO,
        layers: [4, 4, case.nz],
        faces: [
            [FaceTopology::Periodic; 2],
            [FaceTopology::Periodic; 2],
            [FaceTopology::Open; 2],
        ],
    };
    let lat = Lattice::build(&spec).expect("lattice");
    let sys = System::from_lattice(&lat, steel, rot);
    let dt = COURANT * D / steel.vp();
    let duration = case.pulse_layers * h / case.c;
    let pulse = TimeFunction::Bell { duration };
    let (pol, axis) = match case.wave {
        Wave::P => (DVec3::Z, 2),
        Wave::S => (DVec3::X, 0),
    };
    let constraints = Constraints {
        prescribed: vec![PrescribedMotion {
            automata: lat.face_layer(2, 0),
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
                .filter(|&i| lat.grid[i][2] as usize == l)
                .collect()
        })
        .collect();
    assert!(receivers.iter().all(|r| r.len() == 16 || r.len() == 8));
    // Window end: halfway between the end of the direct pulse and the start of the
    // reflection from the free end (at distance L from the source), the same for both
    // receivers: ((z_r/c + T) + (2L − z_r)/c)/2 = L/c + T/2.
    let length = (case.nz - 1) as f64 * h;
    let t_window = length / case.c + 0.5 * duration;
    let steps = (t_window / dt).ceil() as usize;
    let mut sim = Simulation::new(sys, constraints, vec![], dt);
    // Layer-averaged velocity at t_n = n Δt, n = 0..=steps (at rest at n = 0).
    let mut rec = vec![vec![0.0]; 2];
    for _ in 0..steps {
        sim.step().expect("stable run");
        for (r, list) in receivers.iter().enumerate() {
            let v = list.iter().map(|&i| sim.sys.vel.get(i)[axis]).sum::<f64>();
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

    // Window check: the last tenth of each window carries a negligible part of the energy
    // (the whole direct pulse is inside and the reflection outside). Energy fraction ε at
    // most t_window away from the centroid moves the centroid by at most ε·t_window.
    let mut log = String::new();
    let mut truncation = 0.0;
    let mut tails = [0.0; 2];
    for (r, s) in rec.iter().enumerate() {
        let total: f64 = s.iter().map(|v| v * v).sum();
        let tail: f64 = s[s.len() - s.len() / 10..].iter().map(|v| v * v).sum();
        let peak = s.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        tails[r] = tail / total;
        truncation += tails[r] * t_window / (t2 - t1);
        writeln!(
            log,
            "  receiver {r} (layer {}): peak v = {:.4e} m/s, energy in the last tenth of the window = {:.1e}",
            case.receivers[r], peak, tails[r]
        )
        .unwrap();
    }

    let model = BlochModel::new(case.packing, D, steel, rot);
    let omega_lat = |k: f64| model.omega2(k, axis).sqrt();
    let pred = predict(
        &omega_lat,
        h,
        dt,
        &drive,
        &rec[0],
        case.receivers[1] as f64 * h / t_window,
    );
    let elapsed = start.elapsed().as_secs_f64();
    writeln!(
        log,
        "  {} automata, {steps} steps, T = {:.3} µs, dt = {:.4} µs, Δz = {:.1} d, t_c = {:.4} / {:.4} µs",
        lat.n_real,
        duration * 1e6,
        dt * 1e6,
        dz / D,
        t1 * 1e6,
        t2 * 1e6
    )
    .unwrap();
    Outcome {
        c_meas,
        c_meas_half,
        energy_ratio: e2 / e1,
        truncation,
        tails,
        pred,
        elapsed,
        log,
    }
}

/// Lossless propagation: ∫v²dt is the same at both receivers (Parseval: |V(ω)| does not
/// change along the bar). Only the window can change the ratio: the energy outside it
/// (< 10⁻⁵ per receiver, asserted) and the components too slow to reach the second receiver
/// inside its window (< 2·10⁻⁵ of the drive spectrum, computed and asserted).
const ENERGY_TOL: f64 = 5e-5;
/// Check against the prediction weighted with the spectrum recorded at the first receiver,
/// which removes item (3) of the budget. What remains: (1), (2) ≤ 10⁻⁴, and the slow
/// components recorded at the first receiver but missing at the second: fraction
/// ≤ ENERGY_TOL, each with c/v_g − 1 ≤ t_window·c/z_1 − 1 ≈ 4.3, i.e. ≤ 2.2·10⁻⁴.
const RX_TOL: f64 = 4e-4;

/// The cases whose lattice correction at their pulse is below MEASUREMENT_TOL, so that (a)
/// cannot tell them from a dispersion-free result: the S waves of the averaged mode are
/// nearly dispersion-free (sc 0.22 %, FCC 0.065 % at their pulses; FCC reaches only 0.20 %
/// with a pulse of 8 layers, where its correction changes sign).
const WEAKLY_DISPERSIVE: [&str; 2] = ["S, sc, averaged", "S, fcc, averaged"];

/// Run a case, print the numbers and assert (a) agreement with the lattice prediction,
/// (b) that (a) can fail for a dispersion-free result, (c) agreement with the prediction
/// for the received spectrum and (d) lossless propagation.
fn check(case: &Case) -> Outcome {
    let o = run(case);
    let (c, c_lat, c_meas) = (case.c, o.pred.c_lat, o.c_meas);
    let err_lat = (c_meas - c_lat).abs() / c_lat;
    let err_cont = (c_meas - c).abs() / c;
    let disp = (c_lat - c).abs() / c;
    let err_rx = (c_meas - o.pred.c_lat_rx).abs() / o.pred.c_lat_rx;
    let mut log = format!("{}:\n{}", case.name, o.log);
    writeln!(
        log,
        "  c_lat(space only) = {:.3} m/s, c_lat(rx spectrum) = {:.3} m/s, drive energy above the band = {:.1e}, too slow for the window = {:.1e}",
        o.pred.c_lat_space, o.pred.c_lat_rx, o.pred.above_band, o.pred.slow
    )
    .unwrap();
    writeln!(
        log,
        "  sampling: every 2nd sample changes c_meas by {:.1e}; truncation bound {:.1e}; ∫v² rx2/rx1 − 1 = {:.1e}",
        o.c_meas_half / c_meas - 1.0,
        o.truncation,
        o.energy_ratio - 1.0
    )
    .unwrap();
    write!(
        log,
        "  c = {c:.3} m/s, c_lat = {c_lat:.3} m/s, c_meas = {c_meas:.3} m/s | \
         |c_meas−c_lat|/c_lat = {:.4} %, |c_meas−c|/c = {:.4} %, |c_lat−c|/c = {:.4} %, \
         |c_meas−c_lat(rx)|/c_lat(rx) = {:.1e} | {:.2} s",
        100.0 * err_lat,
        100.0 * err_cont,
        100.0 * disp,
        err_rx,
        o.elapsed
    )
    .unwrap();
    // One print per case, so that parallel tests do not interleave their lines.
    println!("{log}");
    for (r, &t) in o.tails.iter().enumerate() {
        assert!(
            t < 1e-5,
            "{}: the window is not quiet at its end at receiver {r} ({t:.2e})",
            case.name
        );
    }
    assert!(
        o.pred.above_band < 1e-4,
        "{}: the pulse is too short for the lattice",
        case.name
    );
    assert!(o.truncation < 1e-4, "{}: window truncation", case.name);
    assert!(
        o.pred.slow < 2e-5,
        "{}: too much of the pulse is slower than the window allows",
        case.name
    );
    assert!(
        err_lat < MEASUREMENT_TOL,
        "{}: c_meas = {c_meas} m/s vs lattice prediction {c_lat} m/s ({:.3} % > {:.1} %)",
        case.name,
        100.0 * err_lat,
        100.0 * MEASUREMENT_TOL
    );
    // (b) The test tells the lattice from the continuum: a dispersion-free result would fail
    // (a), because the lattice correction exceeds the tolerance, except for the cases listed
    // as weakly dispersive at their pulse (and those must stay below it, so the list is true).
    if WEAKLY_DISPERSIVE.contains(&case.name) {
        assert!(
            disp <= MEASUREMENT_TOL,
            "{}: the lattice correction {:.3} % now exceeds the tolerance: remove it from WEAKLY_DISPERSIVE",
            case.name,
            100.0 * disp
        );
    } else {
        assert!(
            disp > MEASUREMENT_TOL,
            "{}: the lattice correction {:.3} % does not exceed the tolerance, so a dispersion-free result would pass: shorten the pulse",
            case.name,
            100.0 * disp
        );
    }
    assert!(
        err_rx < RX_TOL,
        "{}: c_meas = {c_meas} m/s vs {} m/s predicted for the received spectrum",
        case.name,
        o.pred.c_lat_rx
    );
    assert!(
        (o.energy_ratio - 1.0).abs() < ENERGY_TOL,
        "{}: ∫v²dt changes by {:.2e} between the receivers (lossless: 0)",
        case.name,
        o.energy_ratio - 1.0
    );
    let note = format!(
        "continuum {c:.2} m/s ({:+.2} %); lattice correction at the pulse {:.2} %{}",
        100.0 * (c_meas - c) / c,
        100.0 * disp,
        if WEAKLY_DISPERSIVE.contains(&case.name) {
            ", below the tolerance (weakly dispersive)"
        } else {
            ""
        }
    );
    record(&Claim {
        key: &format!("waves.{}", slug(case.name)),
        claim: &format!("plane wave {}: centroid speed", case.name),
        measured: c_meas,
        reference: c_lat,
        reference_from: "Bloch model of the lattice, spectrum-weighted group velocity",
        unit: "m/s",
        tolerance: MEASUREMENT_TOL,
        note: &note,
        test: "tests/waves.rs::check",
    });
    o
}

fn sc(name: &'static str, mode: RotationMode, wave: Wave, c: f64, pulse_layers: f64) -> Case {
    Case {
        name,
        packing: Packing::Cubic,
        mode,
        wave,
        c,
        pulse_layers,
        receivers: [40, 100],
        nz: 200,
    }
}

fn fcc(name: &'static str, mode: RotationMode, wave: Wave, c: f64, pulse_layers: f64) -> Case {
    Case {
        name,
        packing: Packing::Fcc,
        mode,
        wave,
        c,
        pulse_layers,
        // 60 layers of d/√2 = 42.4 d.
        receivers: [40, 100],
        nz: 200,
    }
}

// ---------------------------------------------------------------------------------------
// Tests.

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
fn p_wave_cubic_no_rotation() {
    check(&sc(
        "P, sc, none",
        RotationMode::None,
        Wave::P,
        steel().vp(),
        20.0,
    ));
}

#[test]
fn p_wave_cubic_independent_rotation() {
    check(&sc(
        "P, sc, independent",
        RotationMode::Independent,
        Wave::P,
        steel().vp(),
        20.0,
    ));
}

#[test]
fn p_wave_cubic_averaged_rotation() {
    check(&sc(
        "P, sc, averaged",
        RotationMode::Averaged,
        Wave::P,
        steel().vp(),
        20.0,
    ));
}

/// The paper's claim (docs/theory.md §2.6): without rotation the S wave travels at √2·vs.
#[test]
fn s_wave_without_rotation_is_root2_vs() {
    let vs = steel().vs();
    let o = check(&sc(
        "S, sc, none",
        RotationMode::None,
        Wave::S,
        SQRT_2 * vs,
        16.0,
    ));
    // Explicitly: not vs.
    assert!(o.c_meas > 1.3 * vs, "c_meas = {} m/s", o.c_meas);
}

/// Without rotation the FCC S wave also travels at √2·vs. The normal and the tangential
/// stiffness of a bond are both 2GS/r, so without rotation the lattice is a lattice of
/// isotropic springs; for a shear wave along z (εv = 0 by the ±n_x symmetry of the
/// neighbours) its long-wave limit is ρc² = (GSr/V) Σ n_z², and the isotropic fabric
/// (rS/2V) Σ n⊗n = 𝟙 makes that 2G on every packing (sc: 6/3 neighbours' worth of n_z²
/// with Sr/V = 1, FCC: 12/3 with Sr/V = 1/2).
#[test]
fn s_wave_fcc_without_rotation_is_root2_vs() {
    let vs = steel().vs();
    let o = check(&fcc(
        "S, fcc, none",
        RotationMode::None,
        Wave::S,
        SQRT_2 * vs,
        20.0,
    ));
    assert!(o.c_meas > 1.3 * vs, "c_meas = {} m/s", o.c_meas);
}

#[test]
fn s_wave_cubic_independent_rotation() {
    check(&sc(
        "S, sc, independent",
        RotationMode::Independent,
        Wave::S,
        steel().vs(),
        24.0,
    ));
}

#[test]
fn s_wave_cubic_averaged_rotation() {
    check(&sc(
        "S, sc, averaged",
        RotationMode::Averaged,
        Wave::S,
        steel().vs(),
        20.0,
    ));
}

#[test]
fn p_wave_fcc_independent_rotation() {
    check(&fcc(
        "P, fcc, independent",
        RotationMode::Independent,
        Wave::P,
        steel().vp(),
        20.0,
    ));
}

#[test]
fn s_wave_fcc_independent_rotation() {
    check(&fcc(
        "S, fcc, independent",
        RotationMode::Independent,
        Wave::S,
        steel().vs(),
        28.0,
    ));
}

#[test]
fn s_wave_fcc_averaged_rotation() {
    check(&fcc(
        "S, fcc, averaged",
        RotationMode::Averaged,
        Wave::S,
        steel().vs(),
        20.0,
    ));
}

#[test]
fn s_wave_fcc_cosserat() {
    check(&fcc(
        "S, fcc, cosserat (alpha_c = G/4)",
        RotationMode::Cosserat,
        Wave::S,
        steel().vs(),
        28.0,
    ));
}

#[test]
fn s_wave_cubic_cosserat() {
    // α_c = G/4: the acoustic branch of the coupled (u_x, φ_y) problem, long-wave speed vs.
    check(&sc(
        "S, sc, cosserat (alpha_c = G/4)",
        RotationMode::Cosserat,
        Wave::S,
        steel().vs(),
        24.0,
    ));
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

// ---------------------------------------------------------------------------------------
// Standing Bloch modes off [001].

/// The measured ω² of one standing Bloch mode of a periodic block, started undeformed with
/// the velocity v = V e cos(k·x) (an initial displacement would not do: the shear stress τ
/// is built from the motion, not from positions), from its amplitude a_n = Σ (u_i·e)
/// cos(k·x_i) over the steps. Velocity Verlet on a single linear mode satisfies
/// a_{n+1} + a_{n−1} = (2 − ω²Δt²) a_n exactly, so ω² = 2(1 − c)/Δt² with c the
/// least-squares ratio (a_{n+1} + a_{n−1})/(2a_n): free of any time-step error.
fn standing_mode_omega2(
    packing: Packing,
    mode: RotationMode,
    layers: usize,
    k: DVec3,
    e: DVec3,
    steps: usize,
) -> f64 {
    standing_mode_with_rotation(packing, mode, layers, k, e, None, steps)
}

/// `standing_mode_omega2` for a mode whose rotation about `axis` is `ratio` times its
/// displacement (complex Bloch amplitudes: θ = Re(ratio·U e^{ik·x})), started with the
/// matching angular velocity.
fn standing_mode_with_rotation(
    packing: Packing,
    mode: RotationMode,
    layers: usize,
    k: DVec3,
    e: DVec3,
    rotation_of_mode: Option<(DVec3, C)>,
    steps: usize,
) -> f64 {
    let spec = LatticeSpec {
        packing,
        size: D,
        origin: DVec3::ZERO,
        layers: [layers; 3],
        faces: [[FaceTopology::Periodic; 2]; 3],
    };
    let lat = Lattice::build(&spec).expect("lattice");
    let mut sys = System::from_lattice(&lat, steel(), rotation(packing, mode));
    let x0: Vec<DVec3> = (0..sys.n_real).map(|i| sys.pos.get(i)).collect();
    // Strain ~ V0/c ≈ 2e-7: the law's geometric terms stay below 1e-9.
    for (i, x) in x0.iter().enumerate() {
        let phase = k.dot(*x);
        sys.vel.set(i, e * (V0 * phase.cos()));
        if let Some((axis, t)) = rotation_of_mode {
            sys.omega
                .set(i, axis * (V0 * (t.re * phase.cos() - t.im * phase.sin())));
        }
    }
    let dt = COURANT * D / steel().vp();
    let mut sim = Simulation::new(sys, Constraints::default(), Vec::new(), dt);
    let amplitude = |s: &System| -> f64 {
        x0.iter()
            .enumerate()
            .map(|(i, x)| (s.pos.get(i) - *x).dot(e) * k.dot(*x).cos())
            .sum()
    };
    let mut a = vec![amplitude(&sim.sys)];
    for _ in 0..steps {
        sim.step().unwrap();
        a.push(amplitude(&sim.sys));
    }
    let (mut num, mut den) = (0.0, 0.0);
    for n in 1..steps {
        num += a[n] * (a[n + 1] + a[n - 1]);
        den += 2.0 * a[n] * a[n];
    }
    2.0 * (1.0 - num / den) / (dt * dt)
}

/// Plane waves along [110] and [111] of the cubic and FCC lattices, without rotation and with
/// the averaged rotation (no own rotational degree of freedom, so each polarisation that the
/// direction's symmetry makes pure is one mode): the block's standing modes oscillate at the
/// Bloch model's frequency, whose long-wave limit is the continuum's (ρω²/k² → λ + 2G for
/// P; G with the averaged rotation, 2G without, for S). Tolerances: 1e-8 on ω². The measured
/// ω² has no time-step error, and the small amplitude keeps the law's nonlinear terms below
/// 1e-9; what is left is rounding: displacements of ~1e-10 m read from positions of ~1e-2 m
/// carry 1e-8 relative error each, averaged over 512 automata and 200 steps to ~3e-11, and
/// 1 − c ≈ ω²Δt²/2 ≈ 0.01–0.05 amplifies that by up to 100, to ~3e-9 (measured: ≤ 2.4e-10).
/// The long-wave limit holds to 1e-4 at k d = 1e-3, where the lattice correction is
/// O((kd)²) = 1e-6. The modes are short (kd ≈ 1.1 to 1.6), where
/// the lattice's frequency differs from the continuum's by several per cent, so a
/// dispersion-free or mis-oriented lattice fails.
#[test]
fn standing_modes_off_001_oscillate_at_the_bloch_frequency() {
    let m = steel();
    let (g, lam, rho) = (m.shear_modulus, m.lambda(), m.density);
    let mut checked = 0;
    for packing in [Packing::Cubic, Packing::Fcc] {
        for mode in [RotationMode::None, RotationMode::Averaged] {
            let model = BlochModel::new(packing, D, m, rotation(packing, mode));
            let s_modulus = if mode == RotationMode::None {
                2.0 * g
            } else {
                g
            };
            for (label, k, e) in off_axis_modes(packing, mode) {
                let modulus = if k.cross(e).length() > 0.0 {
                    s_modulus
                } else {
                    lam + 2.0 * g
                };
                // e is an eigenvector of the u block: K e = ω² m e.
                let ke = |km: &[[C; 6]; 6]| {
                    DVec3::from_array(std::array::from_fn(|r| {
                        (0..3).map(|c| km[r][c].re * e[c]).sum::<f64>()
                    }))
                };
                let km = model.matrix(k);
                let v = ke(&km);
                let omega2_lat = v.dot(e) / model.mass;
                assert!(
                    (v - e * v.dot(e)).length() < 1e-9 * v.length(),
                    "{label}: the polarisation is not a mode of the Bloch model"
                );
                let imag: f64 = (0..3)
                    .flat_map(|r| (0..3).map(move |c| (r, c)))
                    .map(|(r, c)| km[r][c].im.abs())
                    .fold(0.0, f64::max);
                assert!(imag < 1e-9 * v.length(), "{label}: complex u block");
                let long = k.normalize() * (1e-3 / D);
                let c2_long = ke(&model.matrix(long)).dot(e) / model.mass / long.length_squared();
                let omega2 = standing_mode_omega2(packing, mode, STANDING_LAYERS, k, e, 200);
                assert_standing_mode(&label, omega2, omega2_lat, c2_long * rho, modulus, k);
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 24);
}

/// Layers per axis of the periodic blocks of the standing-mode tests.
const STANDING_LAYERS: usize = 8;

/// The pure modes along [110] and [111] (label, k, polarisation), one wavelength across
/// the periodic block along each axis the wave crosses.
fn off_axis_modes(packing: Packing, mode: RotationMode) -> Vec<(String, DVec3, DVec3)> {
    let k_unit = 2.0 * PI / (STANDING_LAYERS as f64 * packing.layer_spacing(D));
    let (s2, s3, s6) = (1.0 / SQRT_2, 1.0 / 3f64.sqrt(), 1.0 / 6f64.sqrt());
    let modes = [
        (
            "[110]",
            DVec3::new(1.0, 1.0, 0.0),
            "P",
            DVec3::new(s2, s2, 0.0),
        ),
        (
            "[110]",
            DVec3::new(1.0, 1.0, 0.0),
            "S [1-10]",
            DVec3::new(s2, -s2, 0.0),
        ),
        ("[110]", DVec3::new(1.0, 1.0, 0.0), "S [001]", DVec3::Z),
        ("[111]", DVec3::ONE, "P", DVec3::splat(s3)),
        ("[111]", DVec3::ONE, "S [1-10]", DVec3::new(s2, -s2, 0.0)),
        (
            "[111]",
            DVec3::ONE,
            "S [11-2]",
            DVec3::new(1.0, 1.0, -2.0) * s6,
        ),
    ];
    modes
        .into_iter()
        .map(|(dir_name, dir, pol_name, e)| {
            (
                format!("{packing:?} {mode:?} {dir_name} {pol_name}"),
                dir * k_unit,
                e,
            )
        })
        .collect()
}

/// A standing mode's measured ω² against the Bloch model's (1e-8), the model's long-wave
/// modulus ρω²/k² against the continuum's (1e-4), and the mode short enough that the lattice
/// differs from the continuum (by more than 1 %).
fn assert_standing_mode(
    label: &str,
    omega2: f64,
    omega2_lat: f64,
    long_wave_modulus: f64,
    modulus: f64,
    k: DVec3,
) {
    let dt = COURANT * D / steel().vp();
    let continuum = modulus / steel().density * k.length_squared();
    println!(
        "{label}: ω²·Δt²/2 = {:.4e}, measured/Bloch − 1 = {:.1e}, Bloch/continuum − 1 = {:.3e}",
        omega2 * dt * dt / 2.0,
        omega2 / omega2_lat - 1.0,
        omega2_lat / continuum - 1.0
    );
    assert!(
        (long_wave_modulus / modulus - 1.0).abs() < 1e-4,
        "{label}: long-wave ρω²/k² = {long_wave_modulus:.4e} Pa, continuum {modulus:.4e} Pa"
    );
    assert!(
        (omega2 / omega2_lat - 1.0).abs() < 1e-8,
        "{label}: ω² = {omega2:.6e} against the Bloch model's {omega2_lat:.6e}"
    );
    assert!(
        (omega2_lat / continuum - 1.0).abs() > 1e-2,
        "{label}: the mode is too long to tell the lattice from the continuum"
    );
}

/// The same for the modes with an own rotational degree of freedom (independent, and the
/// micro-rotation of cosserat with α_c = G/4): along [110] and [111] the P mode is pure and
/// each S mode couples u_e with the rotation about k × e only. Each pair is the 2×2 Bloch
/// problem [a − mω², b; b*, c − Jω²] (a, c real, b from the model's u–θ block); the
/// block starts with the acoustic eigenvector θ/u = −(a − mω²)/b, so that only the
/// acoustic mode rings. Long-wave limits: λ + 2G for P and G for S (the acoustic branch
/// of both modes tends to vs). Tolerances as in the test above.
#[test]
fn standing_modes_off_001_with_own_rotation_oscillate_at_the_bloch_frequency() {
    let m = steel();
    let (g, lam, rho) = (m.shear_modulus, m.lambda(), m.density);
    let mut checked = 0;
    for packing in [Packing::Cubic, Packing::Fcc] {
        for mode in [RotationMode::Independent, RotationMode::Cosserat] {
            let model = BlochModel::new(packing, D, m, rotation(packing, mode));
            for (label, k, e) in off_axis_modes(packing, mode) {
                let along = k_axis_pair(k, e);
                let modulus = if along.is_none() { lam + 2.0 * g } else { g };
                let solve = |k: DVec3| -> (f64, Option<(DVec3, C)>) {
                    let km = model.matrix(k);
                    let block = |r: usize, c: usize, x: DVec3, y: DVec3| -> C {
                        let mut sum = C::default();
                        for p in 0..3 {
                            for q in 0..3 {
                                sum = sum + km[r + p][c + q] * (x[p] * y[q]);
                            }
                        }
                        sum
                    };
                    let a = block(0, 0, e, e).re;
                    let Some(ax) = along else {
                        let coupling = [DVec3::X, DVec3::Y, DVec3::Z]
                            .into_iter()
                            .map(|axis| block(3, 0, axis, e).abs())
                            .fold(0.0, f64::max);
                        assert!(coupling < 1e-9 * a, "{label}: P couples to rotation");
                        return (a / model.mass, None);
                    };
                    let (b, c) = (block(0, 3, e, ax), block(3, 3, ax, ax).re);
                    let (mass, j) = (model.mass, model.inertia);
                    let tr = a * j + c * mass;
                    let det = a * c - (b * b.conj()).re;
                    let w2 =
                        (tr - (tr * tr - 4.0 * mass * j * det).max(0.0).sqrt()) / (2.0 * mass * j);
                    // θ/u = −(a − mω²)/b.
                    let t = b.conj() * (-(a - mass * w2) / (b * b.conj()).re);
                    (w2, Some((ax, t)))
                };
                let (omega2_lat, rot) = solve(k);
                let long = k.normalize() * (1e-3 / D);
                let c2_long = solve(long).0 / long.length_squared();
                let omega2 =
                    standing_mode_with_rotation(packing, mode, STANDING_LAYERS, k, e, rot, 200);
                assert_standing_mode(&label, omega2, omega2_lat, c2_long * rho, modulus, k);
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 24);
}

/// The rotation axis that a shear mode of polarisation e along dir couples to (dir × e,
/// normalised), or None for the longitudinal mode.
fn k_axis_pair(dir: DVec3, e: DVec3) -> Option<DVec3> {
    let ax = dir.cross(e);
    (ax.length() > 1e-9 * dir.length()).then(|| ax.normalize())
}
