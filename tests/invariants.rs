//! Invariants: Newton's third law, momentum, angular momentum, energy drift, swap(i, j)
//! symmetry and thread-count independence.

#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use glam::DVec3;
use mdca::boundary::Constraints;
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Packing};
use mdca::observables::{angular_momentum, energies, linear_momentum};
use mdca::rotation::RotationMode;

const MODES: [RotationMode; 4] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
    RotationMode::Cosserat,
];
const PACKINGS: [Packing; 2] = [Packing::Cubic, Packing::Fcc];

/// Displace every automaton randomly (strain ~1e-3) and step a little so that τ and Δφ are non-zero.
fn strained(packing: Packing, mode: RotationMode) -> Simulation {
    let mut sim = agitated(packing, mode, 6, FaceTopology::Open, 2.0);
    for _ in 0..50 {
        sim.step().unwrap();
    }
    sim
}

#[test]
fn newtons_third_law_total_force_and_torque_vanish() {
    for p in PACKINGS {
        for m in MODES {
            let sim = strained(p, m);
            let s = &sim.sys;
            let mut f_sum = DVec3::ZERO;
            let mut f_abs = 0.0;
            let mut torque = DVec3::ZERO;
            let mut torque_abs = 0.0;
            for i in 0..s.n_real {
                f_sum += s.force.get(i);
                f_abs += s.force.get(i).length();
                let t = s.pos.get(i).cross(s.force.get(i)) + s.moment.get(i);
                torque += t;
                torque_abs +=
                    s.pos.get(i).cross(s.force.get(i)).length() + s.moment.get(i).length();
            }
            assert!(f_abs > 0.0);
            // Every bond adds F to one end and exactly −F to the other: only summation round-off remains.
            assert!(
                f_sum.length() < 1e-13 * f_abs,
                "{p:?} {m:?}: ΣF = {f_sum} vs Σ|F| = {f_abs}"
            );
            if m != RotationMode::None {
                // Σ R×F + M vanishes because q_ij + q_ji = r_ij and K_ji = −K_ij; in the
                // averaged modes the Ω-reaction carries the moments that Ω takes from the
                // tangential forces (its torque about i is A_i W_i = M_i, with the same A).
                assert!(
                    torque.length() < 1e-12 * torque_abs,
                    "{p:?}: Σ(R×F + M) = {torque} vs {torque_abs}"
                );
            }
        }
    }
}

#[test]
fn momentum_and_angular_momentum_are_conserved() {
    for p in PACKINGS {
        for m in MODES {
            let mut sim = agitated(p, m, 6, FaceTopology::Open, 2.0);
            let p0 = linear_momentum(&sim.sys);
            let l0 = angular_momentum(&sim.sys);
            let scale_p: f64 = (0..sim.sys.n_real)
                .map(|i| sim.sys.vel.get(i).length() / sim.sys.inv_mass[i])
                .sum();
            let scale_l: f64 = (0..sim.sys.n_real)
                .map(|i| {
                    sim.sys.pos.get(i).length() * sim.sys.vel.get(i).length() / sim.sys.inv_mass[i]
                })
                .sum();
            for _ in 0..500 {
                sim.step().unwrap();
            }
            let dp = (linear_momentum(&sim.sys) - p0).length();
            assert!(
                dp < 1e-12 * scale_p,
                "{p:?} {m:?}: Δp = {dp:e} (scale {scale_p:e})"
            );
            let case = format!("{p:?} {m:?}");
            let test = "tests/invariants.rs::momentum_and_angular_momentum_are_conserved";
            record(&Claim {
                key: &format!("invariants.momentum.{}", slug(&case)),
                claim: &format!("free block, {case}, 500 steps: |Δp| over Σ m|v|"),
                measured: dp / scale_p,
                reference: 0.0,
                reference_from: "Newton's third law per bond (the second end takes the negated force)",
                unit: "",
                tolerance: 1e-12,
                note: "",
                test,
            });
            if m != RotationMode::None {
                // Exact for velocity Verlet: kicks add Σ(R×F + M)Δt = 0, drifts add Σ v×mv Δt = 0.
                let dl = (angular_momentum(&sim.sys) - l0).length();
                assert!(
                    dl < 1e-11 * scale_l,
                    "{p:?}: ΔL = {dl:e} (scale {scale_l:e})"
                );
                record(&Claim {
                    key: &format!("invariants.angular-momentum.{}", slug(&case)),
                    claim: &format!("free block, {case}, 500 steps: |ΔL| over Σ m|R||v|"),
                    measured: dl / scale_l,
                    reference: 0.0,
                    reference_from: "velocity Verlet with moments (r/2) × F on both ends: Σ(R × F + M) = 0 per kick",
                    unit: "",
                    tolerance: 1e-11,
                    note: "",
                    test,
                });
            }
        }
    }
}

