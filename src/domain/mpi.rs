//! The halo exchange between ranks that are MPI processes (feature `mpi`): non-blocking
//! sends and receives of the packed halo values, one message per neighbour and field set.
//! Only the thread that steps the model calls MPI (`Threading::Funneled` suffices).

use super::{Halo, Partition, Subdomain};
use crate::integrator::Simulation;
use crate::observables::FrameSums;
use crate::system::System;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Packed send and receive buffers, one per neighbour, and the requests of an exchange
/// (kept between exchanges: an exchange allocates nothing once they have their sizes).
#[derive(Debug, Default)]
struct Buffers {
    send: Vec<Vec<f64>>,
    recv: Vec<Vec<f64>>,
    requests: Vec<mpi::ffi::MPI_Request>,
    /// An exchange is posted and not yet completed.
    pending: bool,
}

// SAFETY: MPI request handles are plain values; only the thread that steps the model uses
// them (behind the buffers' mutex), and none outlives its exchange.
unsafe impl Send for Buffers {}

/// The tag of halo messages (one message per neighbour and halo step, matched in order).
const HALO_TAG: i32 = 17;

/// The halo exchange of one MPI rank over `MPI_COMM_WORLD`.
#[derive(Debug)]
pub struct MpiHalo {
    pub(super) owned: Arc<[u32]>,
    pub(super) sent: Arc<[u32]>,
    send: Vec<(usize, Vec<u32>)>,
    recv: Vec<(usize, Vec<u32>)>,
    buffers: Mutex<Buffers>,
    bytes_sent: AtomicU64,
    exchanges: AtomicU64,
    /// Time spent in the sends and receives (waiting for the neighbours), ns.
    wait_ns: AtomicU64,
}

impl MpiHalo {
    pub fn halo(sub: &Subdomain) -> Halo {
        Halo::Mpi(Arc::new(MpiHalo {
            owned: sub.owned_local.clone(),
            sent: super::sent_automata(sub).into(),
            send: sub.send.clone(),
            recv: sub.recv.clone(),
            buffers: Mutex::new(Buffers {
                send: vec![Vec::new(); sub.send.len()],
                recv: vec![Vec::new(); sub.recv.len()],
                requests: Vec::with_capacity(sub.send.len() + sub.recv.len()),
                pending: false,
            }),
            bytes_sent: AtomicU64::new(0),
            exchanges: AtomicU64::new(0),
            wait_ns: AtomicU64::new(0),
        }))
    }

    /// Bytes this rank has sent, the number of exchanges and the seconds spent in the
    /// messages.
    pub fn traffic(&self) -> (u64, u64, f64) {
        (
            self.bytes_sent.load(Ordering::Relaxed),
            self.exchanges.load(Ordering::Relaxed),
            self.wait_ns.load(Ordering::Relaxed) as f64 * 1e-9,
        )
    }

    pub(super) fn post(&self, fields: &[&mut [f64]]) {
        let world = SimpleCommunicator::world();
        let mut guard = self.buffers.lock().expect("halo buffers");
        let Buffers {
            send,
            recv,
            requests,
            pending,
        } = &mut *guard;
        assert!(!*pending, "a halo exchange posted twice");
        *pending = true;
        let mut bytes = 0;
        for ((_, list), b) in self.send.iter().zip(send.iter_mut()) {
            b.clear();
            for f in fields.iter() {
                b.extend(list.iter().map(|&i| f[i as usize]));
            }
            bytes += 8 * b.len() as u64;
        }
        for ((_, list), b) in self.recv.iter().zip(recv.iter_mut()) {
            b.resize(list.len() * fields.len(), 0.0);
        }
        let t0 = std::time::Instant::now();
        // The raw non-blocking calls into kept buffers and requests: rsmpi's request scopes
        // allocate their collection and statuses on every exchange.
        let comm = world.as_raw();
        let dtype = f64::equivalent_datatype().as_raw();
        requests.clear();
        // SAFETY: every buffer outlives the requests, which MPI_Waitall completes before
        // the buffers are read or refilled; the counts are the buffers' lengths.
        unsafe {
            for ((src, _), b) in self.recv.iter().zip(recv.iter_mut()) {
                let mut r = mpi::ffi::RSMPI_REQUEST_NULL;
                let len = i32::try_from(b.len()).expect("a halo message under 2^31 values");
                mpi::ffi::MPI_Irecv(
                    b.as_mut_ptr().cast(),
                    len,
                    dtype,
                    *src as i32,
                    HALO_TAG,
                    comm,
                    &mut r,
                );
                requests.push(r);
            }
            for ((dst, _), b) in self.send.iter().zip(send.iter()) {
                let mut r = mpi::ffi::RSMPI_REQUEST_NULL;
                let len = i32::try_from(b.len()).expect("a halo message under 2^31 values");
                mpi::ffi::MPI_Isend(
                    b.as_ptr().cast_mut().cast(),
                    len,
                    dtype,
                    *dst as i32,
                    HALO_TAG,
                    comm,
                    &mut r,
                );
                requests.push(r);
            }
        }
        self.wait_ns
            .fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
        self.bytes_sent.fetch_add(bytes, Ordering::Relaxed);
    }

