//! The energy balance of a run: the work dissipated by the damping forces, the shadow-energy
//! correction of velocity Verlet that bounds the balance error, and the final figures
//! (docs/physics-notes.md, "Energy balance").
//!
//! Velocity Verlet changes the kinetic energy of a free degree of freedom over a step by
//! exactly the trapezoid work ½(F_n + F_{n+1})·Δx of its force over the drift Δx = Δt v_{n+½}
//! plus the change of (Δt²/8)|F|²/m. Summed over the free degrees of freedom this is
//! `shadow_correction`, B = (Δt²/8)(Σ|F|²/m + Σ|M|²/J). The trapezoid work of the loads is
//! the external work W (`integrator`), that of the pair viscosity is booked here as
//! dissipated work D, and so are the damping impulses of the kicks (the impulse times the
//! mean velocity across it, `System::damped_kick`); prescribed components book their kinetic
//! energy change into W. So the balance error e = E + D − W − E(0) is B(t) − B(0) plus what
//! the trapezoid work of the elastic forces misses of the change of the elastic energy: 0
//! for a linear law, independent of Δt and of the order of the bond strain times the energy
//! for the MCA law (its tangential and rotational parts are hypoelastic). The bound is
//! therefore max B + (ŝ + 1e-12)·scale, ŝ the largest bond strain (`Balance`).

use crate::boundary::Constraints;
use crate::damping::HalfKick;
use crate::exact_sum::ExactSum;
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
        Ledger { special }
    }

    /// B = (Δt²/8)(Σ w|F|²/m + Σ w|M|²/J) over the free components of the current force
    /// and moment (the moment only for modes with an own rotation). One pass, at frames.
    pub fn shadow_correction(&self, sys: &System, dt: f64) -> f64 {
        0.125 * dt * dt * self.shadow_sum(sys, None).value()
    }

    /// The sum of `shadow_correction` before its factor Δt²/8, exact, over the automata
    /// that `owned` marks (all without it).
    pub fn shadow_sum(&self, sys: &System, owned: Option<&[bool]>) -> ExactSum {
        let own = sys.rotation.mode.has_own_dof();
        let (f, m, im, ij) = (&sys.force, &sys.moment, &sys.inv_mass, &sys.inv_inertia);
        let mut sum = crate::observables::exact_over(sys.n_real, owned, |i| {
            let t = f.get(i).length_squared() * im[i];
            if own {
                t + m.get(i).length_squared() * ij[i]
            } else {
                t
            }
        });
        for &(i, wt, wr) in &self.special {
            let i = i as usize;
            if owned.is_none_or(|o| o[i]) {
                let t = wt.dot(f.get(i) * f.get(i)) * im[i];
                sum.add(if own {
                    t + wr.dot(m.get(i) * m.get(i)) * ij[i]
                } else {
                    t
                });
            }
        }
        sum
    }

    /// Book `scale` times the power w (F_v·v + M_v·ω) of the pair-viscous forces and moments
    /// of the last force evaluation at the current (half-step) velocities into each real
    /// automaton's `dissipated`, symmetry-weighted; nothing when `System::visc_force` is not
    /// kept. Constrained components have zero velocity or belong to the work of a prescribed
    /// motion, which subtracts the internal forces, these included: every automaton counts.
    pub fn book_viscous_power(&self, sys: &mut System, scale: f64) {
        let n = sys.n_real;
        if sys.visc_force.len() != n {
            return;
        }
        let own = sys.rotation.mode.has_own_dof() && sys.visc_moment.len() == n;
        let (fv, mv, v, w) = (&sys.visc_force, &sys.visc_moment, &sys.vel, &sys.omega);
        let book = &mut sys.dissipated;
        crate::soa::par_book_dot(book, fv, v, n, scale);
        if own {
            crate::soa::par_book_dot(book, mv, w, n, scale);
        }
        for &(k, wk) in &sys.automaton_weights {
            let k = k as usize;
            let p = fv.get(k).dot(v.get(k));
            let p = if own { p + mv.get(k).dot(w.get(k)) } else { p };
            book[k] -= scale * ((wk - 1.0) * p);
        }
    }

    /// Book what the special automata change in the damping work of the coming half kick
    /// (`System::damped_kick` books every component with weight 1): (w − 1) · work, from
    /// the velocities before the kick, into their `dissipated`.
    pub fn book_kick_correction(&self, sys: &mut System, h: f64, half: HalfKick) {
        let own = sys.rotation.mode.has_own_dof();
        for &(i, wt, wr) in &self.special {
            let i = i as usize;
            let kick = |f: DVec3, v: DVec3, im: f64| {
                crate::damping::kick_work(&sys.damping, f, v, im, h, half)
            };
            let t = wt.dot(kick(sys.force.get(i), sys.vel.get(i), sys.inv_mass[i]));
            let work = if own {
                t + wr.dot(kick(
                    sys.moment.get(i),
                    sys.omega.get(i),
                    sys.inv_inertia[i],
                ))
            } else {
                t
            };
            sys.dissipated[i] -= work;
        }
    }
}

