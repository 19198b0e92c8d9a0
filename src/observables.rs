//! Observables computed from the state: energies, momenta, automaton stress tensors.
//! Sums use fixed-size chunks combined in order, so they do not depend on the thread count.

use crate::exact_sum::ExactSum;
use crate::interaction::mca_elastic::{ElasticParams, bond_energy, bond_force};
use crate::material::Plane;
use crate::system::System;
use glam::{DMat3, DVec3};
use rayon::prelude::*;

const CHUNK: usize = 4096;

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

/// The sums of a frame over a model's automata and bonds, or over a rank's part (its owned
/// automata, and the bonds whose first end it owns), exact (`ExactSum`): the parts of any
/// split, merged, give the bits of one process.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameSums {
    pub kinetic: ExactSum,
    pub rotational: ExactSum,
    pub elastic: ExactSum,
    /// The per-automaton books of dissipated work (`System::dissipated`).
    pub dissipated: ExactSum,
    /// Σ w|F|²/m + w|M|²/J over the free components (`Ledger::shadow_sum`).
    pub shadow: ExactSum,
    /// The largest bond strain amplitude, max_b √(U_b/(G S r0)) (a max of correctly
    /// rounded square roots is the root of the max: it merges exactly too).
    pub peak_strain: f64,
}

impl FrameSums {
    pub fn merge(&mut self, other: &FrameSums) {
        self.kinetic.merge(&other.kinetic);
        self.rotational.merge(&other.rotational);
        self.elastic.merge(&other.elastic);
        self.dissipated.merge(&other.dissipated);
        self.shadow.merge(&other.shadow);
        self.peak_strain = self.peak_strain.max(other.peak_strain);
    }

    pub fn energies(&self) -> Energies {
        Energies {
            kinetic: self.kinetic.value(),
            rotational: self.rotational.value(),
            elastic: self.elastic.value(),
        }
    }
}

/// The exact sum of f(i) over the automata 0..n that `owned` marks (all without it).
pub fn exact_over(n: usize, owned: Option<&[bool]>, f: impl Fn(usize) -> f64 + Sync) -> ExactSum {
    (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            // The terms first, then their exact sum (zero, which adds nothing, for the
            // automata of other ranks): the two loops run faster apart.
            let range = c * CHUNK..((c + 1) * CHUNK).min(n);
            let terms: Vec<f64> = range
                .map(|i| {
                    if owned.is_none_or(|o| o[i]) {
                        f(i)
                    } else {
                        0.0
                    }
                })
                .collect();
            let mut s = ExactSum::new();
            s.add_all(&terms);
            s
        })
        .reduce(ExactSum::new, |mut a, b| {
            a.merge(&b);
            a
        })
}

/// Add (w − 1) f(k) for the weighted automata or bonds that `keep` selects.
fn add_weight_corrections(
    sum: &mut ExactSum,
    weights: &[(u32, f64)],
    keep: impl Fn(usize) -> bool,
    f: impl Fn(usize) -> f64,
) {
    for &(k, w) in weights {
        if keep(k as usize) {
            sum.add((w - 1.0) * f(k as usize));
        }
    }
}

pub fn energies(sys: &System) -> Energies {
    energies_and_peak_strain(sys).0
}

/// `energies`, and the largest strain amplitude of a bond from the same pass over the bonds
/// (`StepKernels::bond_energy_and_peak`).
pub fn energies_and_peak_strain(sys: &System) -> (Energies, f64) {
    let s = energy_sums(sys, None);
    (s.energies(), s.peak_strain)
}

/// The energies and the largest bond strain of the automata that `owned` marks and of the
/// bonds of their first ends (all without it), as exact sums; `dissipated` and `shadow` are
/// left empty (`Simulation::frame_sums` adds them).
pub fn energy_sums(sys: &System, owned: Option<&[bool]>) -> FrameSums {
    let p = ElasticParams::of(sys);
    let own = sys.rotation.mode.has_own_dof();
    let kin = |i: usize| 0.5 * sys.vel.get(i).length_squared() / sys.inv_mass[i];
    let rot = |i: usize| 0.5 * sys.omega.get(i).length_squared() / sys.inv_inertia[i];
    let lambda = p.lambda;
    let vol = |i: usize| 0.5 * lambda * sys.eps_v[i] * sys.eps_v[i] / sys.inv_volume[i];
    let n = sys.n_real;
    let keep = |i: usize| owned.is_none_or(|o| o[i]);
    let ends = sys.ends();
    let keep_bond = |b: usize| keep(ends[b][0] as usize);
    let aw = &sys.automaton_weights;
    let mut kinetic = exact_over(n, owned, kin);
    add_weight_corrections(&mut kinetic, aw, keep, kin);
    let mut rotational = ExactSum::new();
    if own {
        rotational = exact_over(n, owned, rot);
        add_weight_corrections(&mut rotational, aw, keep, rot);
    }
    let (mut elastic, peak) = crate::interaction::StepKernels::bond_energy_and_peak(sys, owned);
    elastic.merge(&exact_over(n, owned, vol));
    add_weight_corrections(&mut elastic, aw, keep, vol);
    add_weight_corrections(&mut elastic, &sys.bond_weights, keep_bond, |b| {
        bond_energy_of(sys, &p, b)
    });
    FrameSums {
        kinetic,
        rotational,
        elastic,
        peak_strain: peak,
        ..FrameSums::default()
    }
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
