//! The state of an assembly of automata as flat arrays (structure of arrays), the bond
//! arrays, and the CSR adjacency that lets each automaton gather its bonds.
//!
//! Index layout: real automata `0..n_real`, then ghosts (mirror images maintained by the
//! halo step in `boundary`). Only real automata are integrated; ghosts carry the state
//! that bonds across symmetry planes read.

use crate::damping::Damping;
use crate::lattice::{Ghost, Lattice};
use crate::material::{Material, Plane};
use crate::rotation::{Rotation, RotationMode};
use glam::DVec3;

/// High bit of an adjacency entry: the automaton is the bond's second end `j`.
pub const SECOND_END: u32 = 1 << 31;

#[derive(Clone, Debug)]
pub struct System {
    pub n_real: usize,
    pub size: f64,
    pub material: Material,
    pub rotation: Rotation,
    /// Two-dimensional model: plane strain (the default of the 2D packings) or plane
    /// stress; `None` for 3D packings.
    pub plane: Option<Plane>,

    // Per automaton, real and ghost.
    pub pos: Vec<DVec3>,
    pub vel: Vec<DVec3>,
    /// Angular velocity: the own DOF (independent; the micro-rotation rate φ̇ in cosserat)
    /// or the averaged rate Ω (averaged).
    pub omega: Vec<DVec3>,
    /// Macro-rotation rate Ω of the surroundings (cosserat only; empty otherwise).
    pub omega_macro: Vec<DVec3>,
    /// Volumetric strain εv (physics.md §2.4).
    pub eps_v: Vec<f64>,

    // Per real automaton.
    /// Accumulated rotation vector θ (small-rotation sum of ω dt).
    pub theta: Vec<DVec3>,
    pub force: Vec<DVec3>,
    pub moment: Vec<DVec3>,
    pub pos0: Vec<DVec3>,
    pub inv_mass: Vec<f64>,
    pub inv_inertia: Vec<f64>,
    pub inv_volume: Vec<f64>,
    /// Pseudo-inverse of A_i = Σ (r²𝟙 − r⊗r), symmetric (xx, yy, zz, xy, xz, yz); averaged mode only.
    pub a_inv: Vec<[f64; 6]>,

    pub ghosts: Vec<Ghost>,

    // Per bond.
    pub ends: Vec<[u32; 2]>,
    pub image: Vec<u8>,
    pub image_shifts: [DVec3; 27],
    /// Reference length r0 (initial distance).
    pub r0: Vec<f64>,
    /// Contact area S.
    pub area: Vec<f64>,
    /// Tangential specific force τ on i (Pa), ⊥ n.
    pub tau: Vec<DVec3>,
    /// Couple part of the tangential specific force (cosserat only; empty otherwise): the
    /// force and the energy use τ + τ_c (kept apart for diagnostics of the couple part).
    pub tau_couple: Vec<DVec3>,
    /// Accumulated relative rotation ∫(ω_i − ω_j)dt (independent mode only).
    pub phi: Vec<DVec3>,
    /// ½S(r − r0) of every bond at the current positions (written by the bond pass, summed
    /// into εv).
    pub stretch: Vec<f64>,
    /// Work arrays of the force pass: the force on the first end of each bond, and the
    /// relative-rotation moment on it (modes with an own rotation; empty otherwise).
    pub bond_force: Vec<DVec3>,
    pub bond_moment: Vec<DVec3>,

    // CSR adjacency of real automata: entries are bond ids, SECOND_END set where the automaton is j.
    pub adj_start: Vec<u32>,
    pub adj: Vec<u32>,

    /// Weights (≠ 1) of automata and bonds that lie on or across symmetry planes, for the
    /// energies of the modelled part of a symmetric body.
    pub automaton_weights: Vec<(u32, f64)>,
    pub bond_weights: Vec<(u32, f64)>,

    /// Damping for quasi-static runs (`Damping::None` unless a scenario asks for it).
    pub damping: Damping,
}

