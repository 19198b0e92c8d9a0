//! The state of an assembly of automata as flat arrays (structure of arrays), the bond
//! arrays, and the CSR adjacency that lets each automaton gather its bonds.
//!
//! Index layout: real automata `0..n_real`, then ghosts (mirror images maintained by the
//! halo step in `boundary`). Only real automata are integrated; ghosts carry the state
//! that bonds across symmetry planes read.

use crate::damping::Damping;
use crate::lattice::{Counts, Ghost, Lattice};
use crate::material::{Material, Plane};
use crate::rotation::{Rotation, RotationMode};
use crate::soa::Soa3;
use glam::DVec3;

mod damped;

/// High bit of an adjacency entry: the automaton is the bond's second end `j`.
pub const SECOND_END: u32 = 1 << 31;

/// First ends per block of the bond order.
const LOCALITY_BLOCK: usize = 512;
/// Bonds per task of the bond passes.
pub const TASK_BONDS: usize = 2048;
/// Automata per block of the conflict test between tasks.
const CONFLICT_BLOCK: usize = 64;
/// Phases that may run tasks in parallel; a task that needs more goes to a final serial phase.
const MAX_PARALLEL_PHASES: usize = 63;

/// A phase of the bond passes: tasks (bond ranges) that write disjoint automata when
/// `parallel`, else tasks to run one after the other.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Phase {
    pub parallel: bool,
    pub tasks: Vec<std::ops::Range<usize>>,
}

/// An empty slot of the gather table.
pub const NO_BOND: u32 = u32::MAX;
/// Bit of a gather table's `image` entry: the slot's `LANES` bonds have one image and end,
/// and join consecutive automata to consecutive automata.
pub const CONTIGUOUS_SLOT: u8 = 0x80;

/// The gather table of the averaged rotation (pass A): for every group of `LANES`
/// consecutive real automata and every slot, the `LANES` entries stored together: the
/// other end of the bond (`SECOND_END` set where the automaton is the bond's second end,
/// `NO_BOND` for an empty slot) and the bond's image (`CONTIGUOUS_SLOT` set on the first
/// lane when the slot loads as vectors). An automaton sums its bonds in slot order: bonds
/// from it before bonds to it, each by the other end's index, so that consecutive automata
/// of a regular packing have the same neighbour offset in every slot.
#[derive(Clone, Debug)]
pub struct GatherTable {
    pub slots: usize,
    pub other: Vec<u32>,
    pub image: Vec<u8>,
}

/// CSR adjacency of the real automata: entries are bond ids, `SECOND_END` set where the
/// automaton is j, in bond order.
#[derive(Clone, Debug)]
struct Adjacency {
    start: Vec<u32>,
    entries: Vec<u32>,
}

/// The bond graph: the ends and periodic image of every bond, and the schedule of the bond
/// passes. Bonds are cut into tasks of consecutive bonds; the tasks are coloured into
/// phases so that the tasks of one phase never write the same automaton. A bond pass runs
/// the phases one after the other and the tasks of a phase in parallel, each task adding
/// its bonds' contributions to both ends in bond order. Every automaton thus receives its
/// contributions in the same order for any number of threads (no atomics), and each bond is
/// computed once (compute per bond, scatter in a conflict-free order).
///
/// Built only through `Topology::new`, which checks every index and the disjointness of the
/// tasks of each phase: the kernels rely on both to index and write without checks.
#[derive(Clone, Debug)]
pub struct Topology {
    n_real: usize,
    n_all: usize,
    ends: Vec<[u32; 2]>,
    image: Vec<u8>,
    phases: Vec<Phase>,
    adjacency: std::sync::OnceLock<Adjacency>,
    gather: std::sync::OnceLock<GatherTable>,
}

/// The wire form of a topology: its bonds and schedule (the adjacency and the gather
/// table are derived again when needed).
#[derive(serde::Serialize)]
struct TopologyRef<'a> {
    n_real: usize,
    n_all: usize,
    ends: &'a [[u32; 2]],
    image: &'a [u8],
    phases: &'a [Phase],
}

#[derive(serde::Deserialize)]
struct TopologyOwned {
    n_real: usize,
    n_all: usize,
    #[serde(deserialize_with = "crate::soa::exact")]
    ends: Vec<[u32; 2]>,
    #[serde(deserialize_with = "crate::soa::exact")]
    image: Vec<u8>,
    phases: Vec<Phase>,
}