    pub(super) fn complete(&self, fields: &mut [&mut [f64]]) {
        let mut guard = self.buffers.lock().expect("halo buffers");
        let Buffers {
            recv,
            requests,
            pending,
            ..
        } = &mut *guard;
        assert!(*pending, "a halo exchange completed that was not posted");
        *pending = false;
        let t0 = std::time::Instant::now();
        // SAFETY: the requests of `post`, whose buffers are alive and untouched until now.
        unsafe {
            mpi::ffi::MPI_Waitall(
                requests.len() as i32,
                requests.as_mut_ptr(),
                mpi::ffi::RSMPI_STATUSES_IGNORE,
            );
        }
        self.wait_ns
            .fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
        for ((_, list), b) in self.recv.iter().zip(recv.iter()) {
            let mut at = 0;
            for f in fields.iter_mut() {
                for &i in list {
                    f[i as usize] = b[at];
                    at += 1;
                }
            }
        }
        self.exchanges.fetch_add(1, Ordering::Relaxed);
    }
}

/// The rank and the number of ranks of this process (0 and 1 without MPI).
pub fn rank_and_size() -> (usize, usize) {
    let world = SimpleCommunicator::world();
    (world.rank() as usize, world.size() as usize)
}

/// Rank 0's `flag`, on every rank.
pub fn broadcast_flag(flag: bool) -> bool {
    let world = SimpleCommunicator::world();
    let mut v = u8::from(flag);
    world.process_at_rank(0).broadcast_into(&mut v);
    v != 0
}

/// End every rank of the job with `code` (a failed rank must not leave the others waiting).
pub fn abort(code: i32) -> ! {
    SimpleCommunicator::world().abort(code)
}

/// An entry of a prescribed motion: (motion, index in its list of automata).
type Entry = (u32, u32);

/// Which local values a rank sends to rank 0, and which global slots they fill there.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
struct Lists {
    reals: (Vec<u32>, Vec<u32>),
    ghosts: (Vec<u32>, Vec<u32>),
    bonds: (Vec<u32>, Vec<u32>),
    /// Per sampler, the owned automata it reads.
    samples: Vec<(Vec<u32>, Vec<u32>)>,
    /// Entries (motion, index in its list) of the prescribed motions of owned automata:
    /// local, global.
    prescribed: (Vec<Entry>, Vec<Entry>),
}

/// The lists of every rank: owned reals, the ghosts of which it is the lowest current holder, its
/// owned bonds (first end owned), the owned automata that the samplers read and the entries
/// of the prescribed motions of owned automata.
fn lists(sim: &Simulation, subs: &[Subdomain], sampled: &[&[u32]]) -> Vec<Lists> {
    let global = &sim.sys;
    let n = global.n_real;
    let mut holder = vec![usize::MAX; global.ghosts.len()];
    // A ghost is current where its source is (the mirrors are refreshed after the exchange).
    for s in subs.iter().rev() {
        for &k in &s.ghost_global {
            if s.current(global.ghosts[k as usize].source) {
                holder[k as usize] = s.rank;
            }
        }
    }
    subs.iter()
        .map(|s| {
            let local_of = |g: u32| s.local_of(g).expect("an owned automaton is held");
            let n_local = s.real_global.len();
            let mut l = Lists::default();
            for (&li, &g) in s.owned_local.iter().zip(&s.owned) {
                l.reals.0.push(li);
                l.reals.1.push(g);
            }
            for (k, &g) in s.ghost_global.iter().enumerate() {
                if holder[g as usize] == s.rank {
                    l.ghosts.0.push((n_local + k) as u32);
                    l.ghosts.1.push((n + g as usize) as u32);
                }
            }
            for (b, &g) in s.bond_global.iter().enumerate() {
                if s.owns(global.ends()[g as usize][0]) {
                    l.bonds.0.push(b as u32);
                    l.bonds.1.push(g);
                }
            }
            for automata in sampled {
                let (local, global): (Vec<u32>, Vec<u32>) = automata
                    .iter()
                    .filter(|&&g| s.owns(g))
                    .map(|&g| (local_of(g), g))
                    .unzip();
                l.samples.push((local, global));
            }
            for (p, motion) in sim.constraints.prescribed.iter().enumerate() {
                let owned = motion
                    .automata
                    .iter()
                    .enumerate()
                    .filter(|&(_, &a)| s.owns(a));
                for (j, (k, _)) in owned.enumerate() {
                    l.prescribed.0.push((p as u32, j as u32));
                    l.prescribed.1.push((p as u32, k as u32));
                }
            }
            l
        })
        .collect()
}

/// At most 10 vectors of 3 components, εv and the dissipated work.
const MAX_ARRAYS: usize = 32;

/// The arrays of a gather, in a fixed-size list: a gather allocates nothing.
struct Arrays<S> {
    items: [S; MAX_ARRAYS],
    len: usize,
}

impl<S: Default> Arrays<S> {
    fn new() -> Self {
        Arrays {
            items: std::array::from_fn(|_| S::default()),
            len: 0,
        }
    }
    fn push(&mut self, s: S) {
        self.items[self.len] = s;
        self.len += 1;
    }
}

