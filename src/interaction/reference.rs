//! A plain, serial reference implementation of the `mca_elastic` passes B and C, written
//! straight from docs/theory.md (§1.4–1.7, §3) with no algebraic shortcuts: Rodrigues rotation
//! of the stored vectors, explicit normals, per-bond forces scattered to both ends. The
//! fast kernels are tested against it (tests/reference.rs).

use crate::rotation::RotationMode;
use crate::system::System;
use glam::DVec3;

fn rodrigues(x: DVec3, axis: DVec3, angle: f64) -> DVec3 {
    if angle == 0.0 {
        return x;
    }
    let (s, c) = angle.sin_cos();
    x * c + axis.cross(x) * s + axis * (axis.dot(x) * (1.0 - c))
}

/// Rotation of x by the rotation that takes unit a to unit b (about a × b).
fn rotate_between(x: DVec3, a: DVec3, b: DVec3) -> DVec3 {
    let k = a.cross(b);
    let s = k.length();
    if s < 1e-300 {
        return x;
    }
    rodrigues(x, k / s, s.atan2(a.dot(b)))
}

/// Pass B, reference: update τ (and Δφ) of every bond over one step.
pub fn update_bonds(sys: &mut System, dt: f64) {
    let g = sys.material.shear_modulus;
    let mode = sys.rotation.mode;
    for b in 0..sys.n_bonds() {
        let [i, j] = sys.ends()[b].map(|x| x as usize);
        let r = sys.pair_vector(b);
        let dv = sys.vel.get(j) - sys.vel.get(i);
        let n = r.normalize();
        let r_old = r - dv * dt;
        let n_old = r_old.normalize();
        let r_mid = 0.5 * (r + r_old);
        let n_mid = r_mid.normalize();
        let (q_i, q_j) = (0.5 * r_mid.length(), 0.5 * r_mid.length());
        let cosserat = mode == RotationMode::Cosserat;
        let (wi, wj) = match mode {
            RotationMode::None => (DVec3::ZERO, DVec3::ZERO),
            RotationMode::Cosserat => (sys.omega_macro.get(i), sys.omega_macro.get(j)),
            _ => (sys.omega.get(i), sys.omega.get(j)),
        };
        // Pair-axis rate ω_ij = n × (v_j − v_i)/r and the contact-point slip (docs/theory.md §1.4).
        let w_pair = n_mid.cross(dv) / r_mid.length();
        let dl = ((w_pair - wi) * q_i + (w_pair - wj) * q_j).cross(n_mid) * dt;
        let mut spin = 0.5 * (wi + wj).dot(n_mid) * dt;
        if cosserat {
            // The spin blends macro and micro rates by min(α_c/G, 1) (mca_elastic).
            let share = (sys.rotation.alpha_c / g).min(1.0);
            let micro = 0.5 * (sys.omega.get(i) + sys.omega.get(j)).dot(n_mid) * dt;
            spin += (micro - spin) * share;
        }
        let mut t = rodrigues(rotate_between(sys.tau.get(b), n_old, n), n, spin);
        t += dl / (q_i / (2.0 * g) + q_j / (2.0 * g));
        let alpha = sys.rotation.alpha_c;
        if cosserat && alpha > 0.0 {
            // Couple part, docs/theory.md §3d: [q_ij(Ω_i − φ̇_i) + q_ji(Ω_j − φ̇_j)] × n Δt over
            // the series compliance q_ij/(2α) + q_ji/(2α), stored apart (its own energy).
            let dl_c =
                ((wi - sys.omega.get(i)) * q_i + (wj - sys.omega.get(j)) * q_j).cross(n_mid) * dt;
            let mut c = rodrigues(rotate_between(sys.tau_couple.get(b), n_old, n), n, spin);
            c += dl_c / (q_i / (2.0 * alpha) + q_j / (2.0 * alpha));
            sys.tau_couple.set(b, c - n * c.dot(n));
        }
        t -= n * t.dot(n);
        sys.tau.set(b, t);
        if mode.has_own_dof() {
            let p = rodrigues(rotate_between(sys.phi.get(b), n_old, n), n, spin);
            sys.phi
                .set(b, p + (sys.omega.get(i) - sys.omega.get(j)) * dt);
        }
    }
}

