//! Builders shared by the physics tests.
#![allow(dead_code)]

use glam::DVec3;
use mdca::boundary::Constraints;
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::material::{self, Material};
use mdca::rotation::{Inertia, Rotation, RotationMode};
use mdca::system::System;

mod record;
#[allow(unused_imports)]
pub use record::{Claim, record, slug};

pub const D: f64 = 2.5e-3;

pub fn steel() -> Material {
    material::preset("steel").unwrap()
}

pub fn rotation(mode: RotationMode, packing: Packing) -> Rotation {
    let g = steel().shear_modulus;
    Rotation {
        mode,
        c_t: g,
        c_b: g,
        inertia: Inertia::default_for(packing),
        // Cosserat tests run with α_c ≠ G (α_c = G is mode b).
        alpha_c: if mode == RotationMode::Cosserat {
            0.25 * g
        } else {
            g
        },
        conservative: true,
    }
}

pub fn lattice(packing: Packing, layers: [usize; 3], faces: [[FaceTopology; 2]; 3]) -> Lattice {
    Lattice::build(&LatticeSpec {
        packing,
        size: D,
        origin: DVec3::ZERO,
        layers,
        faces,
    })
    .unwrap()
}

pub fn system(
    packing: Packing,
    mode: RotationMode,
    layers: [usize; 3],
    faces: [[FaceTopology; 2]; 3],
) -> System {
    System::from_lattice(
        &lattice(packing, layers, faces),
        steel(),
        rotation(mode, packing),
    )
}

/// Deterministic pseudo-random numbers in [-0.5, 0.5).
pub fn noise(i: usize, k: u64) -> f64 {
    let x = (i as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(k.wrapping_mul(0xBF58_476D_1CE4_E5B9));
    let x = (x ^ (x >> 31)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((x >> 11) as f64 / (1u64 << 53) as f64) - 0.5
}

pub fn random_vec(i: usize, k: u64) -> DVec3 {
    DVec3::new(noise(i, 3 * k), noise(i, 3 * k + 1), noise(i, 3 * k + 2))
}

/// A free (or periodic) block with random velocities (m/s) and angular velocities.
pub fn agitated(
    packing: Packing,
    mode: RotationMode,
    n: usize,
    faces: FaceTopology,
    speed: f64,
) -> Simulation {
    let mut sys = system(packing, mode, [n; 3], [[faces; 2]; 3]);
    for i in 0..sys.n_real {
        sys.vel.set(i, random_vec(i, 1) * speed);
        if mode.has_own_dof() {
            sys.omega.set(i, random_vec(i, 2) * (speed / D));
        }
    }
    let dt = 0.2 * D / steel().vp();
    Simulation::new(sys, Constraints::default(), Vec::new(), dt)
}

pub fn dt_default() -> f64 {
    0.2 * D / steel().vp()
}
