//! Throughput benchmark (`mdca bench`): automaton-steps/s, bond-steps/s, bytes per
//! automaton, the bytes each step moves (from the passes' own accounting) and the share of
//! the memory-bandwidth bound, with the bandwidth measured in the same process by a STREAM
//! triad, for periodic blocks per packing, rotation mode, size and thread count.

use crate::boundary::Constraints;
use crate::counters::{Counters, STAGES};
use crate::integrator::Simulation;
use crate::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use crate::material;
use crate::rotation::{Inertia, Rotation, RotationMode};
use crate::system::System;
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// One measured case.
#[derive(Clone, Debug, Serialize)]
pub struct BenchResult {
    pub packing: &'static str,
    pub mode: &'static str,
    pub automata: usize,
    pub bonds: usize,
    pub threads: usize,
    pub steps: u64,
    pub seconds: f64,
    pub automaton_steps_per_second: f64,
    pub bond_steps_per_second: f64,
    pub bytes_per_automaton: f64,
    /// Bytes the passes of one step move per automaton (`traffic`).
    pub bytes_moved_per_automaton_step: f64,
    /// STREAM triad bandwidth with the same thread count, measured in this process (GB/s).
    pub triad_gb_per_second: f64,
    /// automaton-steps/s the triad bandwidth allows for `bytes_moved_per_automaton_step`.
    pub bandwidth_bound: f64,
    /// automaton_steps_per_second / bandwidth_bound, in percent.
    pub percent_of_bound: f64,
    /// Wall time per automaton-step of each stage (ns).
    pub stage_ns: Vec<(&'static str, f64)>,
    /// SIMD backend of the kernels.
    pub backend: &'static str,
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
        conservative: true,
    };
    let mut sys = System::from_lattice(&lat, steel, rotation);
    // As in a run whose output does not ask for the rotation θ.
    sys.theta = crate::soa::Soa3::default();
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

/// Layers per axis of a periodic block with about `automata` automata.
pub fn layers_for(packing: Packing, automata: usize) -> usize {
    match packing {
        // FCC occupies half the nodes of its grid.
        Packing::Fcc => {
            let n = (2.0 * automata as f64).cbrt().round() as usize;
            (n + n % 2).max(4)
        }
        _ => (automata as f64).cbrt().round().max(3.0) as usize,
    }
}

/// Bytes one time step moves per automaton, counting each array a pass streams once per
/// pass (reads, and writes without write-allocate, as STREAM counts them). This is the
/// traffic of an ideal cache; gathers of neighbours' state are assumed to hit it.
pub fn traffic(sys: &System) -> f64 {
    let n = sys.n_real as f64;
    let nb = sys.n_bonds() as f64;
    let mode = sys.rotation.mode;
    let own = mode.has_own_dof();
    let average = mode.uses_average();
    let cosserat = mode == RotationMode::Cosserat;
    let with_omega = mode != RotationMode::None;
    let v3 = 24.0;
    // Pass A: bond ends, image, r0, area; positions; εv zeroed, summed, scaled.
    let mut per_bond = 25.0;
    let mut per_automaton = v3 + 5.0 * 8.0;
    if average {
        // The averaged rotation, gathered: positions and velocities, the gather table
        // (5 bytes a slot, two slots a bond), Ω and A⁻¹ (48 bytes) written.
        per_automaton += 2.0 * v3 + v3 + 48.0;
        per_bond += 10.0;
    }
    // Passes B+C: the bond geometry again, τ (φ, τ_c) read and written; positions,
    // velocities, rotation rates, εv; forces (and moments) zeroed and summed.
    per_bond += 25.0 + 2.0 * v3;
    if own {
        per_bond += 2.0 * v3;
    }
    if cosserat {
        per_bond += 2.0 * v3;
        per_automaton += v3;
    }
    per_automaton += 2.0 * v3 + 8.0 + 3.0 * v3;
    if with_omega {
        per_automaton += v3;
    }
    if own {
        per_automaton += 3.0 * v3;
    }
    // Integration: two kicks (force, 1/m, velocity read and written; the same for the
    // rotation), the drift (position and θ), the guard (velocity, ω, position).
    per_automaton += 2.0 * (2.0 * v3 + 8.0 + v3) + (2.0 * v3 + v3) + 2.0 * v3;
    if own {
        per_automaton += 2.0 * (2.0 * v3 + 8.0 + v3) + v3;
    }
    if with_omega && !sys.theta.is_empty() {
        per_automaton += 2.0 * v3 + v3;
    }
    per_automaton + per_bond * nb / n
}

/// STREAM triad `a = b + s·c` on arrays of `len` f64 with the current thread pool: the best
/// of `reps` repetitions, in GB/s (24 bytes per element).
pub fn triad(len: usize, reps: usize) -> f64 {
    let mut a = vec![0.0f64; len];
    let b = vec![1.0f64; len];
    let c = vec![2.0f64; len];
    let chunk = len.div_ceil(rayon::current_num_threads() * 8).max(4096);
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t0 = Instant::now();
        a.par_chunks_mut(chunk)
            .zip(b.par_chunks(chunk))
            .zip(c.par_chunks(chunk))
            .for_each(|((a, b), c)| {
                for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                    *a = b + 3.0 * c;
                }
            });
        best = best.min(t0.elapsed().as_secs_f64());
    }
    std::hint::black_box(&a);
    24.0 * len as f64 / best / 1e9
}