impl<S> std::ops::Deref for Arrays<S> {
    type Target = [S];
    fn deref(&self) -> &[S] {
        &self.items[..self.len]
    }
}

impl<S> std::ops::DerefMut for Arrays<S> {
    fn deref_mut(&mut self) -> &mut [S] {
        &mut self.items[..self.len]
    }
}

/// The per-automaton arrays that the output reads: those of every slot, then (`reals`) θ,
/// the force and the moment, which exist for real automata only; εv last.
fn automaton_arrays(s: &System, reals: bool) -> Arrays<&[f64]> {
    let every = [&s.pos, &s.vel, &s.omega, &s.omega_macro, &s.reaction];
    let real_only = [&s.theta, &s.force, &s.moment, &s.visc_force, &s.visc_moment];
    let mut a = Arrays::new();
    let extra = if reals { &real_only[..] } else { &[] };
    for x in every.iter().chain(extra).filter(|x| !x.is_empty()) {
        a.push(&x.x[..]);
        a.push(&x.y[..]);
        a.push(&x.z[..]);
    }
    a.push(&s.eps_v[..]);
    if reals && !s.dissipated.is_empty() {
        a.push(&s.dissipated[..]);
    }
    a
}

/// `automaton_arrays`, writable, in the same order.
fn automaton_arrays_mut(s: &mut System, reals: bool) -> Arrays<&mut [f64]> {
    let System {
        pos,
        vel,
        omega,
        omega_macro,
        reaction,
        theta,
        force,
        moment,
        visc_force,
        visc_moment,
        eps_v,
        dissipated,
        ..
    } = s;
    let every = [pos, vel, omega, omega_macro, reaction];
    let real_only = [theta, force, moment, visc_force, visc_moment];
    let mut a = Arrays::new();
    let extra = real_only.into_iter().filter(|_| reals);
    for x in every.into_iter().chain(extra).filter(|x| !x.is_empty()) {
        a.push(&mut x.x[..]);
        a.push(&mut x.y[..]);
        a.push(&mut x.z[..]);
    }
    a.push(&mut eps_v[..]);
    if reals && !dissipated.is_empty() {
        a.push(&mut dissipated[..]);
    }
    a
}

fn bond_arrays(s: &System) -> Arrays<&[f64]> {
    let mut a = Arrays::new();
    for v in [&s.tau, &s.phi, &s.tau_couple] {
        if !v.is_empty() {
            a.push(&v.x[..]);
            a.push(&v.y[..]);
            a.push(&v.z[..]);
        }
    }
    a
}

fn bond_arrays_mut(s: &mut System) -> Arrays<&mut [f64]> {
    let System {
        tau,
        phi,
        tau_couple,
        ..
    } = s;
    let mut a = Arrays::new();
    for v in [tau, phi, tau_couple] {
        if !v.is_empty() {
            a.push(&mut v.x[..]);
            a.push(&mut v.y[..]);
            a.push(&mut v.z[..]);
        }
    }
    a
}

fn pack(arrays: &[&[f64]], at: &[u32], out: &mut Vec<f64>) {
    for a in arrays {
        out.extend(at.iter().map(|&i| a[i as usize]));
    }
}

fn unpack(arrays: &mut [&mut [f64]], at: &[u32], data: &[f64], from: &mut usize) {
    for a in arrays.iter_mut() {
        for &i in at {
            a[i as usize] = data[*from];
            *from += 1;
        }
    }
}

/// What a gather brings to rank 0.
#[derive(Clone, Copy, PartialEq)]
enum Gather {
    /// The automata of the samplers due (`Decomposed::due`).
    Samples,
    /// Every owned automaton, held ghost and owned bond.
    Full,
}

/// The number of values of a rank's gather (`pack_gather`): every rank holds the same
/// arrays, so rank 0 counts them in its own system.
fn gather_len(local: &System, l: &Lists, what: Gather, due: &[bool]) -> usize {
    let per_real = automaton_arrays(local, true).len();
    match what {
        Gather::Samples => per_real * due_samples(l, due).map(|s| s.0.len()).sum::<usize>(),
        Gather::Full => {
            per_real * l.reals.0.len()
                + automaton_arrays(local, false).len() * l.ghosts.0.len()
                + bond_arrays(local).len() * l.bonds.0.len()
                + 9 * l.prescribed.0.len()
        }
    }
}

/// A rank's values of a gather, packed.
/// The lists of the samplers that `due` marks.
fn due_samples<'a>(
    l: &'a Lists,
    due: &'a [bool],
) -> impl Iterator<Item = &'a (Vec<u32>, Vec<u32>)> {
    l.samples
        .iter()
        .zip(due)
        .filter(|(_, d)| **d)
        .map(|(s, _)| s)
}

