//! Damping for quasi-static tests (docs/theory.md §7.3). Off by default: wave runs are undamped,
//! and with `Damping::None` the step is bit-identical to the undamped code.
//!
//! * **Pair viscosity** (`Pair`): a viscous force inside the bond force, so Newton's third law
//!   holds exactly (the second end takes the negated value of the same computation) and the
//!   gather stays deterministic. On i, from the half-step velocities of pass C:
//!   `F_v = c_n (n·Δv) n + c_t [Δv⊥ − ½(ω̃_i + ω̃_j) × r]`, `Δv = v_j − v_i`,
//!   with `c = 2ξ √(k m_eff)` per bond, `k_n = S(λ+2G)/r0`, `k_t = 2GS/r0`,
//!   `m_eff = m_i m_j/(m_i + m_j)`. This is the `η dε/dt` of docs/theory.md §7.3 added to σ_ij and
//!   `η dl/dt / r` added to τ_ij with `η = 2ξ r √(k m_eff)/S` (evaluated at r = r0).
//!   Its moment about each centre is `(r/2) × F_v`, as for the elastic force; in mode
//!   `independent` a rotational part `K_v = −[c_rt P_n + c_rb (𝟙 − P_n)] (ω_i − ω_j)` with
//!   `c_r = 2ξ_r √(S r0 c J_eff)` damps relative rotation. Rigid translations and rotations
//!   (Δv = Ω × r, ω̃ = Ω) give exactly zero rates, so they are not damped; momentum and angular
//!   momentum are conserved exactly.
//! * **Local non-viscous damping** (Cundall, `Local`): in each kick the force gets
//!   `−α |F_k| sgn(v_k)` per component (and the moment `−α |M_k| sgn(ω_k)`), with the velocity
//!   at the time of the kick.
//! * **Global mass-proportional damping** (`Global`): in each kick `F − c m v` (and
//!   `M − c J ω`). Damps rigid motion too.
//!
//! Local and global damping act in the kicks only, never on `System::force`: the reaction
//! forces of constrained layers (`probes`) stay `m a − F`, and damping a constrained automaton
//! is undone by its constraint anyway.

use crate::system::System;
use glam::DVec3;

/// The damping of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Damping {
    #[default]
    None,
    /// Pair viscosity, with per-bond coefficients.
    Pair(PairViscosity),
    /// Cundall local non-viscous damping with coefficient α (0 ≤ α < 1).
    Local { alpha: f64 },
    /// Global mass-proportional damping `−c m v` (c in 1/s).
    Global { c: f64 },
}

/// Damping ratios of the pair viscosity and the coefficients they give per bond.
#[derive(Clone, Debug, PartialEq)]
pub struct PairViscosity {
    pub ratio_normal: f64,
    pub ratio_tangential: f64,
    pub ratio_rotational: f64,
    /// Per bond: c_n, c_t (N s m-1), c_rt, c_rb (N m s).
    pub coef: Vec<[f64; 4]>,
}

/// How pass C treats the pair viscosity (a const generic of the gather kernel).
pub const VISC_OFF: u8 = 0;
/// Pair viscosity with ω̃ = 0 in the slip rate (rotation mode `none`).
pub const VISC_NO_SPIN: u8 = 1;
/// Pair viscosity with ω̃ = ω (independent) or Ω (averaged) in the slip rate.
pub const VISC_SPIN: u8 = 2;

impl Damping {
    pub fn name(&self) -> &'static str {
        match self {
            Damping::None => "none",
            Damping::Pair(_) => "pair",
            Damping::Local { .. } => "local",
            Damping::Global { .. } => "global",
        }
    }

    /// One-line description for `mdca check` and the output metadata.
    pub fn describe(&self) -> String {
        match self {
            Damping::None => "none".into(),
            Damping::Pair(p) => format!(
                "pair viscosity, damping ratios normal {}, tangential {}, rotational {}",
                p.ratio_normal, p.ratio_tangential, p.ratio_rotational
            ),
            Damping::Local { alpha } => format!("local non-viscous (Cundall), alpha = {alpha}"),
            Damping::Global { c } => format!("global mass-proportional, c = {c:e} 1/s"),
        }
    }

    /// The pass-C code for this damping in a system of the given rotation mode.
    pub fn visc_code(&self, mode: crate::rotation::RotationMode) -> u8 {
        match self {
            Damping::Pair(_) if mode == crate::rotation::RotationMode::None => VISC_NO_SPIN,
            Damping::Pair(_) => VISC_SPIN,
            _ => VISC_OFF,
        }
    }

    /// Per-bond coefficients of the pair viscosity (empty otherwise).
    pub fn pair_coefficients(&self) -> &[[f64; 4]] {
        match self {
            Damping::Pair(p) => &p.coef,
            _ => &[],
        }
    }
}