/// The energy books of a state: the external work, the dissipated work and the shadow
/// correction (all J, or J m-1 in 2D).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Books {
    pub external_work: f64,
    pub dissipated_work: f64,
    pub shadow_correction: f64,
    /// The largest strain amplitude of a bond (`Ledger::max_bond_strain`).
    pub max_bond_strain: f64,
}

/// Round-off allowance of the balance, relative to its scale.
const ROUND_OFF: f64 = 1e-12;

/// The balance of a run, followed frame by frame: e = E + D − W − E(0) against the bound
/// max B + (ŝ + 1e-12)·scale, with the running maxima of the shadow correction B, of the
/// bond strain ŝ and of the scale max(|W|, E, E(0), D) (docs/physics-notes.md).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Balance {
    /// E at the first record.
    pub initial_energy: f64,
    /// The largest B recorded: the bound from the time step.
    pub bound_verlet: f64,
    /// The largest ŝ recorded, and (ŝ + 1e-12)·scale: the allowance for the law's nonlinearity.
    pub max_bond_strain: f64,
    pub bound_nonlinear: f64,
    /// The largest |e| recorded.
    pub max_error: f64,
    /// The last record: step, e, scale.
    pub step: u64,
    pub error: f64,
    pub scale: f64,
    /// Whether every record had |e| within the bound of its time.
    pub met: bool,
    records: u64,
}

impl Balance {
    /// Record the state of a step: total energy E and the books.
    pub fn record(&mut self, step: u64, total: f64, b: &Books) {
        if self.records == 0 {
            self.initial_energy = total;
            self.met = true;
        }
        self.records += 1;
        let e = total + b.dissipated_work - b.external_work - self.initial_energy;
        self.step = step;
        self.error = e;
        self.scale = self
            .scale
            .max(b.external_work.abs())
            .max(total)
            .max(self.initial_energy)
            .max(b.dissipated_work);
        self.bound_verlet = self.bound_verlet.max(b.shadow_correction);
        self.max_bond_strain = self.max_bond_strain.max(b.max_bond_strain);
        self.bound_nonlinear = (self.max_bond_strain + ROUND_OFF) * self.scale;
        // NaN (an unstable state) fails.
        self.met &= e.abs() <= self.bound();
        self.max_error = if e.is_nan() {
            f64::NAN
        } else {
            self.max_error.max(e.abs())
        };
    }

