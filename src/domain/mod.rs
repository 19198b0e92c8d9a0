//! Domain decomposition: the real automata split into ranks (`partition`: the blocks of a
//! process grid, or index slabs), the local system of one rank with its halo, and the halo
//! exchange that fills the halo slots from the ranks that own them.
//!
//! The local bond list keeps the global bond order, the groups of `LANES` bonds of the
//! kernels and the phases of the schedule: a kept group is a whole group of the one-process
//! run, at the same offset from its task's start. Every owned automaton therefore receives
//! its contributions in the order of the one-process run, and its state is bit-identical
//! for any number of ranks (docs/architecture.md, "Domains"). Halo automata are real
//! automata of the local arrays: the passes compute them from an incomplete set of bonds,
//! and the halo exchange overwrites them with their owners' values before anything reads
//! them.

use crate::boundary::{Constraints, PrescribedMotion};
use crate::integrator::{Simulation, StateSlot};
use crate::lattice::Ghost;
use crate::loading::ForceLoad;
use crate::simd::LANES;
use crate::soa::Soa3;
use crate::system::{Phase, System, Topology};
use std::ops::Range;
use std::sync::{Arc, Barrier, Mutex};

#[cfg(feature = "mpi")]
pub mod mpi;
pub mod partition;

pub use partition::Partition;

/// One rank's part of the model: which global automata and bonds it holds, in which
/// local order, and what it sends and receives in a halo exchange.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Subdomain {
    pub rank: usize,
    pub ranks: usize,
    /// Global indices of the owned real automata, ascending.
    #[serde(deserialize_with = "crate::soa::exact")]
    pub owned: Vec<u32>,
    /// Local indices of the owned automata, ascending (the local order is the global one).
    pub owned_local: Arc<[u32]>,
    /// Whether local real automaton i is owned here.
    #[serde(deserialize_with = "crate::soa::exact")]
    pub owned_mask: Vec<bool>,
    /// Local real automaton → global real automaton, ascending.
    #[serde(deserialize_with = "crate::soa::exact")]
    pub real_global: Vec<u32>,
    /// Local ghost k → global ghost, ascending.
    pub ghost_global: Vec<u32>,
    /// Local bond → global bond, ascending.
    #[serde(deserialize_with = "crate::soa::exact")]
    pub bond_global: Vec<u32>,
    /// The schedule of the local bonds: the global phases and tasks cut to the kept groups.
    pub phases: Vec<Phase>,
    /// Per source rank, the local halo automata it fills, in ascending global order: those
    /// that an owned automaton's bonds read (directly, or as the source of a mirror ghost).
    pub recv: Vec<(usize, Vec<u32>)>,
    /// Local halo automata that only bonds between two halo automata read (the rest of a
    /// kept group): never exchanged, held at rest. Their bonds' contributions go to halo
    /// automata, which the exchange overwrites.
    pub far: Vec<u32>,
    /// Per destination rank, the local owned automata it needs, in ascending global order.
    pub send: Vec<(usize, Vec<u32>)>,
}

impl Subdomain {
    /// Whether local bond `b` is owned here (its first end is owned): the bonds whose
    /// state this rank reports.
    pub fn owns_bond(&self, sys: &System, b: usize) -> bool {
        self.owned_mask[sys.ends()[b][0] as usize]
    }

    /// Whether global real automaton `g` is owned here.
    pub fn owns(&self, g: u32) -> bool {
        self.owned.binary_search(&g).is_ok()
    }

    /// The local index of global real automaton `g`, if the subdomain holds it.
    pub fn local_of(&self, g: u32) -> Option<u32> {
        self.real_global.binary_search(&g).ok().map(|l| l as u32)
    }

    /// Halo automata (local reals that another rank owns).
    pub fn halo_len(&self) -> usize {
        self.real_global.len() - self.owned_local.len()
    }

    /// Whether global real automaton `g` has its current values here: owned, or filled by
    /// the exchange.
    pub fn current(&self, g: u32) -> bool {
        self.local_of(g)
            .is_some_and(|l| self.far.binary_search(&l).is_err())
    }

