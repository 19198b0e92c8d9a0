//! Damping for quasi-static tests (docs/theory.md §7.3): pair viscosity conserves momentum and
//! angular momentum exactly and leaves rigid motion undamped; every damping drains the
//! energy of an agitated free block; without damping nothing changes (tests/golden_undamped.rs).

#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use glam::DVec3;
use mdca::damping::{Damping, PairViscosity};
use mdca::integrator::{Simulation, stability_estimate};
use mdca::interaction::StepKernels;
use mdca::lattice::{FaceTopology, Packing};
use mdca::observables::{angular_momentum, energies, linear_momentum};
use mdca::rotation::RotationMode;

const MODES: [RotationMode; 3] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
];

fn pair(sim: &Simulation, xi: f64) -> Damping {
    Damping::Pair(PairViscosity::new(&sim.sys, xi, xi, xi))
}

/// An agitated free block with the given damping (set before the first force evaluation).
fn damped(packing: Packing, mode: RotationMode, n: usize, speed: f64, kind: &str) -> Simulation {
    let sim = agitated(packing, mode, n, FaceTopology::Open, speed);
    let damping = match kind {
        "none" => Damping::None,
        "pair" => pair(&sim, 0.1),
        "local" => Damping::Local { alpha: 0.7 },
        "global" => Damping::Global { c: 2e-3 / sim.dt },
        _ => unreachable!(),
    };
    let mut sys = sim.sys;
    sys.damping = damping;
    // The scenario check (scenario::build) rejects a step above the damped stability limit;
    // the Gershgorin bound is strict for rotational viscosity with sphere inertia (FCC).
    let est = stability_estimate(&sys);
    let limit = sys.damped_dt_limit(est.omega_translation.max(est.omega_rotation));
    Simulation::new(sys, sim.constraints, sim.loads, sim.dt.min(0.9 * limit))
}

#[test]
fn pair_viscosity_conserves_momentum_and_angular_momentum() {
    for p in [Packing::Cubic, Packing::Fcc] {
        for m in MODES {
            let mut sim = damped(p, m, 6, 2.0, "pair");
            let p0 = linear_momentum(&sim.sys);
            let l0 = angular_momentum(&sim.sys);
            let e0 = energies(&sim.sys).total();
            let n = sim.sys.n_real;
            let scale_p: f64 = (0..n)
                .map(|i| sim.sys.vel.get(i).length() / sim.sys.inv_mass[i])
                .sum();
            let scale_l: f64 = (0..n)
                .map(|i| {
                    sim.sys.pos.get(i).length() * sim.sys.vel.get(i).length() / sim.sys.inv_mass[i]
                })
                .sum();
            for _ in 0..500 {
                sim.step().unwrap();
            }
            let e = energies(&sim.sys).total();
            assert!(e < 0.9 * e0, "{p:?} {m:?}: not damped ({e0:e} → {e:e} J)");
            let dp = (linear_momentum(&sim.sys) - p0).length();
            assert!(
                dp < 1e-12 * scale_p,
                "{p:?} {m:?}: Δp = {dp:e} of {scale_p:e}"
            );
            if m == RotationMode::Independent {
                let dl = (angular_momentum(&sim.sys) - l0).length();
                assert!(dl < 1e-11 * scale_l, "{p:?}: ΔL = {dl:e} of {scale_l:e}");
            }
            // The total viscous (and elastic) force and torque vanish to round-off.
            let s = &sim.sys;
            let (mut f, mut fa, mut t, mut ta) = (DVec3::ZERO, 0.0, DVec3::ZERO, 0.0);
            for i in 0..n {
                f += s.force.get(i);
                fa += s.force.get(i).length();
                t += s.pos.get(i).cross(s.force.get(i)) + s.moment.get(i);
                ta += s.pos.get(i).cross(s.force.get(i)).length() + s.moment.get(i).length();
            }
            assert!(f.length() < 1e-13 * fa, "{p:?} {m:?}: ΣF = {f}");
            if m == RotationMode::Independent {
                assert!(t.length() < 1e-12 * ta, "{p:?}: Σ torque = {t}");
            }
        }
    }
}

