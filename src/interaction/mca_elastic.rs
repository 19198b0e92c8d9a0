//! `mca_elastic`: the many-body elastic MCA law (physics.md §1.4–1.8, §2.4, §3).
//!
//! * Normal specific force, explicit volumetric-strain form (no lagged mean stress):
//!   `σ_ij = 2G ε_ij + λ (εv_i + εv_j)/2`, `ε_ij = (r_ij − r0)/r0`,
//!   `εv_i = (1/V_i) Σ_j q0 S ε_ij`. It is evaluated in total (secant) form, which is the
//!   sum of the hypoelastic increments of §1.5 for identical automata, without drift.
//! * Tangential specific force, incremental and objective:
//!   `Δτ = (2G/r) Δl`, `Δl = [ (v_j − v_i)⊥ − (q_ij ω̃_i + q_ji ω̃_j) × n ] Δt`, with the stored
//!   τ rotated with the pair axis and by the mean spin before the increment is added.
//! * Relative-rotation moment (independent mode): `K_ij = −S r [c_t P_n + c_b (𝟙 − P_n)] Δφ`,
//!   `Δφ = ∫ (ω_i − ω_j) dt`, rotated like τ.
//! * Cosserat (physics.md §3d): ω̃ = Ω (the averaged macro-rotation) in Δl, plus the couple
//!   increment `(2α_c/r) Δl_c`, `Δl_c = −(r/2)[(φ̇_i − Ω_i) + (φ̇_j − Ω_j)] Δt × n`; φ̇ (the own
//!   DOF in `omega`) drives Δφ and the Euler equation as in mode (b). α_c = G is mode (b).
//! * Force on i `F_ij = S (σ n + τ)`; moments `M_i = q_ij n × F + K`, `M_j = q_ji n × F − K`.
//!
//! Kernels follow the compute-per-bond, gather-per-automaton pattern: each pass writes only
//! its own element, so results do not depend on the number of threads. Forces are
//! recomputed per automaton from the bond state instead of being buffered per bond, which
//! keeps the memory per automaton low.

use crate::rotation::RotationMode;
use crate::simd::{LANES, Lanes, Vec3s};
use crate::system::{SECOND_END, System};
use glam::DVec3;
use multiversion::multiversion;
use rayon::prelude::*;

/// Material constants the kernels need.
#[derive(Clone, Copy, Debug)]
pub struct ElasticParams {
    pub shear_modulus: f64,
    /// Coefficient of the volumetric strain: λ, or λ* in plane stress.
    pub lambda: f64,
    pub c_t: f64,
    pub c_b: f64,
}

impl ElasticParams {
    pub fn of(sys: &System) -> Self {
        ElasticParams {
            shear_modulus: sys.material.shear_modulus,
            lambda: sys.normal_law_lambda(),
            c_t: sys.rotation.c_t,
            c_b: sys.rotation.c_b,
        }
    }
}

/// Marker for the three kernel passes of one force evaluation.
pub struct StepKernels;

const MIN_LEN: usize = 512;

const MODE_NONE: u8 = 0;
const MODE_INDEPENDENT: u8 = 1;
const MODE_AVERAGED: u8 = 2;
const MODE_COSSERAT: u8 = 3;

fn mode_code(m: RotationMode) -> u8 {
    match m {
        RotationMode::None => MODE_NONE,
        RotationMode::Independent => MODE_INDEPENDENT,
        RotationMode::Averaged => MODE_AVERAGED,
        RotationMode::Cosserat => MODE_COSSERAT,
    }
}

#[inline(always)]
fn pair_vector(pos: &[DVec3], shifts: &[DVec3; 27], ends: [u32; 2], image: u8) -> DVec3 {
    pos[ends[1] as usize] + shifts[image as usize] - pos[ends[0] as usize]
}

/// Rotate x by the rotation that takes unit vector a to unit vector b (Rodrigues).
#[inline(always)]
pub fn rotate_from_to(x: DVec3, a: DVec3, b: DVec3) -> DVec3 {
    let k = a.cross(b);
    let kx = k.cross(x);
    x + kx + k.cross(kx) / (1.0 + a.dot(b))
}

