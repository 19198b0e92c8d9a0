//! Standing Bloch modes off [001] (along [110] and [111]) of periodic blocks oscillate at
//! the frequency of the Bloch analysis (tests/waves_common/bloch.rs).

mod common;
mod waves_common;

use glam::DVec3;
use mdca::boundary::Constraints;
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Lattice, LatticeSpec, Packing};
use mdca::rotation::RotationMode;
use mdca::system::System;
use std::f64::consts::{PI, SQRT_2};
use waves_common::*;

// ---------------------------------------------------------------------------------------
// Standing Bloch modes off [001].

/// The measured ω² of one standing Bloch mode of a periodic block, started undeformed with
/// the velocity v = V e cos(k·x) (an initial displacement would not do: the shear stress τ
/// is built from the motion, not from positions), from its amplitude a_n = Σ (u_i·e)
/// cos(k·x_i) over the steps. Velocity Verlet on a single linear mode satisfies
/// a_{n+1} + a_{n−1} = (2 − ω²Δt²) a_n exactly, so ω² = 2(1 − c)/Δt² with c the
/// least-squares ratio (a_{n+1} + a_{n−1})/(2a_n): free of any time-step error.
fn standing_mode_omega2(
    packing: Packing,
    mode: RotationMode,
    layers: usize,
    k: DVec3,
    e: DVec3,
    steps: usize,
) -> f64 {
    standing_mode_with_rotation(packing, mode, layers, k, e, None, steps)
}

/// `standing_mode_omega2` for a mode whose rotation about `axis` is `ratio` times its
/// displacement (complex Bloch amplitudes: θ = Re(ratio·U e^{ik·x})), started with the
/// matching angular velocity.
fn standing_mode_with_rotation(
    packing: Packing,
    mode: RotationMode,
    layers: usize,
    k: DVec3,
    e: DVec3,
    rotation_of_mode: Option<(DVec3, C)>,
    steps: usize,
) -> f64 {
    let spec = LatticeSpec {
        packing,
        size: D,
        origin: DVec3::ZERO,
        layers: [layers; 3],
        faces: [[FaceTopology::Periodic; 2]; 3],
    };
    let lat = Lattice::build(&spec).expect("lattice");
    let mut sys = System::from_lattice(&lat, steel(), rotation(packing, mode));
    let x0: Vec<DVec3> = (0..sys.n_real).map(|i| sys.pos.get(i)).collect();
    // Strain ~ V0/c ≈ 2e-7: the law's geometric terms stay below 1e-9.
    for (i, x) in x0.iter().enumerate() {
        let phase = k.dot(*x);
        sys.vel.set(i, e * (V0 * phase.cos()));
        if let Some((axis, t)) = rotation_of_mode {
            sys.omega
                .set(i, axis * (V0 * (t.re * phase.cos() - t.im * phase.sin())));
        }
    }
    let dt = COURANT * D / steel().vp();
    let mut sim = Simulation::new(sys, Constraints::default(), Vec::new(), dt);
    let amplitude = |s: &System| -> f64 {
        x0.iter()
            .enumerate()
            .map(|(i, x)| (s.pos.get(i) - *x).dot(e) * k.dot(*x).cos())
            .sum()
    };
    let mut a = vec![amplitude(&sim.sys)];
    for _ in 0..steps {
        sim.step().unwrap();
        a.push(amplitude(&sim.sys));
    }
    let (mut num, mut den) = (0.0, 0.0);
    for n in 1..steps {
        num += a[n] * (a[n + 1] + a[n - 1]);
        den += 2.0 * a[n] * a[n];
    }
    2.0 * (1.0 - num / den) / (dt * dt)
}