fn pack_gather(sim: &Simulation, l: &Lists, what: Gather, due: &[bool], out: &mut Vec<f64>) {
    let local = &sim.sys;
    out.clear();
    match what {
        Gather::Samples => {
            let arrays = automaton_arrays(local, true);
            for s in due_samples(l, due) {
                pack(&arrays, &s.0, out);
            }
        }
        Gather::Full => {
            pack(&automaton_arrays(local, true), &l.reals.0, out);
            pack(&automaton_arrays(local, false), &l.ghosts.0, out);
            pack(&bond_arrays(local), &l.bonds.0, out);
            // For a checkpoint, which rank 0 writes from the gathered model.
            let (prev, vhalf) = sim.prescribed_history();
            for &(p, j) in &l.prescribed.0 {
                let ((x, v), w) = (prev[p as usize][j as usize], vhalf[p as usize][j as usize]);
                out.extend(
                    x.to_array()
                        .into_iter()
                        .chain(v.to_array())
                        .chain(w.to_array()),
                );
            }
        }
    }
}

fn unpack_gather(sim: &mut Simulation, l: &Lists, what: Gather, due: &[bool], data: &[f64]) {
    if what == Gather::Full {
        let start = data.len() - 9 * l.prescribed.1.len();
        let (prev, vhalf) = sim.prescribed_history_mut();
        let v3 = |c: &[f64]| glam::DVec3::new(c[0], c[1], c[2]);
        for (&(p, k), c) in l.prescribed.1.iter().zip(data[start..].chunks_exact(9)) {
            prev[p as usize][k as usize] = (v3(&c[..3]), v3(&c[3..6]));
            vhalf[p as usize][k as usize] = v3(&c[6..]);
        }
        unpack_state(&mut sim.sys, l, what, due, &data[..start]);
    } else {
        unpack_state(&mut sim.sys, l, what, due, data);
    }
}

fn unpack_state(global: &mut System, l: &Lists, what: Gather, due: &[bool], data: &[f64]) {
    let mut at = 0;
    match what {
        Gather::Samples => {
            let mut arrays = automaton_arrays_mut(global, true);
            for s in due_samples(l, due) {
                unpack(&mut arrays, &s.1, data, &mut at);
            }
        }
        Gather::Full => {
            unpack(
                &mut automaton_arrays_mut(global, true),
                &l.reals.1,
                data,
                &mut at,
            );
            unpack(
                &mut automaton_arrays_mut(global, false),
                &l.ghosts.1,
                data,
                &mut at,
            );
            unpack(&mut bond_arrays_mut(global), &l.bonds.1, data, &mut at);
        }
    }
    assert_eq!(at, data.len(), "gathered values and slots differ");
}

/// Flags of the collective after every step.
const UNSTABLE: u8 = 1;
const STOP: u8 = 2;
/// Rank 0's wall clock asks for a checkpoint: every rank writes its part after this step.
const CHECKPOINT: u8 = 4;

/// The part of a decomposed run that every rank runs: its local simulation and the step
/// protocol (the collective flags, the work terms, the gathers to rank 0).
pub struct Decomposed {
    local: Simulation,
    lists: Vec<Lists>,
    rank: usize,
    /// Gather the whole state for samples (a sampler reads the stress).
    full_samples: bool,
    buffer: Vec<f64>,
    /// Rank 0: the rank of every external-work term, in the one-process order (loads, then
    /// prescribed motions, each in list order), the receive buffers of the other ranks'
    /// terms and the cursors into them.
    term_owner: Vec<u32>,
    terms: Vec<Vec<f64>>,
    next: Vec<usize>,
    /// Every rank stops before the next step (a signal reached one of them).
    stop: bool,
    /// A signal reached this rank (it goes into the next collective).
    signalled: bool,
    /// Rank 0: a wall-clock checkpoint is due (it goes into the next collective).
    wall_pending: bool,
    /// The collective of this step asked for a checkpoint.
    wall_now: bool,
    /// Ranks along x, y and z.
    grid: [usize; 3],
    /// Halo automata of this rank that the exchange fills.
    received: usize,
    /// Seconds this rank waited in the set-up's halo exchanges (for the other ranks to
    /// finish building their parts), left out of the share of the steps in messages.
    setup_wait: f64,
    /// Every rank writes the output file (`output::h5md::collective`).
    collective_output: bool,
    /// Rank 0: a gather happened at this step, after which the others serve the output.
    session: bool,
    /// The local real automata this rank owns (its part of a frame's sums).
    owned_mask: Vec<bool>,
    /// Rank 0: bytes of state that the other ranks sent it (gathers; the frames' sums
    /// apart).
    gathered_bytes: u64,
    /// The samplers due at this step: their automata go to rank 0.
    due: Vec<bool>,
    /// When the samplers sample, and what the other ranks open of their series.
    plan: SamplePlan,
}

/// What a rank other than 0 receives from rank 0 before its part.
#[derive(serde::Serialize, serde::Deserialize)]
struct Welcome {
    sub: Subdomain,
    lists: Lists,
    grid: [usize; 3],
    plan: SamplePlan,
}

/// The samplers as the ranks other than 0 follow them: when each samples, whether a sample
/// reads the neighbours (the whole state is gathered then), and the series they open.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct SamplePlan {
    every: Vec<u64>,
    full: bool,
    series: Vec<SeriesWire>,
}

