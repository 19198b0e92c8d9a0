//! 2D dynamics: in-plane motion, the invariants of the 3D tests, thread independence, the
//! stability estimate and the fast kernels (tests/twod_common/mod.rs).

#![allow(clippy::needless_range_loop)]

mod common;
mod twod_common;

use common::{D, noise, steel};
use glam::DVec3;
use mdca::boundary::Constraints;
use mdca::integrator::{Simulation, stability_estimate};
use mdca::interaction::StepKernels;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::material::Plane;
use mdca::observables::{angular_momentum, energies, linear_momentum};
use mdca::rotation::{Inertia, RotationMode};
use mdca::system::System;
use twod_common::*;

// ---------------------------------------------------------------------------------------
// Dynamics: in-plane motion and invariants.

/// A 2D block with random in-plane velocities (m/s) and, with an own DOF, random ω_z.
fn agitated(
    p: Packing,
    mode: RotationMode,
    rows: usize,
    faces: FaceTopology,
    v: f64,
) -> Simulation {
    let mut sys = system(p, mode, layers(p, rows), faces);
    for i in 0..sys.n_real {
        sys.vel
            .set(i, DVec3::new(noise(i, 1), noise(i, 2), 0.0) * v);
        if mode.has_own_dof() {
            sys.omega.set(i, DVec3::new(0.0, 0.0, noise(i, 3) * v / D));
        }
    }
    Simulation::new(sys, Constraints::default(), Vec::new(), dt())
}

#[test]
fn motion_stays_in_the_plane() {
    // Forces in the plane and moments along z exactly (the z components are products with
    // exact zeros), for every mode and both plane models.
    for p in PACKINGS {
        for mode in MODES {
            for plane in [Plane::Strain, Plane::Stress] {
                let mut sim = agitated(p, mode, 8, FaceTopology::Open, 2.0);
                sim.sys.plane = Some(plane);
                for _ in 0..200 {
                    sim.step().unwrap();
                }
                let s = &sim.sys;
                assert!(s.force.iter().any(|f| f.length() > 0.0));
                for i in 0..s.n_real {
                    assert_eq!(s.force.get(i).z, 0.0, "{p:?} {mode:?}");
                    assert_eq!(s.pos.get(i).z, 0.0);
                    assert_eq!(s.vel.get(i).z, 0.0);
                    assert_eq!(s.moment.get(i).x, 0.0);
                    assert_eq!(s.moment.get(i).y, 0.0);
                    assert_eq!(s.omega.get(i).x, 0.0);
                    assert_eq!(s.omega.get(i).y, 0.0);
                }
                for b in 0..s.n_bonds() {
                    assert_eq!(s.tau.get(b).z, 0.0);
                }
                if mode == RotationMode::Independent {
                    assert!(s.moment.iter().any(|m| m.z != 0.0));
                }
            }
        }
    }
}

#[test]
fn momentum_and_angular_momentum_are_conserved() {
    for p in PACKINGS {
        for mode in MODES {
            let mut sim = agitated(p, mode, 10, FaceTopology::Open, 2.0);
            let p0 = linear_momentum(&sim.sys);
            let l0 = angular_momentum(&sim.sys);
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
            let dp = (linear_momentum(&sim.sys) - p0).length();
            let dl = (angular_momentum(&sim.sys) - l0).length();
            println!(
                "{p:?} {mode:?}: |Δp|/Σ|p| = {:.2e}, |ΔL|/Σ|L| = {:.2e}",
                dp / scale_p,
                dl / scale_l
            );
            assert!(dp < 1e-12 * scale_p, "{p:?} {mode:?}: Δp = {dp:e}");
            if mode != RotationMode::None {
                // Averaged: the Ω-reaction carries the moments of the tangential forces.
                assert!(dl < 1e-11 * scale_l, "{p:?} {mode:?}: ΔL = {dl:e}");
            }
        }
        // The paper's law of the averaged mode discards those moments (docs/theory.md §3c): L
        // is not exactly conserved, which guards the test above against being vacuous.
        let mut sim = agitated(p, RotationMode::Averaged, 10, FaceTopology::Open, 2.0);
        sim.sys.set_conservative(false);
        let mut sim = Simulation::new(sim.sys, sim.constraints, sim.loads, sim.dt);
        let l0 = angular_momentum(&sim.sys);
        for _ in 0..500 {
            sim.step().unwrap();
        }
        let dl = (angular_momentum(&sim.sys) - l0).length();
        assert!(
            dl > 1e-9 * l0.length().max(1e-30),
            "{p:?} paper's law: ΔL = {dl:e}"
        );
    }
}