    /// Halo automata that the exchange fills (the halo without the far automata).
    pub fn received(&self) -> usize {
        self.recv.iter().map(|(_, l)| l.len()).sum()
    }
}

/// Split a system into the subdomains of a partition (one per rank), in a time linear in the
/// model and the parts: one pass over the bond groups, then each rank's own lists. (Rank 0
/// splits the model for every rank.)
pub fn split(sys: &System, parts: &Partition) -> Vec<Subdomain> {
    let ranks = parts.ranks();
    let mut owned: Vec<Vec<u32>> = vec![Vec::new(); ranks];
    for a in 0..sys.n_real {
        owned[parts.owner(a)].push(a as u32);
    }
    let mut marks = Marks {
        need: vec![u32::MAX; sys.pos.len()],
        near: vec![u32::MAX; sys.pos.len()],
    };
    let mut subs: Vec<Subdomain> = owned
        .into_iter()
        .zip(kept_bonds(sys, parts))
        .enumerate()
        .map(|(r, (owned, bonds))| subdomain(sys, parts, r, owned, bonds, &mut marks))
        .collect();
    for r in 0..ranks {
        for (src, list) in subs[r].recv.clone() {
            let from = &subs[src];
            let locals = list
                .iter()
                .map(|&l| {
                    let g = subs[r].real_global[l as usize];
                    let k = from
                        .real_global
                        .binary_search(&g)
                        .expect("halo owner holds it");
                    k as u32
                })
                .collect();
            subs[src].send.push((r, locals));
        }
    }
    for s in &mut subs {
        s.send.sort_by_key(|x| x.0);
    }
    subs
}

/// Per rank, the bonds of the whole groups of the kernels that touch an automaton it owns,
/// ascending.
fn kept_bonds(sys: &System, parts: &Partition) -> Vec<Vec<u32>> {
    let n = sys.n_real;
    let ends = sys.ends();
    let mut kept: Vec<Vec<u32>> = vec![Vec::new(); parts.ranks()];
    let mut touching: Vec<usize> = Vec::with_capacity(2 * LANES);
    for phase in sys.topology.phases() {
        for task in &phase.tasks {
            for b in task.clone().step_by(LANES) {
                let group = b..(b + LANES).min(task.end);
                touching.clear();
                for &a in ends[group.clone()].iter().flatten() {
                    if (a as usize) < n {
                        touching.push(parts.owner(a as usize));
                    }
                }
                touching.sort_unstable();
                touching.dedup();
                for &r in &touching {
                    kept[r].extend(group.clone().map(|b| b as u32));
                }
            }
        }
    }
    // The phases visit the tasks out of bond order: a few ascending runs, which the stable
    // sort merges.
    for k in &mut kept {
        k.sort();
    }
    kept
}

/// Per automaton (reals, then ghosts) of the whole model, the last rank whose subdomain
/// needs it, and the last whose owned automata's bonds read it: one pair of arrays for every
/// rank of a split.
struct Marks {
    need: Vec<u32>,
    near: Vec<u32>,
}

/// Mark `a` for `rank`; whether it was not marked yet.
fn mark(marks: &mut [u32], a: u32, rank: u32) -> bool {
    std::mem::replace(&mut marks[a as usize], rank) != rank
}