/// Rotate x about unit axis n by a small angle (4th-order accurate sine and cosine).
#[inline(always)]
pub fn rotate_about(x: DVec3, n: DVec3, angle: f64) -> DVec3 {
    let a2 = angle * angle;
    let sin = angle * (1.0 - a2 / 6.0);
    let one_minus_cos = 0.5 * a2 * (1.0 - a2 / 12.0);
    let nx = n.cross(x);
    x + nx * sin + n.cross(nx) * one_minus_cos
}

/// Bonds per task of the parallel bond passes (a multiple of the SIMD width).
const BOND_CHUNK: usize = 4096;

/// Read-only inputs of the bond-update kernel.
struct BondUpdateInputs<'a> {
    pos: &'a [DVec3],
    vel: &'a [DVec3],
    omega: &'a [DVec3],
    omega_macro: &'a [DVec3],
    ends: &'a [[u32; 2]],
    image: &'a [u8],
    shifts: &'a [DVec3; 27],
    r0: &'a [f64],
    area: &'a [f64],
    dt: f64,
    g2: f64,
    alpha2: f64,
    micro_share: f64,
}

/// Bond state of one chunk, written by the bond-update kernel (`phi` and `couple` are empty
/// in the modes that do not keep them).
struct BondChunk<'a> {
    first: usize,
    tau: &'a mut [DVec3],
    phi: &'a mut [DVec3],
    couple: &'a mut [DVec3],
    stretch: &'a mut [f64],
}

/// Bond ids of the N lanes starting at `first + c`; lanes past the chunk repeat its last
/// bond (computed, never stored).
#[inline(always)]
fn lane_ids<const N: usize>(first: usize, c: usize, len: usize) -> [usize; N] {
    let mut ids = [0usize; N];
    for (l, id) in ids.iter_mut().enumerate() {
        *id = first + (c + l).min(len - 1);
    }
    ids
}

/// Rotate x about unit axis n by a small angle, N lanes (the same operations as
/// `rotate_about`).
#[inline(always)]
fn rotate_about_lanes<const N: usize>(x: Vec3s<N>, n: Vec3s<N>, angle: Lanes<N>) -> Vec3s<N> {
    let a2 = angle * angle;
    let sin = angle * (1.0 - a2 / 6.0);
    let one_minus_cos = 0.5 * a2 * (1.0 - a2 / 12.0);
    let nx = n.cross(x);
    x + nx * sin + n.cross(nx) * one_minus_cos
}