#[test]
fn the_papers_averaged_law_does_not_conserve_angular_momentum() {
    // docs/theory.md §3c: the paper's law discards the moments of the tangential forces, so L
    // is only approximate. This guards against a test above that could not fail. (The
    // paper's cosserat law keeps the moments of mode b and conserves L.)
    for m in [RotationMode::Averaged] {
        let mut sys = system(Packing::Cubic, m, [6; 3], [[FaceTopology::Open; 2]; 3]);
        sys.set_conservative(false);
        for i in 0..sys.n_real {
            sys.vel.set(i, random_vec(i, 1) * 2.0);
            if m.has_own_dof() {
                sys.omega.set(i, random_vec(i, 2) * (2.0 / D));
            }
        }
        let mut sim = Simulation::new(sys, Constraints::default(), Vec::new(), dt_default());
        let l0 = angular_momentum(&sim.sys);
        for _ in 0..500 {
            sim.step().unwrap();
        }
        let dl = (angular_momentum(&sim.sys) - l0).length();
        assert!(dl > 1e-9 * l0.length().max(1e-30), "{m:?}: ΔL = {dl:e}");
    }
}

#[test]
fn energy_drift_of_an_undamped_free_block() {
    // docs/theory.md §7.2: no energy drift over 10^4 steps at Δt = 0.2 d/vp. Random velocities
    // excite every lattice mode, and velocity Verlet's energy at full steps oscillates about
    // the conserved shadow energy by B = (Δt²/8)(Σ|F|²/m + Σ|M|²/J) (2–3 % of E0 here), so
    // the test follows the shadow energy E − B. What E − B leaves of the modified energy
    // of Verlet is its next order, measured ≤ 2.2e-5 of E0 here (the free-block study of
    // 10⁵ steps with all packings is tests/energy_free.rs); the bound 2e-4 allows 9× that,
    // so a tenfold regression fails, and a drift of 1 % (the old bound) fails by 50×.
    // |E − E0| must stay within B to the same 2e-4.
    for p in PACKINGS {
        for m in MODES {
            let mut sim = agitated(p, m, 6, FaceTopology::Open, 1.0);
            let bound = |sim: &Simulation| {
                let s = &sim.sys;
                let own = s.rotation.mode.has_own_dof();
                (0..s.n_real)
                    .map(|i| {
                        s.force.get(i).length_squared() * s.inv_mass[i]
                            + if own {
                                s.moment.get(i).length_squared() * s.inv_inertia[i]
                            } else {
                                0.0
                            }
                    })
                    .sum::<f64>()
                    * sim.dt
                    * sim.dt
                    / 8.0
            };
            let e0 = energies(&sim.sys).total();
            let h0 = e0 - bound(&sim);
            let (mut shadow, mut excess) = (0.0f64, 0.0f64);
            for k in 0..10_000 {
                sim.step().unwrap();
                if k % 10 == 0 {
                    let (e, b) = (energies(&sim.sys).total(), bound(&sim));
                    shadow = shadow.max((e - b - h0).abs() / e0);
                    excess = excess.max(((e - e0).abs() - b) / e0);
                }
            }
            println!(
                "{p:?} {m:?}: E0 = {e0:.6e} J, max |H̃ − H̃0|/E0 = {shadow:.2e}, max (|E − E0| − B)/E0 = {excess:.2e}"
            );
            assert!(
                shadow < 2e-4,
                "{p:?} {m:?}: shadow energy moved by {shadow:.2e} of E0"
            );
            assert!(
                excess < 2e-4,
                "{p:?} {m:?}: |E − E0| exceeds B by {excess:.2e} of E0"
            );
            let case = format!("{p:?} {m:?}");
            record(&Claim {
                key: &format!("invariants.energy-drift.{}", slug(&case)),
                claim: &format!(
                    "free undamped block, {case}, 10⁴ steps at 0.2 d/vp: largest change of the shadow energy over E0"
                ),
                measured: shadow,
                reference: 0.0,
                reference_from: "velocity Verlet conserves the shadow energy of a linear system exactly",
                unit: "",
                tolerance: 2e-4,
                note: "|E − E0| stays within the Verlet bound B to the same tolerance",
                test: "tests/invariants.rs::energy_drift_of_an_undamped_free_block",
            });
        }
    }
}

#[test]
fn energy_is_exchanged_not_lost() {
    // An energy test that could fail: kinetic energy is converted into elastic energy.
    let mut sim = agitated(
        Packing::Cubic,
        RotationMode::Independent,
        6,
        FaceTopology::Open,
        1.0,
    );
    let e0 = energies(&sim.sys);
    assert_eq!(e0.elastic, 0.0);
    for _ in 0..200 {
        sim.step().unwrap();
    }
    let e = energies(&sim.sys);
    assert!(
        e.elastic > 0.2 * e0.total(),
        "elastic {:e} of {:e}",
        e.elastic,
        e0.total()
    );
}