/// The automata and schedule of rank `rank`, which owns `owned` and keeps `bond_global`
/// (both ascending); its send lists empty.
fn subdomain(
    sys: &System,
    parts: &Partition,
    rank: usize,
    owned: Vec<u32>,
    bond_global: Vec<u32>,
    marks: &mut Marks,
) -> Subdomain {
    let n = sys.n_real;
    let ends = sys.ends();
    let is_owned = |a: u32| (a as usize) < n && parts.owner(a as usize) == rank;
    let tag = rank as u32;
    // What the kept bonds read (`need`), and what an owned automaton's bonds read (`near`):
    // their ends, and the sources of the mirror ghosts among them.
    let mut reals = owned.clone();
    let mut ghosts = Vec::new();
    for &a in &owned {
        mark(&mut marks.need, a, tag);
    }
    for &b in &bond_global {
        let [i, j] = ends[b as usize];
        let near = is_owned(i) || is_owned(j);
        for a in [i, j] {
            if mark(&mut marks.need, a, tag) {
                if (a as usize) < n {
                    reals.push(a);
                } else {
                    ghosts.push(a - n as u32);
                }
            }
            if near {
                mark(&mut marks.near, a, tag);
            }
        }
    }
    ghosts.sort_unstable();
    for &k in &ghosts {
        let source = sys.ghosts[k as usize].source;
        if mark(&mut marks.need, source, tag) {
            reals.push(source);
        }
        if marks.near[n + k as usize] == tag {
            mark(&mut marks.near, source, tag);
        }
    }
    reals.sort_unstable();
    let (real_global, ghost_global) = (reals, ghosts);
    let near = |g: u32| marks.near[g as usize] == tag;
    let owned_mask: Vec<bool> = real_global.iter().map(|&g| is_owned(g)).collect();
    let far: Vec<u32> = (0..real_global.len() as u32)
        .filter(|&l| !owned_mask[l as usize] && !near(real_global[l as usize]))
        .collect();
    let owned_local: Arc<[u32]> = (0..real_global.len() as u32)
        .filter(|&l| owned_mask[l as usize])
        .collect();
    let phases = local_phases(sys.topology.phases(), &bond_global);

    let mut recv: Vec<(usize, Vec<u32>)> = Vec::new();
    for (l, &g) in real_global.iter().enumerate() {
        if owned_mask[l] || !near(g) {
            continue;
        }
        let src = parts.owner(g as usize);
        match recv.iter_mut().find(|x| x.0 == src) {
            Some(x) => x.1.push(l as u32),
            None => recv.push((src, vec![l as u32])),
        }
    }
    recv.sort_by_key(|x| x.0);
    Subdomain {
        rank,
        ranks: parts.ranks(),
        owned,
        owned_local,
        owned_mask,
        real_global,
        ghost_global,
        bond_global,
        phases,
        recv,
        far,
        send: Vec::new(),
    }
}

/// The global phases and tasks cut to the kept bonds `bond_global` (ascending), as ranges of
/// local bonds; the empty ones dropped. Only the tasks that overlap the kept bonds' span are
/// looked at (a phase lists its tasks in bond order).
fn local_phases(global: &[Phase], bond_global: &[u32]) -> Vec<Phase> {
    let (Some(&first), Some(&last)) = (bond_global.first(), bond_global.last()) else {
        return Vec::new();
    };
    let local = |t: &Range<usize>| {
        let lo = bond_global.partition_point(|&b| (b as usize) < t.start);
        let hi = bond_global.partition_point(|&b| (b as usize) < t.end);
        lo..hi
    };
    global
        .iter()
        .filter_map(|p| {
            let ordered = p.tasks.is_sorted_by_key(|t| t.start);
            let from = if ordered {
                p.tasks.partition_point(|t| t.end <= first as usize)
            } else {
                0
            };
            let tasks: Vec<Range<usize>> = p.tasks[from..]
                .iter()
                .take_while(|t| !ordered || t.start <= last as usize)
                .map(local)
                .filter(|t| !t.is_empty())
                .collect();
            (!tasks.is_empty()).then_some(Phase {
                parallel: p.parallel,
                tasks,
            })
        })
        .collect()
}

/// Global → local indices of a subdomain (automata: reals then ghosts; bonds), by binary
/// search in its ascending lists: no map of the whole model per rank.
struct LocalMaps<'a> {
    n_global: usize,
    sub: &'a Subdomain,
}

impl LocalMaps<'_> {
    fn automaton(&self, g: u32) -> Option<u32> {
        let n = self.n_global as u32;
        if g < n {
            self.sub
                .real_global
                .binary_search(&g)
                .ok()
                .map(|l| l as u32)
        } else {
            let k = self.sub.ghost_global.binary_search(&(g - n)).ok()?;
            Some((self.sub.real_global.len() + k) as u32)
        }
    }

    fn bond(&self, g: u32) -> Option<u32> {
        self.sub
            .bond_global
            .binary_search(&g)
            .ok()
            .map(|l| l as u32)
    }
}