/// Pass B for one chunk of bonds, N at a time: rotate and increment τ (and Δφ, τ_c), and
/// store the stretch ½S(r − r0) of each bond for the volumetric strain.
#[multiversion(targets("x86_64+avx2"))]
fn update_bond_chunk<const MODE: u8, const N: usize>(inp: &BondUpdateInputs, out: BondChunk) {
    let len = out.tau.len();
    let dt = inp.dt;
    let mut c = 0;
    while c < len {
        let ids: [usize; N] = lane_ids(out.first, c, len);
        let i: [usize; N] = ids.map(|b| inp.ends[b][0] as usize);
        let j: [usize; N] = ids.map(|b| inp.ends[b][1] as usize);
        let r = Vec3s::<N>::from_fn(|l| {
            inp.pos[j[l]] + inp.shifts[inp.image[ids[l]] as usize] - inp.pos[i[l]]
        });
        let du = (Vec3s::gather(inp.vel, &j) - Vec3s::gather(inp.vel, &i)) * dt;
        let length = r.length();
        let n = r * length.recip();
        // The axis before the drift is r − Δu (no stored normal needed). The increment
        // uses the mid-step vector r − Δu/2, which keeps it second order (an end-of-step
        // axis leaves an O(Δt²) error per step in a rotating pair).
        let n_old = (r - du).normalize();
        let r_mid = r - du * 0.5;
        let (wi, wj) = match MODE {
            MODE_NONE => (Vec3s::zero(), Vec3s::zero()),
            MODE_COSSERAT => (
                Vec3s::gather(inp.omega_macro, &i),
                Vec3s::gather(inp.omega_macro, &j),
            ),
            _ => (Vec3s::gather(inp.omega, &i), Vec3s::gather(inp.omega, &j)),
        };
        let mut w_sum = wi + wj;
        // Δl = Δu⊥ − (r/2)(ω̃_i + ω̃_j)Δt × n at mid-step.
        let inv_len_mid = r_mid.length().recip();
        let dl = du
            - r_mid * (r_mid.dot(du) * inv_len_mid * inv_len_mid)
            - (w_sum * (0.5 * dt)).cross(r_mid);
        // Cosserat couple slip −(r/2)((φ̇_i − Ω_i) + (φ̇_j − Ω_j))Δt × n.
        let mut dl_couple = Vec3s::zero();
        let mut micro = (Vec3s::zero(), Vec3s::zero());
        if MODE == MODE_COSSERAT || MODE == MODE_INDEPENDENT {
            micro = (Vec3s::gather(inp.omega, &i), Vec3s::gather(inp.omega, &j));
        }
        if MODE == MODE_COSSERAT {
            let micro_sum = micro.0 + micro.1;
            dl_couple = -((micro_sum - w_sum) * (0.5 * dt)).cross(r_mid);
            w_sum += (micro_sum - w_sum) * inp.micro_share;
        }
        // τ ⊥ n_old, so the rotation n_old → n reduces to τ − (τ·n)(n_old + n)/(1 + n_old·n).
        let inv_c1 = (1.0 + n_old.dot(n)).recip();
        let tau = Vec3s::from_fn(|l| out.tau[(c + l).min(len - 1)]);
        let mut t = tau - (n_old + n) * (tau.dot(n) * inv_c1);
        let spin = 0.5 * w_sum.dot(r_mid) * inv_len_mid * dt;
        if MODE != MODE_NONE {
            t = rotate_about_lanes(t, n, spin);
        }
        // Compliance q_ij/(2G) + q_ji/(2G) = r/(2G) at mid-step.
        t += dl * (inp.g2 * inv_len_mid);
        let tau_new = t - n * t.dot(n);
        let stretch =
            Lanes::<N>::from_fn(|l| 0.5 * inp.area[ids[l]] * (length.0[l] - inp.r0[ids[l]]));
        let couple_new = if MODE == MODE_COSSERAT {
            let cpl = Vec3s::from_fn(|l| out.couple[(c + l).min(len - 1)]);
            let mut tc = cpl - (n_old + n) * (cpl.dot(n) * inv_c1);
            tc = rotate_about_lanes(tc, n, spin);
            tc += dl_couple * (inp.alpha2 * inv_len_mid);
            tc - n * tc.dot(n)
        } else {
            Vec3s::zero()
        };
        let phi_new = if MODE == MODE_COSSERAT || MODE == MODE_INDEPENDENT {
            // Δφ has a twist part along n_old, so it takes the full Rodrigues rotation.
            let p = Vec3s::from_fn(|l| out.phi[(c + l).min(len - 1)]);
            let k = n_old.cross(n);
            let kp = k.cross(p);
            let q = rotate_about_lanes(p + kp + k.cross(kp) * inv_c1, n, spin);
            q + (micro.0 - micro.1) * dt
        } else {
            Vec3s::zero()
        };
        for l in 0..N.min(len - c) {
            out.tau[c + l] = tau_new.lane(l);
            out.stretch[c + l] = stretch.0[l];
            if MODE == MODE_COSSERAT {
                out.couple[c + l] = couple_new.lane(l);
            }
            if MODE == MODE_COSSERAT || MODE == MODE_INDEPENDENT {
                out.phi[c + l] = phi_new.lane(l);
            }
        }
        c += N;
    }
}

/// Stretch ½S(r − r0) of one chunk of bonds, N at a time (no bond update).
#[allow(clippy::too_many_arguments)]
#[multiversion(targets("x86_64+avx2"))]
fn stretch_chunk<const N: usize>(
    pos: &[DVec3],
    ends: &[[u32; 2]],
    image: &[u8],
    shifts: &[DVec3; 27],
    r0: &[f64],
    area: &[f64],
    first: usize,
    out: &mut [f64],
) {
    let len = out.len();
    let mut c = 0;
    while c < len {
        let ids: [usize; N] = lane_ids(first, c, len);
        let r = Vec3s::<N>::from_fn(|l| {
            let [i, j] = ends[ids[l]];
            pos[j as usize] + shifts[image[ids[l]] as usize] - pos[i as usize]
        });
        let length = r.length();
        let stretch = Lanes::<N>::from_fn(|l| 0.5 * area[ids[l]] * (length.0[l] - r0[ids[l]]));
        let valid = N.min(len - c);
        out[c..c + valid].copy_from_slice(&stretch.0[..valid]);
        c += N;
    }
}

