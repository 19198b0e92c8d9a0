//! Observables computed from the state: energies, momenta, automaton stress tensors.
//! Sums use fixed-size chunks combined in order, so they do not depend on the thread count.

use crate::interaction::mca_elastic::{ElasticParams, bond_energy, bond_force};
use crate::material::Plane;
use crate::system::System;
use glam::{DMat3, DVec3};
use rayon::prelude::*;

const CHUNK: usize = 4096;

/// Sum f(k) for k in 0..n in a thread-count-independent order.
pub fn deterministic_sum(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    let parts: Vec<f64> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(&f).sum())
        .collect();
    parts.iter().sum()
}

fn deterministic_sum_vec(n: usize, f: impl Fn(usize) -> DVec3 + Sync) -> DVec3 {
    let parts: Vec<DVec3> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(&f).sum())
        .collect();
    parts.iter().sum()
}

/// Energies of the modelled body (symmetry planes weighted, see `System`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energies {
    pub kinetic: f64,
    pub rotational: f64,
    pub elastic: f64,
}

impl Energies {
    pub fn total(&self) -> f64 {
        self.kinetic + self.rotational + self.elastic
    }
}

fn weight_correction(weights: &[(u32, f64)], f: impl Fn(usize) -> f64) -> f64 {
    weights
        .iter()
        .map(|&(k, w)| (w - 1.0) * f(k as usize))
        .sum()
}

pub fn energies(sys: &System) -> Energies {
    energies_and_peak_strain(sys).0
}

/// `energies`, and the largest strain amplitude of a bond from the same pass over the bonds
/// (`StepKernels::bond_energy_and_peak`).
pub fn energies_and_peak_strain(sys: &System) -> (Energies, f64) {
    let p = ElasticParams::of(sys);
    let own = sys.rotation.mode.has_own_dof();
    let kin = |i: usize| 0.5 * sys.vel.get(i).length_squared() / sys.inv_mass[i];
    let rot = |i: usize| {
        if own {
            0.5 * sys.omega.get(i).length_squared() / sys.inv_inertia[i]
        } else {
            0.0
        }
    };
    let lambda = p.lambda;
    let vol = |i: usize| 0.5 * lambda * sys.eps_v[i] * sys.eps_v[i] / sys.inv_volume[i];
    let n = sys.n_real;
    // The sums over all automata in chunks of plain slices (the closures above serve the
    // sparse symmetry-weight corrections).
    let square_sum = |a: &crate::soa::Soa3, w: &[f64]| {
        let (x, y, z, w) = (&a.x[..n], &a.y[..n], &a.z[..n], &w[..n]);
        let parts: Vec<f64> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let r = c * CHUNK..((c + 1) * CHUNK).min(n);
                let mut s = 0.0;
                for i in r {
                    s += 0.5 * (x[i] * x[i] + y[i] * y[i] + z[i] * z[i]) / w[i];
                }
                s
            })
            .collect();
        parts.iter().sum::<f64>()
    };
    let bond = |b: usize| bond_energy_of(sys, &p, b);
    let aw = &sys.automaton_weights;
    let (bond_energy, peak) = crate::interaction::StepKernels::bond_energy_and_peak(sys);
    let e = Energies {
        kinetic: square_sum(&sys.vel, &sys.inv_mass) + weight_correction(aw, kin),
        rotational: if own {
            square_sum(&sys.omega, &sys.inv_inertia) + weight_correction(aw, rot)
        } else {
            0.0
        },
        elastic: deterministic_sum(n, vol)
            + weight_correction(aw, vol)
            + bond_energy
            + weight_correction(&sys.bond_weights, bond),
    };
    (e, peak)
}

