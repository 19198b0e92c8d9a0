//! Two-dimensional packings (square, hexagonal; docs/theory.md §1.3, §2.5, §2.6, §3c): Voronoi
//! data, homogeneous deformations against plane-strain and plane-stress elasticity, rotation
//! modes, in-plane kinematics and the invariants of the 3D tests.
//!
//! Statics: interior automata of a free block under a kinematically imposed affine motion
//! (as tests/statics.rs). Strains are 1e-4, so geometric nonlinearity is O(1e-4) relative;
//! the tolerance 2e-3 leaves a margin of 20 while catching any modulus error above 0.2 %
//! (the smallest modulus difference tested here, λ* vs λ, is 43 %).
//!
//! Plane-stress expectations (λ* = 2Gλ/(λ + 2G), E/(1 − ν²) = λ* + 2G, ν = λ*/(λ* + 2G)):
//! * uniaxial strain (ε_xx = ε, ε_yy = 0): σxx = (λ* + 2G)ε = 4G(λ+G)/(λ+2G)·ε = E/(1−ν²)·ε,
//!   σyy = λ*ε = νE/(1−ν²)·ε (not zero: the lateral strain is held);
//! * uniaxial stress (ε_xx = ε, ε_yy = −νε): σxx = Eε, σyy = 0.
//!
//! Plane strain (λ unchanged): uniaxial strain σxx = (λ+2G)ε, σyy = λε, σzz = λε; uniaxial
//! stress (ε_yy = −ν/(1−ν)·ε): σxx = E/(1−ν²)·ε, σyy = 0, σzz = νσxx.

#![allow(dead_code)]
#![allow(clippy::needless_range_loop)]

use crate::common::{D, steel};
use glam::{DMat3, DVec3};
use mdca::interaction::StepKernels;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::material::Plane;
use mdca::observables::{automaton_stress, symmetric_stress};
use mdca::rotation::{Inertia, Rotation, RotationMode};
use mdca::system::System;

pub const TOL: f64 = 2e-3;

pub const STEPS: usize = 20;

pub const PACKINGS: [Packing; 2] = [Packing::Square, Packing::Hexagonal];

pub const MODES: [RotationMode; 3] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
];

pub fn rotation(mode: RotationMode) -> Rotation {
    let g = steel().shear_modulus;
    Rotation {
        mode,
        c_t: g,
        c_b: g,
        inertia: Inertia::Disc,
        alpha_c: g,
        conservative: true,
    }
}

/// Grid layers of a 2D block about `rows` automata high and as wide (hexagonal: two grid
/// columns of d/2 per automaton of a row).
pub fn layers(p: Packing, rows: usize) -> [usize; 3] {
    match p {
        // Even counts (periodic hexagonal axes need them), rows·(2/√3) rows for a square block.
        Packing::Hexagonal => [
            2 * rows,
            2 * (rows as f64 / 3f64.sqrt()).round() as usize,
            1,
        ],
        _ => [rows, rows, 1],
    }
}

pub fn lattice(p: Packing, l: [usize; 3], faces: FaceTopology) -> Lattice {
    Lattice::build(&LatticeSpec {
        packing: p,
        size: D,
        origin: DVec3::ZERO,
        layers: l,
        faces: [[faces; 2], [faces; 2], [FaceTopology::Open; 2]],
    })
    .unwrap()
}

pub fn system(p: Packing, mode: RotationMode, l: [usize; 3], faces: FaceTopology) -> System {
    System::from_lattice(&lattice(p, l, faces), steel(), rotation(mode))
}

pub struct Block {
    pub sys: System,
    pub interior: Vec<usize>,
}

/// A free block; `interior` holds automata whose neighbours all have complete shells (two
/// automaton layers from every face: 4 grid columns of d/2 for hexagonal along x).
pub fn block(p: Packing, mode: RotationMode, plane: Plane) -> Block {
    let l = layers(p, 10);
    let lat = lattice(p, l, FaceTopology::Open);
    let mut sys = System::from_lattice(&lat, steel(), rotation(mode));
    assert_eq!(sys.plane, Some(Plane::Strain), "2D default");
    sys.plane = Some(plane);
    let mx = if p == Packing::Hexagonal { 4 } else { 2 };
    let interior: Vec<usize> = lat
        .grid
        .iter()
        .enumerate()
        .filter(|(_, g)| {
            g[0] as usize >= mx
                && g[0] as usize + mx < l[0]
                && g[1] >= 2
                && g[1] as usize + 2 < l[1]
        })
        .map(|(i, _)| i)
        .collect();
    assert!(interior.len() >= 20, "{p:?}: {}", interior.len());
    Block { sys, interior }
}

pub fn dt() -> f64 {
    0.2 * D / steel().vp()
}

/// Impose v = L (x − c) and, with an own rotational DOF, ω = spin, for `STEPS` steps.
pub fn drive_affine(sys: &mut System, l: DMat3, spin: DVec3) {
    let dt = dt();
    let c = sys.pos.head(sys.n_real).iter().sum::<DVec3>() / sys.n_real as f64;
    for _ in 0..STEPS {
        for i in 0..sys.n_real {
            sys.vel.set(i, l * (sys.pos.get(i) - c));
            if sys.rotation.mode.has_own_dof() {
                sys.omega.set(i, spin);
            }
            sys.pos.add(i, sys.vel.get(i) * dt);
        }
        StepKernels::strain_and_average(sys);
        StepKernels::update_bonds(sys, dt);
    }
    StepKernels::strain_and_average(sys);
    StepKernels::gather_forces(sys);
}

/// Velocity gradient with entries (row α, col β) = ∂v_α/∂x_β.
pub fn gradient(entries: &[(usize, usize, f64)]) -> DMat3 {
    let mut cols = [[0.0; 3]; 3];
    for &(a, b, v) in entries {
        cols[b][a] = v;
    }
    DMat3::from_cols_array_2d(&cols)
}

/// σ^{αβ} (face normal α, force component β) of automaton i.
pub fn sigma(sys: &System, i: usize, a: usize, b: usize) -> f64 {
    automaton_stress(sys, i).col(b)[a]
}

/// Every in-plane component (and the zero out-of-plane ones) of the Love–Weber tensor, and
/// the σzz of the stress output.
pub fn check_stress(blk: &Block, expected: [[f64; 2]; 2], zz: f64, scale: f64, what: &str) {
    for &i in &blk.interior {
        for a in 0..3 {
            for b in 0..3 {
                let want = if a < 2 && b < 2 { expected[a][b] } else { 0.0 };
                let s = sigma(&blk.sys, i, a, b);
                assert!(
                    (s - want).abs() <= TOL * scale,
                    "{what}: automaton {i} σ[{a}][{b}] = {s:.6e}, expected {want:.6e}"
                );
            }
        }
        let s = symmetric_stress(&blk.sys, i)[2];
        assert!(
            (s - zz).abs() <= TOL * scale,
            "{what}: automaton {i} σzz = {s:.6e}, expected {zz:.6e}"
        );
    }
}

pub fn rate(strain: f64) -> f64 {
    strain / (STEPS as f64 * dt())
}
