//! Velocity-Verlet time integration (docs/theory.md §7.1), the stability estimate (§7.2), the
//! instability guard and the accounting of external work.
//!
//! One step:
//! 1. half kick v += ½Δt F/m, ω += ½Δt M/J; constraints at t + Δt/2;
//! 2. drift R += Δt v, θ += Δt ω; halo: ghost kinematics;
//! 3. pass A: εv (and Ω); halo: ghost εv (and Ω);
//! 4. passes B+C, fused per bond: bond state τ, Δφ, then forces and moments;
//! 5. external loads at t + Δt;
//! 6. half kick; constraints at t + Δt; instability check.
//!
//! The work of loads and prescribed motions and the work dissipated by damping are booked
//! along the way (`energy`).

use crate::boundary::{self, Constraints};
use crate::counters::{Counters, Stage};
use crate::damping::HalfKick;
use crate::energy::{Books, Ledger};
use crate::exact_sum::ExactSum;
use crate::interaction::StepKernels;
use crate::loading::ForceLoad;
use crate::observables::{self, Energies, FrameSums};
use crate::soa::{self, Pieces};
use crate::system::System;
use glam::DVec3;
use rayon::prelude::*;
use std::fmt;

/// Gershgorin bound on the highest angular frequency of the assembly (docs/theory.md §7.2).
#[derive(Clone, Copy, Debug)]
pub struct StabilityEstimate {
    pub omega_translation: f64,
    pub omega_rotation: f64,
}

impl StabilityEstimate {
    /// Largest stable time step of central differences for the bounded frequency: 2/ω_max.
    pub fn dt_limit(&self) -> f64 {
        2.0 / self.omega_translation.max(self.omega_rotation)
    }
}

/// Per-automaton row sums: ω² ≤ max_i 2 Σ_j k_ij / m_i (translation, k = S(λ+2G)/r) and
/// max_i 2 Σ_j (q² k_t + S r c)/J_i (rotation, k_t = 2GS/r).
pub fn stability_estimate(sys: &System) -> StabilityEstimate {
    let m = &sys.material;
    let p_modulus = sys.normal_law_lambda() + 2.0 * m.shear_modulus;
    // In 2D the rotation vectors are along z, ⊥ every pair axis: only bending acts.
    let c = if sys.dimension() == 2 {
        sys.rotation.c_b
    } else {
        sys.rotation.c_t.max(sys.rotation.c_b)
    };
    let own = sys.rotation.mode.has_own_dof();
    // The own rotation couples to the tangential springs through G (mode b) or α_c (cosserat).
    let couple = if sys.rotation.mode == crate::rotation::RotationMode::Cosserat {
        sys.rotation.alpha_c
    } else {
        m.shear_modulus
    };
    let mut wt: f64 = 0.0;
    let mut wr: f64 = 0.0;
    for i in 0..sys.n_real {
        let (mut st, mut sr) = (0.0, 0.0);
        for (b, _) in sys.bonds_of(i) {
            let (r, s) = (sys.r0[b], sys.area[b]);
            let kt_rotation = 2.0 * couple * s / r;
            let kn = s * p_modulus / r;
            let kt = 2.0 * m.shear_modulus * s / r;
            st += kn.max(kt);
            sr += 0.25 * r * r * kt_rotation + s * r * c;
        }
        wt = wt.max(2.0 * st * sys.inv_mass[i]);
        if own {
            wr = wr.max(2.0 * sr * sys.inv_inertia[i]);
        }
    }
    StabilityEstimate {
        omega_translation: wt.sqrt(),
        omega_rotation: wr.sqrt(),
    }
}

/// A run that went unstable: where and when.
#[derive(Clone, Debug, PartialEq)]
pub struct Instability {
    pub step: u64,
    pub time: f64,
    pub automaton: usize,
    pub position: DVec3,
    pub what: String,
}

impl fmt::Display for Instability {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the run went unstable at step {} (t = {:.6e} s): automaton {} at ({:.6e}, {:.6e}, {:.6e}) m has {}",
            self.step,
            self.time,
            self.automaton,
            self.position.x,
            self.position.y,
            self.position.z,
            self.what
        )
    }
}

