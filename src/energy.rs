//! The energy balance of a run: the work dissipated by the damping forces, the shadow-energy
//! correction of velocity Verlet that bounds the balance error, and the final figures
//! (docs/physics-notes.md, "Energy balance").
//!
//! Velocity Verlet changes the kinetic energy of a free degree of freedom over a step by
//! exactly the trapezoid work ½(F_n + F_{n+1})·Δx of its force over the drift Δx = Δt v_{n+½}
//! plus the change of (Δt²/8)|F|²/m. Summed over the free degrees of freedom this is
//! `shadow_correction`, B = (Δt²/8)(Σ|F|²/m + Σ|M|²/J). The trapezoid work of the elastic
//! forces is minus the change of the elastic energy for a linear law, that of the loads is
//! the external work W (`integrator`), that of the pair viscosity is booked here as
//! dissipated work D, and so are the damping impulses of the kicks (the impulse times the
//! mean velocity across it, `damping::kick`). Prescribed components book their kinetic
//! energy change into W. So the balance error e = E + D − W − E(0) equals B(t) − B(0) up to
//! the nonlinearity of the law, and |e(t)| ≤ max(B(t), B(0)).

use crate::boundary::Constraints;
use crate::damping::HalfKick;
use crate::system::System;
use glam::DVec3;
use std::collections::BTreeMap;

/// The sums of the energy balance over the degrees of freedom, without allocation in the step.
#[derive(Clone, Debug)]
pub struct Ledger {
    /// Automata with a symmetry weight ≠ 1 or a constrained component: the index, then per
    /// component (translation, rotation) the weight of the degree of freedom minus 1. A
    /// constrained component has weight 0: it does not move (fixed, symmetry plane) or its
    /// energy is booked as external work (prescribed).
    special: Vec<(u32, DVec3, DVec3)>,
    /// Partial sums of fixed chunks (`soa::par_sum`), preallocated.
    parts: Vec<f64>,
}

impl Ledger {
    pub fn new(sys: &System, constraints: &Constraints) -> Self {
        let own = sys.rotation.mode.has_own_dof();
        let mut dofs: BTreeMap<u32, (DVec3, DVec3)> = BTreeMap::new();
        fn at(d: &mut BTreeMap<u32, (DVec3, DVec3)>, i: u32) -> &mut (DVec3, DVec3) {
            d.entry(i).or_insert((DVec3::ONE, DVec3::ONE))
        }
        for &(i, w) in &sys.automaton_weights {
            let e = at(&mut dofs, i);
            (e.0, e.1) = (e.0 * w, e.1 * w);
        }
        for &(i, mask) in &constraints.on_plane {
            let e = at(&mut dofs, i);
            for a in 0..3 {
                if mask & (1 << a) != 0 {
                    e.0[a] = 0.0;
                    if own {
                        // In-plane ω = 0.
                        (0..3).filter(|&c| c != a).for_each(|c| e.1[c] = 0.0);
                    }
                }
            }
        }
        for &i in &constraints.fixed {
            let e = at(&mut dofs, i);
            e.0 = DVec3::ZERO;
            if own {
                e.1 = DVec3::ZERO;
            }
        }
        for p in &constraints.prescribed {
            for &i in &p.automata {
                let e = at(&mut dofs, i);
                let target = if p.angular { &mut e.1 } else { &mut e.0 };
                for c in 0..3 {
                    if p.components[c] {
                        target[c] = 0.0;
                    }
                }
            }
        }
        let special = dofs
            .into_iter()
            .filter(|(_, (t, r))| *t != DVec3::ONE || *r != DVec3::ONE)
            .map(|(i, (t, r))| (i, t - DVec3::ONE, r - DVec3::ONE))
            .collect();
        Ledger {
            special,
            parts: vec![0.0; crate::soa::chunks(sys.n_real)],
        }
    }

    /// The partial-sum buffer (at least `soa::chunks(n_real)` long).
    pub fn parts(&mut self) -> &mut [f64] {
        &mut self.parts
    }

    /// B = (Δt²/8)(Σ w|F|²/m + Σ w|M|²/J) over the free components of the current force
    /// and moment (the moment only for modes with an own rotation). One pass, at frames.
    pub fn shadow_correction(&self, sys: &System, dt: f64) -> f64 {
        let own = sys.rotation.mode.has_own_dof();
        let (f, m, im, ij) = (&sys.force, &sys.moment, &sys.inv_mass, &sys.inv_inertia);
        let sum = crate::observables::deterministic_sum(sys.n_real, |i| {
            let t = f.get(i).length_squared() * im[i];
            if own {
                t + m.get(i).length_squared() * ij[i]
            } else {
                t
            }
        });
        let correction: f64 = self
            .special
            .iter()
            .map(|&(i, wt, wr)| {
                let i = i as usize;
                let t = wt.dot(f.get(i) * f.get(i)) * im[i];
                if own {
                    t + wr.dot(m.get(i) * m.get(i)) * ij[i]
                } else {
                    t
                }
            })
            .sum();
        0.125 * dt * dt * (sum + correction)
    }