impl SamplePlan {
    fn due(&self, step: u64, last_step: u64) -> bool {
        self.every
            .iter()
            .any(|&every| crate::probes::due_every(every, step, last_step))
    }
}

/// Of a series layout, what a rank other than 0 opens in a collectively written file: the
/// names, the rows and each element's components and type.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct SeriesWire {
    name: String,
    rows: Option<usize>,
    elements: Vec<(String, usize, bool)>,
}

impl SeriesWire {
    fn of(l: &crate::probes::SeriesLayout) -> SeriesWire {
        SeriesWire {
            name: l.name.clone(),
            rows: l.rows,
            elements: (l.elements.iter())
                .map(|e| (e.name.to_string(), e.comps, e.f32))
                .collect(),
        }
    }

    fn layout(&self) -> crate::probes::SeriesLayout {
        crate::probes::SeriesLayout {
            name: self.name.clone(),
            rows: self.rows,
            elements: (self.elements.iter())
                .map(|(name, comps, f32)| crate::probes::ElementLayout {
                    // A layout names its elements with static strings; these few names are
                    // made once per run.
                    name: Box::leak(name.clone().into_boxed_str()),
                    unit: "",
                    comps: *comps,
                    f32: *f32,
                    components: None,
                })
                .collect(),
            fixed: Vec::new(),
            attrs: Vec::new(),
            samples: None,
        }
    }
}

/// Bytes per message of a streamed value (`send_value`): the receiver holds one message,
/// not the whole value in bytes as well as the value.
const STREAM_BYTES: usize = 1 << 26;

/// Send `value` to one rank as bytes (postcard), in messages of at most `STREAM_BYTES`.
fn send_value<T: serde::Serialize>(
    to: &mpi::topology::Process<'_>,
    value: &T,
) -> Result<(), String> {
    use std::io::Write as _;
    let stream = SendStream {
        to,
        buffer: Vec::with_capacity(STREAM_BYTES),
    };
    postcard::to_io(value, stream)
        .map_err(|e| e.to_string())?
        .flush()
        .map_err(|e| e.to_string())
}

/// A value from `send_value`.
fn receive_value<T: serde::de::DeserializeOwned>(
    from: &mpi::topology::Process<'_>,
) -> Result<T, String> {
    // Scratch for the longest string of the value.
    let mut scratch = vec![0u8; 1 << 16];
    let stream = ReceiveStream {
        from,
        buffer: Vec::new(),
        at: 0,
    };
    postcard::from_io((stream, &mut scratch[..]))
        .map(|(value, _)| value)
        .map_err(|e| e.to_string())
}

/// Sends what it is given in messages of `STREAM_BYTES`, the rest at `flush`; never an
/// empty message, so the receiver takes exactly the messages that its value needs.
struct SendStream<'a> {
    to: &'a mpi::topology::Process<'a>,
    buffer: Vec<u8>,
}

impl std::io::Write for SendStream<'_> {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        let n = (STREAM_BYTES - self.buffer.len()).min(bytes.len());
        self.buffer.extend_from_slice(&bytes[..n]);
        if self.buffer.len() == STREAM_BYTES {
            self.flush()?;
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if !self.buffer.is_empty() {
            self.to.send(&self.buffer[..]);
            self.buffer.clear();
        }
        Ok(())
    }
}

/// Reads the messages of a `SendStream`, each when the one before is used up.
struct ReceiveStream<'a> {
    from: &'a mpi::topology::Process<'a>,
    buffer: Vec<u8>,
    at: usize,
}