impl serde::Serialize for Topology {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        TopologyRef {
            n_real: self.n_real,
            n_all: self.n_all,
            ends: &self.ends,
            image: &self.image,
            phases: &self.phases,
        }
        .serialize(s)
    }
}

/// Checked as `Topology::with_phases` checks a schedule: the kernels index without checks.
impl<'de> serde::Deserialize<'de> for Topology {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let t = TopologyOwned::deserialize(d)?;
        Topology::with_phases(t.n_real, t.n_all, t.ends, t.image, t.phases)
            .map_err(serde::de::Error::custom)
    }
}

impl Topology {
    /// Validate the bonds (i real, j real or ghost, not i itself, image < 27) of `n_real`
    /// real and `n_all` real and ghost automata, and schedule them.
    pub fn new(
        n_real: usize,
        n_all: usize,
        ends: Vec<[u32; 2]>,
        image: Vec<u8>,
    ) -> Result<Topology, String> {
        let mut t = Topology::new_unscheduled(n_real, n_all, ends, image)?;
        t.phases = Self::schedule(n_real, &t.ends);
        Ok(t)
    }

    fn new_unscheduled(
        n_real: usize,
        n_all: usize,
        ends: Vec<[u32; 2]>,
        image: Vec<u8>,
    ) -> Result<Topology, String> {
        if ends.len() != image.len() {
            return Err(format!("{} bonds but {} images", ends.len(), image.len()));
        }
        if n_all >= SECOND_END as usize || ends.len() >= SECOND_END as usize {
            return Err("too many automata or bonds for 31-bit indices".into());
        }
        for (b, (&[i, j], &m)) in ends.iter().zip(&image).enumerate() {
            if i as usize >= n_real || j as usize >= n_all || (i == j && m == 13) || m >= 27 {
                return Err(format!("bond {b} ({i}, {j}, image {m}) is out of range"));
            }
        }
        Ok(Topology {
            n_real,
            n_all,
            ends,
            image,
            phases: Vec::new(),
            adjacency: std::sync::OnceLock::new(),
            gather: std::sync::OnceLock::new(),
        })
    }

    /// A topology with a given schedule (a rank's part of a decomposed model keeps the
    /// phases of the whole, cut to its bonds): the indices are checked as in `new`, and the
    /// tasks of every parallel phase must write disjoint automata.
    pub fn with_phases(
        n_real: usize,
        n_all: usize,
        ends: Vec<[u32; 2]>,
        image: Vec<u8>,
        phases: Vec<Phase>,
    ) -> Result<Topology, String> {
        let mut t = Topology::new_unscheduled(n_real, n_all, ends, image)?;
        let mut covered = vec![false; t.ends.len()];
        let mut writer = vec![u32::MAX; n_real];
        for (p, phase) in phases.iter().enumerate() {
            for (k, task) in phase.tasks.iter().enumerate() {
                if task.start > task.end || task.end > t.ends.len() {
                    return Err(format!("task {task:?} of phase {p} is out of range"));
                }
                let tag = if phase.parallel { (k + 1) as u32 } else { 0 };
                for b in task.clone() {
                    if std::mem::replace(&mut covered[b], true) {
                        return Err(format!("bond {b} is in two tasks"));
                    }
                    for &a in &t.ends[b] {
                        let a = a as usize;
                        if a >= n_real || !phase.parallel {
                            continue;
                        }
                        if writer[a] != u32::MAX && writer[a] != tag {
                            return Err(format!("two tasks of phase {p} write automaton {a}"));
                        }
                        writer[a] = tag;
                    }
                }
            }
            writer.fill(u32::MAX);
        }
        if let Some(b) = covered.iter().position(|&c| !c) {
            return Err(format!("bond {b} is in no task"));
        }
        t.phases = phases;
        Ok(t)
    }