/// Read-only inputs of the elastic bond-force kernel.
struct BondForceInputs<'a> {
    p: ElasticParams,
    pos: &'a [DVec3],
    eps_v: &'a [f64],
    tau: &'a [DVec3],
    tau_couple: &'a [DVec3],
    phi: &'a [DVec3],
    ends: &'a [[u32; 2]],
    image: &'a [u8],
    shifts: &'a [DVec3; 27],
    r0: &'a [f64],
    area: &'a [f64],
}

/// Pass C1 without pair viscosity for one chunk of bonds, N at a time: F_b and K_b (the
/// same operations as `bond_force`).
#[multiversion(targets("x86_64+avx2"))]
fn bond_force_chunk<const OWN: bool, const COUPLE: bool, const N: usize>(
    inp: &BondForceInputs,
    first: usize,
    force_out: &mut [DVec3],
    moment_out: &mut [DVec3],
) {
    let len = force_out.len();
    let p = &inp.p;
    let mut c = 0;
    while c < len {
        let ids: [usize; N] = lane_ids(first, c, len);
        let i: [usize; N] = ids.map(|b| inp.ends[b][0] as usize);
        let j: [usize; N] = ids.map(|b| inp.ends[b][1] as usize);
        let r = Vec3s::<N>::from_fn(|l| {
            inp.pos[j[l]] + inp.shifts[inp.image[ids[l]] as usize] - inp.pos[i[l]]
        });
        let length = r.length();
        let n = r * length.recip();
        let r0 = Lanes::<N>::from_fn(|l| inp.r0[ids[l]]);
        let area = Lanes::from_fn(|l| inp.area[ids[l]]);
        let eps = (length - r0) / r0;
        let eps_v_sum = Lanes::from_fn(|l| inp.eps_v[i[l]] + inp.eps_v[j[l]]);
        let sigma = 2.0 * p.shear_modulus * eps + 0.5 * p.lambda * eps_v_sum;
        let tau = if COUPLE {
            Vec3s::from_fn(|l| inp.tau[ids[l]] + inp.tau_couple[ids[l]])
        } else {
            Vec3s::from_fn(|l| inp.tau[ids[l]])
        };
        let force = (n * sigma + tau) * area;
        let k = if OWN {
            let phi = Vec3s::from_fn(|l| inp.phi[ids[l]]);
            let twist = n * phi.dot(n);
            -((twist * p.c_t + (phi - twist) * p.c_b) * (area * length))
        } else {
            Vec3s::zero()
        };
        for l in 0..N.min(len - c) {
            force_out[c + l] = force.lane(l);
            if OWN {
                moment_out[c + l] = k.lane(l);
            }
        }
        c += N;
    }
}

impl StepKernels {
    /// Pass A (per real automaton): εv_i from the current positions, and in averaged and
    /// cosserat modes Ω_i (see `rotation_average`). Ghost values are filled by the halo step.
    pub fn strain_and_average(sys: &mut System) {
        Self::stretch(sys);
        Self::volumetric_strain(sys);
        Self::rotation_average(sys);
    }

    /// The stretch ½S(r − r0) of every bond from the current positions.
    pub fn stretch(sys: &mut System) {
        let (pos, ends, image, shifts, r0, area) = (
            &sys.pos,
            &sys.ends,
            &sys.image,
            &sys.image_shifts,
            &sys.r0,
            &sys.area,
        );
        sys.stretch
            .par_chunks_mut(BOND_CHUNK)
            .enumerate()
            .for_each(|(k, out)| {
                stretch_chunk::<LANES>(pos, ends, image, shifts, r0, area, k * BOND_CHUNK, out)
            });
    }