/// Plane waves along [110] and [111] of the cubic and FCC lattices, without rotation and with
/// the averaged rotation (no own rotational degree of freedom, so each polarisation that the
/// direction's symmetry makes pure is one mode): the block's standing modes oscillate at the
/// Bloch model's frequency, whose long-wave limit is the continuum's (ρω²/k² → λ + 2G for
/// P; G with the averaged rotation, 2G without, for S). Tolerances: 1e-8 on ω². The measured
/// ω² has no time-step error, and the small amplitude keeps the law's nonlinear terms below
/// 1e-9; what is left is rounding: displacements of ~1e-10 m read from positions of ~1e-2 m
/// carry 1e-8 relative error each, averaged over 512 automata and 200 steps to ~3e-11, and
/// 1 − c ≈ ω²Δt²/2 ≈ 0.01–0.05 amplifies that by up to 100, to ~3e-9 (measured: ≤ 2.4e-10).
/// The long-wave limit holds to 1e-4 at k d = 1e-3, where the lattice correction is
/// O((kd)²) = 1e-6. The modes are short (kd ≈ 1.1 to 1.6), where
/// the lattice's frequency differs from the continuum's by several per cent, so a
/// dispersion-free or mis-oriented lattice fails.
#[test]
fn standing_modes_off_001_oscillate_at_the_bloch_frequency() {
    let m = steel();
    let (g, lam, rho) = (m.shear_modulus, m.lambda(), m.density);
    let mut checked = 0;
    for packing in [Packing::Cubic, Packing::Fcc] {
        for mode in [RotationMode::None, RotationMode::Averaged] {
            let model = BlochModel::new(packing, D, m, rotation(packing, mode));
            let s_modulus = if mode == RotationMode::None {
                2.0 * g
            } else {
                g
            };
            for (label, k, e) in off_axis_modes(packing, mode) {
                let modulus = if k.cross(e).length() > 0.0 {
                    s_modulus
                } else {
                    lam + 2.0 * g
                };
                // e is an eigenvector of the u block: K e = ω² m e.
                let ke = |km: &[[C; 6]; 6]| {
                    DVec3::from_array(std::array::from_fn(|r| {
                        (0..3).map(|c| km[r][c].re * e[c]).sum::<f64>()
                    }))
                };
                let km = model.matrix(k);
                let v = ke(&km);
                let omega2_lat = v.dot(e) / model.mass;
                assert!(
                    (v - e * v.dot(e)).length() < 1e-9 * v.length(),
                    "{label}: the polarisation is not a mode of the Bloch model"
                );
                let imag: f64 = (0..3)
                    .flat_map(|r| (0..3).map(move |c| (r, c)))
                    .map(|(r, c)| km[r][c].im.abs())
                    .fold(0.0, f64::max);
                assert!(imag < 1e-9 * v.length(), "{label}: complex u block");
                let long = k.normalize() * (1e-3 / D);
                let c2_long = ke(&model.matrix(long)).dot(e) / model.mass / long.length_squared();
                let omega2 = standing_mode_omega2(packing, mode, STANDING_LAYERS, k, e, 200);
                assert_standing_mode(&label, omega2, omega2_lat, c2_long * rho, modulus, k);
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 24);
}

/// Layers per axis of the periodic blocks of the standing-mode tests.
const STANDING_LAYERS: usize = 8;

/// The pure modes along [110] and [111] (label, k, polarisation), one wavelength across
/// the periodic block along each axis the wave crosses.
fn off_axis_modes(packing: Packing, mode: RotationMode) -> Vec<(String, DVec3, DVec3)> {
    let k_unit = 2.0 * PI / (STANDING_LAYERS as f64 * packing.layer_spacing(D));
    let (s2, s3, s6) = (1.0 / SQRT_2, 1.0 / 3f64.sqrt(), 1.0 / 6f64.sqrt());
    let modes = [
        (
            "[110]",
            DVec3::new(1.0, 1.0, 0.0),
            "P",
            DVec3::new(s2, s2, 0.0),
        ),
        (
            "[110]",
            DVec3::new(1.0, 1.0, 0.0),
            "S [1-10]",
            DVec3::new(s2, -s2, 0.0),
        ),
        ("[110]", DVec3::new(1.0, 1.0, 0.0), "S [001]", DVec3::Z),
        ("[111]", DVec3::ONE, "P", DVec3::splat(s3)),
        ("[111]", DVec3::ONE, "S [1-10]", DVec3::new(s2, -s2, 0.0)),
        (
            "[111]",
            DVec3::ONE,
            "S [11-2]",
            DVec3::new(1.0, 1.0, -2.0) * s6,
        ),
    ];
    modes
        .into_iter()
        .map(|(dir_name, dir, pol_name, e)| {
            (
                format!("{packing:?} {mode:?} {dir_name} {pol_name}"),
                dir * k_unit,
                e,
            )
        })
        .collect()
}

/// A standing mode's measured ω² against the Bloch model's (1e-8), the model's long-wave
/// modulus ρω²/k² against the continuum's (1e-4), and the mode short enough that the lattice
/// differs from the continuum (by more than 1 %).
fn assert_standing_mode(
    label: &str,
    omega2: f64,
    omega2_lat: f64,
    long_wave_modulus: f64,
    modulus: f64,
    k: DVec3,
) {
    let dt = COURANT * D / steel().vp();
    let continuum = modulus / steel().density * k.length_squared();
    println!(
        "{label}: ω²·Δt²/2 = {:.4e}, measured/Bloch − 1 = {:.1e}, Bloch/continuum − 1 = {:.3e}",
        omega2 * dt * dt / 2.0,
        omega2 / omega2_lat - 1.0,
        omega2_lat / continuum - 1.0
    );
    assert!(
        (long_wave_modulus / modulus - 1.0).abs() < 1e-4,
        "{label}: long-wave ρω²/k² = {long_wave_modulus:.4e} Pa, continuum {modulus:.4e} Pa"
    );
    assert!(
        (omega2 / omega2_lat - 1.0).abs() < 1e-8,
        "{label}: ω² = {omega2:.6e} against the Bloch model's {omega2_lat:.6e}"
    );
    assert!(
        (omega2_lat / continuum - 1.0).abs() > 1e-2,
        "{label}: the mode is too long to tell the lattice from the continuum"
    );
}

/// The same for the modes with an own rotational degree of freedom (independent, and the
/// micro-rotation of cosserat with α_c = G/4): along [110] and [111] the P mode is pure and
/// each S mode couples u_e with the rotation about k × e only. Each pair is the 2×2 Bloch
/// problem [a − mω², b; b*, c − Jω²] (a, c real, b from the model's u–θ block); the
/// block starts with the acoustic eigenvector θ/u = −(a − mω²)/b, so that only the
/// acoustic mode rings. Long-wave limits: λ + 2G for P and G for S (the acoustic branch
/// of both modes tends to vs). Tolerances as in the test above.
#[test]
fn standing_modes_off_001_with_own_rotation_oscillate_at_the_bloch_frequency() {
    let m = steel();
    let (g, lam, rho) = (m.shear_modulus, m.lambda(), m.density);
    let mut checked = 0;
    for packing in [Packing::Cubic, Packing::Fcc] {
        for mode in [RotationMode::Independent, RotationMode::Cosserat] {
            let model = BlochModel::new(packing, D, m, rotation(packing, mode));
            for (label, k, e) in off_axis_modes(packing, mode) {
                let along = k_axis_pair(k, e);
                let modulus = if along.is_none() { lam + 2.0 * g } else { g };
                let solve = |k: DVec3| -> (f64, Option<(DVec3, C)>) {
                    let km = model.matrix(k);
                    let block = |r: usize, c: usize, x: DVec3, y: DVec3| -> C {
                        let mut sum = C::default();
                        for p in 0..3 {
                            for q in 0..3 {
                                sum = sum + km[r + p][c + q] * (x[p] * y[q]);
                            }
                        }
                        sum
                    };
                    let a = block(0, 0, e, e).re;
                    let Some(ax) = along else {
                        let coupling = [DVec3::X, DVec3::Y, DVec3::Z]
                            .into_iter()
                            .map(|axis| block(3, 0, axis, e).abs())
                            .fold(0.0, f64::max);
                        assert!(coupling < 1e-9 * a, "{label}: P couples to rotation");
                        return (a / model.mass, None);
                    };
                    let (b, c) = (block(0, 3, e, ax), block(3, 3, ax, ax).re);
                    let (mass, j) = (model.mass, model.inertia);
                    let tr = a * j + c * mass;
                    let det = a * c - (b * b.conj()).re;
                    let w2 =
                        (tr - (tr * tr - 4.0 * mass * j * det).max(0.0).sqrt()) / (2.0 * mass * j);
                    // θ/u = −(a − mω²)/b.
                    let t = b.conj() * (-(a - mass * w2) / (b * b.conj()).re);
                    (w2, Some((ax, t)))
                };
                let (omega2_lat, rot) = solve(k);
                let long = k.normalize() * (1e-3 / D);
                let c2_long = solve(long).0 / long.length_squared();
                let omega2 =
                    standing_mode_with_rotation(packing, mode, STANDING_LAYERS, k, e, rot, 200);
                assert_standing_mode(&label, omega2, omega2_lat, c2_long * rho, modulus, k);
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 24);
}

/// The rotation axis that a shear mode of polarisation e along dir couples to (dir × e,
/// normalised), or None for the longitudinal mode.
fn k_axis_pair(dir: DVec3, e: DVec3) -> Option<DVec3> {
    let ax = dir.cross(e);
    (ax.length() > 1e-9 * dir.length()).then(|| ax.normalize())
}