    /// The schedule: tasks are runs of consecutive bonds, coloured greedily by the blocks
    /// of automata they write. A task is made of as many consecutive chunks of
    /// `TASK_BONDS` as it takes for three colours to suffice (when the bond graph is local,
    /// as on a lattice in grid order; periodic wraps may need the third): then each phase walks long contiguous stretches of
    /// memory, and an automaton's data is loaded by few tasks.
    fn schedule(n_real: usize, ends: &[[u32; 2]]) -> Vec<Phase> {
        let chunks: Vec<std::ops::Range<usize>> = (0..ends.len())
            .step_by(TASK_BONDS)
            .map(|f| f..(f + TASK_BONDS).min(ends.len()))
            .collect();
        let touched: Vec<Vec<usize>> = chunks
            .iter()
            .map(|r| {
                let mut t: Vec<usize> = ends[r.clone()]
                    .iter()
                    .flatten()
                    .filter(|&&a| (a as usize) < n_real)
                    .map(|&a| a as usize / CONFLICT_BLOCK)
                    .collect();
                t.sort_unstable();
                t.dedup();
                t
            })
            .collect();
        let blocks = n_real.div_ceil(CONFLICT_BLOCK);
        let mut per_task = 1;
        loop {
            let phases = Self::colour(&chunks, &touched, blocks, per_task);
            let parallel = phases.iter().filter(|p| p.parallel).count();
            let serial = phases.iter().any(|p| !p.parallel);
            if (parallel <= 3 && !serial) || per_task >= chunks.len() {
                return phases;
            }
            per_task *= 2;
        }
    }

    /// Greedy colouring of tasks of `per_task` consecutive chunks.
    fn colour(
        chunks: &[std::ops::Range<usize>],
        touched: &[Vec<usize>],
        blocks: usize,
        per_task: usize,
    ) -> Vec<Phase> {
        let mut used = vec![0u64; blocks];
        let mut phases: Vec<Phase> = Vec::new();
        let mut serial = Vec::new();
        let mut blocks_of = Vec::new();
        for first in (0..chunks.len()).step_by(per_task) {
            let last = (first + per_task).min(chunks.len()) - 1;
            let range = chunks[first].start..chunks[last].end;
            blocks_of.clear();
            for t in &touched[first..=last] {
                blocks_of.extend_from_slice(t);
            }
            blocks_of.sort_unstable();
            blocks_of.dedup();
            let taken = blocks_of.iter().fold(0u64, |m, &k| m | used[k]);
            let colour = (!taken).trailing_zeros() as usize;
            if colour >= MAX_PARALLEL_PHASES {
                serial.push(range);
                continue;
            }
            for &k in &blocks_of {
                used[k] |= 1 << colour;
            }
            while phases.len() <= colour {
                phases.push(Phase {
                    parallel: true,
                    tasks: Vec::new(),
                });
            }
            phases[colour].tasks.push(range);
        }
        if !serial.is_empty() {
            phases.push(Phase {
                parallel: false,
                tasks: serial,
            });
        }
        phases
    }

    pub fn n_bonds(&self) -> usize {
        self.ends.len()
    }
    /// Real and ghost automata.
    pub fn n_all(&self) -> usize {
        self.n_all
    }
    pub fn ends(&self) -> &[[u32; 2]] {
        &self.ends
    }
    pub fn image(&self) -> &[u8] {
        &self.image
    }
    /// The phases of the bond passes.
    pub fn phases(&self) -> &[Phase] {
        &self.phases
    }

    fn adjacency(&self) -> &Adjacency {
        self.adjacency.get_or_init(|| {
            let n = self.n_real;
            let mut start = vec![0u32; n + 1];
            for e in &self.ends {
                start[e[0] as usize + 1] += 1;
                if (e[1] as usize) < n {
                    start[e[1] as usize + 1] += 1;
                }
            }
            for i in 0..n {
                start[i + 1] += start[i];
            }
            let mut fill = start.clone();
            let mut entries = vec![0u32; start[n] as usize];
            for (b, e) in self.ends.iter().enumerate() {
                let i = e[0] as usize;
                entries[fill[i] as usize] = b as u32;
                fill[i] += 1;
                let j = e[1] as usize;
                if j < n {
                    entries[fill[j] as usize] = b as u32 | SECOND_END;
                    fill[j] += 1;
                }
            }
            Adjacency { start, entries }
        })
    }

