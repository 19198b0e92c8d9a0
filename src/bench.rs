//! Throughput benchmark (`mdca bench`): automaton-steps/s, bond-steps/s and bytes per
//! automaton for periodic blocks, per packing, rotation mode, size and thread count.

use crate::boundary::Constraints;
use crate::integrator::Simulation;
use crate::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use crate::material;
use crate::rotation::{Inertia, Rotation, RotationMode};
use crate::system::System;
use glam::DVec3;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct BenchResult {
    pub packing: Packing,
    pub mode: RotationMode,
    pub automata: usize,
    pub bonds: usize,
    pub threads: usize,
    pub steps: u64,
    pub seconds: f64,
    pub bytes_per_automaton: f64,
    /// Per-stage times of the timed steps.
    pub counters: crate::counters::Counters,
}

impl BenchResult {
    pub fn automaton_steps_per_second(&self) -> f64 {
        self.automata as f64 * self.steps as f64 / self.seconds
    }
    pub fn bond_steps_per_second(&self) -> f64 {
        self.bonds as f64 * self.steps as f64 / self.seconds
    }
}

/// A periodic block of steel with small pseudo-random velocities (a deterministic hash).
pub fn block(packing: Packing, mode: RotationMode, layers: usize) -> Simulation {
    let layers = if packing == Packing::Fcc {
        layers + layers % 2
    } else {
        layers
    };
    let spec = LatticeSpec {
        packing,
        size: 2.5e-3,
        origin: DVec3::ZERO,
        layers: [layers; 3],
        faces: [[FaceTopology::Periodic; 2]; 3],
    };
    let lat = Lattice::build(&spec).expect("bench lattice");
    let steel = material::preset("steel").expect("steel");
    let rotation = Rotation {
        mode,
        c_t: steel.shear_modulus,
        c_b: steel.shear_modulus,
        inertia: if packing == Packing::Cubic {
            Inertia::Cube
        } else {
            Inertia::Sphere
        },
        // α_c ≠ G so that the cosserat case runs its own code path, not mode (b).
        alpha_c: if mode == RotationMode::Cosserat {
            0.25 * steel.shear_modulus
        } else {
            steel.shear_modulus
        },
    };
    let mut sys = System::from_lattice(&lat, steel, rotation);
    for i in 0..sys.n_real {
        let h = |k: u64| {
            let x = (i as u64)
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(k.wrapping_mul(0xBF58_476D_1CE4_E5B9));
            ((x >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        sys.vel.set(i, DVec3::new(h(1), h(2), h(3)) * 1e-2);
    }
    let dt = 0.2 * 2.5e-3 / steel.vp();
    Simulation::new(sys, Constraints::default(), Vec::new(), dt)
}

/// Time `steps` steps of a block after a short warm-up.
pub fn run_one(
    packing: Packing,
    mode: RotationMode,
    layers: usize,
    threads: usize,
    steps: u64,
) -> BenchResult {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    pool.install(|| {
        let mut sim = block(packing, mode, layers);
        for _ in 0..2 {
            sim.step().expect("bench stays stable");
        }
        sim.counters = Default::default();
        let t0 = Instant::now();
        for _ in 0..steps {
            sim.step().expect("bench stays stable");
        }
        let seconds = t0.elapsed().as_secs_f64();
        BenchResult {
            packing,
            mode,
            automata: sim.sys.n_real,
            bonds: sim.sys.n_bonds(),
            threads,
            steps,
            seconds,
            bytes_per_automaton: sim.sys.bytes_per_automaton(),
            counters: sim.counters.clone(),
        }
    })
}

pub fn header() -> String {
    format!(
        "{:<7} {:<12} {:>9} {:>8} {:>7} {:>8} {:>14} {:>14} {:>10}",
        "packing",
        "mode",
        "automata",
        "threads",
        "steps",
        "time(s)",
        "automaton-st/s",
        "bond-steps/s",
        "bytes/aut"
    )
}

pub fn row(r: &BenchResult) -> String {
    format!(
        "{:<7} {:<12} {:>9} {:>8} {:>7} {:>8.3} {:>14.3e} {:>14.3e} {:>10.0}",
        r.packing.name(),
        r.mode.name(),
        r.automata,
        r.threads,
        r.steps,
        r.seconds,
        r.automaton_steps_per_second(),
        r.bond_steps_per_second(),
        r.bytes_per_automaton
    )
}

/// Thread-time per automaton-step of every stage (ns), one line.
pub fn stage_line(r: &BenchResult) -> String {
    let per = 1e9 / (r.automata as f64 * r.steps as f64);
    crate::counters::STAGES
        .iter()
        .map(|&s| format!("{} {:.1}", s.name(), r.counters.get(s).as_secs_f64() * per))
        .collect::<Vec<_>>()
        .join(" | ")
}