    /// Every field by name, for a checkpoint (counts as f64: exact below 2^53).
    pub fn state(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("initial_energy", self.initial_energy),
            ("bound_verlet", self.bound_verlet),
            ("max_bond_strain", self.max_bond_strain),
            ("bound_nonlinear", self.bound_nonlinear),
            ("max_error", self.max_error),
            ("step", self.step as f64),
            ("error", self.error),
            ("scale", self.scale),
            ("met", f64::from(u8::from(self.met))),
            ("records", self.records as f64),
        ]
    }

    /// The balance that `state` gave (missing names stay at their defaults).
    pub fn from_state(values: &[(String, f64)]) -> Balance {
        let mut b = Balance::default();
        for (name, v) in values {
            let v = *v;
            match name.as_str() {
                "initial_energy" => b.initial_energy = v,
                "bound_verlet" => b.bound_verlet = v,
                "max_bond_strain" => b.max_bond_strain = v,
                "bound_nonlinear" => b.bound_nonlinear = v,
                "max_error" => b.max_error = v,
                "step" => b.step = v as u64,
                "error" => b.error = v,
                "scale" => b.scale = v,
                "met" => b.met = v != 0.0,
                "records" => b.records = v as u64,
                _ => {}
            }
        }
        b
    }

    /// The bound at the last record.
    pub fn bound(&self) -> f64 {
        self.bound_verlet + self.bound_nonlinear
    }

    /// |e| / scale at the last record (0 for a body that never moved).
    pub fn relative_error(&self) -> f64 {
        if self.scale > 0.0 {
            self.error.abs() / self.scale
        } else {
            0.0
        }
    }

    /// One line for the end of `mdca run`.
    pub fn line(&self, two_d: bool) -> String {
        let j = if two_d { "J/m" } else { "J" };
        let above = if self.met {
            String::new()
        } else {
            format!(
                "; ABOVE the bound (largest |E + D - W - E0| over the frames {} {j})",
                short(self.max_error)
            )
        };
        format!(
            "energy balance at step {}: |E + D - W - E0| = {} {j} = {} of max(|W|, E, E0, D); bound {} {j} = dt^2 term {} {j} + nonlinearity of the law {} {j}{above}",
            self.step,
            short(self.error.abs()),
            short(self.relative_error()),
            short(self.bound()),
            short(self.bound_verlet),
            short(self.bound_nonlinear),
        )
    }
}

/// Three significant digits.
fn short(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:.2e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::boundary::PrescribedMotion;
    use crate::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
    use crate::loading::TimeFunction;
    use crate::rotation::{Inertia, Rotation, RotationMode};

    fn block(mode: RotationMode) -> System {
        let lat = Lattice::build(&LatticeSpec {
            packing: Packing::Cubic,
            size: 1e-3,
            origin: DVec3::ZERO,
            layers: [2, 2, 2],
            faces: [[FaceTopology::Open; 2]; 3],
        })
        .unwrap();
        let m = crate::material::preset("steel").unwrap();
        let g = m.shear_modulus;
        let rotation = Rotation {
            mode,
            c_t: g,
            c_b: g,
            inertia: Inertia::Cube,
            alpha_c: g,
            conservative: true,
        };
        System::from_lattice(&lat, m, rotation)
    }

    #[test]
    fn constrained_components_and_weights_leave_the_free_degrees_of_freedom() {
        let sys = block(RotationMode::Independent);
        let motion = |automata: Vec<u32>, angular, components| PrescribedMotion {
            automata,
            value: DVec3::X,
            function: TimeFunction::SmoothRamp { rise: 1e-6 },
            start: 0.0,
            angular,
            components,
        };
        let c = Constraints {
            fixed: vec![0],
            prescribed: vec![
                motion(vec![1], false, [true, false, false]),
                motion(vec![2], true, [true; 3]),
            ],
            on_plane: vec![(3, 0b001)],
        };
        let l = Ledger::new(&sys, &c);
        let (o, z) = (DVec3::ZERO, -DVec3::ONE);
        assert_eq!(
            l.special,
            vec![
                (0, z, z),
                (1, DVec3::new(-1.0, 0.0, 0.0), o),
                (2, o, z),
                // On a plane ⊥ x: v_x = 0 and ω_y = ω_z = 0.
                (3, DVec3::new(-1.0, 0.0, 0.0), DVec3::new(0.0, -1.0, -1.0)),
            ]
        );
    }

    #[test]
    fn the_balance_holds_each_record_to_the_bound_of_its_time() {
        let books = |w: f64, b: f64, s: f64| Books {
            external_work: w,
            dissipated_work: 0.0,
            shadow_correction: b,
            max_bond_strain: s,
        };
        let mut bal = Balance::default();
        bal.record(0, 0.0, &books(0.0, 0.0, 0.0));
        bal.record(10, 1.0 + 2e-3, &books(1.0, 1e-3, 1e-3));
        // e = 2e-3 ≤ B + (ŝ + 1e-12)·scale, scale = E = 1.002: met.
        assert!(bal.met, "{}", bal.line(false));
        assert!((bal.bound() - (1e-3 + (1e-3 + 1e-12) * 1.002)).abs() < 1e-15);
        bal.record(20, 1.0 + 3e-3, &books(1.0, 1e-4, 1e-4));
        assert!(!bal.met && bal.max_error > 2.9e-3, "{}", bal.line(false));
        assert!(bal.line(false).contains("ABOVE the bound"));
    }
}