fn gather(v: &[f64], at: impl Iterator<Item = usize>) -> Vec<f64> {
    at.map(|i| v[i]).collect()
}

fn gather3(v: &Soa3, at: &[usize]) -> Soa3 {
    if v.is_empty() {
        return Soa3::default();
    }
    Soa3 {
        x: gather(&v.x, at.iter().copied()),
        y: gather(&v.y, at.iter().copied()),
        z: gather(&v.z, at.iter().copied()),
    }
}

/// The local system of a subdomain: the state of its automata and bonds copied from the
/// global system, indices renumbered, the halo exchange `halo` installed.
pub fn local_system(sys: &System, sub: &Subdomain, halo: Halo) -> Result<System, String> {
    let n = sys.n_real;
    let maps = LocalMaps { n_global: n, sub };
    let reals: Vec<usize> = sub.real_global.iter().map(|&g| g as usize).collect();
    let all: Vec<usize> = reals
        .iter()
        .copied()
        .chain(sub.ghost_global.iter().map(|&k| n + k as usize))
        .collect();
    let bonds: Vec<usize> = sub.bond_global.iter().map(|&b| b as usize).collect();
    let local = |g: u32| maps.automaton(g).expect("a kept bond's ends are held");
    let ends: Vec<[u32; 2]> = bonds.iter().map(|&b| sys.ends()[b].map(local)).collect();
    let image: Vec<u8> = bonds.iter().map(|&b| sys.topology.image()[b]).collect();
    let topology = Topology::with_phases(reals.len(), all.len(), ends, image, sub.phases.clone())?;
    let ghosts: Vec<Ghost> = sub
        .ghost_global
        .iter()
        .map(|&k| {
            let g = &sys.ghosts[k as usize];
            Ghost {
                source: local(g.source),
                ..*g
            }
        })
        .collect();
    let pick = |v: &Vec<(u32, f64)>, map: &dyn Fn(u32) -> Option<u32>| -> Vec<(u32, f64)> {
        v.iter()
            .filter_map(|&(i, w)| map(i).map(|l| (l, w)))
            .collect()
    };
    let local_sys = System {
        n_real: reals.len(),
        size: sys.size,
        material: sys.material,
        rotation: sys.rotation,
        plane: sys.plane,
        pos: gather3(&sys.pos, &all),
        vel: gather3(&sys.vel, &all),
        omega: gather3(&sys.omega, &all),
        omega_macro: gather3(&sys.omega_macro, &all),
        reaction: gather3(&sys.reaction, &all),
        eps_v: gather(&sys.eps_v, all.iter().copied()),
        theta: gather3(&sys.theta, &reals),
        force: gather3(&sys.force, &reals),
        moment: gather3(&sys.moment, &reals),
        pos0: gather3(&sys.pos0, &reals),
        inv_mass: gather(&sys.inv_mass, reals.iter().copied()),
        inv_inertia: gather(&sys.inv_inertia, reals.iter().copied()),
        inv_volume: gather(&sys.inv_volume, reals.iter().copied()),
        a_inv: if sys.a_inv.is_empty() {
            Vec::new()
        } else {
            reals.iter().map(|&i| sys.a_inv[i]).collect()
        },
        a_singular: sys
            .a_singular
            .iter()
            .filter_map(|&(i, a)| maps.automaton(i).map(|l| (l, a)))
            .collect(),
        ghosts,
        topology,
        image_shifts: sys.image_shifts,
        r0: gather(&sys.r0, bonds.iter().copied()),
        area: gather(&sys.area, bonds.iter().copied()),
        tau: gather3(&sys.tau, &bonds),
        tau_couple: gather3(&sys.tau_couple, &bonds),
        phi: gather3(&sys.phi, &bonds),
        automaton_weights: pick(&sys.automaton_weights, &|g| maps.automaton(g)),
        bond_weights: pick(&sys.bond_weights, &|b| maps.bond(b)),
        damping: match &sys.damping {
            crate::damping::Damping::Pair(p) => {
                crate::damping::Damping::Pair(crate::damping::PairViscosity {
                    coef: bonds.iter().map(|&b| p.coef[b]).collect(),
                    ..p.clone()
                })
            }
            d => d.clone(),
        },
        visc_force: Soa3::default(),
        visc_moment: Soa3::default(),
        dissipated: Vec::new(),
        completion: sys
            .completion
            .iter()
            .filter_map(|c| {
                maps.bond(c.bond)
                    .map(|bond| crate::surface::CompletedBond { bond, ..*c })
            })
            .collect(),
        halo,
    };
    Ok(local_sys)
}