impl PairViscosity {
    /// Coefficients for every bond of `sys` (ghost ends take the mass of their source).
    pub fn new(sys: &System, normal: f64, tangential: f64, rotational: f64) -> Self {
        let m = &sys.material;
        let (kn_mod, g2) = (m.p_wave_modulus(), 2.0 * m.shear_modulus);
        let (ct, cb) = (sys.rotation.c_t, sys.rotation.c_b);
        let n = sys.n_real;
        let real = |j: usize| {
            if j < n {
                j
            } else {
                sys.ghosts[j - n].source as usize
            }
        };
        let reduced = |a: f64, b: f64| {
            // From inverse masses: m_eff = 1/(1/m_i + 1/m_j).
            1.0 / (a + b)
        };
        let coef = sys
            .ends()
            .iter()
            .enumerate()
            .map(|(b, e)| {
                let (i, j) = (e[0] as usize, real(e[1] as usize));
                let (r0, s) = (sys.r0[b], sys.area[b]);
                let m_eff = reduced(sys.inv_mass[i], sys.inv_mass[j]);
                let j_eff = reduced(sys.inv_inertia[i], sys.inv_inertia[j]);
                [
                    2.0 * normal * (s * kn_mod / r0 * m_eff).sqrt(),
                    2.0 * tangential * (s * g2 / r0 * m_eff).sqrt(),
                    2.0 * rotational * (s * r0 * ct * j_eff).sqrt(),
                    2.0 * rotational * (s * r0 * cb * j_eff).sqrt(),
                ]
            })
            .collect();
        PairViscosity {
            ratio_normal: normal,
            ratio_tangential: tangential,
            ratio_rotational: rotational,
            coef,
        }
    }
}

/// Viscous force on i, its moment about each centre and the rotational viscous moment on i,
/// for pair vector r, relative velocity Δv = v_j − v_i and the rotation rates of both ends.
/// `spin` (ω̃ in the slip) and `own` (rotational part) are constants of the calling kernel.
#[inline(always)]
pub fn pair_viscous(
    c: &[f64; 4],
    r: DVec3,
    dv: DVec3,
    wi: DVec3,
    wj: DVec3,
    spin: bool,
    own: bool,
) -> (DVec3, DVec3, DVec3) {
    let inv_len2 = 1.0 / r.length_squared();
    // n (n·Δv) = r (r·Δv)/r².
    let normal = r * (r.dot(dv) * inv_len2);
    let mut slip = dv - normal;
    if spin {
        slip -= (wi + wj).cross(r) * 0.5;
    }
    let f = normal * c[0] + slip * c[1];
    let arm = (r * 0.5).cross(f);
    let k = if own {
        let dw = wi - wj;
        let twist = r * (r.dot(dw) * inv_len2);
        -(twist * c[2] + (dw - twist) * c[3])
    } else {
        DVec3::ZERO
    };
    (f, arm, k)
}

/// Largest stable time step with damping, from the undamped Gershgorin bound ω_max and a
/// bound γ_max on the damping rates (row sums of the damping matrix, like the stiffness
/// bound): central differences with a damping ratio ξ = γ/(2ω) are stable for
/// `Δt ≤ (2/ω)(√(1+ξ²) − ξ) = 2/(γ/2 + √(ω² + γ²/4))`. Local damping (α < 1) only scales
/// forces down and keeps the undamped limit.
pub fn dt_limit(sys: &System, omega_max: f64) -> f64 {
    let gamma = damping_rate_bound(sys);
    2.0 / (0.5 * gamma + (omega_max * omega_max + 0.25 * gamma * gamma).sqrt())
}

/// Upper bound on the damping rates γ (1/s) of the assembly.
pub fn damping_rate_bound(sys: &System) -> f64 {
    match &sys.damping {
        Damping::None | Damping::Local { .. } => 0.0,
        Damping::Global { c } => *c,
        Damping::Pair(p) => {
            let own = sys.rotation.mode.has_own_dof();
            let mut g: f64 = 0.0;
            for i in 0..sys.n_real {
                let (mut gt, mut gr) = (0.0, 0.0);
                for (b, _) in sys.bonds_of(i) {
                    let c = &p.coef[b];
                    let q = 0.5 * sys.r0[b];
                    gt += c[0].max(c[1]);
                    gr += q * q * c[1] + c[2].max(c[3]);
                }
                g = g.max(2.0 * gt * sys.inv_mass[i]);
                if own {
                    g = g.max(2.0 * gr * sys.inv_inertia[i]);
                }
            }
            g
        }
    }
}

/// Per component: f − α |f| sgn(v), with sgn(0) = 0.
#[inline(always)]
fn local(f: DVec3, v: DVec3, alpha: f64) -> DVec3 {
    let d = |f: f64, v: f64| {
        if v > 0.0 {
            f - alpha * f.abs()
        } else if v < 0.0 {
            f + alpha * f.abs()
        } else {
            f
        }
    };
    DVec3::new(d(f.x, v.x), d(f.y, v.y), d(f.z, v.z))
}

/// Whether the damping acts in the kicks (local and global damping).
pub fn kicks(d: &Damping) -> bool {
    matches!(d, Damping::Local { .. } | Damping::Global { .. })
}

/// Which half kick: the one leaving a full step (before the drift) or the one arriving at
/// the next (after the force evaluation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HalfKick {
    Leaving,
    Arriving,
}

