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

// What needs a whole `System` (the coefficients per bond, the rate bound, the damped kick)
// is in `system::damped`, so that this module does not depend on `System`.

use glam::DVec3;

/// The damping of a run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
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
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairViscosity {
    pub ratio_normal: f64,
    pub ratio_tangential: f64,
    pub ratio_rotational: f64,
    /// Per bond: c_n, c_t (N s m-1), c_rt, c_rb (N m s).
    #[serde(deserialize_with = "crate::soa::exact")]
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

/// Whether the damping acts in the kicks (local and global damping; `System::damped_kick`).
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
pub(crate) fn kicked_local(
    f: DVec3,
    v: DVec3,
    im: f64,
    h: f64,
    alpha: f64,
    half: HalfKick,
) -> (DVec3, DVec3) {
    let g = local(f, v, alpha);
    let hm = h * im;
    (v + g * hm, impulse_work(g - f, f, v, hm, h, half))
}

/// A global-damping half kick of one velocity (F − c m v), as `kicked_local`.
#[inline(always)]
pub(crate) fn kicked_global(
    f: DVec3,
    v: DVec3,
    im: f64,
    h: f64,
    c: f64,
    half: HalfKick,
) -> (DVec3, DVec3) {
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