/// The automata of `list` that the subdomain owns, as local indices (with the positions in
/// `list` they came from).
fn owned_of(list: &[u32], sub: &Subdomain) -> Vec<u32> {
    list.iter()
        .filter(|&&g| sub.owns(g))
        .map(|&g| sub.local_of(g).expect("an owned automaton is held"))
        .collect()
}

/// The constraints and loads of a simulation restricted to the owned automata of a
/// subdomain (halo automata take their owners' values in the halo exchange), and the far
/// halo automata held at rest.
pub fn local_constraints(c: &Constraints, sub: &Subdomain) -> Constraints {
    let mut fixed = owned_of(&c.fixed, sub);
    fixed.extend_from_slice(&sub.far);
    Constraints {
        fixed,
        prescribed: c
            .prescribed
            .iter()
            .map(|p| PrescribedMotion {
                automata: owned_of(&p.automata, sub),
                ..p.clone()
            })
            .collect(),
        on_plane: c
            .on_plane
            .iter()
            .filter(|&&(g, _)| sub.owns(g))
            .map(|&(g, m)| (sub.local_of(g).expect("an owned automaton is held"), m))
            .collect(),
    }
}

pub fn local_loads(loads: &[ForceLoad], sub: &Subdomain) -> Vec<ForceLoad> {
    loads
        .iter()
        .map(|l| ForceLoad {
            automata: owned_of(&l.automata, sub),
            ..l.clone()
        })
        .collect()
}

/// The simulation of one subdomain of `global` (a simulation at its start), with the
/// halo exchange `halo`. Every rank must build its own at the same time: the set-up
/// computes the initial forces, which exchanges halos.
pub fn local_simulation(
    global: &Simulation,
    sub: &Subdomain,
    halo: Halo,
) -> Result<Simulation, String> {
    LocalPart::of(global, sub)?.simulation(halo)
}

/// A rank's part of a model at its start, without its halo exchange: what the rank's
/// `Simulation::new` takes, and (`state`) the values of a resume. Rank 0 makes every part
/// and sends each to its rank as bytes (`domain::mpi`), so that the other ranks never build
/// the whole model.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct LocalPart {
    pub sys: System,
    pub constraints: Constraints,
    pub loads: Vec<ForceLoad>,
    pub dt: f64,
    pub speed_limit: f64,
    /// A resume: the state of the part.
    pub state: Option<PartState>,
}

/// The step and every `Simulation::state_slots` array of a part by name, flattened.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct PartState {
    pub step: u64,
    pub slots: Vec<(String, Vec<f64>)>,
}

impl LocalPart {
    /// The part of `global` (a simulation at its start) on `sub`.
    pub fn of(global: &Simulation, sub: &Subdomain) -> Result<LocalPart, String> {
        Ok(LocalPart {
            sys: local_system(&global.sys, sub, Halo::None)?,
            constraints: local_constraints(&global.constraints, sub),
            loads: local_loads(&global.loads, sub),
            dt: global.dt,
            speed_limit: global.speed_limit,
            state: None,
        })
    }

    /// The part of `global` on `sub` with the state of `global`, which was set from a
    /// checkpoint (`take_state`, on a throw-away simulation of the part that only lends
    /// the arrays their local shape).
    pub fn resumed(global: &mut Simulation, sub: &Subdomain) -> Result<LocalPart, String> {
        let mut part = LocalPart::of(global, sub)?;
        let mut shape = Simulation::new(
            part.sys.clone(),
            part.constraints.clone(),
            part.loads.clone(),
            part.dt,
        );
        take_state(global, &mut shape, sub)?;
        let slots = shape
            .state_slots()
            .into_iter()
            .map(|(name, slot)| (name, slot.flat()))
            .collect();
        part.state = Some(PartState {
            step: shape.step,
            slots,
        });
        Ok(part)
    }