fn reversed(sim: &Simulation) -> Simulation {
    let mut sys = sim.sys.clone();
    // Reverse each bond (i ↔ j) and the bond order; rebuild the adjacency.
    let nb = sys.n_bonds();
    let n = sys.n_real;
    let mut ends = Vec::with_capacity(nb);
    let mut image = Vec::with_capacity(nb);
    for b in (0..nb).rev() {
        let [i, j] = sys.ends()[b];
        assert!((j as usize) < n, "test lattices have no ghosts");
        ends.push([j, i]);
        image.push(26 - sys.image()[b]);
    }
    sys.set_bonds(ends, image).unwrap();
    sys.r0.reverse();
    sys.area.reverse();
    sys.tau.reverse();
    sys.phi.reverse();
    sys.tau_couple.reverse();
    Simulation::new(sys, Constraints::default(), Vec::new(), sim.dt)
}

#[test]
fn swapping_bond_ends_and_order_changes_nothing() {
    // LAMMPS PR #4945: results must not depend on bond orientation or ordering.
    for p in PACKINGS {
        for m in MODES {
            let mut a = agitated(p, m, 6, FaceTopology::Periodic, 2.0);
            let mut b = reversed(&a);
            for _ in 0..300 {
                a.step().unwrap();
                b.step().unwrap();
            }
            let scale = a.sys.vel.iter().map(|v| v.length()).fold(0.0, f64::max);
            let mut worst: f64 = 0.0;
            for i in 0..a.sys.n_real {
                worst = worst.max((a.sys.vel.get(i) - b.sys.vel.get(i)).length());
                worst = worst.max((a.sys.omega.get(i) - b.sys.omega.get(i)).length() * D);
            }
            assert!(
                worst < 1e-10 * scale,
                "{p:?} {m:?}: max difference {worst:e} of {scale:e}"
            );
        }
    }
}

#[test]
fn one_and_two_threads_give_bit_identical_results() {
    let run = |threads: usize, p: Packing, m: RotationMode| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = agitated(p, m, 18, FaceTopology::Periodic, 2.0);
            for _ in 0..100 {
                sim.step().unwrap();
            }
            let e = energies(&sim.sys);
            (
                sim.sys.pos.to_vecs(),
                sim.sys.vel.to_vecs(),
                sim.sys.omega.to_vecs(),
                sim.sys.tau.to_vecs(),
                e.total(),
            )
        })
    };
    for p in PACKINGS {
        for m in MODES {
            let a = run(1, p, m);
            let b = run(2, p, m);
            let bits = |v: &[DVec3]| {
                v.iter()
                    .flat_map(|x| x.to_array().map(f64::to_bits))
                    .collect::<Vec<_>>()
            };
            assert!(bits(&a.0) == bits(&b.0), "{p:?} {m:?}: positions differ");
            assert!(bits(&a.1) == bits(&b.1), "{p:?} {m:?}: velocities differ");
            assert!(
                bits(&a.2) == bits(&b.2),
                "{p:?} {m:?}: angular velocities differ"
            );
            assert!(
                bits(&a.3) == bits(&b.3),
                "{p:?} {m:?}: bond shear stresses differ"
            );
            assert_eq!(a.4.to_bits(), b.4.to_bits(), "{p:?} {m:?}: energies differ");
        }
    }
}

#[test]
fn work_of_a_prescribed_angular_velocity_balances_the_energy() {
    // The constraint's work is ΔKE_rot of the driven automata minus the work of the internal
    // moments on them (integrator.rs). E − W then only shows velocity Verlet's full-step
    // energy oscillation, ~(ω Δt)²/8 of the energy in a mode: ωΔt ≈ 0.5 for the rotational
    // modes (cutoff ω0 = √24 vs/d), so up to ~3 % of their share of E; without the
    // bookkeeping W would be 0 and the gap 100 %.
    for m in [RotationMode::Independent, RotationMode::Cosserat] {
        let mut sys = system(Packing::Cubic, m, [8, 4, 4], [[FaceTopology::Open; 2]; 3]);
        if m == RotationMode::Cosserat {
            // α_c = G: the potential case, where the balance is exact up to the integrator.
            sys.rotation.alpha_c = sys.material.shear_modulus;
        }
        let face: Vec<u32> = (0..sys.n_real as u32)
            .filter(|&i| sys.pos.get(i as usize).x < D)
            .collect();
        let constraints = Constraints {
            prescribed: vec![mdca::boundary::PrescribedMotion {
                automata: face,
                value: DVec3::new(100.0, 30.0, 0.0),
                function: mdca::loading::TimeFunction::Bell { duration: 2e-6 },
                start: 0.0,
                angular: true,
                components: [true; 3],
            }],
            ..Constraints::default()
        };
        let mut sim = Simulation::new(sys, constraints, Vec::new(), dt_default());
        let mut worst: f64 = 0.0;
        for _ in 0..400 {
            sim.step().unwrap();
            let gap = energies(&sim.sys).total() - sim.external_work;
            worst = worst.max(gap.abs());
        }
        let w = sim.external_work;
        println!("{m:?}: external work {w:e} J, max |E − W| {worst:e} J");
        assert!(w > 0.0);
        assert!(worst < 1e-2 * w, "{m:?}: |E − W| = {worst:e} of W = {w:e}");
    }
}
