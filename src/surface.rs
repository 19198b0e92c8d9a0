//! Surface treatment: how the law treats an automaton with missing neighbours
//! (docs/physics-notes.md, "Completed surface").
//!
//! * `paper`: the missing bonds are left out, also in εv = (1/V) Σ q0 S ε. A free surface
//!   is then not traction-free in homogeneous deformation, and the lattice Rayleigh wave
//!   has a first-order dispersion term (docs/validation.md).
//! * `completed`: each missing bond whose opposite bond is present is replaced by a copy of
//!   that opposite bond. The end of a bond whose opposite is missing weighs it twice in its
//!   εv (w = 2, else 1), and the bond's pair energy (normal, shear, relative rotation) is
//!   f = (w_i + w_j)/2 times the interior one. The forces stay the gradient of the energy
//!   Σ_b f_b E_b + Σ_i V λ/2 εv_i², and homogeneous plane stress is an exact equilibrium.
//!
//! The factor f is folded into the bond's contact area at build time. What f S does not
//! give is sparse: εv of an end with w ≠ f gains (w − f) q0 S ε, and the λ force of that
//! bond gains ½ λ S [(w_i − f) εv_i + (w_j − f) εv_j] = ½ λ c (εv_i − εv_j) along n, with
//! c = (w_i − w_j) S/2 (`CompletedBond`). Both are serial loops over the surface bonds in a
//! fixed order, so the result does not depend on the thread count.

use crate::system::System;
use glam::DVec3;

/// How the law treats automata with missing neighbours.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SurfaceTreatment {
    /// Missing bonds are left out (the paper's law).
    #[default]
    Paper,
    /// Missing bonds are replaced by copies of their opposite bonds.
    Completed,
}

impl SurfaceTreatment {
    pub fn name(self) -> &'static str {
        match self {
            SurfaceTreatment::Paper => "paper",
            SurfaceTreatment::Completed => "completed",
        }
    }
}

/// A bond whose ends weigh it differently in εv: c = (w_i − w_j) S0/2 (S0 the contact area
/// before the factor f).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CompletedBond {
    pub bond: u32,
    pub c: f64,
}

/// Cosine above which two bond directions count as the same lattice direction.
const SAME_DIRECTION: f64 = 1.0 - 1e-6;

/// Unit bond directions of real automaton i, seen from it (computed on the fly: a table
/// for every automaton would cost more memory than the state).
fn directions(sys: &System, i: usize) -> impl Iterator<Item = DVec3> + '_ {
    sys.bonds_of(i).map(|(b, second)| {
        let u = sys.pair_vector(b).normalize();
        if second { -u } else { u }
    })
}

fn has_direction(sys: &System, i: usize, u: DVec3) -> bool {
    directions(sys, i).any(|d| d.dot(u) > SAME_DIRECTION)
}

/// Switch a built system (initial positions) to the completed surface: scale the contact
/// areas by f and list the bonds with unequal end weights. Returns the number of real
/// automata that lack a bond direction on both sides (FCC edges and corners, strips one or
/// two automata wide): no copy completes those directions, so they keep the paper's law.
pub fn complete(sys: &mut System) -> usize {
    assert!(
        sys.completion.is_empty(),
        "the surface of this system is already completed"
    );
    let n = sys.n_real;
    let mut list = Vec::new();
    for b in 0..sys.n_bonds() {
        let [i, j] = sys.ends()[b].map(|x| x as usize);
        let u = sys.pair_vector(b).normalize();
        // The end's weight: 2 if it lacks the bond opposite to this one.
        let w_i = if has_direction(sys, i, -u) { 1.0 } else { 2.0 };
        let w_j = if j < n {
            if has_direction(sys, j, u) { 1.0 } else { 2.0 }
        } else {
            // A mirror ghost stands for the reflection of its source: look up the
            // reflected direction there.
            let g = &sys.ghosts[j - n];
            if has_direction(sys, g.source as usize, g.signs * u) {
                1.0
            } else {
                2.0
            }
        };
        let s0 = sys.area[b];
        sys.area[b] = s0 * 0.5 * (w_i + w_j);
        if w_i != w_j {
            list.push(CompletedBond {
                bond: b as u32,
                c: 0.5 * (w_i - w_j) * s0,
            });
        }
    }
    sys.completion = list;
    incomplete_automata(sys)
}

/// Automata missing some bond direction of the packing on both sides; the packing's
/// directions are those of the most connected automaton.
fn incomplete_automata(sys: &System) -> usize {
    let Some(most) = (0..sys.n_real).max_by_key(|&i| sys.bonds_of(i).count()) else {
        return 0;
    };
    let full: Vec<DVec3> = directions(sys, most).collect();
    (0..sys.n_real)
        .filter(|&i| {
            full.iter()
                .any(|&u| !has_direction(sys, i, u) && !has_direction(sys, i, -u))
        })
        .count()
}

/// Pass A's part, after its division by V: εv gains (w − f) q0 S ε / V at both ends.
pub fn add_strain(sys: &mut System) {
    let n = sys.n_real;
    for k in 0..sys.completion.len() {
        let cb = sys.completion[k];
        let b = cb.bond as usize;
        let [i, j] = sys.ends()[b].map(|x| x as usize);
        let stretch = cb.c * 0.5 * (sys.pair_vector(b).length() - sys.r0[b]);
        sys.eps_v[i] += stretch * sys.inv_volume[i];
        if j < n {
            sys.eps_v[j] -= stretch * sys.inv_volume[j];
        }
    }
}

/// The ends of completed bond `cb` and the λ force on its first end, along n.
#[inline]
fn lambda_force(sys: &System, cb: &CompletedBond) -> (usize, usize, DVec3) {
    let b = cb.bond as usize;
    let [i, j] = sys.ends()[b].map(|x| x as usize);
    let r = sys.pair_vector(b);
    let f = 0.5 * sys.normal_law_lambda() * cb.c * (sys.eps_v[i] - sys.eps_v[j]);
    (i, j, r * (f / r.length()))
}

/// Pass C's part: the λ forces that f S does not give (along n, equal and opposite, so no
/// moment about the centres).
pub fn add_forces(sys: &mut System) {
    let n = sys.n_real;
    for k in 0..sys.completion.len() {
        let (i, j, f) = lambda_force(sys, &sys.completion[k]);
        sys.force.add(i, f);
        if j < n {
            sys.force.add(j, -f);
        }
    }
}

/// The force on the first end of bond b that `add_forces` adds (zero for other bonds), for
/// observables that rebuild bond forces.
pub fn extra_force(sys: &System, b: usize) -> DVec3 {
    match sys
        .completion
        .binary_search_by_key(&(b as u32), |cb| cb.bond)
    {
        Ok(k) => lambda_force(sys, &sys.completion[k]).2,
        Err(_) => DVec3::ZERO,
    }
}
