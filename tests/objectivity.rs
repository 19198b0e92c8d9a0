//! Objectivity under a finite superposed rotation (issue 10): a body pre-strained
//! homogeneously and then turned rigidly by 0.5 rad must carry the rotated stress,
//! σ1 = R σ0 Rᵀ, in every mode with rotation, Cosserat at 0 < α_c < G included
//! (common::rotation uses α_c = G/4). Mode `none` is the negative control: its tangential
//! law follows the relative translation only, so the rotation adds a stress of order
//! 2G·angle (docs/theory.md §2.6).
//!
//! Error budget: the positions are set exactly (R(t) applied to the pre-strained
//! configuration) and the normal stress is secant (exact). The tangential increment of a
//! step that turns a bond by δ compares the chord, 2|r| sin(δ/2), with the rotation term
//! |r_mid| δ = |r| cos(δ/2) δ: they differ by |r| δ³/12, so τ drifts by 2G δ³/12 per step
//! and 2G θ δ²/12 over a turn θ — second order in the step's angle, independent of the
//! pre-strain. (The averaged modes add an error of the same order through Ω of the chord
//! velocities.) The test allows 4 × 2G θ δ²/12 on each stress component and checks the
//! order: halving δ divides the error by 4 (3–5). A τ that did not turn with the body
//! would be off by θ|σ0|, 10⁴ times the allowance.

#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use glam::{DMat3, DQuat, DVec3};
use mdca::interaction::StepKernels;
use mdca::lattice::{FaceTopology, Packing};
use mdca::observables::automaton_stress;
use mdca::rotation::RotationMode;
use mdca::system::System;

const MODES: [RotationMode; 4] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
    RotationMode::Cosserat,
];

fn interior(n: usize, sys: &System, grid: &[[u32; 3]]) -> Vec<usize> {
    (0..sys.n_real)
        .filter(|&i| grid[i].iter().all(|&c| c >= 2 && c as usize <= n - 3))
        .collect()
}

fn forces(sys: &mut System) {
    StepKernels::strain_and_average(sys);
    StepKernels::gather_forces(sys);
}

/// Pre-strain an 8³ free block, turn it by `angle` about a fixed axis in `steps` steps;
/// returns (max |σ1 − R σ0 Rᵀ| over interior automata and components, max |σ0|).
fn turn(p: Packing, mode: RotationMode, angle: f64, steps: usize) -> (f64, f64) {
    let n = 8;
    let dt = dt_default();
    // A general small strain (stretch and shears), imposed over 20 steps.
    let strain = DMat3::from_cols(
        DVec3::new(1.0e-4, 0.5e-4, 0.0),
        DVec3::new(0.5e-4, -0.4e-4, 0.3e-4),
        DVec3::new(0.0, 0.3e-4, 0.6e-4),
    );
    let axis = DVec3::new(0.3, -0.5, 0.8).normalize();
    let lat = lattice(p, [n; 3], [[FaceTopology::Open; 2]; 3]);
    let mut sys = System::from_lattice(&lat, steel(), rotation(mode, p));
    let inner = interior(n, &sys, &lat.grid);
    let x0: Vec<DVec3> = sys.pos.head(sys.n_real);
    let c = x0.iter().sum::<DVec3>() / x0.len() as f64;
    let strain_steps = 20;
    for k in 1..=strain_steps {
        let e = strain * (k as f64 / strain_steps as f64);
        for i in 0..sys.n_real {
            let x = x0[i] + e * (x0[i] - c);
            sys.vel.set(i, (x - sys.pos.get(i)) / dt);
            sys.pos.set(i, x);
        }
        StepKernels::strain_and_average(&mut sys);
        StepKernels::update_bonds(&mut sys, dt);
    }
    forces(&mut sys);
    let max_abs = |s: &DMat3| {
        (0..3)
            .map(|b| s.col(b).abs().max_element())
            .fold(0.0, f64::max)
    };
    let s0: Vec<DMat3> = inner.iter().map(|&i| automaton_stress(&sys, i)).collect();
    let scale = s0.iter().map(max_abs).fold(0.0, f64::max);

    let xs: Vec<DVec3> = sys.pos.head(sys.n_real);
    let rate = angle / (steps as f64 * dt);
    for k in 1..=steps {
        let q = DQuat::from_axis_angle(axis, angle * k as f64 / steps as f64);
        for i in 0..sys.n_real {
            let x = c + q * (xs[i] - c);
            sys.vel.set(i, (x - sys.pos.get(i)) / dt);
            sys.pos.set(i, x);
            if mode.has_own_dof() {
                sys.omega.set(i, axis * rate);
            }
        }
        StepKernels::strain_and_average(&mut sys);
        StepKernels::update_bonds(&mut sys, dt);
    }
    forces(&mut sys);
    let r = DMat3::from_quat(DQuat::from_axis_angle(axis, angle));
    let worst = inner
        .iter()
        .zip(&s0)
        .map(|(&i, s)| max_abs(&(automaton_stress(&sys, i) - r * *s * r.transpose())))
        .fold(0.0, f64::max);
    (worst, scale)
}

#[test]
fn a_finite_rotation_of_a_strained_body_rotates_its_stress() {
    let g = steel().shear_modulus;
    let (angle, steps) = (0.5, 2000);
    let delta = angle / steps as f64;
    let allowance = 4.0 * 2.0 * g * angle * delta * delta / 12.0;
    for p in [Packing::Cubic, Packing::Fcc] {
        for mode in MODES {
            let (worst, scale) = turn(p, mode, angle, steps);
            println!(
                "{p:?} {mode:?}: max|σ1 − R σ0 Rᵀ| = {worst:.3e} Pa after {angle} rad in {steps} steps \
                 ({:.2e} of max|σ0|, {:.2} of 2Gθδ²/12)",
                worst / scale,
                worst / (allowance / 4.0)
            );
            if mode == RotationMode::None {
                assert!(
                    worst > 0.1 * scale,
                    "{p:?}: the mode without rotation should not be objective ({:.2e})",
                    worst / scale
                );
            } else {
                assert!(
                    worst < allowance,
                    "{p:?} {mode:?}: {worst:.3e} Pa off the rotated stress, allowed {allowance:.3e}"
                );
                let case = format!("{p:?} {mode:?}");
                record(&Claim {
                    key: &format!("objectivity.finite-rotation.{}", slug(&case)),
                    claim: &format!(
                        "pre-strained block ({case}) turned rigidly by {angle} rad in {steps} steps: largest |σ1 − R σ0 Rᵀ| of the interior automata, in units of 2Gθδ²/12"
                    ),
                    measured: worst / (allowance / 4.0),
                    reference: 0.0,
                    reference_from: "objectivity: the stress of a rigidly rotated body is the rotated stress",
                    unit: "",
                    tolerance: 4.0,
                    note: &format!(
                        "{:.1e} of max|σ0|; the mode without rotation is off by more than 0.1 (checked)",
                        worst / scale
                    ),
                    test: "tests/objectivity.rs::a_finite_rotation_of_a_strained_body_rotates_its_stress",
                });
            }
        }
    }
}

#[test]
fn the_rotation_error_is_second_order_in_the_step_angle() {
    for mode in [RotationMode::Independent, RotationMode::Cosserat] {
        let (coarse, _) = turn(Packing::Cubic, mode, 0.5, 1000);
        let (fine, _) = turn(Packing::Cubic, mode, 0.5, 2000);
        let ratio = coarse / fine;
        println!("{mode:?}: error ratio for half the step angle {ratio:.2}");
        assert!((3.0..5.0).contains(&ratio), "{mode:?}: ratio {ratio:.2}");
    }
}