    /// The rank's simulation, with its halo exchange. Every rank must build its own at the
    /// same time: the set-up computes the initial forces, which exchanges halos.
    pub fn simulation(self, halo: Halo) -> Result<Simulation, String> {
        let mut sys = self.sys;
        sys.halo = halo;
        let mut sim = Simulation::new(sys, self.constraints, self.loads, self.dt);
        sim.speed_limit = self.speed_limit;
        if let Some(PartState { step, slots }) = self.state {
            sim.step = step;
            let mut to = sim.state_slots();
            if to.len() != slots.len() {
                return Err("the part's state differs from the model in its arrays".into());
            }
            for ((name, slot), (sent, values)) in to.iter_mut().zip(&slots) {
                if name != sent {
                    return Err(format!("state array {sent} where {name} was expected"));
                }
                slot.set(values)
                    .map_err(|m| format!("state array {name}: {m}"))?;
            }
        }
        Ok(sim)
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        postcard::to_stdvec(self).map_err(|e| format!("the part of a rank: {e}"))
    }

    /// A part from `to_bytes`, its bond graph and schedule checked again.
    pub fn from_bytes(bytes: &[u8]) -> Result<LocalPart, String> {
        postcard::from_bytes(bytes).map_err(|e| format!("the part of a rank: {e}"))
    }
}

/// Give `local` (the part of `global` on `sub`, just built by `local_simulation`) the state
/// of `global`, which was set from a checkpoint: every array that a step reads from the step
/// before (`Simulation::state_slots`), each value from its global slot, and the step. So a
/// run stopped on one number of ranks continues on another, bit for bit.
pub fn take_state(
    global: &mut Simulation,
    local: &mut Simulation,
    sub: &Subdomain,
) -> Result<(), String> {
    let (n_global, n_local) = (global.sys.n_real, local.sys.n_real);
    let automaton = |i: usize| {
        if i < n_local {
            sub.real_global[i] as usize
        } else {
            n_global + sub.ghost_global[i - n_local] as usize
        }
    };
    // The entries of each prescribed motion that the rank keeps (`local_constraints`).
    let picks: Vec<Vec<usize>> = global
        .constraints
        .prescribed
        .iter()
        .map(|p| {
            (p.automata.iter().enumerate())
                .filter(|&(_, &a)| sub.owns(a))
                .map(|(k, _)| k)
                .collect()
        })
        .collect();
    local.step = global.step;
    let mut from = global.state_slots();
    let mut to = local.state_slots();
    if from.len() != to.len() {
        return Err("the local and global state differ in their arrays".into());
    }
    for ((name, g), (local_name, l)) in from.iter_mut().zip(to.iter_mut()) {
        if name != local_name {
            return Err(format!(
                "state array {local_name} where {name} was expected"
            ));
        }
        // The per-bond arrays: the shear and couple histories.
        let per_bond = name.starts_with("tau") || name.starts_with("phi");
        let bad = || format!("state array {name}: the local and global lengths do not match");
        match (g, l) {
            (StateSlot::Values(g), StateSlot::Values(l)) => {
                for (i, x) in l.iter_mut().enumerate() {
                    let k = if per_bond {
                        sub.bond_global[i] as usize
                    } else {
                        automaton(i)
                    };
                    *x = *g.get(k).ok_or_else(bad)?;
                }
            }
            (StateSlot::Sixes(g), StateSlot::Sixes(l)) => {
                for (i, x) in l.iter_mut().enumerate() {
                    *x = *g.get(automaton(i)).ok_or_else(bad)?;
                }
            }
            (StateSlot::PairLists(g), StateSlot::PairLists(l)) => {
                for ((gl, ll), pick) in g.iter().zip(l.iter_mut()).zip(&picks) {
                    if ll.len() != pick.len() {
                        return Err(bad());
                    }
                    for (x, &k) in ll.iter_mut().zip(pick) {
                        *x = gl[k];
                    }
                }
            }
            (StateSlot::VectorLists(g), StateSlot::VectorLists(l)) => {
                for ((gl, ll), pick) in g.iter().zip(l.iter_mut()).zip(&picks) {
                    if ll.len() != pick.len() {
                        return Err(bad());
                    }
                    for (x, &k) in ll.iter_mut().zip(pick) {
                        *x = gl[k];
                    }
                }
            }
            (StateSlot::Number(g), StateSlot::Number(l)) => **l = **g,
            _ => return Err(format!("state array {name}: of another kind here")),
        }
    }
    Ok(())
}

