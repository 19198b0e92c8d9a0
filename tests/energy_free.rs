//! Energy of undamped free blocks in every rotation mode and packing (issue: conservative
//! rotation modes on free surfaces).
//!
//! Velocity Verlet conserves, for a linear system, the shadow energy
//! H̃ = E − (Δt²/8) Σ (|F_i|²/m_i + |M_i|²/J_i) exactly (1D check: ½v² + ½ω²x²(1 − ω²Δt²/4)),
//! where E is the energy at full steps and F, M the forces and moments of the step. So E
//! itself only fluctuates within B = (Δt²/8) Σ |F|²/m + |M|²/J about a constant, and a
//! conservative discrete law shows no growth of H̃ beyond the geometric (hypoelastic)
//! nonlinearity, which is of the order of the strain (1e-4 here) times the energy.
//!
//! Free faces on every side, random velocities (and own angular velocities), 10⁵ steps at
//! Δt = 0.2 d/vp. The paper's force law of the averaged modes is the negative control: it
//! grows exponentially from the free surfaces (docs/physics-notes.md).

mod common;

use common::{D, noise, random_vec, steel};
use glam::DVec3;
use mdca::boundary::Constraints;
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::observables::energies;
use mdca::rotation::{Rotation, RotationMode};
use mdca::surface::SurfaceTreatment;
use mdca::system::System;

const MODES: [RotationMode; 4] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
    RotationMode::Cosserat,
];

fn rotation(mode: RotationMode, packing: Packing, conservative: bool) -> Rotation {
    Rotation {
        conservative,
        ..common::rotation(mode, packing)
    }
}

/// A free block of about `n` automata per edge with random velocities of `speed` m/s.
fn free_block(packing: Packing, mode: RotationMode, n: usize, conservative: bool) -> Simulation {
    free_block_with(packing, mode, n, conservative, SurfaceTreatment::Paper)
}

fn free_block_with(
    packing: Packing,
    mode: RotationMode,
    n: usize,
    conservative: bool,
    surface: SurfaceTreatment,
) -> Simulation {
    let two_d = packing.is_2d();
    let layers = match packing {
        Packing::Hexagonal => [2 * n, 2 * ((n as f64 / 3f64.sqrt()).round() as usize), 1],
        Packing::Square => [n, n, 1],
        _ => [n; 3],
    };
    let lat = Lattice::build(&LatticeSpec {
        packing,
        size: D,
        origin: DVec3::ZERO,
        layers,
        faces: [[FaceTopology::Open; 2]; 3],
    })
    .unwrap();
    let mut sys = System::from_lattice(&lat, steel(), rotation(mode, packing, conservative));
    if surface == SurfaceTreatment::Completed {
        mdca::surface::complete(&mut sys);
    }
    let speed = 1.0;
    for i in 0..sys.n_real {
        let mut v = random_vec(i, 1) * speed;
        let mut w = random_vec(i, 2) * (speed / D);
        if two_d {
            v.z = 0.0;
            w = DVec3::new(0.0, 0.0, noise(i, 7) * speed / D);
        }
        sys.vel.set(i, v);
        if mode.has_own_dof() {
            sys.omega.set(i, w);
        }
    }
    let dt = 0.2 * D / steel().vp();
    Simulation::new(sys, Constraints::default(), Vec::new(), dt)
}

/// (Δt²/8) Σ |F|²/m + |M|²/J over the real automata.
fn verlet_bound(sim: &Simulation) -> f64 {
    let s = &sim.sys;
    let own = s.rotation.mode.has_own_dof();
    let mut b = 0.0;
    for i in 0..s.n_real {
        b += s.force.get(i).length_squared() * s.inv_mass[i];
        if own {
            b += s.moment.get(i).length_squared() * s.inv_inertia[i];
        }
    }
    b * sim.dt * sim.dt / 8.0
}

struct Record {
    e0: f64,
    /// Largest |E − E0| / E0.
    max_dev: f64,
    /// Largest B / E0.
    max_bound: f64,
    /// Largest |H̃ − H̃0| / E0.
    shadow_dev: f64,
    /// Change of the mean energy from the first to the last tenth, / E0.
    drift: f64,
}

fn record(mut sim: Simulation, steps: usize) -> Record {
    let e0 = energies(&sim.sys).total();
    let h0 = e0 - verlet_bound(&sim);
    let (mut max_dev, mut max_bound, mut shadow_dev) = (0.0f64, 0.0f64, 0.0f64);
    let tenth = steps / 10;
    let (mut first, mut last) = (0.0, 0.0);
    for k in 0..steps {
        sim.step().unwrap();
        if k % 10 != 0 {
            continue;
        }
        let e = energies(&sim.sys).total();
        let b = verlet_bound(&sim);
        max_dev = max_dev.max((e - e0).abs() / e0);
        max_bound = max_bound.max(b / e0);
        shadow_dev = shadow_dev.max((e - b - h0).abs() / e0);
        if k < tenth {
            first += e;
        } else if k >= steps - tenth {
            last += e;
        }
    }
    let samples = (tenth / 10) as f64;
    Record {
        e0,
        max_dev,
        max_bound,
        shadow_dev,
        drift: (last - first) / samples / e0,
    }
}