impl System {
    pub fn from_lattice(lat: &Lattice, material: Material, rotation: Rotation) -> System {
        let n_real = lat.n_real;
        let n_all = lat.positions.len();
        let d = lat.size;
        let volume = lat.packing.cell_volume(d);
        let area = lat.packing.contact_area(d);
        let mass = material.density * volume;
        let inertia = rotation.inertia.moment(mass, d);

        let ends: Vec<[u32; 2]> = lat.bonds.iter().map(|b| [b.i, b.j]).collect();
        let image: Vec<u8> = lat.bonds.iter().map(|b| b.image).collect();
        let r0: Vec<f64> = lat
            .bonds
            .iter()
            .map(|b| lat.bond_vector(b).length())
            .collect();
        let nb = ends.len();

        // CSR adjacency in bond order, so that every gather sums in a fixed order.
        let mut count = vec![0u32; n_real + 1];
        for e in &ends {
            count[e[0] as usize + 1] += 1;
            if (e[1] as usize) < n_real {
                count[e[1] as usize + 1] += 1;
            }
        }
        for i in 0..n_real {
            count[i + 1] += count[i];
        }
        let adj_start = count.clone();
        let mut fill = count;
        let mut adj = vec![0u32; adj_start[n_real] as usize];
        for (b, e) in ends.iter().enumerate() {
            let i = e[0] as usize;
            adj[fill[i] as usize] = b as u32;
            fill[i] += 1;
            let j = e[1] as usize;
            if j < n_real {
                adj[fill[j] as usize] = b as u32 | SECOND_END;
                fill[j] += 1;
            }
        }

        let mut sys = System {
            n_real,
            size: d,
            material,
            rotation,
            plane: lat.packing.is_2d().then_some(Plane::Strain),
            pos: lat.positions.clone(),
            vel: vec![DVec3::ZERO; n_all],
            omega: vec![DVec3::ZERO; n_all],
            omega_macro: if rotation.mode == RotationMode::Cosserat {
                vec![DVec3::ZERO; n_all]
            } else {
                Vec::new()
            },
            eps_v: vec![0.0; n_all],
            theta: vec![DVec3::ZERO; n_real],
            force: vec![DVec3::ZERO; n_real],
            moment: vec![DVec3::ZERO; n_real],
            pos0: lat.positions[..n_real].to_vec(),
            inv_mass: vec![1.0 / mass; n_real],
            inv_inertia: vec![1.0 / inertia; n_real],
            inv_volume: vec![1.0 / volume; n_real],
            a_inv: Vec::new(),
            ghosts: lat.ghosts.clone(),
            ends,
            image,
            image_shifts: lat.image_shifts,
            r0,
            area: vec![area; nb],
            tau: vec![DVec3::ZERO; nb],
            tau_couple: if rotation.mode == RotationMode::Cosserat {
                vec![DVec3::ZERO; nb]
            } else {
                Vec::new()
            },
            phi: if rotation.mode.has_own_dof() {
                vec![DVec3::ZERO; nb]
            } else {
                Vec::new()
            },
            stretch: vec![0.0; nb],
            bond_force: vec![DVec3::ZERO; nb],
            bond_moment: if rotation.mode.has_own_dof() {
                vec![DVec3::ZERO; nb]
            } else {
                Vec::new()
            },
            adj_start,
            adj,
            automaton_weights: Vec::new(),
            bond_weights: Vec::new(),
            damping: Damping::None,
        };
        if rotation.mode.uses_average() {
            sys.a_inv = sys.averaging_inverses();
        }
        sys.set_symmetry_weights(lat);
        sys
    }

    /// λ of the normal law (λ, or λ* in plane stress; `Material::normal_law_lambda`).
    pub fn normal_law_lambda(&self) -> f64 {
        self.material.normal_law_lambda(self.plane)
    }

    /// Dimension of the model: 3, or 2 for the planar packings (values per unit thickness).
    pub fn dimension(&self) -> usize {
        if self.plane.is_some() { 2 } else { 3 }
    }

    /// Symmetry weight of a real automaton (1 unless it lies on a symmetry plane).
    pub fn automaton_weight(&self, i: u32) -> f64 {
        // Built in index order, so sorted.
        self.automaton_weights
            .binary_search_by_key(&i, |w| w.0)
            .map_or(1.0, |k| self.automaton_weights[k].1)
    }

    pub fn n_bonds(&self) -> usize {
        self.ends.len()
    }

    /// Pair vector r_ij of bond b in the current configuration.
    #[inline(always)]
    pub fn pair_vector(&self, b: usize) -> DVec3 {
        let [i, j] = self.ends[b];
        self.pos[j as usize] + self.image_shifts[self.image[b] as usize] - self.pos[i as usize]
    }

    /// Total tangential specific force of bond b (τ, plus τ_c in cosserat mode).
    #[inline]
    pub fn shear_stress(&self, b: usize) -> DVec3 {
        match self.tau_couple.get(b) {
            Some(c) => self.tau[b] + *c,
            None => self.tau[b],
        }
    }

