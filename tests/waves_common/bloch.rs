//! Exact linearised Bloch analysis of the pair law, written independently of the simulator
//! (the theory is in the comment of tests/waves_common/mod.rs).

use super::*;

// ---------------------------------------------------------------------------------------
// Minimal complex arithmetic for the Bloch analysis.

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct C {
    pub re: f64,
    pub im: f64,
}

impl C {
    pub const ONE: C = C { re: 1.0, im: 0.0 };
    pub fn cis(phi: f64) -> C {
        C {
            re: phi.cos(),
            im: phi.sin(),
        }
    }
    pub fn conj(self) -> C {
        C {
            re: self.re,
            im: -self.im,
        }
    }
    pub fn abs(self) -> f64 {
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
pub struct CV {
    pub re: DVec3,
    pub im: DVec3,
}

impl CV {
    pub const ZERO: CV = CV {
        re: DVec3::ZERO,
        im: DVec3::ZERO,
    };
    pub fn real(v: DVec3) -> CV {
        CV {
            re: v,
            im: DVec3::ZERO,
        }
    }
    pub fn scale(self, c: C) -> CV {
        CV {
            re: self.re * c.re - self.im * c.im,
            im: self.im * c.re + self.re * c.im,
        }
    }
    pub fn dot(self, n: DVec3) -> C {
        C {
            re: self.re.dot(n),
            im: self.im.dot(n),
        }
    }
    /// self × n
    pub fn cross(self, n: DVec3) -> CV {
        CV {
            re: self.re.cross(n),
            im: self.im.cross(n),
        }
    }
    pub fn transform(self, m: DMat3) -> CV {
        CV {
            re: m * self.re,
            im: m * self.im,
        }
    }
    pub fn component(self, a: usize) -> C {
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
pub struct BlochModel {
    /// Neighbour vectors r (|r| = d).
    pub neighbours: Vec<DVec3>,
    pub d: f64,
    pub area: f64,
    pub volume: f64,
    pub mass: f64,
    pub inertia: f64,
    pub g: f64,
    pub lambda: f64,
    pub c_t: f64,
    pub c_b: f64,
    /// Cosserat couple modulus α_c (docs/theory.md §3d).
    pub alpha: f64,
    pub mode: RotationMode,
    /// A⁻¹ with A = Σ (r²𝟙 − r⊗r) (docs/theory.md §3c).
    pub a_inv: DMat3,
    /// The share of the G part of τ whose moment acts back through Ω (the gradient of the
    /// shear energy; 0 for the paper's law): 1 averaged, 1 − α_c/G cosserat.
    pub reaction: f64,
}

impl BlochModel {
    pub fn new(packing: Packing, d: f64, m: Material, rot: Rotation) -> Self {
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
            _ => unreachable!("3D packings only (2D: tests/twod_waves_common/bloch.rs)"),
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
    pub fn generalized_force(&self, k: DVec3, u: CV, th: CV) -> [C; 6] {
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
    pub fn matrix(&self, k: DVec3) -> [[C; 6]; 6] {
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
    pub fn omega2(&self, k: f64, pol: usize) -> f64 {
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
pub fn cross_real(a: DVec3, v: CV) -> CV {
    CV {
        re: a.cross(v.re),
        im: a.cross(v.im),
    }
}