/// The halo exchange of a system: none (one process), or between ranks.
#[derive(Clone, Debug, Default)]
pub enum Halo {
    #[default]
    None,
    /// Ranks that are threads of one process (tests and the reference of the MPI path).
    Threads(ThreadHalo),
    /// Ranks that are MPI processes.
    #[cfg(feature = "mpi")]
    Mpi(std::sync::Arc<mpi::MpiHalo>),
}

impl Halo {
    /// The local indices of the owned real automata, ascending; None: all of them (no
    /// halo).
    pub fn owned(&self) -> Option<&[u32]> {
        match self {
            Halo::None => None,
            Halo::Threads(t) => Some(&t.owned),
            #[cfg(feature = "mpi")]
            Halo::Mpi(m) => Some(&m.owned),
        }
    }

    /// The local automata that other ranks receive, ascending; None without a halo.
    pub fn sent(&self) -> Option<&[u32]> {
        match self {
            Halo::None => None,
            Halo::Threads(t) => Some(&t.sent),
            #[cfg(feature = "mpi")]
            Halo::Mpi(m) => Some(&m.sent),
        }
    }

    /// Fill the halo slots of every array of `fields` (indexed by local automaton) with the
    /// values of their owners. Every rank calls it with the same fields.
    pub fn exchange(&self, fields: &mut [&mut [f64]]) {
        self.post(fields);
        self.complete(fields);
    }

    /// Start an exchange: send the values of `fields` that other ranks receive (they must be
    /// final), and post the receives. The rank may then work on anything but the halo slots
    /// and the sent values until `complete` with the same fields.
    pub fn post(&self, fields: &[&mut [f64]]) {
        match self {
            Halo::None => {}
            Halo::Threads(t) => t.post(fields),
            #[cfg(feature = "mpi")]
            Halo::Mpi(m) => m.post(fields),
        }
    }

    /// Finish the exchange that `post` started: wait for the neighbours' values and write
    /// them into the halo slots.
    pub fn complete(&self, fields: &mut [&mut [f64]]) {
        match self {
            Halo::None => {}
            Halo::Threads(t) => t.complete(fields),
            #[cfg(feature = "mpi")]
            Halo::Mpi(m) => m.complete(fields),
        }
    }
}

/// The local automata of a subdomain that some other rank receives, ascending.
pub(crate) fn sent_automata(sub: &Subdomain) -> Vec<u32> {
    let mut sent: Vec<u32> = sub
        .send
        .iter()
        .flat_map(|(_, l)| l.iter().copied())
        .collect();
    sent.sort_unstable();
    sent.dedup();
    sent
}

/// Mailboxes between ranks that are threads: `boxes[src * ranks + dst]`.
#[derive(Debug)]
pub struct ThreadHub {
    ranks: usize,
    barrier: Barrier,
    boxes: Vec<Mutex<Vec<f64>>>,
}

impl ThreadHub {
    pub fn new(ranks: usize) -> Arc<ThreadHub> {
        Arc::new(ThreadHub {
            ranks,
            barrier: Barrier::new(ranks),
            boxes: (0..ranks * ranks).map(|_| Mutex::new(Vec::new())).collect(),
        })
    }
}

/// The halo exchange of one rank that is a thread.
#[derive(Clone, Debug)]
pub struct ThreadHalo {
    hub: Arc<ThreadHub>,
    rank: usize,
    owned: Arc<[u32]>,
    sent: Arc<[u32]>,
    send: Vec<(usize, Vec<u32>)>,
    recv: Vec<(usize, Vec<u32>)>,
}