    /// Bonds of real automaton i in bond order, with a flag telling whether i is the second
    /// end (from an adjacency built on first use, outside the time step).
    pub fn bonds_of(&self, i: usize) -> impl Iterator<Item = (usize, bool)> + '_ {
        let a = self.adjacency();
        let (s, e) = (a.start[i] as usize, a.start[i + 1] as usize);
        a.entries[s..e]
            .iter()
            .map(|&x| ((x & !SECOND_END) as usize, x & SECOND_END != 0))
    }

    /// The gather table of the averaged rotation (built on first use; `System` builds it
    /// with the topology in the averaged modes, outside the time step).
    pub fn gather(&self) -> &GatherTable {
        self.gather.get_or_init(|| {
            let lanes = crate::simd::LANES;
            let adj = self.adjacency();
            let n = self.n_real;
            let slots = (0..n)
                .map(|i| (adj.start[i + 1] - adj.start[i]) as usize)
                .max()
                .unwrap_or(0);
            let groups = n.div_ceil(lanes);
            let mut other = vec![NO_BOND; groups * slots * lanes];
            let mut image = vec![13u8; groups * slots * lanes];
            let mut mine: Vec<(u32, u32, u8)> = Vec::with_capacity(slots);
            for i in 0..n {
                mine.clear();
                for &e in &adj.entries[adj.start[i] as usize..adj.start[i + 1] as usize] {
                    let b = (e & !SECOND_END) as usize;
                    let end = e & SECOND_END;
                    let o = self.ends[b][(end == 0) as usize];
                    mine.push((end, o, self.image[b]));
                }
                mine.sort_unstable();
                let (g, l) = (i / lanes, i % lanes);
                for (s, &(end, o, m)) in mine.iter().enumerate() {
                    other[(g * slots + s) * lanes + l] = o | end;
                    image[(g * slots + s) * lanes + l] = m;
                }
            }
            for at in (0..other.len()).step_by(lanes) {
                let o = &other[at..at + lanes];
                let contiguous = o
                    .iter()
                    .all(|&x| x != NO_BOND && x & SECOND_END == o[0] & SECOND_END)
                    && (1..lanes).all(|l| o[l] == o[0] + l as u32)
                    && image[at..at + lanes].iter().all(|&m| m == image[at]);
                if contiguous {
                    image[at] |= CONTIGUOUS_SLOT;
                }
            }
            GatherTable {
                slots,
                other,
                image,
            }
        })
    }

    /// Bytes held (the adjacency and the gather table only once something has asked for
    /// them).
    pub fn bytes(&self) -> usize {
        let adjacency = self
            .adjacency
            .get()
            .map_or(0, |a| 4 * (a.start.len() + a.entries.len()));
        let gather = self.gather.get().map_or(0, |g| 5 * g.other.len());
        self.ends.len() * 9 + adjacency + gather
    }
}

