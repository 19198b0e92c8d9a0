//! The output file of a decomposed run, written by every rank through MPI-IO (feature `mpi`).
//!
//! - Rank 0 creates the file alone, with the serial driver, as one process does: every
//!   group, attribute and fixed dataset, among them the variable-length texts that HDF5 1.10
//!   does not write in parallel. A resume opens it alone the same way. Then it closes it.
//! - Every rank then opens the file through MPI-IO (`Open`). From there every call that
//!   changes its metadata (a series grows, a flush) is made by all ranks, in the same order.
//!   Rank 0 writes the values; a compressed dataset takes collective transfers, in which the
//!   other ranks take part with no rows.
//! - At the end every rank closes the file (`Close`), and rank 0 opens it alone again to record
//!   the status and the energy balance (variable-length strings) and write the XDMF sidecars.
//!
//! Rank 0 drives. What `run::execute` hands the writer waits in a queue until a session: a
//! step at which every rank took part in a gather (`Engine::output_session`), the start and
//! the end. Then rank 0 broadcasts one command per item and every rank carries it out; the
//! other ranks serve the commands (`Follower::serve`) until `End` or `Close`.
//!
//! An HDF5 error on any rank ends the job (`domain::mpi::abort`): the frames flushed before are
//! kept, and `/parameters@status` still says "running".

use super::*;
use crate::output::mpio::{self, Transfer, Values};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

const OPEN: u64 = 1;
const FRAME: u64 = 2;
const BLOCK: u64 = 3;
const FLUSH: u64 = 4;
const END: u64 = 5;
const CLOSE: u64 = 6;

/// A command: kind and up to three numbers, from rank 0 to every rank.
fn broadcast(command: &mut [u64; 4]) {
    SimpleCommunicator::world()
        .process_at_rank(0)
        .broadcast_into(&mut command[..]);
}

fn transfer(compressed: bool) -> Transfer {
    if compressed {
        Transfer::Collective
    } else {
        Transfer::Independent
    }
}

/// Open the file through MPI-IO on every rank (`path` only matters on rank 0, which sends it).
fn open_all(
    path: &Path,
    settings: &OutputSettings,
    layouts: &[SeriesLayout],
    started: std::time::Instant,
) -> hdf5::Result<Parts> {
    use std::os::unix::ffi::{OsStrExt, OsStringExt};
    let world = SimpleCommunicator::world();
    let root = world.process_at_rank(0);
    let mut bytes = path.as_os_str().as_bytes().to_vec();
    let mut len = bytes.len() as u64;
    root.broadcast_into(&mut len);
    bytes.resize(len as usize, 0);
    root.broadcast_into(&mut bytes[..]);
    let path = PathBuf::from(std::ffi::OsString::from_vec(bytes));
    let file = mpio::open(&path, &world)?;
    open_parts(file, settings, layouts, started)
}

/// Close the file on every rank: the datasets first, then the file (strong close degree).
fn close_all(parts: Parts) -> hdf5::Result<()> {
    let Parts {
        file,
        step,
        time,
        fields,
        observables,
        edges,
        parameters,
        provenance,
        series,
        ..
    } = parts;
    drop((
        step,
        time,
        fields,
        observables,
        edges,
        parameters,
        provenance,
        series,
    ));
    mpio::close(file)
}