    /// Bonds of real automaton i, with a flag telling whether i is the second end.
    pub fn bonds_of(&self, i: usize) -> impl Iterator<Item = (usize, bool)> + '_ {
        let (s, e) = (self.adj_start[i] as usize, self.adj_start[i + 1] as usize);
        self.adj[s..e]
            .iter()
            .map(|&x| ((x & !SECOND_END) as usize, x & SECOND_END != 0))
    }

    fn averaging_inverses(&self) -> Vec<[f64; 6]> {
        (0..self.n_real)
            .map(|i| {
                let mut a = [[0.0; 3]; 3];
                for (b, _) in self.bonds_of(i) {
                    let r = self.pair_vector(b);
                    let r2 = r.length_squared();
                    for p in 0..3 {
                        for q in 0..3 {
                            a[p][q] += if p == q { r2 } else { 0.0 } - r[p] * r[q];
                        }
                    }
                }
                let m = symmetric_pseudo_inverse(a);
                [m[0][0], m[1][1], m[2][2], m[0][1], m[0][2], m[1][2]]
            })
            .collect()
    }

    /// Weights for energies of a body cut by symmetry planes (each plane halves what lies
    /// on it; a bond counts by the part of its segment on the real side).
    fn set_symmetry_weights(&mut self, lat: &Lattice) {
        let planes: Vec<(usize, f64, f64)> = (0..3)
            .flat_map(|a| {
                (0..2).filter_map(move |s| {
                    lat.mirror_planes[a][s].map(|c| (a, c, if s == 0 { 1.0 } else { -1.0 }))
                })
            })
            .collect();
        if planes.is_empty() {
            return;
        }
        let tol = 1e-9 * self.size;
        let dist = |x: DVec3, &(a, c, dir): &(usize, f64, f64)| {
            let s = (x[a] - c) * dir;
            if s.abs() < tol { 0.0 } else { s }
        };
        for i in 0..self.n_real {
            let w: f64 = planes
                .iter()
                .map(|p| {
                    if dist(self.pos[i], p) == 0.0 {
                        0.5
                    } else {
                        1.0
                    }
                })
                .product();
            if w != 1.0 {
                self.automaton_weights.push((i as u32, w));
            }
        }
        for b in 0..self.n_bonds() {
            let xi = self.pos[self.ends[b][0] as usize];
            let xj = xi + self.pair_vector(b);
            let w: f64 = planes
                .iter()
                .map(|p| {
                    let (u, v) = (dist(xi, p), dist(xj, p));
                    if u == 0.0 && v == 0.0 {
                        0.5
                    } else if u >= 0.0 && v >= 0.0 {
                        1.0
                    } else if u <= 0.0 && v <= 0.0 {
                        0.0
                    } else {
                        u.max(v) / (u - v).abs()
                    }
                })
                .product();
            if w != 1.0 {
                self.bond_weights.push((b as u32, w));
            }
        }
    }

    /// Bytes held per real automaton by the state, bond and adjacency arrays.
    pub fn bytes_per_automaton(&self) -> f64 {
        let v3 = std::mem::size_of::<DVec3>();
        let n_all = self.pos.len();
        let per_all = n_all * (3 * v3 + 8) + self.omega_macro.len() * v3;
        let per_real = self.n_real * (4 * v3 + 3 * 8) + self.a_inv.len() * 48;
        let nb = self.n_bonds();
        let per_bond = nb * (8 + 1 + 8 + 8 + v3 + 8)
            + (self.phi.len() + self.tau_couple.len()) * v3
            + (self.bond_force.len() + self.bond_moment.len()) * v3
            + self.adj.len() * 4
            + self.adj_start.len() * 4
            + std::mem::size_of_val(self.damping.pair_coefficients());
        (per_all + per_real + per_bond) as f64 / self.n_real as f64
    }

    pub fn mode(&self) -> RotationMode {
        self.rotation.mode
    }
}

/// Moore–Penrose pseudo-inverse of a symmetric 3×3 matrix by Jacobi eigen-decomposition;
/// eigenvalues below 1e-10 of the largest count as zero (physics.md §3c: singular A).
pub fn symmetric_pseudo_inverse(mut a: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-300 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vkp, vkq) = (row[p], row[q]);
                row[p] = c * vkp - s * vkq;
                row[q] = s * vkp + c * vkq;
            }
        }
    }
    let eig = [a[0][0], a[1][1], a[2][2]];
    let max = eig.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
    let mut out = [[0.0; 3]; 3];
    for (k, &e) in eig.iter().enumerate() {
        if e.abs() > 1e-10 * max {
            for p in 0..3 {
                for q in 0..3 {
                    out[p][q] += v[p][k] * v[q][k] / e;
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pseudo_inverse_of_full_and_singular_matrices() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let m = symmetric_pseudo_inverse(a);
        for p in 0..3 {
            for q in 0..3 {
                let s: f64 = (0..3).map(|k| a[p][k] * m[k][q]).sum();
                assert!((s - if p == q { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        // Rank 2: a single bond along z gives A = r²(𝟙 − ẑẑ).
        let s = symmetric_pseudo_inverse([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]);
        assert_eq!(s[2][2], 0.0);
        assert!((s[0][0] - 1.0).abs() < 1e-14);
    }
}
