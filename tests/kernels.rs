//! The fast paths of the bond kernels against their plain variants, bit for bit: the
//! contiguous-load variant against the general one, the fused bond pass against the
//! separate update and force passes, and the schedule against its own invariants.

mod common;

use common::*;
use glam::DVec3;
use mdca::interaction::StepKernels;
use mdca::lattice::{FaceTopology, Packing};
use mdca::rotation::RotationMode;
use mdca::system::System;

const MODES: [RotationMode; 4] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
    RotationMode::Cosserat,
];

fn bits(s: &System) -> Vec<u64> {
    let mut v = Vec::new();
    for a in [&s.force, &s.moment, &s.tau, &s.phi, &s.tau_couple, &s.omega] {
        for x in a.iter() {
            v.extend(x.to_array().map(f64::to_bits));
        }
    }
    v.extend(s.eps_v.iter().map(|x| x.to_bits()));
    v
}

/// A drifted state of an agitated block, ready for a bond pass.
fn drifted(p: Packing, m: RotationMode, faces: FaceTopology) -> (System, f64) {
    let mut sim = agitated(p, m, 10, faces, 5.0);
    for _ in 0..20 {
        sim.step().unwrap();
    }
    let dt = sim.dt;
    let mut sys = sim.sys.clone();
    for i in 0..sys.n_real {
        let v = sys.vel.get(i);
        sys.pos.add(i, v * dt);
    }
    mdca::boundary::refresh_ghost_kinematics(&mut sys);
    (sys, dt)
}

#[test]
fn contiguous_and_fused_kernels_give_the_bits_of_the_plain_ones() {
    for p in [Packing::Cubic, Packing::Fcc] {
        for m in MODES {
            for faces in [
                FaceTopology::Periodic,
                FaceTopology::Symmetry,
                FaceTopology::Open,
            ] {
                let (sys, dt) = drifted(p, m, faces);
                let (mut fast, mut plain, mut split) = (sys.clone(), sys.clone(), sys);
                StepKernels::strain_and_average(&mut fast);
                StepKernels::strain_and_average_general(&mut plain);
                StepKernels::strain_and_average(&mut split);
                for s in [&mut fast, &mut plain, &mut split] {
                    mdca::boundary::refresh_ghost_strain(s);
                }
                StepKernels::update_bonds_and_forces(&mut fast, dt);
                StepKernels::update_bonds_and_forces_general(&mut plain, dt);
                StepKernels::update_bonds(&mut split, dt);
                StepKernels::gather_forces(&mut split);
                let f = fast.force.get(fast.n_real / 2);
                assert!(f != DVec3::ZERO, "{p:?} {m:?} {faces:?}: no force");
                assert!(
                    bits(&fast) == bits(&plain),
                    "{p:?} {m:?} {faces:?}: the contiguous variant differs"
                );
                assert!(
                    bits(&fast) == bits(&split),
                    "{p:?} {m:?} {faces:?}: the fused pass differs from update + forces"
                );
            }
        }
    }
}

#[test]
fn the_avx_and_portable_backends_give_the_same_bits() {
    for p in [Packing::Cubic, Packing::Fcc] {
        for m in MODES {
            let (sys, dt) = drifted(p, m, FaceTopology::Symmetry);
            let run = |portable: bool| {
                mdca::simd::force_portable(portable);
                let mut s = sys.clone();
                StepKernels::strain_and_average(&mut s);
                mdca::boundary::refresh_ghost_strain(&mut s);
                StepKernels::update_bonds_and_forces(&mut s, dt);
                mdca::simd::force_portable(false);
                bits(&s)
            };
            assert!(run(true) == run(false), "{p:?} {m:?}: the backends differ");
        }
    }
}