/// What the damping of a run keeps in memory (`System::estimate_bytes`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DampingStore {
    /// No damping.
    None,
    /// Damping in the kicks (local, global): the dissipated work per automaton.
    Kicks,
    /// Pair viscosity: also the per-bond coefficients and the viscous force per automaton.
    Pair,
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct System {
    pub n_real: usize,
    pub size: f64,
    pub material: Material,
    pub rotation: Rotation,
    /// Two-dimensional model: plane strain (the default of the 2D packings) or plane
    /// stress; `None` for 3D packings.
    pub plane: Option<Plane>,

    // Per automaton, real and ghost.
    pub pos: Soa3,
    pub vel: Soa3,
    /// Angular velocity: the own DOF (independent; the micro-rotation rate φ̇ in cosserat)
    /// or the averaged rate Ω (averaged).
    pub omega: Soa3,
    /// Macro-rotation rate Ω of the surroundings (cosserat only; empty otherwise).
    pub omega_macro: Soa3,
    /// The Ω-reaction of the conservative averaged modes (empty otherwise): the bond pass
    /// sums the moment M_i of the shares of τ that enter through Ω, then it becomes
    /// W_i = A_i⁻¹ M_i, and the ghosts take the W of their sources (the halo step).
    pub reaction: Soa3,
    /// Volumetric strain εv (docs/theory.md §2.4).
    #[serde(deserialize_with = "crate::soa::exact")]
    pub eps_v: Vec<f64>,

    // Per real automaton.
    /// Accumulated rotation vector θ (small-rotation sum of ω dt); output only, so empty
    /// when no output asks for it (then not integrated).
    pub theta: Soa3,
    pub force: Soa3,
    pub moment: Soa3,
    pub pos0: Soa3,
    #[serde(deserialize_with = "crate::soa::exact")]
    pub inv_mass: Vec<f64>,
    #[serde(deserialize_with = "crate::soa::exact")]
    pub inv_inertia: Vec<f64>,
    #[serde(deserialize_with = "crate::soa::exact")]
    pub inv_volume: Vec<f64>,
    /// A_i⁻¹ with A_i = Σ (r²𝟙 − r⊗r) over the current bond vectors, symmetric (xx, yy, zz,
    /// xy, xz, yz); averaged modes only. Pass A recomputes it every step, so that Ω and the
    /// Ω-reaction use the same A and the angular momentum balance is exact.
    #[serde(deserialize_with = "crate::soa::exact")]
    pub a_inv: Vec<[f64; 6]>,
    /// The automata whose initial A is singular (≤ 2 neighbours, or collinear ones), with
    /// the pseudo-inverse of that A: they keep it (a current A would be near-singular).
    pub a_singular: Vec<SingularA>,

    pub ghosts: Vec<Ghost>,

    /// The bond graph (ends, periodic images, adjacency), validated.
    pub topology: Topology,
    pub image_shifts: [DVec3; 27],

    // Per bond.
    /// Reference length r0 (initial distance).
    #[serde(deserialize_with = "crate::soa::exact")]
    pub r0: Vec<f64>,
    /// Contact area S.
    #[serde(deserialize_with = "crate::soa::exact")]
    pub area: Vec<f64>,
    /// Tangential specific force τ on i (Pa), ⊥ n.
    pub tau: Soa3,
    /// Couple part of the tangential specific force (cosserat only; empty otherwise): the
    /// force and the energy use τ + τ_c (kept apart for diagnostics of the couple part).
    pub tau_couple: Soa3,
    /// Accumulated relative rotation ∫(ω_i − ω_j)dt (independent mode only).
    pub phi: Soa3,

    /// Weights (≠ 1) of automata and bonds that lie on or across symmetry planes, for the
    /// energies of the modelled part of a symmetric body.
    pub automaton_weights: Vec<(u32, f64)>,
    pub bond_weights: Vec<(u32, f64)>,

    /// Damping for quasi-static runs (`Damping::None` unless a scenario asks for it).
    pub damping: Damping,
    /// Per real automaton, the pair-viscous part of `force` and `moment` (pass C), for the
    /// dissipated work (`energy`). Empty unless pair viscosity is on: `Simulation::new`
    /// sizes them (the moment only for modes with an own rotation).
    pub visc_force: Soa3,
    pub visc_moment: Soa3,
    /// Per real automaton, the work the damping has taken out there so far (J, or J m-1 in
    /// 2D; symmetry-weighted). The dissipated work is their sum in global order
    /// (`Simulation::dissipated_work`), so it is the same for any split into ranks. Empty
    /// without damping: `Simulation::new` sizes it.
    pub dissipated: Vec<f64>,

    /// The completed surface's bonds with unequal end weights in εv, by bond index (empty
    /// for the paper's surface; `surface::complete`).
    pub completion: Vec<crate::surface::CompletedBond>,

    /// The halo exchange of a rank's part of a decomposed model (`domain`; none in one
    /// process): the halo steps fill the halo slots from their owners before the mirrors.
    #[serde(skip)]
    pub halo: crate::domain::Halo,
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

        // Bond order: blocks of first ends, within a block by direction, then by first end.
        // Along a direction consecutive bonds then join consecutive automata (the kernels
        // load them as contiguous vectors), and a task of consecutive bonds touches a
        // compact set of automata.
        let mut bonds = lat.bonds.clone();
        bonds.sort_by_key(|b| (b.i as usize / LOCALITY_BLOCK, b.class, b.i));
        let ends: Vec<[u32; 2]> = bonds.iter().map(|b| [b.i, b.j]).collect();
        let image: Vec<u8> = bonds.iter().map(|b| b.image).collect();
        let r0: Vec<f64> = bonds.iter().map(|b| lat.bond_vector(b).length()).collect();
        let nb = ends.len();
        let topology = Topology::new(n_real, n_all, ends, image).expect("lattice bonds are valid");

        let mut sys = System {
            n_real,
            size: d,
            material,
            rotation,
            plane: lat.packing.is_2d().then_some(Plane::Strain),
            pos: Soa3::from_vecs(&lat.positions),
            vel: Soa3::zeros(n_all),
            omega: Soa3::zeros(n_all),
            omega_macro: if rotation.mode == RotationMode::Cosserat {
                Soa3::zeros(n_all)
            } else {
                Soa3::default()
            },
            reaction: if rotation.has_reaction() {
                Soa3::zeros(n_all)
            } else {
                Soa3::default()
            },
            eps_v: vec![0.0; n_all],
            theta: Soa3::zeros(n_real),
            force: Soa3::zeros(n_real),
            moment: Soa3::zeros(n_real),
            pos0: Soa3::from_vecs(&lat.positions[..n_real]),
            inv_mass: vec![1.0 / mass; n_real],
            inv_inertia: vec![1.0 / inertia; n_real],
            inv_volume: vec![1.0 / volume; n_real],
            a_inv: Vec::new(),
            a_singular: Vec::new(),
            ghosts: lat.ghosts.clone(),
            topology,
            image_shifts: lat.image_shifts,
            r0,
            area: vec![area; nb],
            tau: Soa3::zeros(nb),
            tau_couple: if rotation.mode == RotationMode::Cosserat {
                Soa3::zeros(nb)
            } else {
                Soa3::default()
            },
            phi: if rotation.mode.has_own_dof() {
                Soa3::zeros(nb)
            } else {
                Soa3::default()
            },
            automaton_weights: Vec::new(),
            bond_weights: Vec::new(),
            damping: Damping::None,
            visc_force: Soa3::default(),
            visc_moment: Soa3::default(),
            dissipated: Vec::new(),
            completion: Vec::new(),
            halo: crate::domain::Halo::None,
        };
        if rotation.mode.uses_average() {
            (sys.a_inv, sys.a_singular) = sys.averaging_inverses();
            sys.topology.gather();
        }
        sys.set_symmetry_weights(lat);
        sys
    }

    /// Choose the force law of the averaged modes (`Rotation::conservative`) on a built
    /// system: the Ω-reaction array and A⁻¹ of the initial positions are set up anew.
    pub fn set_conservative(&mut self, conservative: bool) {
        self.rotation.conservative = conservative;
        self.reaction = if self.rotation.has_reaction() {
            Soa3::zeros(self.pos.len())
        } else {
            Soa3::default()
        };
        if self.rotation.mode.uses_average() {
            (self.a_inv, self.a_singular) = self.averaging_inverses();
        }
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
        self.topology.n_bonds()
    }

    /// Ends [i, j] of every bond (j may be a ghost).
    pub fn ends(&self) -> &[[u32; 2]] {
        &self.topology.ends
    }

    /// Periodic image of every bond (index into `image_shifts`).
    pub fn image(&self) -> &[u8] {
        &self.topology.image
    }

    /// Replace the bonds (ends and images) and rebuild the adjacency. The per-bond state
    /// arrays are the caller's to reorder.
    pub fn set_bonds(&mut self, ends: Vec<[u32; 2]>, image: Vec<u8>) -> Result<(), String> {
        self.topology = Topology::new(self.n_real, self.pos.len(), ends, image)?;
        if self.rotation.mode.uses_average() {
            self.topology.gather();
        }
        Ok(())
    }

    /// Check that every per-automaton and per-bond array has the length the topology was
    /// validated for: the kernels then index them without bounds checks.
    pub fn check_lengths(&self) {
        let (n, n_all, nb) = (self.n_real, self.topology.n_all, self.n_bonds());
        assert_eq!(
            self.topology.n_real, n,
            "the topology is for another system"
        );
        assert!(
            self.pos.len() == n_all
                && self.vel.len() == n_all
                && self.omega.len() == n_all
                && self.eps_v.len() == n_all
                && (self.omega_macro.is_empty() || self.omega_macro.len() == n_all)
                && (self.reaction.is_empty() || self.reaction.len() == n_all)
                && (self.theta.is_empty() || self.theta.len() == n)
                && self.force.len() == n
                && self.moment.len() == n
                && self.inv_volume.len() == n
                && (self.a_inv.is_empty() || self.a_inv.len() == n),
            "per-automaton arrays do not match the topology"
        );
        assert!(
            self.r0.len() == nb
                && self.area.len() == nb
                && self.tau.len() == nb
                && (self.phi.is_empty() || self.phi.len() == nb)
                && (self.tau_couple.is_empty() || self.tau_couple.len() == nb),
            "per-bond arrays do not match the topology"
        );
        assert!(
            !self.rotation.mode.has_own_dof() || self.phi.len() == nb,
            "the rotation mode needs the relative rotations of every bond"
        );
        assert!(
            self.rotation.mode != RotationMode::Cosserat
                || (self.tau_couple.len() == nb && self.omega_macro.len() == n_all),
            "cosserat mode needs the couple stresses and the macro rotations"
        );
        assert!(
            !self.rotation.has_reaction() || self.reaction.len() == n_all,
            "the conservative averaged modes need the reaction sums"
        );
        assert!(
            !self.rotation.mode.uses_average() || self.a_inv.len() == n,
            "an averaged mode needs the averaging inverses"
        );
    }

    /// Pair vector r_ij of bond b in the current configuration.
    #[inline(always)]
    pub fn pair_vector(&self, b: usize) -> DVec3 {
        let [i, j] = self.topology.ends[b];
        self.pos.get(j as usize) + self.image_shifts[self.topology.image[b] as usize]
            - self.pos.get(i as usize)
    }

    /// Total tangential specific force of bond b (τ, plus τ_c in cosserat mode).
    #[inline]
    pub fn shear_stress(&self, b: usize) -> DVec3 {
        match self.tau_couple.try_get(b) {
            Some(c) => self.tau.get(b) + c,
            None => self.tau.get(b),
        }
    }

    /// Bonds of real automaton i in slot order, with a flag telling whether i is the
    /// second end.
    pub fn bonds_of(&self, i: usize) -> impl Iterator<Item = (usize, bool)> + '_ {
        self.topology.bonds_of(i)
    }

    /// A_i⁻¹ of the initial positions, and the automata whose A is singular.
    fn averaging_inverses(&self) -> (Vec<[f64; 6]>, Vec<SingularA>) {
        let mut singular = Vec::new();
        let inverses = (0..self.n_real)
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
                let packed = [m[0][0], m[1][1], m[2][2], m[0][1], m[0][2], m[1][2]];
                if !well_conditioned([a[0][0], a[1][1], a[2][2], a[0][1], a[0][2], a[1][2]]) {
                    singular.push((i as u32, packed));
                }
                packed
            })
            .collect();
        (inverses, singular)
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
                    if dist(self.pos.get(i), p) == 0.0 {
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
            let xi = self.pos.get(self.topology.ends[b][0] as usize);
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
        let per_all = n_all * (3 * v3 + 8) + (self.omega_macro.len() + self.reaction.len()) * v3;
        let per_real = self.n_real * (3 * v3 + 3 * 8)
            + self.theta.bytes()
            + self.a_inv.len() * 48
            + self.a_singular.len() * 56
            + self.visc_force.bytes()
            + self.visc_moment.bytes()
            + self.dissipated.len() * 8;
        let nb = self.n_bonds();
        let per_bond = nb * (8 + 8 + v3)
            + (self.phi.len() + self.tau_couple.len()) * v3
            + self.topology.bytes()
            + std::mem::size_of_val(self.damping.pair_coefficients());
        (per_all + per_real + per_bond) as f64 / self.n_real as f64
    }

    pub fn mode(&self) -> RotationMode {
        self.rotation.mode
    }

    /// Bytes that the arrays of a system with these counts will hold, before building it:
    /// the accounting of `bytes_per_automaton` (with the adjacency, which the stability
    /// estimate always builds) plus the ghost list. `keep_theta`: an output asks for the
    /// rotation; `damping`: any damping keeps the dissipated work per automaton, the pair
    /// viscosity also 4 coefficients per bond and its force (and moment) per automaton.
    pub fn estimate_bytes(
        c: &Counts,
        mode: RotationMode,
        keep_theta: bool,
        damping: DampingStore,
    ) -> u64 {
        let pair_damping = damping == DampingStore::Pair;
        let v3 = 24u64;
        let (n, nb) = (c.automata, c.bonds());
        let n_all = n + c.ghosts;
        let cosserat = mode == RotationMode::Cosserat;
        // Ω (cosserat) and the Ω-reaction (both averaged modes; counted also for the
        // paper's law, which does not allocate it).
        let per_all = n_all * (3 * v3 + 8)
            + if cosserat { n_all * v3 } else { 0 }
            + if mode.uses_average() { n_all * v3 } else { 0 };
        let per_real = n * (3 * v3 + 3 * 8)
            + if keep_theta { n * v3 } else { 0 }
            // A⁻¹, and the gather table of the averaged rotation (5 bytes a slot, as
            // many slots as a full automaton has bonds: exact when one automaton has all
            // its neighbours)
            + if mode.uses_average() {
                n * 48 + 5 * c.coordination * n.div_ceil(crate::simd::LANES as u64) * crate::simd::LANES as u64
            } else {
                0
            }
            + if damping == DampingStore::None { 0 } else { n * 8 }
            // The viscous force (and moment) per automaton, for the dissipated work.
            + if pair_damping {
                n * v3 * (1 + u64::from(mode.has_own_dof()))
            } else {
                0
            };
        let rotational = u64::from(mode.has_own_dof()) + u64::from(cosserat);
        let adjacency = 4 * (n + 1 + 2 * c.real_bonds + c.ghost_bonds);
        let per_bond = nb * (8 + 8 + v3)
            + rotational * nb * v3
            + nb * 9
            + adjacency
            + if pair_damping { nb * 32 } else { 0 };
        let ghosts = c.ghosts * std::mem::size_of::<Ghost>() as u64;
        per_all + per_real + per_bond + ghosts
    }

    /// The part of `estimate_bytes` that starts as zeros (velocities, rates, forces and
    /// moments, volumetric strains, shear stresses, relative rotations): zeroed allocations
    /// take no physical memory until the first step writes them, after the lattice is gone.
    pub fn estimate_zero_bytes(c: &Counts, mode: RotationMode, keep_theta: bool) -> u64 {
        let v3 = 24u64;
        let (n, nb) = (c.automata, c.bonds());
        let n_all = n + c.ghosts;
        let cosserat = mode == RotationMode::Cosserat;
        let rotational = u64::from(mode.has_own_dof()) + u64::from(cosserat);
        n_all
            * (2 * v3
                + 8
                + if cosserat { v3 } else { 0 }
                + if mode.uses_average() { v3 } else { 0 })
            + n * (2 * v3 + if keep_theta { v3 } else { 0 })
            + nb * v3 * (1 + rotational)
    }
}