/// Elastic energy of bond b (unweighted): normal, shear and relative-rotation parts, and in
/// cosserat mode the couple part's excess compliance.
pub fn bond_energy_of(sys: &System, p: &ElasticParams, b: usize) -> f64 {
    let own = sys.rotation.mode.has_own_dof();
    let r = sys.pair_vector(b);
    let len = r.length();
    let phi = if own { Some(sys.phi.get(b)) } else { None };
    // Cosserat: the total τ + τ_c with compliance r/(2G), plus the couple part's excess
    // compliance r/(2α_c) − r/(2G). Exactly mode b at α_c = G (one spring), mode c at
    // α_c = 0 (τ_c stays 0), and close to the micropolar split G|sym|² + α|skew|² for
    // α_c ≪ G. Neither the plain total nor the plain split τ²/4G + τ_c²/4α_c balances
    // the work of a rotation drive at both ends (docs/physics-notes.md).
    let couple_excess = match sys.tau_couple.try_get(b) {
        Some(c) if sys.rotation.alpha_c > 0.0 => {
            let a = sys.rotation.alpha_c;
            sys.area[b] * sys.r0[b] * c.length_squared() * (0.25 / a - 0.25 / p.shear_modulus)
        }
        _ => 0.0,
    };
    bond_energy(
        p,
        len,
        sys.r0[b],
        sys.area[b],
        sys.shear_stress(b),
        phi,
        r / len,
    ) + couple_excess
}

/// Total linear momentum of the real automata (no symmetry weights).
pub fn linear_momentum(sys: &System) -> DVec3 {
    deterministic_sum_vec(sys.n_real, |i| sys.vel.get(i) / sys.inv_mass[i])
}

/// Total angular momentum about the origin: Σ R × m v + J ω.
pub fn angular_momentum(sys: &System) -> DVec3 {
    let own = sys.rotation.mode.has_own_dof();
    deterministic_sum_vec(sys.n_real, |i| {
        let l = sys.pos.get(i).cross(sys.vel.get(i)) / sys.inv_mass[i];
        if own {
            l + sys.omega.get(i) / sys.inv_inertia[i]
        } else {
            l
        }
    })
}

/// Homogenised (Love–Weber) stress tensor of automaton i: σ^{αβ} = (1/V) Σ q n^α F^β
/// (docs/theory.md §1.8). Returned as a matrix with `col(β)[α] = σ^{αβ}`.
pub fn automaton_stress(sys: &System, i: usize) -> DMat3 {
    let p = ElasticParams::of(sys);
    let mut s = DMat3::ZERO;
    for (b, second) in sys.bonds_of(i) {
        let r = sys.pair_vector(b);
        let [bi, bj] = sys.ends()[b];
        let ev = sys.eps_v[bi as usize] + sys.eps_v[bj as usize];
        let (f, _, _) = bond_force::<false>(
            &p,
            r,
            sys.r0[b],
            sys.area[b],
            ev,
            sys.shear_stress(b),
            DVec3::ZERO,
        );
        let f = f + crate::surface::extra_force(sys, b);
        // Seen from i: n_i = ±n and F_i = ±F, so q n ⊗ F is the same for both ends.
        let _ = second;
        let qn = r * 0.5;
        s += DMat3::from_cols(qn * f.x, qn * f.y, qn * f.z);
    }
    s * sys.inv_volume[i]
}

/// Symmetric part of the automaton stress as (xx, yy, zz, xy, xz, yz). In plane strain
/// the out-of-plane stress is σzz = λ εs_i = ν(σxx + σyy) for homogeneous strain
/// (docs/theory.md §2.5); in plane stress it is zero.
pub fn symmetric_stress(sys: &System, i: usize) -> [f64; 6] {
    let s = automaton_stress(sys, i);
    let e = |a: usize, b: usize| 0.5 * (s.col(b)[a] + s.col(a)[b]);
    let zz = match sys.plane {
        Some(Plane::Strain) => sys.material.lambda() * sys.eps_v[i],
        _ => e(2, 2),
    };
    [e(0, 0), e(1, 1), zz, e(0, 1), e(0, 2), e(1, 2)]
}
