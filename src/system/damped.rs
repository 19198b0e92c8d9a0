//! The damping of a whole assembly: the pair-viscosity coefficients of its bonds, the bound
//! on its damping rates and the damped half kick (docs/theory.md §7.3). Kept here so that
//! `damping` (the data and the per-pair and per-automaton kernels) does not use `System`.

use super::System;
use crate::damping::{Damping, HalfKick, PairViscosity, kicked_global, kicked_local};
use glam::DVec3;

impl PairViscosity {
    /// Coefficients for every bond of `sys` (ghost ends take the mass of their source).
    pub fn new(sys: &System, normal: f64, tangential: f64, rotational: f64) -> Self {
        let m = &sys.material;
        let (kn_mod, g2) = (m.p_wave_modulus(), 2.0 * m.shear_modulus);
        let (ct, cb) = (sys.rotation.c_t, sys.rotation.c_b);
        let n = sys.n_real;
        let real = |j: usize| {
            if j < n {
                j
            } else {
                sys.ghosts[j - n].source as usize
            }
        };
        let reduced = |a: f64, b: f64| {
            // From inverse masses: m_eff = 1/(1/m_i + 1/m_j).
            1.0 / (a + b)
        };
        let coef = sys
            .ends()
            .iter()
            .enumerate()
            .map(|(b, e)| {
                let (i, j) = (e[0] as usize, real(e[1] as usize));
                let (r0, s) = (sys.r0[b], sys.area[b]);
                let m_eff = reduced(sys.inv_mass[i], sys.inv_mass[j]);
                let j_eff = reduced(sys.inv_inertia[i], sys.inv_inertia[j]);
                [
                    2.0 * normal * (s * kn_mod / r0 * m_eff).sqrt(),
                    2.0 * tangential * (s * g2 / r0 * m_eff).sqrt(),
                    2.0 * rotational * (s * r0 * ct * j_eff).sqrt(),
                    2.0 * rotational * (s * r0 * cb * j_eff).sqrt(),
                ]
            })
            .collect();
        PairViscosity {
            ratio_normal: normal,
            ratio_tangential: tangential,
            ratio_rotational: rotational,
            coef,
        }
    }
}

impl System {
    /// Largest stable time step with damping, from the undamped Gershgorin bound ω_max and a
    /// bound γ_max on the damping rates (row sums of the damping matrix, like the stiffness
    /// bound): central differences with a damping ratio ξ = γ/(2ω) are stable for
    /// `Δt ≤ (2/ω)(√(1+ξ²) − ξ) = 2/(γ/2 + √(ω² + γ²/4))`. Local damping (α < 1) only scales
    /// forces down and keeps the undamped limit.
    pub fn damped_dt_limit(&self, omega_max: f64) -> f64 {
        let gamma = self.damping_rate_bound();
        2.0 / (0.5 * gamma + (omega_max * omega_max + 0.25 * gamma * gamma).sqrt())
    }

    /// Upper bound on the damping rates γ (1/s) of the assembly.
    pub fn damping_rate_bound(&self) -> f64 {
        match &self.damping {
            Damping::None | Damping::Local { .. } => 0.0,
            Damping::Global { c } => *c,
            Damping::Pair(p) => {
                let own = self.rotation.mode.has_own_dof();
                let mut g: f64 = 0.0;
                for i in 0..self.n_real {
                    let (mut gt, mut gr) = (0.0, 0.0);
                    for (b, _) in self.bonds_of(i) {
                        let c = &p.coef[b];
                        let q = 0.5 * self.r0[b];
                        gt += c[0].max(c[1]);
                        gr += q * q * c[1] + c[2].max(c[3]);
                    }
                    g = g.max(2.0 * gt * self.inv_mass[i]);
                    if own {
                        g = g.max(2.0 * gr * self.inv_inertia[i]);
                    }
                }
                g
            }
        }
    }

    /// A damped half kick `v += h F_damped/m` (and ω), for local and global damping. Books the
    /// work of the damping impulses on each real automaton into `dissipated` (unweighted: the
    /// energy they took out, ≥ 0 up to round-off). Does nothing when the damping does not act
    /// in the kicks (the caller takes the undamped kick then).
    pub fn damped_kick(&mut self, h: f64, half: HalfKick) {
        let n = self.n_real;
        let own = self.rotation.mode.has_own_dof();
        let sum = |w: DVec3| w.x + w.y + w.z;
        let (f, m) = (&self.force, &self.moment);
        let (im, ij) = (&self.inv_mass, &self.inv_inertia);
        let book = &mut self.dissipated;
        match self.damping {
            Damping::Local { alpha } => {
                crate::soa::par_map_book(&mut self.vel, n, book, |i, v| {
                    let (v, w) = kicked_local(f.get(i), v, im[i], h, alpha, half);
                    (v, sum(w))
                });
                if own {
                    crate::soa::par_map_book(&mut self.omega, n, book, |i, w| {
                        let (w, e) = kicked_local(m.get(i), w, ij[i], h, alpha, half);
                        (w, sum(e))
                    });
                }
            }
            Damping::Global { c } => {
                crate::soa::par_map_book(&mut self.vel, n, book, |i, v| {
                    let (v, w) = kicked_global(f.get(i), v, im[i], h, c, half);
                    (v, sum(w))
                });
                if own {
                    crate::soa::par_map_book(&mut self.omega, n, book, |i, w| {
                        let (w, e) = kicked_global(m.get(i), w, ij[i], h, c, half);
                        (w, sum(e))
                    });
                }
            }
            Damping::None | Damping::Pair(_) => {}
        }
    }
}