/// How much memory a build may use (`Setup::memory_limit`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum MemoryLimit {
    /// What the machine has available now (`available_memory`); no check where unknown.
    #[default]
    Available,
    /// At most this many bytes.
    Bytes(u64),
    /// No check (the `--ignore-memory-limit` flag).
    Unlimited,
}

impl MemoryLimit {
    /// The limit in bytes and what sets it, or `None` for no check.
    pub fn resolve(self) -> Option<(u64, &'static str)> {
        match self {
            MemoryLimit::Available => available_memory(),
            MemoryLimit::Bytes(b) => Some((b, "memory_limit")),
            MemoryLimit::Unlimited => None,
        }
    }
}

/// Memory available to this process and what bounds it: `MemAvailable` of /proc/meminfo,
/// lowered to what the cgroup (v2) still allows and to what the address-space limit
/// (`ulimit -v`, as batch systems set) leaves; `None` where none is known.
pub fn available_memory() -> Option<(u64, &'static str)> {
    let read = |path: &str| std::fs::read_to_string(path).ok();
    let kib_field = |text: &str, key: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map(|kb| kb.saturating_mul(1024))
    };
    let number = |path: &str| read(path).and_then(|t| t.trim().parse::<u64>().ok());
    let meminfo = read("/proc/meminfo").and_then(|t| kib_field(&t, "MemAvailable:"));
    let cgroup = number("/sys/fs/cgroup/memory.max")
        .map(|max| max.saturating_sub(number("/sys/fs/cgroup/memory.current").unwrap_or(0)));
    // Soft limit in bytes ("unlimited" does not parse), less the address space in use.
    let address_space = read("/proc/self/limits").and_then(|t| {
        let limit = t
            .lines()
            .find(|l| l.starts_with("Max address space"))?
            .split_whitespace()
            .nth(3)?
            .parse::<u64>()
            .ok()?;
        let used = read("/proc/self/status").and_then(|s| kib_field(&s, "VmSize:"));
        // Address space runs ahead of resident memory (allocator arenas, thread stacks,
        // a vector's old and new buffers while it grows): keep a fifth in hand.
        Some(limit.saturating_sub(used.unwrap_or(0)) / 5 * 4)
    });
    [
        (meminfo, "MemAvailable"),
        (cgroup, "cgroup memory.max"),
        (address_space, "ulimit -v"),
    ]
    .into_iter()
    .filter_map(|(b, what)| b.map(|b| (b, what)))
    .min_by_key(|&(b, _)| b)
}

/// An automaton whose initial A is singular, with the pseudo-inverse of that A.
pub type SingularA = (u32, [f64; 6]);

/// Whether a symmetric A (xx, yy, zz, xy, xz, yz) ≥ 0 is far from singular: its
/// determinant above 1e-6 of (tr A/3)³, i.e. no eigenvalue below about 1e-6 of the mean.
pub fn well_conditioned(a: [f64; 6]) -> bool {
    let t = (a[0] + a[1] + a[2]) / 3.0;
    symmetric_det(a) > 1e-6 * t * t * t
}

fn symmetric_det(a: [f64; 6]) -> f64 {
    let [xx, yy, zz, xy, xz, yz] = a;
    xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz) + xz * (xy * yz - yy * xz)
}

/// Moore–Penrose pseudo-inverse of a symmetric 3×3 matrix by Jacobi eigen-decomposition;
/// eigenvalues below 1e-10 of the largest count as zero (docs/theory.md §3c: singular A).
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