/// A system with its constraints and loads, advanced in time.
pub struct Simulation {
    pub sys: System,
    pub constraints: Constraints,
    pub loads: Vec<ForceLoad>,
    pub dt: f64,
    pub step: u64,
    pub time: f64,
    pub counters: Counters,
    /// Work done on the body by loads and prescribed motions (symmetry-weighted).
    pub external_work: f64,
    /// Speeds above this count as a runaway (non-physical strain ~ v/vp ≥ 1).
    pub speed_limit: f64,
    /// Keep the terms of each step's external work (loads, then prescribed motions, in list
    /// order) in `work_terms`: a rank of a decomposed model sends them to rank 0, which adds
    /// them in the order of the one-process run.
    pub record_work_terms: bool,
    pub work_terms: Vec<f64>,
    load_weights: Vec<Vec<f64>>,
    prescribed_weights: Vec<Vec<f64>>,
    /// Per prescribed automaton, the components whose work it books (1 or 0): the prescribed
    /// ones that no later motion of the same kind takes over. Free components of a roller
    /// grip are integrated and booked like any free degree of freedom.
    prescribed_owned: Vec<Vec<DVec3>>,
    // Previous full-step internal force and velocity of prescribed automata, for their work.
    prescribed_prev: Vec<Vec<(DVec3, DVec3)>>,
    prescribed_vhalf: Vec<Vec<DVec3>>,
    /// Positions and rotations of the constrained automata before the fused kick and drift
    /// (preallocated; see `kick_and_drift`).
    constrained_before: Vec<(DVec3, DVec3)>,
    ledger: Ledger,
    drift_parts: DriftParts,
}

/// The real automata in the parts of the fused kick and drift. One process: all of them,
/// in one part. A rank of a decomposed model: first those that other ranks receive and the
/// constrained ones, then (`rest`) the others, updated while the halo messages travel.
/// Every automaton takes the operations of the one-process step, so the bits do not change.
struct DriftParts {
    first: Pieces,
    rest: Option<Pieces>,
}

impl DriftParts {
    fn new(sys: &System, cons: &Constraints) -> DriftParts {
        let Some(sent) = sys.halo.sent() else {
            return DriftParts {
                first: Pieces::all(sys.n_real),
                rest: None,
            };
        };
        let mut first = vec![false; sys.n_real];
        for &i in sent {
            first[i as usize] = true;
        }
        for i in cons.automata() {
            first[i] = true;
        }
        DriftParts {
            first: Pieces::where_mask(&first, true),
            rest: Some(Pieces::where_mask(&first, false)),
        }
    }
}

impl Simulation {
    pub fn new(sys: System, constraints: Constraints, loads: Vec<ForceLoad>, dt: f64) -> Self {
        let weight_of = |sys: &System, list: &[u32]| -> Vec<f64> {
            list.iter().map(|&i| sys.automaton_weight(i)).collect()
        };
        let load_weights = loads.iter().map(|l| weight_of(&sys, &l.automata)).collect();
        let prescribed_weights = constraints
            .prescribed
            .iter()
            .map(|p| weight_of(&sys, &p.automata))
            .collect();
        let prescribed_prev = constraints
            .prescribed
            .iter()
            .map(|p| vec![(DVec3::ZERO, DVec3::ZERO); p.automata.len()])
            .collect();
        let prescribed_vhalf = constraints
            .prescribed
            .iter()
            .map(|p| vec![DVec3::ZERO; p.automata.len()])
            .collect();
        let prescribed_owned = owned_components(&constraints);
        let mut sys = sys;
        if sys.damping != crate::damping::Damping::None {
            sys.dissipated = vec![0.0; sys.n_real];
        }
        if matches!(sys.damping, crate::damping::Damping::Pair(_)) {
            // The viscous parts of the forces, for the dissipated work.
            sys.visc_force = crate::soa::Soa3::zeros(sys.n_real);
            if sys.rotation.mode.has_own_dof() {
                sys.visc_moment = crate::soa::Soa3::zeros(sys.n_real);
            }
        }
        let ledger = Ledger::new(&sys, &constraints);
        let speed_limit = sys.material.vp();
        let drift_parts = DriftParts::new(&sys, &constraints);
        let mut sim = Simulation {
            sys,
            constraints,
            loads,
            dt,
            step: 0,
            time: 0.0,
            counters: Counters::default(),
            external_work: 0.0,
            speed_limit,
            record_work_terms: false,
            work_terms: Vec::new(),
            load_weights,
            prescribed_weights,
            prescribed_owned,
            prescribed_prev,
            prescribed_vhalf,
            constrained_before: Vec::new(),
            ledger,
            drift_parts,
        };
        sim.constraints.apply(&mut sim.sys, 0.0);
        boundary::refresh_ghost_kinematics(&mut sim.sys);
        sim.compute_strain();
        sim.compute_forces(0.0);
        sim.record_prescribed_state();
        sim
    }