#[test]
fn energy_drift_of_an_undamped_2d_block() {
    // docs/theory.md §7.2: drift < 1 % over 10⁴ steps at Δt = 0.2 d/vp, measured as the change
    // of the mean over the first and the last 1000 steps (the full-step energy of velocity
    // Verlet oscillates about the shadow energy). Free faces in every mode (10⁵ steps in
    // tests/energy_free.rs).
    for p in PACKINGS {
        for mode in MODES {
            for plane in [Plane::Strain, Plane::Stress] {
                if plane == Plane::Stress && mode != RotationMode::Independent {
                    continue;
                }
                let mut sim = agitated(p, mode, 10, FaceTopology::Open, 1.0);
                sim.sys.plane = Some(plane);
                let e0 = energies(&sim.sys).total();
                let mut samples = Vec::new();
                for k in 0..10_000 {
                    sim.step().unwrap();
                    if k % 10 == 0 {
                        samples.push(energies(&sim.sys).total());
                    }
                }
                let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
                let (first, last) = (mean(&samples[..100]), mean(&samples[samples.len() - 100..]));
                let drift = (last - first) / first;
                let max_dev = samples
                    .iter()
                    .map(|e| ((e - e0) / e0).abs())
                    .fold(0.0, f64::max);
                println!(
                    "{p:?} {mode:?} {plane:?}: E0 = {e0:.6e} J/m, drift {drift:.3e}, max deviation {max_dev:.3e}"
                );
                assert!(drift.abs() < 0.01, "{p:?} {mode:?}: drift {drift}");
                assert!(max_dev < 0.05, "{p:?} {mode:?}: max deviation {max_dev}");
            }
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
            let mut sim = agitated(p, m, 80, FaceTopology::Periodic, 2.0);
            assert!(sim.sys.n_real >= 6000);
            for _ in 0..100 {
                sim.step().unwrap();
            }
            let e = energies(&sim.sys).total();
            (
                sim.sys.pos.to_vecs(),
                sim.sys.vel.to_vecs(),
                sim.sys.omega.to_vecs(),
                sim.sys.tau.to_vecs(),
                e,
            )
        })
    };
    let bits = |v: &[DVec3]| {
        v.iter()
            .flat_map(|x| x.to_array().map(f64::to_bits))
            .collect::<Vec<_>>()
    };
    for p in PACKINGS {
        for m in MODES {
            let a = run(1, p, m);
            let b = run(2, p, m);
            assert!(bits(&a.0) == bits(&b.0), "{p:?} {m:?}: positions differ");
            assert!(bits(&a.1) == bits(&b.1), "{p:?} {m:?}: velocities differ");
            assert!(bits(&a.2) == bits(&b.2), "{p:?} {m:?}: ω differ");
            assert!(bits(&a.3) == bits(&b.3), "{p:?} {m:?}: τ differ");
            assert_eq!(a.4.to_bits(), b.4.to_bits(), "{p:?} {m:?}: energies differ");
        }
    }
}

#[test]
fn stability_estimate_counts_2d_neighbours() {
    // The Gershgorin row sums use the bonds of each automaton: 4 (square) or 6 (hexagonal)
    // in-plane neighbours, the 2D cell mass, the disc inertia, and λ* in plane stress.
    let m = steel();
    let (g, lam) = (m.shear_modulus, m.lambda());
    for p in PACKINGS {
        let mut sys = system(
            p,
            RotationMode::Independent,
            layers(p, 8),
            FaceTopology::Periodic,
        );
        let (s, v) = (p.contact_area(D), p.cell_volume(D));
        let mass = m.density * v;
        let z = p.coordination() as f64;
        let est = stability_estimate(&sys);
        let wt = (2.0 * z * s * (lam + 2.0 * g) / D / mass).sqrt();
        let kt = 2.0 * g * s / D;
        let wr = (2.0 * z * (0.25 * D * D * kt + s * D * g) / (mass * D * D / 8.0)).sqrt();
        assert!((est.omega_translation / wt - 1.0).abs() < 1e-12, "{p:?}");
        assert!((est.omega_rotation / wr - 1.0).abs() < 1e-12, "{p:?}");
        println!(
            "{p:?}: Gershgorin limit {:.4} d/vp (translation {:.4}, rotation {:.4})",
            2.0 / wt.max(wr) * m.vp() / D,
            2.0 / wt * m.vp() / D,
            2.0 / wr * m.vp() / D
        );
        sys.plane = Some(Plane::Stress);
        let ls = 2.0 * g * lam / (lam + 2.0 * g);
        let est = stability_estimate(&sys);
        let wt = (2.0 * z * s * (ls + 2.0 * g) / D / mass).sqrt();
        assert!(
            (est.omega_translation / wt - 1.0).abs() < 1e-12,
            "{p:?} stress"
        );
    }
}

