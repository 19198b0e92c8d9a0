//! The fast kernels against the plain reference implementation of the pair law of
//! docs/theory.md (src/interaction/reference.rs).

mod common;

use common::*;
use glam::DVec3;
use mdca::interaction::{StepKernels, reference};
use mdca::lattice::{FaceTopology, Packing};
use mdca::rotation::RotationMode;

fn max_len(v: &[DVec3]) -> f64 {
    v.iter().map(|x| x.length()).fold(0.0, f64::max)
}

fn max_diff(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length())
        .fold(0.0, f64::max)
}

#[test]
fn fast_kernels_match_the_reference() {
    for p in [Packing::Cubic, Packing::Fcc] {
        for m in [
            RotationMode::None,
            RotationMode::Independent,
            RotationMode::Averaged,
            RotationMode::Cosserat,
        ] {
            for faces in [FaceTopology::Periodic, FaceTopology::Symmetry] {
                let mut sim = agitated(p, m, 6, faces, 5.0);
                for _ in 0..30 {
                    sim.step().unwrap();
                }
                // One more drift-like state: move with the current velocities.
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
                    "{p:?} {m:?} {faces:?}: τ differs by {d_tau:e} of {scale:e}"
                );
                if m.has_own_dof() {
                    let s = max_len(&slow.phi.to_vecs());
                    let d = max_diff(&fast.phi.to_vecs(), &slow.phi.to_vecs());
                    assert!(
                        d < 1e-10 * s,
                        "{p:?} {faces:?}: Δφ differs by {d:e} of {s:e}"
                    );
                }
                if m == RotationMode::Cosserat {
                    // The couple part τ_c (α_c = G/4 here, so it is not zero).
                    let s = max_len(&slow.tau_couple.to_vecs());
                    let d = max_diff(&fast.tau_couple.to_vecs(), &slow.tau_couple.to_vecs());
                    assert!(
                        s > 1e-3 * scale && d < 1e-10 * s,
                        "{p:?} {faces:?}: τ_c differs by {d:e} of {s:e}"
                    );
                }
                StepKernels::gather_forces(&mut fast);
                let (f_ref, m_ref) = reference::forces(&fast);
                let n = fast.n_real;
                let fs = max_len(&f_ref);
                let df = max_diff(&fast.force.head(n), &f_ref);
                assert!(
                    df < 1e-10 * fs,
                    "{p:?} {m:?} {faces:?}: forces differ by {df:e} of {fs:e}"
                );
                if m.has_own_dof() {
                    let ms = max_len(&m_ref);
                    let dm = max_diff(&fast.moment.head(n), &m_ref);
                    assert!(
                        dm < 1e-10 * ms,
                        "{p:?} {faces:?}: moments differ by {dm:e} of {ms:e}"
                    );
                }
            }
        }
    }
}