    /// Pass A and its halo: εv and Ω at the current positions and (half-step) velocities,
    /// before the bond update that uses Ω.
    fn compute_strain(&mut self) {
        let sys = &mut self.sys;
        self.counters
            .time(Stage::Strain, || StepKernels::strain_and_average(sys));
        self.counters
            .time(Stage::Boundary, || boundary::refresh_ghost_strain(sys));
    }

    /// Pass C and the external loads at time t.
    fn compute_forces(&mut self, t: f64) {
        let sys = &mut self.sys;
        self.counters
            .time(Stage::Forces, || StepKernels::gather_forces(sys));
        self.add_loads(t);
    }

    /// External forces at time t, added to the internal ones.
    fn add_loads(&mut self, t: f64) {
        let sys = &mut self.sys;
        let loads = &self.loads;
        self.counters.time(Stage::Boundary, || {
            for l in loads {
                let f = l.force_at(t);
                for &i in &l.automata {
                    sys.force.add(i as usize, f);
                }
            }
        });
    }

    fn record_prescribed_state(&mut self) {
        for (p, prev) in self
            .constraints
            .prescribed
            .iter()
            .zip(&mut self.prescribed_prev)
        {
            for (k, &i) in p.automata.iter().enumerate() {
                let i = i as usize;
                prev[k] = if p.angular {
                    (self.sys.moment.get(i), self.sys.omega.get(i))
                } else {
                    (self.sys.force.get(i), self.sys.vel.get(i))
                };
            }
        }
    }

    /// A half kick; the energy that the damping in the kicks takes out is booked per
    /// automaton (`System::dissipated`).
    fn kick(sys: &mut System, h: f64, half: HalfKick, ledger: &Ledger) {
        // Local and global damping act in the kicks (docs/theory.md §7.3); off by default.
        if crate::damping::kicks(&sys.damping) {
            ledger.book_kick_correction(sys, h, half);
            sys.damped_kick(h, half);
            return;
        }
        let n = sys.n_real;
        crate::soa::par_add_scaled(&mut sys.vel, n, &sys.force, &sys.inv_mass, h);
        if sys.rotation.mode.has_own_dof() {
            crate::soa::par_add_scaled(&mut sys.omega, n, &sys.moment, &sys.inv_inertia, h);
        }
    }

    /// The trapezoid work ½(F_v,n + F_v,n+1)·Δt v_{n+½} of the pair viscosity, one half per
    /// call (before and after the force evaluation): the energy it takes out.
    fn book_viscous_work(&mut self) {
        if self.sys.visc_force.is_empty() {
            return;
        }
        let t0 = std::time::Instant::now();
        self.ledger.book_viscous_power(&mut self.sys, 0.5 * self.dt);
        self.counters.add(Stage::Integrate, t0.elapsed());
    }

    /// The external and dissipated work so far, the shadow correction of the current forces
    /// and the largest bond strain (`energy`; one pass over the automata and one over the
    /// bonds).
    pub fn books(&self) -> Books {
        self.books_of(&self.frame_sums(None))
    }