#[test]
fn fast_kernels_match_the_reference_in_2d() {
    // The fast kernels against the plain reference of docs/theory.md
    // (src/interaction/reference.rs)
    // on 2D blocks with symmetry ghosts at x_min and y_min, in plane strain and plane stress.
    use mdca::interaction::reference;
    let max_len = |v: &[DVec3]| v.iter().map(|x| x.length()).fold(0.0, f64::max);
    let max_diff = |a: &[DVec3], b: &[DVec3]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (*x - *y).length())
            .fold(0.0, f64::max)
    };
    for p in PACKINGS {
        for mode in MODES {
            for plane in [Plane::Strain, Plane::Stress] {
                let lat = Lattice::build(&LatticeSpec {
                    packing: p,
                    size: D,
                    origin: DVec3::ZERO,
                    layers: layers(p, 6),
                    faces: [
                        [FaceTopology::Symmetry, FaceTopology::Open],
                        [FaceTopology::Symmetry, FaceTopology::Open],
                        [FaceTopology::Open; 2],
                    ],
                })
                .unwrap();
                assert!(!lat.ghosts.is_empty());
                let mut sys = System::from_lattice(&lat, steel(), rotation(mode));
                sys.plane = Some(plane);
                for i in 0..sys.n_real {
                    sys.vel
                        .set(i, DVec3::new(noise(i, 1), noise(i, 2), 0.0) * 5.0);
                    if mode.has_own_dof() {
                        sys.omega
                            .set(i, DVec3::new(0.0, 0.0, noise(i, 3) * 5.0 / D));
                    }
                }
                let cons = Constraints {
                    on_plane: lat.on_plane.clone(),
                    ..Default::default()
                };
                let mut sim = Simulation::new(sys, cons, Vec::new(), dt());
                for _ in 0..30 {
                    sim.step().unwrap();
                }
                let dt = sim.dt;
                let mut fast = sim.sys.clone();
                for i in 0..fast.n_real {
                    let v = fast.vel.get(i);
                    fast.pos.add(i, v * dt);
                }
                mdca::boundary::refresh_ghost_kinematics(&mut fast);
                StepKernels::strain_and_average(&mut fast);
                mdca::boundary::refresh_ghost_strain(&mut fast);
                let mut slow = fast.clone();
                StepKernels::update_bonds(&mut fast, dt);
                reference::update_bonds(&mut slow, dt);
                let scale = max_len(&slow.tau.to_vecs());
                let d_tau = max_diff(&fast.tau.to_vecs(), &slow.tau.to_vecs());
                assert!(
                    scale > 0.0 && d_tau < 1e-10 * scale,
                    "{p:?} {mode:?}: τ differs by {d_tau:e} of {scale:e}"
                );
                StepKernels::gather_forces(&mut fast);
                let (f_ref, m_ref) = reference::forces(&fast);
                let n = fast.n_real;
                let df = max_diff(&fast.force.head(n), &f_ref);
                assert!(
                    df < 1e-10 * max_len(&f_ref),
                    "{p:?} {mode:?} {plane:?}: forces"
                );
                if mode.has_own_dof() {
                    let dm = max_diff(&fast.moment.head(n), &m_ref);
                    assert!(dm < 1e-10 * max_len(&m_ref), "{p:?} {plane:?}: moments");
                }
            }
        }
    }
}