/// Time steps of a block until at least `min_seconds` (and 5 steps) have passed, after a
/// warm-up of 2 steps; `triad_gb` is the bandwidth measured with the same threads.
pub fn run_case(
    packing: Packing,
    mode: RotationMode,
    automata: usize,
    threads: usize,
    min_seconds: f64,
    triad_gb: f64,
) -> BenchResult {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    pool.install(|| {
        let mut sim = block(packing, mode, layers_for(packing, automata));
        for _ in 0..2 {
            sim.step().expect("bench stays stable");
        }
        sim.counters = Counters::default();
        let t0 = Instant::now();
        let mut steps = 0u64;
        while steps < 5 || t0.elapsed().as_secs_f64() < min_seconds {
            sim.step().expect("bench stays stable");
            steps += 1;
        }
        let seconds = t0.elapsed().as_secs_f64();
        let (n, nb) = (sim.sys.n_real, sim.sys.n_bonds());
        let rate = n as f64 * steps as f64 / seconds;
        let moved = traffic(&sim.sys);
        let bound = triad_gb * 1e9 / moved;
        let per = 1e9 / (n as f64 * steps as f64);
        BenchResult {
            packing: packing.name(),
            mode: mode.name(),
            automata: n,
            bonds: nb,
            threads,
            steps,
            seconds,
            automaton_steps_per_second: rate,
            bond_steps_per_second: nb as f64 * steps as f64 / seconds,
            bytes_per_automaton: sim.sys.bytes_per_automaton(),
            bytes_moved_per_automaton_step: moved,
            triad_gb_per_second: triad_gb,
            bandwidth_bound: bound,
            percent_of_bound: 100.0 * rate / bound,
            stage_ns: STAGES
                .iter()
                .map(|&s| (s.name(), sim.counters.get(s).as_secs_f64() * per))
                .collect(),
            backend: crate::simd::backend_name(),
        }
    })
}

/// The triad bandwidth with `threads` threads.
pub fn triad_with(threads: usize, len: usize) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    pool.install(|| triad(len, 5))
}

pub fn header() -> String {
    format!(
        "{:<7} {:<12} {:>9} {:>3} {:>6} {:>12} {:>12} {:>9} {:>9} {:>8} {:>7}",
        "packing",
        "mode",
        "automata",
        "thr",
        "steps",
        "aut-steps/s",
        "bond-steps/s",
        "B/aut",
        "B/a-step",
        "triad",
        "%bound"
    )
}

pub fn row(r: &BenchResult) -> String {
    format!(
        "{:<7} {:<12} {:>9} {:>3} {:>6} {:>12.3e} {:>12.3e} {:>9.0} {:>9.0} {:>6.1}GB {:>6.1}%",
        r.packing,
        r.mode,
        r.automata,
        r.threads,
        r.steps,
        r.automaton_steps_per_second,
        r.bond_steps_per_second,
        r.bytes_per_automaton,
        r.bytes_moved_per_automaton_step,
        r.triad_gb_per_second,
        r.percent_of_bound
    )
}

/// Wall time per automaton-step of every stage (ns), one line.
pub fn stage_line(r: &BenchResult) -> String {
    r.stage_ns
        .iter()
        .map(|(name, ns)| format!("{name} {ns:.1}"))
        .collect::<Vec<_>>()
        .join(" | ")
}