    /// Σ w (F_v·v + M_v·ω): the power of the pair-viscous forces and moments of the last
    /// force evaluation at the current (half-step) velocities, symmetry-weighted; 0 when
    /// `System::visc_force` is not kept. Constrained components have zero velocity or belong
    /// to the work of a prescribed motion, which subtracts the internal forces, these
    /// included: every automaton counts.
    pub fn viscous_power(&mut self, sys: &System) -> f64 {
        let n = sys.n_real;
        if sys.visc_force.len() != n {
            return 0.0;
        }
        let own = sys.rotation.mode.has_own_dof() && sys.visc_moment.len() == n;
        let (fv, mv, v, w) = (&sys.visc_force, &sys.visc_moment, &sys.vel, &sys.omega);
        let power = |i: usize| {
            let p = fv.get(i).dot(v.get(i));
            if own { p + mv.get(i).dot(w.get(i)) } else { p }
        };
        let sum = crate::soa::par_sum(n, &mut self.parts, power);
        let correction: f64 = sys
            .automaton_weights
            .iter()
            .map(|&(k, wk)| (wk - 1.0) * power(k as usize))
            .sum();
        sum + correction
    }

    /// What the special automata change in the damping work of the coming half kick
    /// (`damping::kick` sums every component with weight 1): Σ (w − 1) · work, from the
    /// velocities before the kick.
    pub fn kick_correction(&self, sys: &System, h: f64, half: HalfKick) -> f64 {
        let own = sys.rotation.mode.has_own_dof();
        let d = &sys.damping;
        self.special
            .iter()
            .map(|&(i, wt, wr)| {
                let i = i as usize;
                let kick =
                    |f: DVec3, v: DVec3, im: f64| crate::damping::kick_work(d, f, v, im, h, half);
                let t = wt.dot(kick(sys.force.get(i), sys.vel.get(i), sys.inv_mass[i]));
                if own {
                    t + wr.dot(kick(
                        sys.moment.get(i),
                        sys.omega.get(i),
                        sys.inv_inertia[i],
                    ))
                } else {
                    t
                }
            })
            .sum()
    }
}

/// The energy books of a state: the external work, the dissipated work and the shadow
/// correction (all J, or J m-1 in 2D).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Books {
    pub external_work: f64,
    pub dissipated_work: f64,
    pub shadow_correction: f64,
}

/// The balance of a run, followed frame by frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Balance {
    /// E at the first record.
    pub initial_energy: f64,
    /// B at the first record.
    pub initial_bound: f64,
    /// The largest B and |e| recorded.
    pub bound: f64,
    pub max_error: f64,
    /// The last record: step, e, and the scale max(|W|, E, E(0), D).
    pub step: u64,
    pub error: f64,
    pub scale: f64,
    records: u64,
}

impl Balance {
    /// Record the state of a step: total energy E and the books.
    pub fn record(&mut self, step: u64, total: f64, b: &Books) {
        if self.records == 0 {
            self.initial_energy = total;
            self.initial_bound = b.shadow_correction;
        }
        self.records += 1;
        let e = total + b.dissipated_work - b.external_work - self.initial_energy;
        self.step = step;
        self.error = e;
        self.bound = self.bound.max(b.shadow_correction);
        // NaN propagates (an unstable state): the bound is then not met.
        self.max_error = if e.is_nan() {
            f64::NAN
        } else {
            self.max_error.max(e.abs())
        };
        self.scale = b
            .external_work
            .abs()
            .max(total)
            .max(self.initial_energy)
            .max(b.dissipated_work);
    }

    /// |e| / max(|W|, E, E(0), D) at the last record (0 for a body that never moved).
    pub fn relative_error(&self) -> f64 {
        if self.scale > 0.0 {
            self.error.abs() / self.scale
        } else {
            0.0
        }
    }

    /// Whether every recorded |e| stays within the bound from the time step.
    pub fn met(&self) -> bool {
        self.max_error <= self.bound
    }

    /// One line for the end of `mdca run`.
    pub fn line(&self, two_d: bool) -> String {
        let j = if two_d { "J/m" } else { "J" };
        format!(
            "energy balance: |E + D - W - E0| = {} {j} = {} of max(|W|, E, E0, D) at step {}; largest over the frames {} {j}, {} the bound from the time step {} {j}",
            num_short(self.error.abs()),
            num_short(self.relative_error()),
            self.step,
            num_short(self.max_error),
            if self.met() { "within" } else { "ABOVE" },
            num_short(self.bound),
        )
    }
}

/// Three significant digits.
fn num_short(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:.2e}")
    }
}