#[test]
fn square_packing_equals_a_z_invariant_cubic_slab() {
    // A 3D simple-cubic slab, periodic in z, moving identically in every z layer is a plane-
    // strain square packing: the z bonds are unstrained and unsheared, εv = εxx + εyy, and per
    // unit thickness S = d²/d, V = d³/d, m = ρd³/d. So the 2D model (its own lattice, cell
    // data, free faces, symmetry ghosts, point load, modes) must reproduce the validated 3D
    // engine to round-off. Lamb-like set-up: mirror at x_min, a sine-dome line load at the
    // corner, 300 steps.
    use mdca::loading::{ForceLoad, TimeFunction};
    use std::collections::HashMap;
    let m = steel();
    let (nx, ny) = (14, 10);
    for mode in MODES {
        let build = |p: Packing, l: [usize; 3], z: FaceTopology| {
            Lattice::build(&LatticeSpec {
                packing: p,
                size: D,
                origin: DVec3::ZERO,
                layers: l,
                faces: [
                    [FaceTopology::Symmetry, FaceTopology::Open],
                    [FaceTopology::Open; 2],
                    [z; 2],
                ],
            })
            .unwrap()
        };
        let lat2 = build(Packing::Square, [nx, ny, 1], FaceTopology::Open);
        let lat3 = build(Packing::Cubic, [nx, ny, 3], FaceTopology::Periodic);
        let mut rot3 = rotation(mode);
        rot3.inertia = Inertia::Value(m.density * D * D * D * D * D / 8.0);
        let sys2 = System::from_lattice(&lat2, m, rotation(mode));
        let sys3 = System::from_lattice(&lat3, m, rot3);
        let f2 = 4e6; // N/m
        let pulse = TimeFunction::SineDome { duration: 5e-6 };
        let load2 = ForceLoad {
            automata: vec![0],
            force: DVec3::Y * f2,
            function: pulse,
            start: 0.0,
        };
        let column: Vec<u32> = (0..lat3.n_real as u32)
            .filter(|&i| lat3.grid[i as usize][0] == 0 && lat3.grid[i as usize][1] == 0)
            .collect();
        assert_eq!(column.len(), 3);
        let load3 = ForceLoad {
            automata: column,
            force: DVec3::Y * (f2 * D),
            function: pulse,
            start: 0.0,
        };
        let mut a = Simulation::new(sys2, Constraints::default(), vec![load2], dt());
        let mut b = Simulation::new(sys3, Constraints::default(), vec![load3], dt());
        for _ in 0..300 {
            a.step().unwrap();
            b.step().unwrap();
        }
        let index2: HashMap<[u32; 2], usize> = lat2
            .grid
            .iter()
            .enumerate()
            .map(|(i, g)| ([g[0], g[1]], i))
            .collect();
        let vmax = a.sys.vel.iter().map(|v| v.length()).fold(0.0, f64::max);
        let wmax = a.sys.omega.iter().map(|v| v.length()).fold(0.0, f64::max);
        let (mut dv, mut dw): (f64, f64) = (0.0, 0.0);
        for (i3, g) in lat3.grid.iter().enumerate() {
            let i2 = index2[&[g[0], g[1]]];
            dv = dv.max((a.sys.vel.get(i2) - b.sys.vel.get(i3)).length());
            dw = dw.max((a.sys.omega.get(i2) - b.sys.omega.get(i3)).length());
            let dx = a.sys.pos.get(i2) - b.sys.pos.get(i3);
            assert!(dx.x.abs() + dx.y.abs() < 1e-12 * D, "{mode:?}: positions");
        }
        let (e2, e3) = (
            energies(&a.sys).total(),
            energies(&b.sys).total() / (3.0 * D),
        );
        println!(
            "{mode:?}: max |v| = {vmax:.3e} m/s, max |Δv| = {dv:.1e}, max |ω| = {wmax:.3e}, max |Δω| = {dw:.1e}, energy per unit thickness 2D {e2:.6e} / 3D {e3:.6e} J/m"
        );
        assert!(vmax > 0.1, "the load moved nothing");
        assert!(dv < 1e-9 * vmax, "{mode:?}: velocities differ by {dv:e}");
        if mode != RotationMode::None {
            assert!(
                wmax > 0.0 && dw < 1e-9 * wmax,
                "{mode:?}: ω differ by {dw:e}"
            );
        }
        assert!(
            (e2 / e3 - 1.0).abs() < 1e-9,
            "{mode:?}: energies {e2} vs {e3}"
        );
    }
}