    /// Everything a step reads from the steps before it, by name: the per-automaton and
    /// per-bond arrays (ghost slots included) and the books. A checkpoint saves these and a
    /// resume sets them, so that the next step is the one an uninterrupted run takes.
    pub fn state_slots(&mut self) -> Vec<(String, StateSlot<'_>)> {
        let s = &mut self.sys;
        let mut slots: Vec<(String, StateSlot<'_>)> = Vec::new();
        for (name, v) in [
            ("pos", &mut s.pos),
            ("vel", &mut s.vel),
            ("omega", &mut s.omega),
            ("omega_macro", &mut s.omega_macro),
            ("reaction", &mut s.reaction),
            ("theta", &mut s.theta),
            ("force", &mut s.force),
            ("moment", &mut s.moment),
            ("tau", &mut s.tau),
            ("tau_couple", &mut s.tau_couple),
            ("phi", &mut s.phi),
            ("visc_force", &mut s.visc_force),
            ("visc_moment", &mut s.visc_moment),
        ] {
            let crate::soa::Soa3 { x, y, z } = v;
            slots.push((format!("{name}.x"), StateSlot::Values(x)));
            slots.push((format!("{name}.y"), StateSlot::Values(y)));
            slots.push((format!("{name}.z"), StateSlot::Values(z)));
        }
        slots.push(("eps_v".into(), StateSlot::Values(&mut s.eps_v)));
        slots.push(("dissipated".into(), StateSlot::Values(&mut s.dissipated)));
        slots.push(("a_inv".into(), StateSlot::Sixes(&mut s.a_inv)));
        slots.push((
            "prescribed_prev".into(),
            StateSlot::PairLists(&mut self.prescribed_prev),
        ));
        slots.push((
            "prescribed_vhalf".into(),
            StateSlot::VectorLists(&mut self.prescribed_vhalf),
        ));
        slots.push(("time".into(), StateSlot::Number(&mut self.time)));
        slots.push((
            "external_work".into(),
            StateSlot::Number(&mut self.external_work),
        ));
        slots
    }

    /// Work done against the damping forces: the energy they took out (symmetry-weighted;
    /// 0 without damping). The exact sum of the per-automaton books: the same for any
    /// number of threads or ranks.
    pub fn dissipated_work(&self) -> f64 {
        self.dissipated_sum(None).value()
    }

    fn dissipated_sum(&self, owned: Option<&[bool]>) -> ExactSum {
        let d = &self.sys.dissipated;
        crate::observables::exact_over(d.len(), owned, |i| d[i])
    }

    /// The exact sums of a frame (energies, dissipated work, shadow correction, largest bond
    /// strain) over the automata that `owned` marks and the bonds of their first ends (all
    /// without it): a rank's parts, merged, give the bits of one process.
    pub fn frame_sums(&self, owned: Option<&[bool]>) -> FrameSums {
        FrameSums {
            dissipated: self.dissipated_sum(owned),
            shadow: self.ledger.shadow_sum(&self.sys, owned),
            ..observables::energy_sums(&self.sys, owned)
        }
    }

    /// `books` from the sums of a frame (`frame_sums`, of this model or merged from ranks).
    pub fn books_of(&self, sums: &FrameSums) -> Books {
        Books {
            external_work: self.external_work,
            dissipated_work: sums.dissipated.value(),
            shadow_correction: 0.125 * self.dt * self.dt * sums.shadow.value(),
            max_bond_strain: sums.peak_strain,
        }
    }

    /// Half kick, constraints at t + Δt/2, drift. Without damping in the kicks the kick and
    /// the drift are one pass over the state; the constrained automata are then drifted
    /// again from their saved positions with their constrained velocities, which gives the
    /// bits of the three separate steps. A rank of a decomposed model posts the kinematic
    /// halo exchange in between, once the automata that its neighbours receive are final;
    /// it returns whether it did.
    fn kick_and_drift(&mut self, t_half: f64) -> bool {
        let dt = self.dt;
        let h = 0.5 * dt;
        let (sys, cons) = (&mut self.sys, &self.constraints);
        if crate::damping::kicks(&sys.damping) {
            let ledger = &self.ledger;
            self.counters.time(Stage::Integrate, || {
                Self::kick(sys, h, HalfKick::Leaving, ledger)
            });
            self.counters
                .time(Stage::Boundary, || cons.apply(sys, t_half));
            self.counters
                .time(Stage::Integrate, || Self::drift(sys, dt));
            return false;
        }
        let rotates =
            sys.rotation.mode != crate::rotation::RotationMode::None && !sys.theta.is_empty();
        let saved = &mut self.constrained_before;
        self.counters.time(Stage::Boundary, || {
            saved.clear();
            for i in cons.automata() {
                let th = if rotates {
                    sys.theta.get(i)
                } else {
                    DVec3::ZERO
                };
                saved.push((sys.pos.get(i), th));
            }
        });
        let parts = &self.drift_parts;
        self.counters.time(Stage::Integrate, || {
            Self::kick_drift_part(sys, h, dt, rotates, &parts.first)
        });
        // Every constrained automaton is in the first part.
        self.counters.time(Stage::Boundary, || {
            cons.apply(sys, t_half);
            for (i, &(x, th)) in cons.automata().zip(saved.iter()) {
                sys.pos.set(i, x + sys.vel.get(i) * dt);
                if rotates {
                    sys.theta.set(i, th + sys.omega.get(i) * dt);
                }
            }
        });
        let Some(rest) = &parts.rest else {
            return false;
        };
        self.counters
            .time(Stage::Boundary, || boundary::post_kinematics(sys));
        self.counters.time(Stage::Integrate, || {
            Self::kick_drift_part(sys, h, dt, rotates, rest)
        });
        true
    }

    /// The fused kick and drift of the automata of `part` (no constraints).
    fn kick_drift_part(sys: &mut System, h: f64, dt: f64, rotates: bool, part: &Pieces) {
        let own = sys.rotation.mode.has_own_dof();
        let (v, x) = (&mut sys.vel, &mut sys.pos);
        soa::par_kick_drift_on(v, x, &sys.force, &sys.inv_mass, h, dt, part);
        if own && rotates {
            let (w, th) = (&mut sys.omega, &mut sys.theta);
            soa::par_kick_drift_on(w, th, &sys.moment, &sys.inv_inertia, h, dt, part);
        } else if own {
            soa::par_add_scaled_on(&mut sys.omega, part, &sys.moment, &sys.inv_inertia, h);
        } else if rotates {
            soa::par_add_uniform_on(&mut sys.theta, part, &sys.omega, dt);
        }
    }

    fn drift(sys: &mut System, dt: f64) {
        let n = sys.n_real;
        crate::soa::par_add_uniform(&mut sys.pos, n, &sys.vel, dt);
        if sys.rotation.mode != crate::rotation::RotationMode::None && !sys.theta.is_empty() {
            crate::soa::par_add_uniform(&mut sys.theta, n, &sys.omega, dt);
        }
    }

    /// Advance one step.
    /// The histories of the prescribed motions, per motion and automaton of its list: the
    /// (position, velocity) of the step before and the half-step velocity (for the gathers
    /// of a decomposed run; a checkpoint holds them).
    pub fn prescribed_history(&self) -> (&[PrescribedPrev], &[Vec<DVec3>]) {
        (&self.prescribed_prev, &self.prescribed_vhalf)
    }

    /// `prescribed_history`, writable.
    pub fn prescribed_history_mut(&mut self) -> (&mut [PrescribedPrev], &mut [Vec<DVec3>]) {
        (&mut self.prescribed_prev, &mut self.prescribed_vhalf)
    }

    pub fn step(&mut self) -> Result<(), Instability> {
        let dt = self.dt;
        let t_half = self.time + 0.5 * dt;
        let t_new = self.time + dt;
        let posted = self.kick_and_drift(t_half);
        // The old viscous forces over this drift (before pass C replaces them).
        self.book_viscous_work();
        let sys = &mut self.sys;
        self.counters.time(Stage::Boundary, || {
            if posted {
                boundary::finish_ghost_kinematics(sys)
            } else {
                boundary::refresh_ghost_kinematics(sys)
            }
        });
        self.compute_strain();
        // Passes B and C fused: each bond is updated, then its force added, in one visit.
        let sys = &mut self.sys;
        self.counters.time(Stage::Bonds, || {
            StepKernels::update_bonds_and_forces(sys, dt)
        });
        self.book_viscous_work();

        // Load work: ½(F_n + F_{n+1})·Δx with Δx = Δt v_{n+½}.
        let mut work = 0.0;
        let record = self.record_work_terms;
        let mut terms = std::mem::take(&mut self.work_terms);
        terms.clear();
        for (l, w) in self.loads.iter().zip(&self.load_weights) {
            let f = 0.5 * (l.force_at(self.time) + l.force_at(t_new));
            for (&i, &wi) in l.automata.iter().zip(w) {
                let term = wi * f.dot(self.sys.vel.get(i as usize)) * dt;
                if record {
                    terms.push(term);
                }
                work += term;
            }
        }
        for (p, vh) in self
            .constraints
            .prescribed
            .iter()
            .zip(&mut self.prescribed_vhalf)
        {
            for (k, &i) in p.automata.iter().enumerate() {
                let i = i as usize;
                vh[k] = if p.angular {
                    self.sys.omega.get(i)
                } else {
                    self.sys.vel.get(i)
                };
            }
        }

        self.add_loads(t_new);
        let sys = &mut self.sys;
        let cons = &self.constraints;
        let ledger = &self.ledger;
        self.counters.time(Stage::Integrate, || {
            Self::kick(sys, 0.5 * dt, HalfKick::Arriving, ledger)
        });
        self.counters
            .time(Stage::Boundary, || cons.apply(sys, t_new));

        // Work of prescribed motions: ΔKE of the driven automata minus the work of the
        // internal forces on them (exact energy bookkeeping of the constraint).
        for ((((p, prev), w), vh), own) in self
            .constraints
            .prescribed
            .iter()
            .zip(&mut self.prescribed_prev)
            .zip(&self.prescribed_weights)
            .zip(&self.prescribed_vhalf)
            .zip(&self.prescribed_owned)
        {
            for (k, &i) in p.automata.iter().enumerate() {
                let i = i as usize;
                // A prescribed angular velocity: the same with J, ω and the moment M.
                let (m, f_new, v_new) = if p.angular {
                    (
                        1.0 / self.sys.inv_inertia[i],
                        self.sys.moment.get(i),
                        self.sys.omega.get(i),
                    )
                } else {
                    (
                        1.0 / self.sys.inv_mass[i],
                        self.sys.force.get(i),
                        self.sys.vel.get(i),
                    )
                };
                let (f_old, v_old) = prev[k];
                // Only the components this motion prescribes (× 1.0 keeps the bits).
                let c = own[k];
                let dke = 0.5 * m * ((v_new * c).length_squared() - (v_old * c).length_squared());
                let term = w[k] * (dke - 0.5 * (f_old + f_new).dot(vh[k] * c) * dt);
                if record {
                    terms.push(term);
                }
                work += term;
                prev[k] = (f_new, v_new);
            }
        }
        self.work_terms = terms;
        self.external_work += work;
        self.step += 1;
        self.time = t_new;
        let t0 = std::time::Instant::now();
        let status = self.check_stability();
        self.counters.add(Stage::Integrate, t0.elapsed());
        status
    }

    /// The guard: the first owned automaton with a non-finite state or a runaway speed.
    pub fn check_stability(&self) -> Result<(), Instability> {
        let sys = &self.sys;
        let limit2 = self.speed_limit * self.speed_limit;
        let own = sys.rotation.mode.has_own_dof();
        let half = 0.5 * sys.size;
        // The sweep over plain slices, then the first offender. A decomposed model checks its
        // owned automata (the halo holds values of the previous exchange).
        let (v, w, x) = (&sys.vel, &sys.omega, &sys.pos);
        let ok = |i: usize| {
            let v2 = v.x[i] * v.x[i] + v.y[i] * v.y[i] + v.z[i] * v.z[i];
            let finite = x.x[i].is_finite() & x.y[i].is_finite() & x.z[i].is_finite();
            let mut ok = (v2 <= limit2) & finite;
            if own {
                let w2 = (w.x[i] * w.x[i] + w.y[i] * w.y[i] + w.z[i] * w.z[i]) * half * half;
                ok &= w2 <= limit2;
            }
            ok
        };
        const CHUNK: usize = 8192;
        let i = match sys.halo.owned() {
            None => {
                let n = sys.n_real;
                let any_bad = (0..n.div_ceil(CHUNK)).into_par_iter().any(|c| {
                    let mut all = true;
                    for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                        all &= ok(i);
                    }
                    !all
                });
                if !any_bad {
                    return Ok(());
                }
                (0..n).find(|&i| !ok(i)).unwrap_or(0)
            }
            Some(owned) => {
                let any_bad = owned.par_chunks(CHUNK).any(|c| {
                    let mut all = true;
                    for &i in c {
                        all &= ok(i as usize);
                    }
                    !all
                });
                if !any_bad {
                    return Ok(());
                }
                let first = owned.first().map_or(0, |&i| i as usize);
                (owned.iter().map(|&i| i as usize))
                    .find(|&i| !ok(i))
                    .unwrap_or(first)
            }
        };
        let (v, w) = (sys.vel.get(i), sys.omega.get(i));
        let what = if !v.is_finite() || !w.is_finite() || !sys.pos.get(i).is_finite() {
            "a non-finite position or velocity".to_string()
        } else {
            format!(
                "a runaway speed (|v| = {:.3e} m/s, |ω|·d/2 = {:.3e} m/s, limit vp = {:.3e} m/s)",
                v.length(),
                w.length() * half,
                self.speed_limit
            )
        };
        Err(Instability {
            step: self.step,
            time: self.time,
            automaton: i,
            position: sys.pos0.get(i),
            what,
        })
    }