#[test]
fn the_vectorised_bond_energy_is_the_sum_of_the_bond_energies() {
    use mdca::interaction::ElasticParams;
    use mdca::interaction::mca_elastic::bond_energy;
    for p in [Packing::Cubic, Packing::Fcc] {
        for m in MODES {
            let (mut sys, dt) = drifted(p, m, FaceTopology::Symmetry);
            StepKernels::strain_and_average(&mut sys);
            mdca::boundary::refresh_ghost_strain(&mut sys);
            StepKernels::update_bonds_and_forces(&mut sys, dt);
            let q = ElasticParams::of(&sys);
            let alpha = sys.rotation.alpha_c;
            let per_bond: Vec<f64> = (0..sys.n_bonds())
                .map(|b| {
                    let r = sys.pair_vector(b);
                    let phi = m.has_own_dof().then(|| sys.phi.get(b));
                    let excess = match sys.tau_couple.try_get(b) {
                        Some(c) if alpha > 0.0 => {
                            sys.area[b]
                                * sys.r0[b]
                                * c.length_squared()
                                * (0.25 / alpha - 0.25 / q.shear_modulus)
                        }
                        _ => 0.0,
                    };
                    let (len, r0, s) = (r.length(), sys.r0[b], sys.area[b]);
                    bond_energy(&q, len, r0, s, sys.shear_stress(b), phi, r / len) + excess
                })
                .collect();
            let reference: f64 = per_bond.iter().sum();
            let fast = StepKernels::bond_energy(&sys);
            assert!(
                reference > 0.0 && (fast - reference).abs() < 1e-12 * reference,
                "{p:?} {m:?}: {fast:e} against {reference:e}"
            );
            // The largest strain amplitude √(U/(G S r0)) from the same pass.
            let peak = per_bond
                .iter()
                .enumerate()
                .map(|(b, u)| (u / (q.shear_modulus * sys.area[b] * sys.r0[b])).sqrt())
                .fold(0.0, f64::max);
            let (energy, fast_peak) = StepKernels::bond_energy_and_peak(&sys, None);
            assert_eq!(energy.value().to_bits(), fast.to_bits());
            // The bonds of two disjoint sets of first ends, merged: the same bits, as the
            // parts of ranks give one process's sum.
            let even: Vec<bool> = (0..sys.n_real).map(|i| i % 3 == 0).collect();
            let odd: Vec<bool> = even.iter().map(|e| !e).collect();
            let (mut merged, peak_even) = StepKernels::bond_energy_and_peak(&sys, Some(&even));
            let (rest, peak_odd) = StepKernels::bond_energy_and_peak(&sys, Some(&odd));
            assert!(rest.value() > 0.0 && rest.value() < fast);
            merged.merge(&rest);
            assert_eq!(merged.value().to_bits(), fast.to_bits(), "{p:?} {m:?}");
            assert_eq!(peak_even.max(peak_odd).to_bits(), fast_peak.to_bits());
            assert!(
                peak > 0.0 && (fast_peak - peak).abs() < 1e-12 * peak,
                "{p:?} {m:?}: peak strain {fast_peak:e} against {peak:e}"
            );
        }
    }
}

#[test]
fn the_schedule_covers_every_bond_once_with_disjoint_phases() {
    for p in [Packing::Cubic, Packing::Fcc] {
        let (sys, _) = drifted(p, RotationMode::Independent, FaceTopology::Periodic);
        let t = &sys.topology;
        let mut seen = vec![0u8; t.n_bonds()];
        let mut tasks = 0;
        for phase in t.phases() {
            let mut owner = vec![usize::MAX; sys.n_real];
            for (k, r) in phase.tasks.iter().enumerate() {
                tasks += 1;
                for b in r.clone() {
                    seen[b] += 1;
                    for a in t.ends()[b] {
                        let a = a as usize;
                        if a < sys.n_real && phase.parallel {
                            assert!(
                                owner[a] == usize::MAX || owner[a] == k,
                                "{p:?}: automaton {a} written by two tasks of one phase"
                            );
                            owner[a] = k;
                        }
                    }
                }
            }
        }
        assert!(
            seen.iter().all(|&c| c == 1),
            "{p:?}: a bond is not in exactly one task"
        );
        assert!(tasks > 1, "{p:?}: the test block should need several tasks");
    }
}