/// A frame `t` on every rank: every frame series grows by one; each rank writes the rows
/// `rows` (its own automata, ascending) of every field (`fields`), and rank 0 (`frame`) the
/// step, time, observables and box.
fn frame_ops(
    h: &Parts,
    settings: &OutputSettings,
    t: usize,
    frame: Option<(&Frame, &[f64; 3])>,
    rows: &[u32],
    fields: &[FieldData],
) -> hdf5::Result<()> {
    h.step.resize(t + 1)?;
    h.time.resize(t + 1)?;
    if let Some((f, _)) = frame {
        h.step.write_slice(&[f.step as i64], t..t + 1)?;
        h.time.write_slice(&[f.time], t..t + 1)?;
    }
    for ((s, &field), data) in h.fields.iter().zip(&settings.fields).zip(fields) {
        s.value.resize((t + 1, h.n, field.components()))?;
        let values = match data {
            FieldData::F64(v) => Values::F64(v),
            FieldData::F32(v) => Values::F32(v),
        };
        mpio::write_samples(
            &s.value,
            t..t + 1,
            rows,
            values,
            transfer(settings.compression),
        )?;
    }
    for (i, ds) in h.observables.iter().enumerate() {
        ds.resize(t + 1)?;
        if let Some((f, _)) = frame {
            ds.write_slice(&[f.observables[i]], t..t + 1)?;
        }
    }
    if let Some(e) = &h.edges {
        e.resize((t + 1, 3))?;
        if let Some((_, box_edges)) = frame {
            let row = ndarray::ArrayView2::from_shape((1, 3), box_edges).expect("shape");
            e.write_slice(row, (t..t + 1, ..))?;
        }
    }
    h.file.flush()
}