impl ThreadHalo {
    pub fn halo(hub: &Arc<ThreadHub>, sub: &Subdomain) -> Halo {
        Halo::Threads(ThreadHalo {
            hub: hub.clone(),
            rank: sub.rank,
            owned: sub.owned_local.clone(),
            sent: sent_automata(sub).into(),
            send: sub.send.clone(),
            recv: sub.recv.clone(),
        })
    }

    fn post(&self, fields: &[&mut [f64]]) {
        let hub = &*self.hub;
        for (dst, list) in &self.send {
            let mut b = hub.boxes[self.rank * hub.ranks + dst]
                .lock()
                .expect("mailbox");
            b.clear();
            for f in fields.iter() {
                b.extend(list.iter().map(|&i| f[i as usize]));
            }
        }
    }

    fn complete(&self, fields: &mut [&mut [f64]]) {
        let hub = &*self.hub;
        // Every rank has filled its mailboxes.
        hub.barrier.wait();
        for (src, list) in &self.recv {
            let b = hub.boxes[src * hub.ranks + self.rank]
                .lock()
                .expect("mailbox");
            let mut at = 0;
            for f in fields.iter_mut() {
                for &i in list {
                    f[i as usize] = b[at];
                    at += 1;
                }
            }
        }
        // Nobody refills a mailbox before its reader has emptied it.
        hub.barrier.wait();
    }
}

/// The first differences (at most `limit`) between the owned automata and bonds of a rank's
/// local system and the one-process system, compared bit for bit.
pub fn differences(global: &System, local: &System, sub: &Subdomain, limit: usize) -> Vec<String> {
    let (g, l) = (global, local);
    let mut out = Vec::new();
    let bits = |v: &Soa3, i: usize| v.get(i).to_array().map(f64::to_bits);
    let automaton: [(&str, &Soa3, &Soa3); 10] = [
        ("position", &g.pos, &l.pos),
        ("velocity", &g.vel, &l.vel),
        ("omega", &g.omega, &l.omega),
        ("omega_macro", &g.omega_macro, &l.omega_macro),
        ("force", &g.force, &l.force),
        ("moment", &g.moment, &l.moment),
        ("theta", &g.theta, &l.theta),
        ("reaction", &g.reaction, &l.reaction),
        ("viscous force", &g.visc_force, &l.visc_force),
        ("viscous moment", &g.visc_moment, &l.visc_moment),
    ];
    for &li in sub.owned_local.iter() {
        let (li, gi) = (li as usize, sub.real_global[li as usize] as usize);
        for (name, a, b) in automaton {
            if !a.is_empty() && bits(a, gi) != bits(b, li) {
                out.push(format!(
                    "{name} of automaton {gi}: {} against {}",
                    a.get(gi),
                    b.get(li)
                ));
            }
        }
        if g.eps_v[gi].to_bits() != l.eps_v[li].to_bits() {
            out.push(format!(
                "εv of automaton {gi}: {} against {}",
                g.eps_v[gi], l.eps_v[li]
            ));
        }
        if g.dissipated.is_empty() != l.dissipated.is_empty() {
            out.push("one system books the dissipated work, the other does not".into());
        } else if !g.dissipated.is_empty()
            && g.dissipated[gi].to_bits() != l.dissipated[li].to_bits()
        {
            out.push(format!(
                "dissipated work of automaton {gi}: {} against {}",
                g.dissipated[gi], l.dissipated[li]
            ));
        }
        if out.len() >= limit {
            return out;
        }
    }
    let bonds: [(&str, &Soa3, &Soa3); 3] = [
        ("tau", &g.tau, &l.tau),
        ("phi", &g.phi, &l.phi),
        ("tau_couple", &g.tau_couple, &l.tau_couple),
    ];
    for lb in (0..l.n_bonds()).filter(|&b| sub.owns_bond(l, b)) {
        let gb = sub.bond_global[lb] as usize;
        for (name, a, b) in bonds {
            if !a.is_empty() && bits(a, gb) != bits(b, lb) {
                out.push(format!(
                    "{name} of bond {gb}: {} against {}",
                    a.get(gb),
                    b.get(lb)
                ));
            }
        }
        if out.len() >= limit {
            break;
        }
    }
    out
}