    pub fn energies(&self) -> Energies {
        observables::energies(&self.sys)
    }
}

/// For each prescribed motion and automaton, the components it books (1.0) or not (0.0): the
/// prescribed ones that no later motion of the same kind (translation or rotation) also
/// prescribes, since the last one applied holds the velocity.
fn owned_components(c: &Constraints) -> Vec<Vec<DVec3>> {
    let mut last = std::collections::HashMap::new();
    for (k, p) in c.prescribed.iter().enumerate() {
        for &i in &p.automata {
            let e = last.entry((i, p.angular)).or_insert([usize::MAX; 3]);
            for a in 0..3 {
                if p.components[a] {
                    e[a] = k;
                }
            }
        }
    }
    c.prescribed
        .iter()
        .enumerate()
        .map(|(k, p)| {
            p.automata
                .iter()
                .map(|&i| {
                    let e = last[&(i, p.angular)];
                    DVec3::from_array(std::array::from_fn(|a| f64::from(u8::from(e[a] == k))))
                })
                .collect()
        })
        .collect()
}

/// The (position, velocity) of the step before of each automaton of a prescribed motion.
pub type PrescribedPrev = Vec<(DVec3, DVec3)>;

/// One piece of the evolving state of a `Simulation` (`Simulation::state_slots`), seen as a
/// flat array of f64 for a checkpoint.
pub enum StateSlot<'a> {
    Values(&'a mut Vec<f64>),
    Sixes(&'a mut Vec<[f64; 6]>),
    PairLists(&'a mut Vec<Vec<(DVec3, DVec3)>>),
    VectorLists(&'a mut Vec<Vec<DVec3>>),
    Number(&'a mut f64),
}

impl StateSlot<'_> {
    /// The values in a fixed order.
    pub fn flat(&self) -> Vec<f64> {
        match self {
            StateSlot::Values(v) => v.to_vec(),
            StateSlot::Sixes(v) => v.iter().flatten().copied().collect(),
            StateSlot::PairLists(v) => v
                .iter()
                .flatten()
                .flat_map(|(a, b)| a.to_array().into_iter().chain(b.to_array()))
                .collect(),
            StateSlot::VectorLists(v) => v.iter().flatten().flat_map(|a| a.to_array()).collect(),
            StateSlot::Number(x) => vec![**x],
        }
    }

    /// Set the values from `flat`, which must have the length that `flat()` gives.
    pub fn set(&mut self, flat: &[f64]) -> Result<(), String> {
        let want = self.flat().len();
        if flat.len() != want {
            return Err(format!("{} values where the model has {want}", flat.len()));
        }
        let v3 = |c: &[f64]| DVec3::new(c[0], c[1], c[2]);
        match self {
            StateSlot::Values(v) => v.copy_from_slice(flat),
            StateSlot::Sixes(v) => {
                for (a, c) in v.iter_mut().zip(flat.chunks_exact(6)) {
                    a.copy_from_slice(c);
                }
            }
            StateSlot::PairLists(v) => {
                let mut c = flat.chunks_exact(6);
                for p in v.iter_mut().flatten() {
                    let c = c.next().expect("length checked");
                    *p = (v3(&c[..3]), v3(&c[3..]));
                }
            }
            StateSlot::VectorLists(v) => {
                let mut c = flat.chunks_exact(3);
                for p in v.iter_mut().flatten() {
                    *p = v3(c.next().expect("length checked"));
                }
            }
            StateSlot::Number(x) => **x = flat[0],
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::boundary::PrescribedMotion;
    use crate::loading::TimeFunction;

    #[test]
    fn each_prescribed_component_is_booked_once_by_the_motion_that_holds_it() {
        let motion = |automata: Vec<u32>, angular, components| PrescribedMotion {
            automata,
            value: DVec3::X,
            function: TimeFunction::SmoothRamp { rise: 1e-6 },
            start: 0.0,
            angular,
            components,
        };
        let c = Constraints {
            prescribed: vec![
                motion(vec![0, 1], false, [true; 3]),
                // A later roller on automaton 1 takes x over; a rotation is its own kind.
                motion(vec![1], false, [true, false, false]),
                motion(vec![1], true, [true; 3]),
            ],
            ..Constraints::default()
        };
        let owned = owned_components(&c);
        assert_eq!(owned[0], vec![DVec3::ONE, DVec3::new(0.0, 1.0, 1.0)]);
        assert_eq!(owned[1], vec![DVec3::X]);
        assert_eq!(owned[2], vec![DVec3::ONE]);
    }
}