    /// εv_i = (1/V_i) Σ q0 S ε_ij (q0 = r0/2): the bond stretches summed in adjacency order.
    pub fn volumetric_strain(sys: &mut System) {
        let n = sys.n_real;
        let (stretch, inv_v, adj, start) =
            (&sys.stretch, &sys.inv_volume, &sys.adj, &sys.adj_start);
        sys.eps_v[..n]
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_LEN)
            .for_each(|(i, out)| {
                let mut ev = 0.0;
                for &e in &adj[start[i] as usize..start[i + 1] as usize] {
                    ev += stretch[(e & !SECOND_END) as usize];
                }
                *out = ev * inv_v[i];
            });
    }

    /// Averaged and cosserat modes: Ω_i = A⁻¹ Σ r × (v_j − v_i), written into `omega`
    /// (averaged) or `omega_macro` (cosserat); nothing in the other modes.
    pub fn rotation_average(sys: &mut System) {
        if !sys.rotation.mode.uses_average() {
            return;
        }
        let n = sys.n_real;
        let (pos, vel, ends, image, shifts) =
            (&sys.pos, &sys.vel, &sys.ends, &sys.image, &sys.image_shifts);
        let (adj, start, a_inv) = (&sys.adj, &sys.adj_start, &sys.a_inv);
        let target = if sys.rotation.mode == RotationMode::Cosserat {
            &mut sys.omega_macro
        } else {
            &mut sys.omega
        };
        target[..n]
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_LEN)
            .for_each(|(i, out)| {
                let mut l = DVec3::ZERO;
                for &e in &adj[start[i] as usize..start[i + 1] as usize] {
                    let b = (e & !SECOND_END) as usize;
                    let [bi, bj] = ends[b];
                    let r = pair_vector(pos, shifts, ends[b], image[b]);
                    // r_ij × (v_j − v_i) is the same seen from either end.
                    l += r.cross(vel[bj as usize] - vel[bi as usize]);
                }
                let m = a_inv[i];
                *out = DVec3::new(
                    m[0] * l.x + m[3] * l.y + m[4] * l.z,
                    m[3] * l.x + m[1] * l.y + m[5] * l.z,
                    m[4] * l.x + m[5] * l.y + m[2] * l.z,
                );
            });
    }

    /// Pass B (per bond): objective update of τ (and Δφ, τ_c) over one step, and the stretch
    /// of every bond at the new positions. Positions are at the end of the drift,
    /// velocities at the half step, Ω (averaged, cosserat) from `rotation_average`.
    pub fn update_bonds(sys: &mut System, dt: f64) {
        Self::update_bonds_lanes::<LANES>(sys, dt)
    }

    /// Pass B with N bonds per kernel iteration (N = 1 is the scalar reference; every N
    /// gives the same bits).
    pub fn update_bonds_lanes<const N: usize>(sys: &mut System, dt: f64) {
        match mode_code(sys.rotation.mode) {
            MODE_NONE => Self::update_bonds_mode::<MODE_NONE, N>(sys, dt),
            MODE_INDEPENDENT => Self::update_bonds_mode::<MODE_INDEPENDENT, N>(sys, dt),
            MODE_COSSERAT => Self::update_bonds_mode::<MODE_COSSERAT, N>(sys, dt),
            _ => Self::update_bonds_mode::<MODE_AVERAGED, N>(sys, dt),
        }
    }

    fn update_bonds_mode<const MODE: u8, const N: usize>(sys: &mut System, dt: f64) {
        let g = sys.material.shear_modulus;
        let inp = BondUpdateInputs {
            pos: &sys.pos,
            vel: &sys.vel,
            omega: &sys.omega,
            omega_macro: &sys.omega_macro,
            ends: &sys.ends,
            image: &sys.image,
            shifts: &sys.image_shifts,
            r0: &sys.r0,
            area: &sys.area,
            dt,
            g2: 2.0 * g,
            // Cosserat: the symmetric part follows Ω (modulus G), the couple part φ̇ − Ω (α_c).
            alpha2: 2.0 * sys.rotation.alpha_c,
            // The stored τ turns with the micro spin at α_c ≥ G, with the macro spin at
            // α_c = 0, and in between with the blend: exact in both limits (modes b and c),
            // and objective, because a superposed rigid rotation shifts φ̇ and Ω alike.
            micro_share: (sys.rotation.alpha_c / g).min(1.0),
        };
        let chunks = sys
            .tau
            .par_chunks_mut(BOND_CHUNK)
            .zip(sys.stretch.par_chunks_mut(BOND_CHUNK))
            .enumerate();
        match MODE {
            MODE_COSSERAT => chunks
                .zip(sys.phi.par_chunks_mut(BOND_CHUNK))
                .zip(sys.tau_couple.par_chunks_mut(BOND_CHUNK))
                .for_each(|(((k, (tau, stretch)), phi), couple)| {
                    let first = k * BOND_CHUNK;
                    update_bond_chunk::<MODE, N>(
                        &inp,
                        BondChunk {
                            first,
                            tau,
                            phi,
                            couple,
                            stretch,
                        },
                    )
                }),
            MODE_INDEPENDENT => chunks.zip(sys.phi.par_chunks_mut(BOND_CHUNK)).for_each(
                |((k, (tau, stretch)), phi)| {
                    let first = k * BOND_CHUNK;
                    let couple = &mut [][..];
                    update_bond_chunk::<MODE, N>(
                        &inp,
                        BondChunk {
                            first,
                            tau,
                            phi,
                            couple,
                            stretch,
                        },
                    )
                },
            ),
            _ => chunks.for_each(|(k, (tau, stretch))| {
                let first = k * BOND_CHUNK;
                let (phi, couple) = (&mut [][..], &mut [][..]);
                update_bond_chunk::<MODE, N>(
                    &inp,
                    BondChunk {
                        first,
                        tau,
                        phi,
                        couple,
                        stretch,
                    },
                )
            }),
        }
    }

    /// Forces and moments of the current state: the per-bond force pass, then the gather.
    pub fn gather_forces(sys: &mut System) {
        Self::bond_forces(sys);
        Self::gather(sys);
    }

    /// Pass C1 (per bond): the force on the first end F_b (normal, tangential, and with pair
    /// viscosity its viscous part) and the relative-rotation moment K_b, each computed once.
    pub fn bond_forces(sys: &mut System) {
        Self::bond_forces_lanes::<LANES>(sys)
    }

    /// Pass C1 with N bonds per kernel iteration (the elastic part; every N gives the same bits).
    pub fn bond_forces_lanes<const N: usize>(sys: &mut System) {
        use crate::damping::{VISC_NO_SPIN, VISC_OFF, VISC_SPIN};
        let visc = sys.damping.visc_code(sys.rotation.mode);
        let couple = !sys.tau_couple.is_empty();
        match (sys.rotation.mode.has_own_dof(), couple, visc) {
            (true, false, VISC_OFF) => Self::elastic_bond_forces::<true, false, N>(sys),
            (true, false, _) => Self::bond_forces_mode::<true, false, VISC_SPIN>(sys),
            (true, true, VISC_OFF) => Self::elastic_bond_forces::<true, true, N>(sys),
            (true, true, _) => Self::bond_forces_mode::<true, true, VISC_SPIN>(sys),
            (_, _, VISC_OFF) => Self::elastic_bond_forces::<false, false, N>(sys),
            (_, _, VISC_NO_SPIN) => Self::bond_forces_mode::<false, false, VISC_NO_SPIN>(sys),
            _ => Self::bond_forces_mode::<false, false, VISC_SPIN>(sys),
        }
    }

    fn elastic_bond_forces<const OWN: bool, const COUPLE: bool, const N: usize>(sys: &mut System) {
        let inp = BondForceInputs {
            p: ElasticParams::of(sys),
            pos: &sys.pos,
            eps_v: &sys.eps_v,
            tau: &sys.tau,
            tau_couple: &sys.tau_couple,
            phi: &sys.phi,
            ends: &sys.ends,
            image: &sys.image,
            shifts: &sys.image_shifts,
            r0: &sys.r0,
            area: &sys.area,
        };
        let forces = sys.bond_force.par_chunks_mut(BOND_CHUNK).enumerate();
        if OWN {
            forces
                .zip(sys.bond_moment.par_chunks_mut(BOND_CHUNK))
                .for_each(|((k, f), m)| {
                    bond_force_chunk::<OWN, COUPLE, N>(&inp, k * BOND_CHUNK, f, m)
                });
        } else {
            forces.for_each(|(k, f)| {
                bond_force_chunk::<OWN, COUPLE, N>(&inp, k * BOND_CHUNK, f, &mut [])
            });
        }
    }

    /// Pass C1 with pair viscosity (quasi-static runs), one bond at a time.
    fn bond_forces_mode<const OWN: bool, const COUPLE: bool, const VISC: u8>(sys: &mut System) {
        let p = ElasticParams::of(sys);
        let (pos, eps_v, tau, phi) = (&sys.pos, &sys.eps_v, &sys.tau, &sys.phi);
        let tau_couple = &sys.tau_couple;
        let (ends, image, shifts, r0, area) =
            (&sys.ends, &sys.image, &sys.image_shifts, &sys.r0, &sys.area);
        let (vel, omega, visc) = (&sys.vel, &sys.omega, sys.damping.pair_coefficients());
        let force_of = |b: usize| {
            let r = pair_vector(pos, shifts, ends[b], image[b]);
            let [bi, bj] = ends[b].map(|x| x as usize);
            let (mut force, _, mut k) = bond_force::<OWN>(
                &p,
                r,
                r0[b],
                area[b],
                eps_v[bi] + eps_v[bj],
                if COUPLE {
                    tau[b] + tau_couple[b]
                } else {
                    tau[b]
                },
                if OWN { phi[b] } else { DVec3::ZERO },
            );
            if VISC != crate::damping::VISC_OFF {
                let (fv, _, kv) = crate::damping::pair_viscous(
                    &visc[b],
                    r,
                    vel[bj] - vel[bi],
                    omega[bi],
                    omega[bj],
                    VISC == crate::damping::VISC_SPIN,
                    OWN,
                );
                force += fv;
                k += kv;
            }
            (force, k)
        };
        if OWN {
            sys.bond_force
                .par_iter_mut()
                .zip(sys.bond_moment.par_iter_mut())
                .enumerate()
                .with_min_len(MIN_LEN)
                .for_each(|(b, (f, k))| (*f, *k) = force_of(b));
        } else {
            sys.bond_force
                .par_iter_mut()
                .enumerate()
                .with_min_len(MIN_LEN)
                .for_each(|(b, f)| *f = force_of(b).0);
        }
    }

    /// Pass C2 (per real automaton): gather the bond forces and moments, in adjacency order.
    /// The moment of F_b about either centre is (r/2) × F_b (q_ij = q_ji = r/2).
    pub fn gather(sys: &mut System) {
        if sys.rotation.mode.has_own_dof() {
            Self::gather_mode::<true>(sys)
        } else {
            Self::gather_mode::<false>(sys)
        }
    }

    fn gather_mode<const OWN: bool>(sys: &mut System) {
        let n = sys.n_real;
        let (pos, ends, image, shifts) = (&sys.pos, &sys.ends, &sys.image, &sys.image_shifts);
        let (bond_force, bond_moment) = (&sys.bond_force, &sys.bond_moment);
        let (adj, start) = (&sys.adj, &sys.adj_start);
        sys.force[..n]
            .par_iter_mut()
            .zip(sys.moment[..n].par_iter_mut())
            .enumerate()
            .with_min_len(MIN_LEN)
            .for_each(|(i, (f_out, m_out))| {
                let mut f = DVec3::ZERO;
                let mut m = DVec3::ZERO;
                for &e in &adj[start[i] as usize..start[i + 1] as usize] {
                    let b = (e & !SECOND_END) as usize;
                    let force = bond_force[b];
                    // Newton's third law exactly: the second end takes the negated force.
                    if e & SECOND_END == 0 {
                        f += force;
                    } else {
                        f -= force;
                    }
                    if OWN {
                        let r = pair_vector(pos, shifts, ends[b], image[b]);
                        let arm = (r * 0.5).cross(force);
                        if e & SECOND_END == 0 {
                            m += arm + bond_moment[b];
                        } else {
                            m += arm - bond_moment[b];
                        }
                    }
                }
                *f_out = f;
                *m_out = if OWN { m } else { DVec3::ZERO };
            });
    }
}