/// Viscous part of the forces and moments for the current velocities.
fn viscous_forces(sim: &Simulation, damping: &Damping) -> (Vec<DVec3>, Vec<DVec3>) {
    let mut with = sim.sys.clone();
    with.damping = damping.clone();
    let mut without = sim.sys.clone();
    without.damping = Damping::None;
    for s in [&mut with, &mut without] {
        mdca::boundary::refresh_ghost_kinematics(s);
        StepKernels::strain_and_average(s);
        mdca::boundary::refresh_ghost_strain(s);
        StepKernels::gather_forces(s);
    }
    let n = sim.sys.n_real;
    (
        (0..n)
            .map(|i| with.force.get(i) - without.force.get(i))
            .collect(),
        (0..n)
            .map(|i| with.moment.get(i) - without.moment.get(i))
            .collect(),
    )
}

fn max_len(v: &[DVec3]) -> f64 {
    v.iter().map(|x| x.length()).fold(0.0, f64::max)
}

#[test]
fn pair_viscosity_leaves_rigid_motion_undamped() {
    for p in [Packing::Cubic, Packing::Fcc] {
        for m in MODES {
            let mut sim = agitated(p, m, 6, FaceTopology::Open, 1.0);
            let damping = pair(&sim, 0.3);
            // Reference: the viscous forces of random velocities of the same size.
            let (f_rand, _) = viscous_forces(&sim, &damping);
            let scale = max_len(&f_rand);
            assert!(scale > 0.0);
            let n = sim.sys.n_real;
            let w = DVec3::new(30.0, -50.0, 70.0);
            let v0 = DVec3::new(0.3, -0.2, 0.5);
            for rotate in [false, true] {
                for i in 0..n {
                    let x = sim.sys.pos.get(i);
                    sim.sys
                        .vel
                        .set(i, v0 + if rotate { w.cross(x) } else { DVec3::ZERO });
                    sim.sys.omega.set(i, if rotate { w } else { DVec3::ZERO });
                }
                if rotate && m == RotationMode::None {
                    // Without rotation a rigid rotation slips at every contact (the mode's
                    // known defect): it is damped like the spurious stress it causes.
                    continue;
                }
                let (f, k) = viscous_forces(&sim, &damping);
                let (fr, kr) = (max_len(&f), max_len(&k));
                assert!(
                    fr < 1e-12 * scale && kr < 1e-12 * scale * D,
                    "{p:?} {m:?} rotate={rotate}: viscous force {fr:e}, moment {kr:e} (random motion {scale:e})"
                );
            }
        }
    }
}

#[test]
fn a_spinning_free_block_keeps_spinning() {
    // Independent rotation, no symmetry: a rigid spin about an arbitrary axis through the
    // centre. The rotation is not damped; only the elastic response to the centrifugal load
    // (tiny here) is.
    let mut sim = agitated(
        Packing::Cubic,
        RotationMode::Independent,
        6,
        FaceTopology::Open,
        0.0,
    );
    let n = sim.sys.n_real;
    let centre = sim.sys.pos.head(n).iter().sum::<DVec3>() / n as f64;
    let w = DVec3::new(3.0, -5.0, 7.0);
    for i in 0..n {
        sim.sys.vel.set(
            i,
            w.cross(sim.sys.pos.get(i) - centre) + DVec3::new(0.1, 0.0, 0.0),
        );
        sim.sys.omega.set(i, w);
    }
    let mut sys = sim.sys.clone();
    sys.damping = Damping::Pair(PairViscosity::new(&sys, 0.3, 0.3, 0.3));
    let mut sim = Simulation::new(sys, Default::default(), Vec::new(), sim.dt);
    let e0 = energies(&sim.sys).total();
    for _ in 0..2000 {
        sim.step().unwrap();
    }
    let e = energies(&sim.sys).total();
    assert!(
        (e - e0).abs() < 1e-6 * e0,
        "a rigid spin lost {:e} of its energy",
        (e0 - e) / e0
    );
}