/// The averaged rotation of pass A (gathered per automaton): its contiguous variant against
/// the lane-by-lane one bit for bit, and both against a scalar sum over the adjacency, on
/// every packing, open, mirrored and periodic faces, both surface laws, both force laws,
/// and block sizes that are not multiples of the lane count.
#[test]
fn the_gathered_averaged_rotation_matches_its_lane_by_lane_and_scalar_forms() {
    let mut cases = 0;
    for p in [
        Packing::Cubic,
        Packing::Fcc,
        Packing::Square,
        Packing::Hexagonal,
    ] {
        for m in [RotationMode::Averaged, RotationMode::Cosserat] {
            for faces in [
                FaceTopology::Periodic,
                FaceTopology::Symmetry,
                FaceTopology::Open,
            ] {
                for (n, completed, conservative) in [
                    (7, false, true),
                    (9, true, true),
                    (9, false, false),
                    (31, false, true),
                ] {
                    // FCC and hexagonal periodic faces need even layer counts.
                    let even = |k: usize| {
                        if faces == FaceTopology::Periodic
                            && !matches!(p, Packing::Cubic | Packing::Square)
                        {
                            k + k % 2
                        } else {
                            k
                        }
                    };
                    let layers = if p.is_2d() {
                        [even(n * 3), even(n * 2 + 1), 1]
                    } else {
                        [even(n), even(n + 1), even(n)]
                    };
                    let mut face_list = [[faces; 2]; 3];
                    if p.is_2d() {
                        face_list[2] = [FaceTopology::Open; 2];
                    }
                    let mut sys = system(p, m, layers, face_list);
                    if !conservative {
                        sys.set_conservative(false);
                    }
                    if completed {
                        mdca::surface::complete(&mut sys);
                    }
                    for i in 0..sys.n_real {
                        sys.vel.set(i, random_vec(i, 1));
                        sys.pos.add(i, random_vec(i, 2) * (0.05 * D));
                    }
                    mdca::boundary::refresh_ghost_kinematics(&mut sys);
                    let (mut fast, mut plain) = (sys.clone(), sys);
                    StepKernels::strain_and_average(&mut fast);
                    StepKernels::strain_and_average_general(&mut plain);
                    let n = fast.n_real;
                    let spin = |s: &System| {
                        let w = if m == RotationMode::Cosserat {
                            &s.omega_macro
                        } else {
                            &s.omega
                        };
                        w.head(n)
                            .iter()
                            .flat_map(|v| v.to_array().map(f64::to_bits))
                            .collect::<Vec<_>>()
                    };
                    let label = format!(
                        "{p:?} {m:?} {faces:?} {layers:?} completed {completed} conservative {conservative}"
                    );
                    assert!(
                        fast.eps_v[..n] == plain.eps_v[..n]
                            && fast.eps_v[..n].iter().any(|&e| e != 0.0),
                        "{label}: εv differs"
                    );
                    assert!(
                        spin(&fast) == spin(&plain) && spin(&fast).iter().any(|&w| w != 0),
                        "{label}: Ω differs"
                    );
                    assert!(fast.a_inv == plain.a_inv, "{label}: A⁻¹ differs");
                    assert_matches_scalar_average(&fast, &label);
                    cases += 1;
                }
            }
        }
    }
    assert_eq!(cases, 96);
}

/// Ω_i = A_i⁻¹ Σ r × (v_j − v_i) summed in plain scalar code over the adjacency, with A_i
/// of the current positions (conservative law, unless singular) or the stored one.
fn assert_matches_scalar_average(sys: &System, label: &str) {
    let cosserat = sys.rotation.mode == RotationMode::Cosserat;
    let spin_of = |i: usize| {
        if cosserat {
            sys.omega_macro.get(i)
        } else {
            sys.omega.get(i)
        }
    };
    let scale = (0..sys.n_real)
        .map(|i| spin_of(i).length())
        .fold(0.0, f64::max);
    for i in 0..sys.n_real {
        let (mut spin, mut a) = (DVec3::ZERO, glam::DMat3::ZERO);
        for (b, _) in sys.bonds_of(i) {
            let [p, q] = sys.ends()[b].map(|x| x as usize);
            let r = sys.pair_vector(b);
            spin += r.cross(sys.vel.get(q) - sys.vel.get(p));
            a += glam::DMat3::from_diagonal(DVec3::splat(r.length_squared()))
                - glam::DMat3::from_cols(r * r.x, r * r.y, r * r.z);
        }
        let m = sys.a_inv[i];
        let stored =
            glam::DMat3::from_cols_array(&[m[0], m[3], m[4], m[3], m[1], m[5], m[4], m[5], m[2]]);
        let singular = sys.a_singular.iter().any(|&(k, _)| k as usize == i);
        if sys.rotation.has_reaction() && !singular {
            let err = (stored * a - glam::DMat3::IDENTITY).abs().to_cols_array();
            assert!(
                err.iter().all(|&e| e < 1e-9),
                "{label}: A⁻¹ of automaton {i} is not the inverse of its current A"
            );
        }
        let want = stored * spin;
        assert!(
            (spin_of(i) - want).length() <= 1e-12 * scale,
            "{label}: Ω of automaton {i} is {:?}, the scalar sum gives {want:?}",
            spin_of(i)
        );
    }
}