/// Pass C, reference: forces and moments on the real automata from per-bond values.
pub fn forces(sys: &System) -> (Vec<DVec3>, Vec<DVec3>) {
    let m = &sys.material;
    let lambda = sys.normal_law_lambda();
    let rot = &sys.rotation;
    let own = rot.mode.has_own_dof();
    let n_real = sys.n_real;
    let mut f = vec![DVec3::ZERO; n_real];
    let mut mom = vec![DVec3::ZERO; n_real];
    let mut react = vec![DVec3::ZERO; n_real];
    let share = rot.reaction_share(m.shear_modulus);
    for b in 0..sys.n_bonds() {
        let [i, j] = sys.ends()[b].map(|x| x as usize);
        let r = sys.pair_vector(b);
        let len = r.length();
        let n = r / len;
        let strain = (len - sys.r0[b]) / sys.r0[b];
        let sigma = 2.0 * m.shear_modulus * strain + lambda * 0.5 * (sys.eps_v[i] + sys.eps_v[j]);
        let force = (n * sigma + sys.shear_stress(b)) * sys.area[b];
        let (q_i, q_j) = (0.5 * len, 0.5 * len);
        let k = if own {
            let phi = sys.phi.get(b);
            let twist = n * phi.dot(n);
            -(twist * rot.c_t + (phi - twist) * rot.c_b) * (sys.area[b] * len)
        } else {
            DVec3::ZERO
        };
        // The conservative averaged modes: the part of the tangential force whose moment
        // the energy owes to Ω drives the Ω-reaction instead of the own rotation.
        let through_omega = if rot.has_reaction() {
            sys.tau.get(b) * (sys.area[b] * share)
        } else {
            DVec3::ZERO
        };
        f[i] += force;
        react[i] += (n * q_i).cross(through_omega);
        if own {
            mom[i] += (n * q_i).cross(force - through_omega) + k;
        }
        if j < n_real {
            f[j] -= force;
            react[j] += (-n * q_j).cross(-through_omega);
            if own {
                // The contact point seen from j is at −q_ji n; the force on j is −F.
                mom[j] += (-n * q_j).cross(-(force - through_omega)) - k;
            }
        }
    }
    if rot.has_reaction() {
        add_reaction(sys, &react, &mut f);
    }
    (f, mom)
}

/// The Ω-reaction from the moments M_i, straight from the gradient: Ω_i = A_i⁻¹ Σ_k
/// r_ik × (v_k − v_i), so the power −Ω_i·M_i of i's moment is carried by the forces
/// (A_i⁻¹M_i) × r_ik on every neighbour k and their negative sum on i.
fn add_reaction(sys: &System, moments: &[DVec3], f: &mut [DVec3]) {
    let n_real = sys.n_real;
    let a_inv = |i: usize, m: DVec3| {
        let a = sys.a_inv[i];
        DVec3::new(
            a[0] * m.x + a[3] * m.y + a[4] * m.z,
            a[3] * m.x + a[1] * m.y + a[5] * m.z,
            a[4] * m.x + a[5] * m.y + a[2] * m.z,
        )
    };
    let mut w: Vec<DVec3> = (0..n_real).map(|i| a_inv(i, moments[i])).collect();
    for g in &sys.ghosts {
        w.push(g.axial(w[g.source as usize]));
    }
    for b in 0..sys.n_bonds() {
        let [i, j] = sys.ends()[b].map(|x| x as usize);
        let r_ij = sys.pair_vector(b);
        let r_ji = -r_ij;
        // Ω_i depends on the motion of j relative to i …
        if j < n_real {
            f[j] += w[i].cross(r_ij);
        }
        f[i] -= w[i].cross(r_ij);
        // … and Ω_j on that of i relative to j.
        f[i] += w[j].cross(r_ji);
        if j < n_real {
            f[j] -= w[j].cross(r_ji);
        }
    }
}