impl std::io::Read for ReceiveStream<'_> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if out.is_empty() {
            return Ok(0);
        }
        if self.at == self.buffer.len() {
            (self.buffer, _) = self.from.receive_vec::<u8>();
            self.at = 0;
        }
        let n = (self.buffer.len() - self.at).min(out.len());
        out[..n].copy_from_slice(&self.buffer[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

impl Decomposed {
    /// Rank 0: split `global` (the simulation at its start, or set from the checkpoint of a
    /// resume: `resumed`) over the ranks of `MPI_COMM_WORLD`, send every other rank its part
    /// (`join` receives it) and set up rank 0's own. Only rank 0 builds the whole model.
    pub fn lead(
        global: &mut Simulation,
        parts: &Partition,
        samplers: &[crate::probes::Sampler],
        resumed: bool,
    ) -> Result<Self, String> {
        let (rank, ranks) = rank_and_size();
        assert_eq!(rank, 0, "rank 0 leads the decomposition");
        if parts.ranks() != ranks {
            return Err(format!(
                "a partition of {} ranks for {ranks} MPI ranks",
                parts.ranks()
            ));
        }
        let subs = super::split(&global.sys, parts);
        let sampled: Vec<&[u32]> = samplers.iter().map(|s| s.automata()).collect();
        let lists = lists(global, &subs, &sampled);
        let plan = SamplePlan {
            every: samplers.iter().map(|s| s.every).collect(),
            full: samplers.iter().any(|s| s.reads_neighbours()),
            series: samplers.iter().map(|s| SeriesWire::of(&s.layout)).collect(),
        };
        let part = |sub: &Subdomain, global: &mut Simulation| {
            if resumed {
                super::LocalPart::resumed(global, sub)
            } else {
                super::LocalPart::of(global, sub)
            }
        };
        let world = SimpleCommunicator::world();
        for (r, sub) in subs.iter().enumerate().skip(1) {
            let welcome = Welcome {
                sub: sub.clone(),
                lists: lists[r].clone(),
                grid: parts.grid_shape(),
                plan: plan.clone(),
            };
            let to = world.process_at_rank(r as i32);
            send_value(&to, &welcome)?;
            send_value(&to, &part(sub, global)?)?;
        }
        let local = part(&subs[0], global)?.simulation(MpiHalo::halo(&subs[0]))?;
        let term_owner: Vec<u32> = global
            .loads
            .iter()
            .map(|l| &l.automata)
            .chain(global.constraints.prescribed.iter().map(|p| &p.automata))
            .flatten()
            .map(|&a| parts.owner(a as usize) as u32)
            .collect();
        let terms = (0..ranks)
            .map(|r| vec![0.0; term_owner.iter().filter(|&&o| o as usize == r).count()])
            .collect();
        Ok(
            Decomposed::with(local, &subs[0], lists, parts.grid_shape(), plan)
                .with_terms(term_owner, terms),
        )
    }

    /// A rank other than 0: receive this rank's part from rank 0 (`lead`) and set it up.
    /// The rank never holds more of the model than its part.
    pub fn join() -> Result<Self, String> {
        let (rank, ranks) = rank_and_size();
        let world = SimpleCommunicator::world();
        let root = world.process_at_rank(0);
        let welcome: Welcome = receive_value(&root)?;
        let part: super::LocalPart =
            receive_value(&root).map_err(|e| format!("the part of rank {rank}: {e}"))?;
        if welcome.sub.rank != rank || welcome.sub.ranks != ranks {
            return Err(format!(
                "rank {rank} of {ranks} received the part of rank {} of {}",
                welcome.sub.rank, welcome.sub.ranks
            ));
        }
        let local = part.simulation(MpiHalo::halo(&welcome.sub))?;
        let mut lists = vec![Lists::default(); ranks];
        lists[rank] = welcome.lists;
        Ok(Decomposed::with(
            local,
            &welcome.sub,
            lists,
            welcome.grid,
            welcome.plan,
        ))
    }

    fn with(
        mut local: Simulation,
        sub: &Subdomain,
        lists: Vec<Lists>,
        grid: [usize; 3],
        plan: SamplePlan,
    ) -> Self {
        local.record_work_terms = true;
        let ranks = lists.len();
        let setup_wait = match &local.sys.halo {
            Halo::Mpi(halo) => halo.traffic().2,
            _ => 0.0,
        };
        let mut owned_mask = vec![false; local.sys.n_real];
        for &l in &lists[sub.rank].reals.0 {
            owned_mask[l as usize] = true;
        }
        Decomposed {
            owned_mask,
            gathered_bytes: 0,
            due: vec![false; plan.every.len()],
            setup_wait,
            term_owner: Vec::new(),
            terms: Vec::new(),
            next: vec![0; ranks],
            local,
            lists,
            rank: sub.rank,
            full_samples: plan.full,
            plan,
            buffer: Vec::new(),
            stop: false,
            signalled: false,
            wall_pending: false,
            wall_now: false,
            grid,
            received: sub.received(),
            collective_output: false,
            session: false,
        }
    }

    fn with_terms(mut self, term_owner: Vec<u32>, terms: Vec<Vec<f64>>) -> Self {
        self.term_owner = term_owner;
        self.terms = terms;
        self
    }

    /// The process grid (ranks along x, y and z).
    pub fn grid(&self) -> [usize; 3] {
        self.grid
    }

    /// The layouts of the sampled series, as a rank other than 0 opens them in a
    /// collectively written file.
    pub fn series_layouts(&self) -> Vec<crate::probes::SeriesLayout> {
        self.plan.series.iter().map(SeriesWire::layout).collect()
    }

    /// Write the output file from every rank (`output::h5md::collective`): rank 0 runs the
    /// writer, the others pass a `Follower` to `follow`.
    pub fn write_output_collectively(&mut self) {
        self.collective_output = true;
    }

    /// (global index, local slot) of every automaton this rank owns.
    pub fn owned(&self) -> Vec<(u32, u32)> {
        let (slots, globals) = &self.lists[self.rank].reals;
        globals.iter().copied().zip(slots.iter().copied()).collect()
    }

    /// One step and its collective: returns the flags of all ranks.
    fn step_local(&mut self, stop_here: bool) -> (u8, Option<crate::integrator::Instability>) {
        let status = self.local.step();
        let mine = (u8::from(status.is_err()) * UNSTABLE)
            | (u8::from(stop_here) * STOP)
            | (u8::from(std::mem::take(&mut self.wall_pending)) * CHECKPOINT);
        let mut all = 0u8;
        SimpleCommunicator::world().all_reduce_into(
            &mine,
            &mut all,
            mpi::collective::SystemOperation::bitwise_or(),
        );
        self.stop = all & STOP != 0;
        self.wall_now = all & CHECKPOINT != 0;
        (all, status.err())
    }

    /// Send this rank's part of a gather to rank 0 (ranks other than 0).
    fn send(&mut self, what: Gather) {
        let l = &self.lists[self.rank];
        pack_gather(&self.local, l, what, &self.due, &mut self.buffer);
        SimpleCommunicator::world()
            .process_at_rank(0)
            .send(&self.buffer[..]);
    }

    /// Send this rank's part of a frame's sums to rank 0 (ranks other than 0).
    fn send_frame_sums(&self) {
        let sums = self.local.frame_sums(Some(&self.owned_mask));
        let world = SimpleCommunicator::world();
        if let Err(m) = send_value(&world.process_at_rank(0), &sums) {
            eprintln!(
                "error: rank {}: cannot send the sums of a frame: {m}",
                self.rank
            );
            abort(1);
        }
    }

    fn send_terms(&self) {
        SimpleCommunicator::world()
            .process_at_rank(0)
            .send(&self.local.work_terms[..]);
    }

    /// Rank 0: bring every rank's part of a gather into `global`.
    fn gather(&mut self, global: &mut Simulation, what: Gather) {
        let world = SimpleCommunicator::world();
        pack_gather(
            &self.local,
            &self.lists[0],
            what,
            &self.due,
            &mut self.buffer,
        );
        unpack_gather(global, &self.lists[0], what, &self.due, &self.buffer);
        for r in 1..self.lists.len() {
            let len = gather_len(&self.local.sys, &self.lists[r], what, &self.due);
            self.buffer.resize(len, 0.0);
            world
                .process_at_rank(r as i32)
                .receive_into(&mut self.buffer[..]);
            self.gathered_bytes += 8 * len as u64;
            unpack_gather(global, &self.lists[r], what, &self.due, &self.buffer);
        }
        global.counters = self.local.counters.clone();
    }

    /// Rank 0: the external work of the step, its terms added in the order of the
    /// one-process run (loads, then prescribed motions, each in list order).
    fn add_work(&mut self, global: &mut Simulation) {
        let world = SimpleCommunicator::world();
        for (r, buf) in self.terms.iter_mut().enumerate().skip(1) {
            world.process_at_rank(r as i32).receive_into(&mut buf[..]);
        }
        self.next.fill(0);
        let mut work = 0.0;
        for &r in &self.term_owner {
            let r = r as usize;
            let stream = if r == 0 {
                &self.local.work_terms
            } else {
                &self.terms[r]
            };
            work += stream[self.next[r]];
            self.next[r] += 1;
        }
        global.external_work += work;
    }

    /// The loop of a rank other than 0: the same steps, collectives and gathers as
    /// `run::execute` makes through the engine on rank 0.
    pub fn follow(
        mut self,
        steps: u64,
        frame_every: u64,
        checkpoint_every: Option<u64>,
        stop: &crate::run::StopRequest,
        mut output: Option<crate::output::h5md::Follower>,
    ) -> u8 {
        // The output's commands, after the gathers of a step as rank 0 writes after them.
        let rank = self.rank;
        let serve = |output: &mut Option<crate::output::h5md::Follower>,
                     local: &crate::system::System| {
            if let Some(o) = output
                && let Err(m) = o.serve(local)
            {
                eprintln!("error: rank {rank}: {m}");
                abort(1);
            }
        };
        serve(&mut output, &self.local.sys);
        let mut code = 0;
        while self.local.step < steps {
            if self.stop {
                break;
            }
            let (flags, _) = self.step_local(stop.requested());
            self.send_terms();
            if flags & UNSTABLE != 0 {
                self.send(Gather::Full);
                code = 1;
                break;
            }
            let step = self.local.step;
            let mut gathered = false;
            if self.plan.due(step, steps) {
                for (d, &every) in self.due.iter_mut().zip(&self.plan.every) {
                    *d = crate::probes::due_every(every, step, steps);
                }
                self.send(if self.full_samples {
                    Gather::Full
                } else {
                    Gather::Samples
                });
                gathered = true;
            }
            if step.is_multiple_of(frame_every) || step == steps {
                // A file that every rank writes needs only the frame's sums at rank 0.
                if self.collective_output {
                    self.send_frame_sums();
                } else {
                    self.send(Gather::Full);
                }
                if let Some(o) = &mut output {
                    o.capture_frame(&self.local.sys);
                }
                gathered = true;
            }
            // As rank 0 decides in `run::execute` (`Engine::checkpoint_due`).
            let scheduled = checkpoint_every.is_some_and(|k| step.is_multiple_of(k));
            if (scheduled || self.wall_now) && step < steps {
                self.send(Gather::Full);
                gathered = true;
            }
            if gathered {
                serve(&mut output, &self.local.sys);
            }
        }
        if self.stop && code == 0 {
            // Rank 0 writes a checkpoint: the job can be resumed (EX_TEMPFAIL), as rank 0
            // exits; after Ctrl-C the code of SIGINT.
            code = match stop.signal() {
                Some(signal_hook::consts::SIGINT) => 130,
                _ => 75,
            };
        }
        self.send(Gather::Full);
        // The last session ends with the file closed.
        serve(&mut output, &self.local.sys);
        self.traffic_summary();
        code
    }

    /// On every rank after the run: the halo bytes of all ranks per step, and the largest
    /// share of a rank's step time spent in the halo messages (the line, on rank 0).
    fn traffic_summary(&self) -> Option<String> {
        let world = SimpleCommunicator::world();
        let Halo::Mpi(halo) = &self.local.sys.halo else {
            return None;
        };
        let (bytes, _, wait) = halo.traffic();
        let steps = self.local.step.max(1);
        let step_seconds = self.local.counters.total().as_secs_f64().max(1e-12);
        let share = (wait - self.setup_wait) / step_seconds;
        let mut all_bytes = 0u64;
        let mut max_share = 0.0f64;
        let sum = mpi::collective::SystemOperation::sum();
        world.all_reduce_into(&bytes, &mut all_bytes, sum);
        world.all_reduce_into(
            &share,
            &mut max_share,
            mpi::collective::SystemOperation::max(),
        );
        (self.rank == 0).then(|| {
            format!(
                "decomposition: {} ranks ({}), {} halo automata on rank 0 ({} exchanged), \
                 halo {:.1} kB per step over all ranks, at most {:.1} % of a rank's step time \
                 in the halo messages, {:.1} MB of state gathered to rank 0",
                self.lists.len(),
                super::partition::layout(self.grid),
                self.local.sys.n_real - self.lists[0].reals.0.len(),
                self.received,
                all_bytes as f64 / steps as f64 / 1e3,
                100.0 * max_share,
                self.gathered_bytes as f64 / 1e6
            )
        })
    }
}

/// Rank 0's engine: its part steps, and the output's simulation receives what it reads.
impl crate::run::Engine for Decomposed {
    fn step(&mut self, sim: &mut Simulation) -> Result<(), crate::integrator::Instability> {
        let (flags, mine) = self.step_local(self.signalled);
        self.add_work(sim);
        sim.step = self.local.step;
        sim.time = self.local.time;
        if flags & UNSTABLE != 0 {
            self.gather(sim, Gather::Full);
            // The one-process guard on the gathered state names the automaton it would.
            return Err(sim
                .check_stability()
                .err()
                .or(mine)
                .expect("a rank found the step unstable"));
        }
        Ok(())
    }

    fn stop_requested(&mut self, local: bool) -> bool {
        // This rank's signal goes into the next collective; every rank stops after it.
        self.signalled = local;
        self.stop
    }

    fn before_samples(&mut self, sim: &mut Simulation, due: &[bool]) {
        self.due.copy_from_slice(due);
        let what = if self.full_samples {
            Gather::Full
        } else {
            Gather::Samples
        };
        self.gather(sim, what);
        self.session = self.collective_output;
    }

    fn before_frame(&mut self, sim: &mut Simulation) {
        // Every rank writes its own rows of a collectively written file: the state stays.
        if !self.collective_output {
            self.gather(sim, Gather::Full);
        }
        self.session = self.collective_output;
    }

    fn before_end(&mut self, sim: &mut Simulation) {
        self.gather(sim, Gather::Full);
        self.session = self.collective_output;
    }

    fn frame_sums(&mut self, sim: &Simulation) -> FrameSums {
        if !self.collective_output {
            return sim.frame_sums(None);
        }
        // Exact sums: merged in any order, the one-process bits.
        let mut sums = self.local.frame_sums(Some(&self.owned_mask));
        let world = SimpleCommunicator::world();
        for r in 1..self.lists.len() {
            let part: FrameSums =
                receive_value(&world.process_at_rank(r as i32)).unwrap_or_else(|m| {
                    eprintln!("error: the sums of a frame from rank {r}: {m}");
                    abort(1)
                });
            sums.merge(&part);
        }
        sums
    }

    fn own_rows(&self) -> Option<(&System, &[u32])> {
        self.collective_output
            .then(|| (&self.local.sys, &self.lists[0].reals.0[..]))
    }

    fn checkpoints(&self) -> bool {
        true
    }

    fn checkpoint_due(&mut self, scheduled: bool, wall_due: bool) -> bool {
        // Rank 0's wall clock alone decides; the others learn it from the next collective,
        // so every rank writes its part after the same step.
        let due = scheduled || self.wall_now;
        if wall_due && !due {
            self.wall_pending = true;
        }
        due
    }

    fn before_checkpoint(&mut self, sim: &mut Simulation) {
        self.gather(sim, Gather::Full);
        self.session = self.collective_output;
    }

    fn collective_output(&self) -> Option<Vec<u32>> {
        self.collective_output.then(|| {
            let mut rows = self.lists[0].reals.1.clone();
            rows.sort_unstable();
            rows
        })
    }

    fn output_session(&mut self) -> bool {
        std::mem::take(&mut self.session)
    }

    fn summary(&mut self) -> Option<String> {
        self.traffic_summary()
    }
}
