//! `mca_elastic`: the many-body elastic MCA law (docs/theory.md §1.4–1.8, §2.4, §3).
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
//! * Cosserat (docs/theory.md §3d): ω̃ = Ω (the averaged macro-rotation) in Δl, plus the couple
//!   increment `(2α_c/r) Δl_c`, `Δl_c = −(r/2)[(φ̇_i − Ω_i) + (φ̇_j − Ω_j)] Δt × n`; φ̇ (the own
//!   DOF in `omega`) drives Δφ and the Euler equation as in mode (b). α_c = G is mode (b).
//! * Force on i `F_ij = S (σ n + τ)`; moments `M_i = q_ij n × F + K`, `M_j = q_ji n × F − K`.
//!
//! This file holds the law for one bond (`bond_force`, `bond_energy`, the rotations of the
//! stored vectors); `kernels` applies it to a whole system, pass by pass.

use crate::system::System;
use glam::DVec3;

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

/// Elastic energy stored in one bond: normal, shear and relative rotation (docs/theory.md §2.4).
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