/// Force on i, moment of that force about each centre (q n × F, the same for both ends
/// because q_ij = q_ji = r/2), and the relative-rotation moment K on i.
#[inline(always)]
pub fn bond_force<const OWN: bool>(
    p: &ElasticParams,
    r: DVec3,
    r0: f64,
    area: f64,
    eps_v_sum: f64,
    tau: DVec3,
    phi: DVec3,
) -> (DVec3, DVec3, DVec3) {
    let len = r.length();
    let n = r * (1.0 / len);
    let eps = (len - r0) / r0;
    let sigma = 2.0 * p.shear_modulus * eps + 0.5 * p.lambda * eps_v_sum;
    let force = (n * sigma + tau) * area;
    let arm = (n * (0.5 * len)).cross(force);
    let k = if OWN {
        let twist = n * phi.dot(n);
        -((twist * p.c_t + (phi - twist) * p.c_b) * (area * len))
    } else {
        DVec3::ZERO
    };
    (force, arm, k)
}

/// Elastic energy stored in one bond: normal, shear and relative rotation (physics.md §2.4).
#[inline]
pub fn bond_energy(
    p: &ElasticParams,
    len: f64,
    r0: f64,
    area: f64,
    tau: DVec3,
    phi: Option<DVec3>,
    n: DVec3,
) -> f64 {
    let eps = (len - r0) / r0;
    let normal = p.shear_modulus * area * r0 * eps * eps;
    let shear = area * r0 * tau.length_squared() / (4.0 * p.shear_modulus);
    let rot = phi.map_or(0.0, |ph| {
        let t = ph.dot(n);
        let b2 = (ph - n * t).length_squared();
        0.5 * area * r0 * (p.c_t * t * t + p.c_b * b2)
    });
    normal + shear + rot
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ElasticParams {
        ElasticParams {
            shear_modulus: 80e9,
            lambda: 120e9,
            c_t: 80e9,
            c_b: 40e9,
        }
    }

    #[test]
    fn golden_bond_force() {
        // Hand-computed: r along x stretched by 1e-4, εv sum 2e-4, τ = (0, 1e6, 0), φ = (1e-5, 2e-5, 0).
        let p = params();
        let (d, s) = (1e-3, 1e-6);
        let r = DVec3::new(d * (1.0 + 1e-4), 0.0, 0.0);
        let (f, arm, k) = bond_force::<true>(
            &p,
            r,
            d,
            s,
            2e-4,
            DVec3::new(0.0, 1e6, 0.0),
            DVec3::new(1e-5, 2e-5, 0.0),
        );
        let sigma = 2.0 * 80e9 * 1e-4 + 0.5 * 120e9 * 2e-4;
        assert!((f.x - s * sigma).abs() < 1e-9 * s * sigma);
        assert!((f.y - s * 1e6).abs() < 1e-9);
        // q n × F = (r/2) x̂ × (S τ ŷ) = (r/2) S τ ẑ.
        assert!((arm.z - 0.5 * r.x * s * 1e6).abs() < 1e-15);
        // K = −S r (c_t φ_x x̂ + c_b φ_y ŷ).
        assert!((k.x + s * r.x * 80e9 * 1e-5).abs() < 1e-15);
        assert!((k.y + s * r.x * 40e9 * 2e-5).abs() < 1e-15);
    }

    #[test]
    fn rotations_preserve_length_and_map_axes() {
        let a = DVec3::new(1.0, 0.0, 0.0);
        let b = DVec3::new(0.6, 0.8, 0.0);
        let x = DVec3::new(0.0, 0.0, 2.0);
        assert!((rotate_from_to(x, a, b) - x).length() < 1e-15);
        let y = DVec3::new(0.0, 3.0, 0.0);
        let ry = rotate_from_to(y, a, b);
        assert!((ry - DVec3::new(-2.4, 1.8, 0.0)).length() < 1e-14);
        let z = rotate_about(DVec3::X, DVec3::Z, 1e-3);
        assert!((z - DVec3::new(1e-3f64.cos(), 1e-3f64.sin(), 0.0)).length() < 1e-15);
    }

    #[test]
    fn energy_derivative_is_the_force() {
        // d(energy)/dr of the normal part equals the pair force S·2Gε (εv = 0).
        let p = params();
        let (d, s) = (1e-3, 1e-6);
        let e = |l: f64| bond_energy(&p, l, d, s, DVec3::ZERO, None, DVec3::X);
        let l = d * 1.001;
        let h = 1e-9 * d;
        let de = (e(l + h) - e(l - h)) / (2.0 * h);
        let (f, _, _) = bond_force::<false>(
            &p,
            DVec3::new(l, 0.0, 0.0),
            d,
            s,
            0.0,
            DVec3::ZERO,
            DVec3::ZERO,
        );
        assert!((de - f.x).abs() < 1e-6 * f.x);
    }
}