/// Work done by the damping impulse h·d of a half kick, per component: the impulse times
/// the mean velocity across it. The kick is split as damping then force when leaving a full
/// step and as force then damping when arriving, so that the force impulses and the drift
/// between them form an undamped velocity-Verlet step (`energy`); v is the velocity before
/// the kick, f the force, hm = h/m.
#[inline(always)]
fn impulse_work(d: DVec3, f: DVec3, v: DVec3, hm: f64, h: f64, half: HalfKick) -> DVec3 {
    let before = match half {
        HalfKick::Leaving => v,
        HalfKick::Arriving => v + f * hm,
    };
    d * (before + d * (0.5 * hm)) * h
}

/// A local-damping half kick of one velocity: the new velocity and the damping work per
/// component.
#[inline(always)]
fn kicked_local(f: DVec3, v: DVec3, im: f64, h: f64, alpha: f64, half: HalfKick) -> (DVec3, DVec3) {
    let g = local(f, v, alpha);
    let hm = h * im;
    (v + g * hm, impulse_work(g - f, f, v, hm, h, half))
}

/// A global-damping half kick of one velocity (F − c m v), as `kicked_local`.
#[inline(always)]
fn kicked_global(f: DVec3, v: DVec3, im: f64, h: f64, c: f64, half: HalfKick) -> (DVec3, DVec3) {
    let d = v * (-c / im);
    (
        v + (f * im - v * c) * h,
        impulse_work(d, f, v, h * im, h, half),
    )
}

/// The damping work per component of one automaton's half kick (translation with the
/// inverse mass, rotation with the inverse inertia); zero for a damping outside the kicks.
pub fn kick_work(d: &Damping, f: DVec3, v: DVec3, im: f64, h: f64, half: HalfKick) -> DVec3 {
    match *d {
        Damping::Local { alpha } => kicked_local(f, v, im, h, alpha, half).1,
        Damping::Global { c } => kicked_global(f, v, im, h, c, half).1,
        Damping::None | Damping::Pair(_) => DVec3::ZERO,
    }
}

/// A damped half kick `v += h F_damped/m` (and ω), for local and global damping. Returns the
/// work done by the damping impulses on all real automata (unweighted, ≤ 0 up to round-off;
/// `parts`: at least `soa::chunks(n)` partial sums), or None (and does nothing) when the
/// damping does not act in the kicks.
pub fn kick(sys: &mut System, h: f64, half: HalfKick, parts: &mut [f64]) -> Option<f64> {
    let n = sys.n_real;
    let own = sys.rotation.mode.has_own_dof();
    let sum = |w: DVec3| w.x + w.y + w.z;
    match sys.damping {
        Damping::Local { alpha } => {
            let (f, im) = (&sys.force, &sys.inv_mass);
            let mut work = crate::soa::par_map_sum(&mut sys.vel, n, parts, |i, v| {
                let (v, w) = kicked_local(f.get(i), v, im[i], h, alpha, half);
                (v, sum(w))
            });
            if own {
                let (m, ij) = (&sys.moment, &sys.inv_inertia);
                work += crate::soa::par_map_sum(&mut sys.omega, n, parts, |i, w| {
                    let (w, e) = kicked_local(m.get(i), w, ij[i], h, alpha, half);
                    (w, sum(e))
                });
            }
            Some(work)
        }
        Damping::Global { c } => {
            let (f, im) = (&sys.force, &sys.inv_mass);
            let mut work = crate::soa::par_map_sum(&mut sys.vel, n, parts, |i, v| {
                let (v, w) = kicked_global(f.get(i), v, im[i], h, c, half);
                (v, sum(w))
            });
            if own {
                let (m, ij) = (&sys.moment, &sys.inv_inertia);
                work += crate::soa::par_map_sum(&mut sys.omega, n, parts, |i, w| {
                    let (w, e) = kicked_global(m.get(i), w, ij[i], h, c, half);
                    (w, sum(e))
                });
            }
            Some(work)
        }
        Damping::None | Damping::Pair(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_motion_has_no_viscous_force() {
        let c = [3.0, 2.0, 1.5, 0.5];
        let r = DVec3::new(1e-3, 2e-4, -3e-4);
        let w = DVec3::new(10.0, -20.0, 5.0);
        // Rigid rotation: Δv = Ω × r, ω_i = ω_j = Ω.
        let (f, arm, k) = pair_viscous(&c, r, w.cross(r), w, w, true, true);
        assert!(f.length() < 1e-18 && arm.length() < 1e-21 && k == DVec3::ZERO);
        // A stretch along the pair pulls i towards j.
        let (f, _, _) = pair_viscous(&c, r, r * 10.0, DVec3::ZERO, DVec3::ZERO, true, true);
        assert!(f.dot(r) > 0.0 && (f - r * 30.0).length() < 1e-12);
    }

    #[test]
    fn local_damping_opposes_the_velocity() {
        let f = DVec3::new(1.0, -2.0, 3.0);
        let d = local(f, DVec3::new(1.0, 1.0, 0.0), 0.5);
        assert_eq!(d, DVec3::new(0.5, -3.0, 3.0));
    }
}