#[test]
fn every_mode_conserves_energy_on_free_blocks() {
    let steps: usize = std::env::var("MDCA_ENERGY_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    for (packing, n) in [
        (Packing::Cubic, 5),
        (Packing::Fcc, 5),
        (Packing::Square, 10),
        (Packing::Hexagonal, 10),
    ] {
        for mode in MODES {
            let sim = free_block(packing, mode, n, true);
            let automata = sim.sys.n_real;
            let r = record(sim, steps);
            println!(
                "{packing:?} {mode:?} ({automata} automata, {steps} steps): E0 = {:.4e} J, max |E−E0|/E0 {:.2e}, max B/E0 {:.2e}, max |H̃−H̃0|/E0 {:.2e}, drift {:+.2e}",
                r.e0, r.max_dev, r.max_bound, r.shadow_dev, r.drift
            );
            // No growth: the shadow energy holds to the nonlinearity (SHADOW_TOL; the paper's
            // law leaves 5e-2 after 10⁴ steps, below).
            assert!(
                r.shadow_dev < SHADOW_TOL,
                "{packing:?} {mode:?}: the shadow energy moved by {:.2e} of E0",
                r.shadow_dev
            );
            // The full-step energy fluctuates within the Verlet bound.
            assert!(
                r.max_dev <= r.max_bound + SHADOW_TOL,
                "{packing:?} {mode:?}: |E − E0| reached {:.2e} of E0, the bound B only {:.2e}",
                r.max_dev,
                r.max_bound
            );
            // The bound is not vacuous: random velocities excite the grid-scale modes.
            assert!(r.max_bound > 1e-3 && r.max_bound < 0.1);
            let case = format!("{packing:?} {mode:?}");
            common::record(&common::Claim {
                key: &format!("energy-free.{}", common::slug(&case)),
                claim: &format!(
                    "free undamped block, {case} ({automata} automata, {steps} steps): largest change of the shadow energy over E0"
                ),
                measured: r.shadow_dev,
                reference: 0.0,
                reference_from: "velocity Verlet conserves the shadow energy of a linear system exactly",
                unit: "",
                tolerance: SHADOW_TOL,
                note: &format!(
                    "|E − E0| ≤ {:.1e} E0 within the Verlet bound B ≤ {:.1e} E0{}",
                    r.max_dev,
                    r.max_bound,
                    if mode == RotationMode::Cosserat {
                        "; α_c = G/4, translation and micro-rotation coupled"
                    } else {
                        ""
                    }
                ),
                test: "tests/energy_free.rs::every_mode_conserves_energy_on_free_blocks",
            });
        }
    }
}

/// The nonlinearity budget of the shadow energy: strains are about v/vp ≈ 2e-4, and the
/// geometric and hypoelastic terms of the law are of that order relative to the energy
/// (docs/physics-notes.md, "R is not O(Δt²)"); 1e-3 allows five times that. Measured over
/// 10⁵ steps: 1.5e-5 … 1.7e-4, and 4.5e-4 for FCC averaged; the paper's averaged law leaves
/// 5e-2 (the negative control below).
const SHADOW_TOL: f64 = 1e-3;

#[test]
fn the_completed_surface_conserves_energy_on_free_blocks() {
    // Its forces are the gradient of Σ f E_bond + Σ V λ/2 εv² with the weighted εv
    // (mdca::surface): the same bounds as the paper's surface, over 2·10⁴ steps.
    let steps: usize = std::env::var("MDCA_ENERGY_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000);
    for (packing, n) in [
        (Packing::Cubic, 5),
        (Packing::Fcc, 5),
        (Packing::Square, 10),
        (Packing::Hexagonal, 10),
    ] {
        for mode in [RotationMode::Independent, RotationMode::Averaged] {
            let sim = free_block_with(packing, mode, n, true, SurfaceTreatment::Completed);
            assert!(!sim.sys.completion.is_empty());
            let r = record(sim, steps);
            println!(
                "completed {packing:?} {mode:?} ({steps} steps): max |E−E0|/E0 {:.2e}, max B/E0 {:.2e}, max |H̃−H̃0|/E0 {:.2e}, drift {:+.2e}",
                r.max_dev, r.max_bound, r.shadow_dev, r.drift
            );
            assert!(
                r.shadow_dev < SHADOW_TOL,
                "completed {packing:?} {mode:?}: the shadow energy moved by {:.2e} of E0",
                r.shadow_dev
            );
            assert!(r.max_dev <= r.max_bound + SHADOW_TOL);
        }
    }
}

#[test]
fn the_papers_averaged_law_is_not_conservative_on_free_blocks() {
    for mode in [RotationMode::Averaged, RotationMode::Cosserat] {
        let r = record(free_block(Packing::Cubic, mode, 6, false), 10_000);
        println!(
            "paper law {mode:?}: max |E−E0|/E0 {:.2e}, max B/E0 {:.2e}, max |H̃−H̃0|/E0 {:.2e}, drift {:+.2e}",
            r.max_dev, r.max_bound, r.shadow_dev, r.drift
        );
        assert!(
            r.shadow_dev > 10.0 * SHADOW_TOL,
            "{mode:?}: the paper's law was expected to gain energy at the free faces"
        );
    }
}
