//! Exact linearised Bloch analysis of the 2D pair law (tests/twod_waves_common/mod.rs).

use super::*;

// ---------------------------------------------------------------------------------------
// Complex numbers.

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
    pub fn norm2(self) -> f64 {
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

pub struct Bloch2 {
    pub neighbours: Vec<DVec3>,
    pub d: f64,
    pub area: f64,
    pub volume: f64,
    pub mass: f64,
    pub inertia: f64,
    pub g: f64,
    /// λ of the normal law (λ* in plane stress).
    pub lambda: f64,
    pub c_b: f64,
    pub mode: RotationMode,
    /// The conservative averaged law: the Ω-reaction (gradient of the shear energy
    /// through Ω); false for the paper's law.
    pub reaction: bool,
}

impl Bloch2 {
    pub fn new(packing: Packing, m: Material, plane: Plane, rot: Rotation) -> Self {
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
    pub fn generalized_force(&self, k: DVec3, u: [C; 2], th: C) -> [C; 3] {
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
    pub fn matrix(&self, k: DVec3) -> [[C; 3]; 3] {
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
    pub fn dynamical(&self, k: DVec3) -> Vec<Vec<C>> {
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
    pub fn branches(&self, k: DVec3) -> Vec<f64> {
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
    pub fn omega2(&self, k: f64, axis: usize, pol: usize) -> f64 {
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
pub fn hermitian_eigenvalues(a: &[Vec<C>]) -> Vec<f64> {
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