/// `k` samples of series `series` from sample `t` on every rank; rank 0 (`block`) writes them.
fn block_ops(
    h: &Parts,
    compressed: bool,
    series: usize,
    t: usize,
    k: usize,
    block: Option<&Block>,
    scratch: &mut Vec<f32>,
) -> hdf5::Result<()> {
    let s = &h.series[series];
    s.step.resize(t + k)?;
    s.time.resize(t + k)?;
    if let Some(b) = block {
        s.step.write_slice(&b.steps, t..t + k)?;
        s.time.write_slice(&b.times, t..t + k)?;
    }
    for (e, (ds, comps, narrow)) in s.values.iter().enumerate() {
        let (c, narrow) = (*comps, *narrow);
        let v: &[f64] = block.map_or(&[], |b| &b.values[e]);
        if narrow {
            scratch.clear();
            scratch.extend(v.iter().map(|&x| x as f32));
        }
        let values = if narrow {
            Values::F32(scratch)
        } else {
            Values::F64(v)
        };
        match s.rows {
            Some(n) => {
                ds.resize((t + k, n, c))?;
                let rows: Vec<u32> = if block.is_some() {
                    (0..n as u32).collect()
                } else {
                    Vec::new()
                };
                mpio::write_samples(ds, t..t + k, &rows, values, transfer(compressed))?;
            }
            None => {
                ds.resize((t + k, c))?;
                if block.is_some() {
                    match values {
                        Values::F32(v) => {
                            let a = ndarray::ArrayView2::from_shape((k, c), v).expect("shape");
                            ds.write_slice(a, (t..t + k, ..))?;
                        }
                        Values::F64(v) => {
                            let a = ndarray::ArrayView2::from_shape((k, c), v).expect("shape");
                            ds.write_slice(a, (t..t + k, ..))?;
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

enum Item {
    Frame(Frame),
    Block(Block),
    Publish,
}

/// Rank 0's side: the state of the file (its handles over MPI-IO) and the queue.
pub(super) struct Writer {
    state: State,
    /// The automata of rank 0, ascending: the rows of the frames it writes.
    rows: Vec<u32>,
    queue: Vec<Item>,
    spare_frames: Vec<Frame>,
    spare_blocks: Vec<Block>,
    scratch: Vec<f32>,
}

fn failed(state: &State, e: &hdf5::Error) -> OutputError {
    let (no_space, why) = cause(e);
    let path = state.target.path().display();
    OutputError::failed(if no_space {
        format!(
            "no space left on device writing {path} at step {}",
            state.at_step
        )
    } else {
        format!("cannot write {path} at step {}: {why}", state.at_step)
    })
}

impl Writer {
    /// Rank 0: the file created alone (`state`, with a strong close degree), closed and opened
    /// again by every rank. Starts the first session.
    pub(super) fn new(state: State, rows: Vec<u32>) -> Result<Writer, OutputError> {
        let open = |path: &Path, settings: &OutputSettings, layouts: &[SeriesLayout], started| {
            broadcast(&mut [OPEN, 0, 0, 0]);
            open_all(path, settings, layouts, started)
        };
        let state = state
            .reopened_with(close_all, open)
            .map_err(|(target, e)| {
                OutputError::failed(format!(
                    "{}: cannot open the file on every rank through MPI-IO: {}",
                    target.path().display(),
                    cause(&e).1
                ))
            })?;
        Ok(Writer {
            state,
            rows,
            queue: Vec::new(),
            spare_frames: Vec::new(),
            spare_blocks: Vec::new(),
            scratch: Vec::new(),
        })
    }

    pub(super) fn rows(&self) -> &[u32] {
        &self.rows
    }

    pub(super) fn write(&mut self, frame: Frame) {
        self.queue.push(Item::Frame(frame));
    }

    pub(super) fn write_block(&mut self, block: Block) {
        self.queue.push(Item::Block(block));
    }

    pub(super) fn publish(&mut self) {
        self.queue.push(Item::Publish);
    }

    pub(super) fn recycled_frame(&mut self) -> Option<Frame> {
        self.spare_frames.pop()
    }

    pub(super) fn recycled(&mut self) -> Option<Block> {
        self.spare_blocks.pop()
    }

    /// Carry out the queue on every rank.
    fn run_queue(&mut self) -> Result<(), OutputError> {
        let compressed = self.state.settings.compression;
        for item in std::mem::take(&mut self.queue) {
            let st = &mut self.state;
            match item {
                Item::Frame(f) => {
                    st.at_step = f.step;
                    let t = st.frames;
                    broadcast(&mut [FRAME, t as u64, 0, 0]);
                    // The frame holds the rows of rank 0 only (`H5mdWriter::frame_rows`).
                    let meta = Some((&f, &st.box_edges));
                    frame_ops(&st.h, &st.settings, t, meta, &self.rows, &f.fields)
                        .map_err(|e| failed(st, &e))?;
                    st.frames += 1;
                    st.commit_pending();
                    if self.spare_frames.len() < 2 {
                        self.spare_frames.push(f);
                    }
                }
                Item::Block(b) => {
                    if let Some(&s) = b.steps.first() {
                        st.at_step = s.max(0) as u64;
                    }
                    let s = &st.h.series[b.series];
                    let (t, k) = (s.samples + s.pending, b.steps.len());
                    broadcast(&mut [BLOCK, b.series as u64, t as u64, k as u64]);
                    block_ops(
                        &st.h,
                        compressed,
                        b.series,
                        t,
                        k,
                        Some(&b),
                        &mut self.scratch,
                    )
                    .map_err(|e| failed(st, &e))?;
                    st.h.series[b.series].pending += k;
                    if self.spare_blocks.len() < 64 {
                        self.spare_blocks.push(b);
                    }
                }
                // The sidecars wait for the end: they read the file, which only rank 0 does.
                Item::Publish => st.target.publish()?,
            }
        }
        Ok(())
    }

    /// Flush on every rank; what the file then holds (for a checkpoint). The session goes on.
    pub(super) fn sync(&mut self) -> Result<OutputLengths, OutputError> {
        self.run_queue()?;
        broadcast(&mut [FLUSH, 0, 0, 0]);
        let st = &mut self.state;
        st.h.file.flush().map_err(|e| failed(st, &e))?;
        st.commit_pending();
        Ok(OutputLengths {
            frames: st.frames as u64,
            samples: st.h.series.iter().map(|s| s.samples as u64).collect(),
        })
    }

    /// End a session: the queue on every rank, then the other ranks go back to stepping.
    pub(super) fn end_session(&mut self) -> Result<(), OutputError> {
        self.run_queue()?;
        broadcast(&mut [END, 0, 0, 0]);
        Ok(())
    }

    /// The last session: the queue, the file closed on every rank, then opened by rank 0 alone
    /// for the status, the energy balance and the sidecars.
    pub(super) fn finish(
        mut self,
        status: &str,
        message: &str,
        balance: &Balance,
    ) -> Result<(), OutputError> {
        self.run_queue()?;
        broadcast(&mut [CLOSE, 0, 0, 0]);
        let mut state = self.state;
        state.commit_pending();
        let open = |path: &Path, settings: &OutputSettings, layouts: &[SeriesLayout], started| {
            open_file(path, false, false)
                .and_then(|file| open_parts(file, settings, layouts, started))
        };
        let mut state = state.reopened_with(close_all, open).map_err(|(target, e)| {
            OutputError::failed(format!(
                "{}: cannot close the file on every rank and open it alone to record its status: {}; the frames flushed so far are kept",
                target.path().display(),
                cause(&e).1
            ))
        })?;
        state.target.publish()?;
        let recorded = state
            .write_balance(balance)
            .and_then(|()| state.finish(status, message));
        match recorded {
            Ok(()) => {
                state.write_sidecars();
                Ok(())
            }
            Err(e) => Err(state.fail(e)),
        }
    }
}

/// The other ranks' side: the same calls, and the frame rows of their own automata.
pub struct Follower {
    h: Option<Parts>,
    settings: OutputSettings,
    layouts: Vec<SeriesLayout>,
    /// The automata of this rank, ascending, and their slots in its local system.
    rows: Vec<u32>,
    slots: Vec<u32>,
    /// The rows of the frame of this step, captured while rank 0 makes its frame.
    frame: Option<Vec<FieldData>>,
}

impl Follower {
    /// `owned`: (global index, local slot) of every automaton the rank owns.
    pub fn new(
        settings: &OutputSettings,
        layouts: Vec<SeriesLayout>,
        mut owned: Vec<(u32, u32)>,
    ) -> Follower {
        owned.sort_unstable();
        Follower {
            h: None,
            settings: settings.clone(),
            layouts,
            rows: owned.iter().map(|o| o.0).collect(),
            slots: owned.iter().map(|o| o.1).collect(),
            frame: None,
        }
    }

    /// Capture this rank's rows of the frame at this step (after its part of the gather, while
    /// rank 0 computes the energies and its own rows).
    pub fn capture_frame(&mut self, local: &crate::system::System) {
        self.frame = Some(super::super::capture_rows(
            local,
            &self.settings,
            &self.slots,
        ));
    }

    /// Carry out rank 0's commands until it ends the session; `Ok(true)` once the file is
    /// closed for good. `local`: this rank's system at the step of the session.
    pub fn serve(&mut self, local: &crate::system::System) -> Result<bool, String> {
        let mut scratch = Vec::new();
        loop {
            let mut c = [0u64; 4];
            broadcast(&mut c);
            let done = match c[0] {
                OPEN => {
                    let parts = open_all(
                        Path::new(""),
                        &self.settings,
                        &self.layouts,
                        std::time::Instant::now(),
                    );
                    self.h = Some(parts.map_err(|e| {
                        format!(
                            "cannot open the output file through MPI-IO: {}",
                            cause(&e).1
                        )
                    })?);
                    Ok(())
                }
                FRAME => {
                    let mine = match self.frame.take() {
                        Some(f) => f,
                        None => super::super::capture_rows(local, &self.settings, &self.slots),
                    };
                    frame_ops(
                        self.parts()?,
                        &self.settings,
                        c[1] as usize,
                        None,
                        &self.rows,
                        &mine,
                    )
                }
                BLOCK => block_ops(
                    self.parts()?,
                    self.settings.compression,
                    c[1] as usize,
                    c[2] as usize,
                    c[3] as usize,
                    None,
                    &mut scratch,
                ),
                FLUSH => self.parts()?.file.flush(),
                END => return Ok(false),
                CLOSE => {
                    let h = self.h.take().ok_or("the output file was never opened")?;
                    close_all(h)
                        .map_err(|e| format!("cannot close the output file: {}", cause(&e).1))?;
                    return Ok(true);
                }
                other => return Err(format!("unknown output command {other}")),
            };
            done.map_err(|e| format!("cannot write the output file: {}", cause(&e).1))?;
        }
    }

    fn parts(&self) -> Result<&Parts, String> {
        self.h
            .as_ref()
            .ok_or_else(|| "the output file was never opened".to_string())
    }
}