/// Mean total energy over consecutive windows of `window` steps.
fn window_means(sim: &mut Simulation, windows: usize, window: usize) -> Vec<f64> {
    (0..windows)
        .map(|_| {
            (0..window)
                .map(|_| {
                    sim.step().unwrap();
                    energies(&sim.sys).total()
                })
                .sum::<f64>()
                / window as f64
        })
        .collect()
}

#[test]
fn every_damping_drains_an_agitated_free_block_monotonically() {
    for p in [Packing::Cubic, Packing::Fcc] {
        for m in [RotationMode::None, RotationMode::Independent] {
            let e_start = energies(&damped(p, m, 6, 1.0, "none").sys).total();
            let undamped = window_means(&mut damped(p, m, 6, 1.0, "none"), 10, 100);
            // The guard: without damping the windowed energy stays put.
            let spread = undamped
                .iter()
                .fold(0.0_f64, |a, e| a.max((e - undamped[0]).abs()));
            assert!(
                spread < 0.02 * undamped[0],
                "{p:?} {m:?}: undamped spread {spread:e}"
            );
            for kind in ["pair", "local", "global"] {
                let mut sim = damped(p, m, 6, 1.0, kind);
                let means = window_means(&mut sim, 10, 100);
                println!(
                    "{p:?} {m:?} {kind}: E0 {e_start:.4e} J, window means {:?}",
                    means
                        .iter()
                        .map(|e| format!("{:.3e}", e))
                        .collect::<Vec<_>>()
                );
                for k in 1..means.len() {
                    // Falling until the energy reaches its floor (the rigid motion a damping
                    // cannot reach, or round-off): allow 1e-9 of the initial energy.
                    assert!(
                        means[k] < means[k - 1] + 1e-9 * e_start,
                        "{p:?} {m:?} {kind}: window {k} mean {:e} ≥ window {} mean {:e}",
                        means[k],
                        k - 1,
                        means[k - 1]
                    );
                }
                // Measured: pair 0.3–0.9 % left (the rigid-body part of the random start,
                // which it keeps), local < 1e-10, global 14–15 % (c Δt = 2e-3).
                let floor = match kind {
                    "pair" => 0.02,
                    "local" => 1e-6,
                    _ => 0.2,
                };
                assert!(
                    means[9] < floor * e_start,
                    "{p:?} {m:?} {kind}: {:.3} of the energy left after 1000 steps",
                    means[9] / e_start
                );
            }
        }
    }
}

#[test]
fn local_and_global_damping_leave_the_force_array_alone() {
    // Reaction forces of constrained layers are m a − F: the kicks damp, System::force does not.
    for kind in ["local", "global"] {
        let mut a = damped(Packing::Cubic, RotationMode::Independent, 5, 1.0, kind);
        let b = damped(Packing::Cubic, RotationMode::Independent, 5, 1.0, "none");
        assert!(a.sys.force == b.sys.force, "{kind}: initial forces differ");
        a.step().unwrap();
        let mut c = a.sys.clone();
        c.damping = Damping::None;
        StepKernels::gather_forces(&mut c);
        assert!(
            a.sys.force == c.force,
            "{kind}: the force array holds damping"
        );
    }
}

#[test]
fn damped_runs_do_not_depend_on_the_thread_count() {
    let run = |threads: usize, m: RotationMode, kind: &str| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = damped(Packing::Cubic, m, 18, 2.0, kind);
            for _ in 0..60 {
                sim.step().unwrap();
            }
            let bits = |v: &[DVec3]| {
                v.iter()
                    .flat_map(|x| x.to_array().map(f64::to_bits))
                    .collect::<Vec<_>>()
            };
            (
                bits(&sim.sys.pos.to_vecs()),
                bits(&sim.sys.vel.to_vecs()),
                bits(&sim.sys.omega.to_vecs()),
            )
        })
    };
    for m in MODES {
        for kind in ["pair", "local", "global"] {
            assert!(
                run(1, m, kind) == run(2, m, kind),
                "{m:?} {kind}: 1 and 2 threads differ"
            );
        }
    }
}
