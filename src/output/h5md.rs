//! H5MD 1.1 writer on its own thread. hdf5-metno serialises every HDF5 call behind a
//! global lock, so the solver hands frames over a bounded channel and keeps computing.
//! The file is flushed after every frame: a run that is stopped or killed keeps every
//! frame written so far. `/parameters@status` says whether the run completed. On a write
//! error (a full disk) the writer gives back the reserved space, trims every series to its
//! complete samples, records the status "failed" and stops.

use super::target::{PathError, Target};
use super::{Field, FieldData, Frame, OBSERVABLES, OutputSettings};
use crate::checkpoint::OutputLengths;
use crate::energy::Balance;
use crate::probes::{AttrValue, Block, FixedData, SeriesLayout};
use glam::DVec3;
use hdf5::types::VarLenUnicode;
use hdf5::{Dataset, File, Group};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

#[cfg(feature = "mpi")]
mod collective;
#[cfg(feature = "mpi")]
pub use collective::Follower;

/// Everything written once, at creation.
#[derive(Clone, Debug)]
pub struct RunMetadata {
    pub title: String,
    pub packing: String,
    /// Dimension of the model: 3, or 2 for the planar packings (values per unit thickness).
    pub dimension: u8,
    pub size: f64,
    pub initial_position: Vec<DVec3>,
    pub mass: Vec<f64>,
    pub inertia: Vec<f64>,
    /// Bonds between real automata.
    pub bonds: Vec<[u32; 2]>,
    /// Bonds to mirror images across symmetry planes: (real automaton, source of the image).
    pub mirror_bonds: Vec<[u32; 2]>,
    pub box_lo: DVec3,
    pub box_hi: DVec3,
    pub periodic: [bool; 3],
    pub scenario: String,
    pub scenario_effective: String,
    pub overrides: Vec<String>,
    /// Derived constants: (name, value, unit).
    pub constants: Vec<(String, f64, String)>,
    /// Derived counts (automata, bonds, steps, ...), stored as integers.
    pub counts: Vec<(String, i64)>,
    /// How the file was made (/parameters/provenance).
    pub provenance: crate::provenance::Provenance,
    /// Derived settings as text: (name, value).
    pub settings: Vec<(String, String)>,
    /// Probes and loading diagrams, each written to /observables/<name>.
    pub series: Vec<SeriesLayout>,
}

/// A failure of the output, in one line.
#[derive(Debug)]
pub struct OutputError {
    pub message: String,
    /// The output path cannot be used (exit 2), rather than a failure while writing (exit 1).
    pub bad_input: bool,
}

impl OutputError {
    pub fn failed(message: String) -> Self {
        OutputError {
            message,
            bad_input: false,
        }
    }
}

impl From<PathError> for OutputError {
    fn from(e: PathError) -> Self {
        OutputError {
            bad_input: !matches!(e, PathError::Io(_)),
            message: e.message().to_string(),
        }
    }
}

impl std::fmt::Display for OutputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}
impl std::error::Error for OutputError {}

/// The cause of an HDF5 error in a few words: the system's error text when a write
/// failed, else the first line of the HDF5 message. `true` if the disk is full.
fn cause(e: &hdf5::Error) -> (bool, String) {
    let text = e.to_string();
    let errno = text
        .split("errno = ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|d| d.parse::<i32>().ok());
    let system = text
        .split("error message = '")
        .nth(1)
        .and_then(|r| r.split('\'').next());
    if let Some(n) = errno {
        let io = std::io::Error::from_raw_os_error(n);
        if super::target::is_no_space(&io) {
            return (true, io.to_string());
        }
        return (false, system.map_or_else(|| io.to_string(), str::to_string));
    }
    let first = text.lines().next().unwrap_or("unknown HDF5 error");
    (false, first.chars().take(200).collect())
}

enum Msg {
    Frame(Frame),
    Block(Block),
    /// Move the file to its final name once the first frame is on disk; the reply says done.
    Publish(SyncSender<()>),
    /// Flush, and reply with what the file holds (for a checkpoint).
    Sync(SyncSender<OutputLengths>),
    Finish {
        status: String,
        message: String,
        balance: Box<Balance>,
    },
}

/// Handle of the writer thread.
pub struct H5mdWriter {
    tx: Option<SyncSender<Msg>>,
    handle: Option<JoinHandle<Result<(), OutputError>>>,
    path: PathBuf,
    /// Written blocks come back empty for reuse.
    returned: Receiver<Block>,
    returned_frames: Receiver<Frame>,
    /// A decomposed run's file, written by every rank on the main thread (no writer thread).
    #[cfg(feature = "mpi")]
    collective: Option<Box<collective::Writer>>,
}

pub(crate) fn vlu(s: &str) -> VarLenUnicode {
    VarLenUnicode::from_str(s).unwrap_or_else(|_| VarLenUnicode::from_str("?").unwrap())
}

pub(crate) fn str_attr(loc: &hdf5::Location, name: &str, value: &str) -> hdf5::Result<()> {
    loc.new_attr::<VarLenUnicode>()
        .shape(())
        .create(name)?
        .write_scalar(&vlu(value))
}

/// A fixed-length ASCII string attribute, scalar (one value) or of shape [values]: the type
/// H5MD 1.1 gives its own string attributes (names, versions, units, the box boundary).
/// Characters outside ASCII become '?'.
fn fixed_attr(loc: &hdf5::Location, name: &str, values: &[&str], scalar: bool) -> hdf5::Result<()> {
    const MOST: usize = 255;
    let ascii: Vec<String> = values
        .iter()
        .map(|v| {
            v.chars()
                .map(|c| if c.is_ascii() && c != '\0' { c } else { '?' })
                .take(MOST)
                .collect()
        })
        .collect();
    let size = ascii.iter().map(String::len).max().unwrap_or(0).max(1);
    let file_type =
        hdf5::Datatype::from_descriptor(&hdf5::types::TypeDescriptor::FixedAscii(size))?;
    let data = ascii
        .iter()
        .map(|v| hdf5::types::FixedAscii::<MOST>::from_ascii(v.as_bytes()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| hdf5::Error::from(e.to_string()))?;
    let builder = loc.new_attr_builder().empty_as(&file_type);
    if scalar {
        builder.shape(()).create(name)?.write_scalar(&data[0])
    } else {
        builder.shape(data.len()).create(name)?.write(&data)
    }
}

/// A `unit` attribute: fixed-length as H5MD asks, except in the MDAnalysis mode, whose
/// reader looks units up as Python str (h5py gives bytes for fixed-length strings).
fn unit_attr(loc: &hdf5::Location, unit: &str, settings: &OutputSettings) -> hdf5::Result<()> {
    if settings.mdanalysis_compat {
        str_attr(loc, "unit", unit)
    } else {
        fixed_attr(loc, "unit", &[unit], true)
    }
}

/// The text of a string attribute of either kind (files before 0.1 wrote variable-length).
pub fn read_text_attr(attr: &hdf5::Attribute) -> hdf5::Result<String> {
    if let Ok(v) = attr.read_scalar::<VarLenUnicode>() {
        return Ok(v.as_str().to_string());
    }
    if let Ok(v) = attr.read_scalar::<hdf5::types::VarLenAscii>() {
        return Ok(v.as_str().to_string());
    }
    Ok(attr
        .read_scalar::<hdf5::types::FixedAscii<255>>()?
        .as_str()
        .to_string())
}

/// An object reference to `/particles/automata`: H5MD 1.1 names the group of a particle list
/// this way.
fn particles_group_attr(loc: &hdf5::Location, file: &File) -> hdf5::Result<()> {
    let target: hdf5::ObjectReference1 = file.reference("particles/automata")?;
    loc.new_attr::<hdf5::ObjectReference1>()
        .shape(())
        .create("particles_group")?
        .write_scalar(&target)
}

fn f64_attr(loc: &hdf5::Location, name: &str, value: f64) -> hdf5::Result<()> {
    if loc.attr(name).is_ok() {
        return loc.attr(name)?.write_scalar(&value);
    }
    loc.new_attr::<f64>()
        .shape(())
        .create(name)?
        .write_scalar(&value)
}

/// Chunk rows for [T, N, C]: a divisor of N near 1 MiB per chunk, or the whole frame.
fn chunk_rows(n: usize, c: usize, bytes: usize) -> usize {
    let target = ((1 << 20) / (c * bytes)).max(1);
    if n <= target {
        return n.max(1);
    }
    (target / 4..=target)
        .rev()
        .find(|r| n.is_multiple_of(*r))
        .unwrap_or(target)
}

struct Series {
    value: Dataset,
}

/// A probe or loading diagram: its own step/time, one value dataset per element.
struct SampledSeries {
    /// Samples on disk (flushed); `pending` were written after the last flush.
    samples: usize,
    pending: usize,
    rows: Option<usize>,
    step: Dataset,
    time: Dataset,
    values: Vec<(Dataset, usize, bool)>,
}

struct State {
    /// The open file and its time series.
    h: Parts,
    target: Target,
    /// The step being written, for the messages.
    at_step: u64,
    settings: OutputSettings,
    frames: usize,
    /// Wall seconds of the runs before a resume.
    wall_before: f64,
    scratch: Vec<f32>,
    /// The probe and diagram series, for opening the file again (`reopened`).
    layouts: Vec<SeriesLayout>,
    /// SWMR write mode is on: no object or attribute may be created, no series cut.
    swmr: bool,
    /// The box edges as written with every frame in the MDAnalysis mode (its reader wants
    /// time-dependent edges).
    box_edges: [f64; 3],
}

/// The open file and its datasets (by name: `open_parts`).
struct Parts {
    file: File,
    n: usize,
    step: Dataset,
    time: Dataset,
    fields: Vec<Series>,
    observables: Vec<Dataset>,
    /// `box/edges/value` in the MDAnalysis mode.
    edges: Option<Dataset>,
    parameters: Group,
    provenance: Group,
    started: std::time::Instant,
    series: Vec<SampledSeries>,
}

impl Parts {
    fn into_state(
        self,
        target: Target,
        settings: &OutputSettings,
        layouts: &[SeriesLayout],
    ) -> State {
        State {
            h: self,
            target,
            at_step: 0,
            settings: settings.clone(),
            frames: 0,
            wall_before: 0.0,
            scratch: Vec::new(),
            layouts: layouts.to_vec(),
            swmr: false,
            box_edges: [0.0; 3],
        }
    }
}

impl State {
    /// `strong`: closing the file closes every object in it (for the file of a decomposed run,
    /// which the ranks then open together).
    fn create(
        target: Target,
        settings: &OutputSettings,
        meta: &RunMetadata,
        strong: bool,
    ) -> Result<State, (Target, hdf5::Error)> {
        let created =
            Self::create_file(target.temp_path(), settings, meta, strong).and_then(|parts| {
                if settings.live {
                    parts.file.start_swmr()?;
                }
                Ok(parts)
            });
        match created {
            Ok(parts) => {
                let mut state = parts.into_state(target, settings, &meta.series);
                state.swmr = settings.live;
                state.box_edges = compat_box_edges(meta, settings);
                Ok(state)
            }
            Err(e) => Err((target, e)),
        }
    }

    /// Close the file and open it again, in SWMR write mode or not: SWMR forbids creating
    /// attributes and cutting series, which the end of a run and a resume need. The counts of
    /// frames and samples carry over.
    fn reopened(self, swmr: bool) -> Result<State, (Target, hdf5::Error)> {
        let close = |h: Parts| {
            // Every handle goes, so that HDF5 closes the file.
            drop(h);
            Ok(())
        };
        let mut state = self.reopened_with(close, |path, settings, layouts, started| {
            let file = open_file(path, false, false)?;
            if swmr {
                file.start_swmr()?;
            }
            open_parts(file, settings, layouts, started)
        })?;
        state.swmr = swmr;
        Ok(state)
    }

    /// Close the file with `close` and open it again with `open` (given the file's current
    /// path, the settings, the layouts of the sampled series and the start of the run): the
    /// step, the counts of frames and samples and the box edges carry over. On failure the
    /// target comes back, for the report.
    pub(super) fn reopened_with(
        self,
        close: impl FnOnce(Parts) -> hdf5::Result<()>,
        open: impl FnOnce(
            &Path,
            &OutputSettings,
            &[SeriesLayout],
            std::time::Instant,
        ) -> hdf5::Result<Parts>,
    ) -> Result<State, (Target, hdf5::Error)> {
        let State {
            h,
            target,
            at_step,
            settings,
            frames,
            wall_before,
            layouts,
            box_edges,
            ..
        } = self;
        let counts: Vec<(usize, usize)> = h.series.iter().map(|s| (s.samples, s.pending)).collect();
        let started = h.started;
        let path = if target.is_published() {
            target.path()
        } else {
            target.temp_path()
        }
        .to_path_buf();
        let parts = match close(h).and_then(|()| open(&path, &settings, &layouts, started)) {
            Ok(p) => p,
            Err(e) => return Err((target, e)),
        };
        let mut state = parts.into_state(target, &settings, &layouts);
        state.at_step = at_step;
        state.frames = frames;
        state.wall_before = wall_before;
        state.box_edges = box_edges;
        for (s, (samples, pending)) in state.h.series.iter_mut().zip(counts) {
            (s.samples, s.pending) = (samples, pending);
        }
        Ok(state)
    }

    /// The state in plain (not SWMR) mode, for the end of the run.
    fn plain(self) -> Result<State, OutputError> {
        if !self.swmr {
            return Ok(self);
        }
        self.reopened(false).map_err(|(target, e)| {
            let (_, why) = cause(&e);
            OutputError::failed(format!(
                "{}: cannot reopen the file to record its status: {why}; the frames flushed so far are kept",
                target.path().display()
            ))
        })
    }

    /// Open the file of a run to resume it: cut every series back to the lengths of the
    /// checkpoint, mark it running, and write the parameters of the resumed scenario and a
    /// line of /parameters/provenance/resumes.
    fn reopen(
        target: Target,
        settings: &OutputSettings,
        meta: &RunMetadata,
        lengths: &OutputLengths,
        resumed_at: u64,
        strong: bool,
    ) -> Result<State, (Target, hdf5::Error)> {
        let open = || -> hdf5::Result<Parts> {
            // A live run killed before it closed its file leaves the SWMR flags set.
            let file = open_file(target.path(), true, strong)?;
            open_parts(file, settings, &meta.series, meta.provenance.started())
        };
        let parts = match open() {
            Ok(p) => p,
            Err(e) => return Err((target, e)),
        };
        let mut state = parts.into_state(target, settings, &meta.series);
        state.box_edges = compat_box_edges(meta, settings);
        match state.resume_at(meta, lengths, resumed_at) {
            Ok(()) if settings.live => state.reopened(true),
            Ok(()) => Ok(state),
            Err(e) => Err((state.target, e)),
        }
    }

    fn resume_at(
        &mut self,
        meta: &RunMetadata,
        lengths: &OutputLengths,
        resumed_at: u64,
    ) -> hdf5::Result<()> {
        let short = |what: &str| {
            hdf5::Error::from(format!(
                "the file holds fewer {what} than the checkpoint recorded: it is not the file the checkpoint was taken of, or it was damaged"
            ))
        };
        if (self.h.step.shape()[0] as u64) < lengths.frames {
            return Err(short("frames"));
        }
        if lengths.samples.len() != self.h.series.len() {
            return Err(short("probe and diagram series"));
        }
        for (s, &k) in self.h.series.iter_mut().zip(&lengths.samples) {
            if (s.step.shape()[0] as u64) < k {
                return Err(short("samples"));
            }
            s.samples = k as usize;
        }
        self.frames = lengths.frames as usize;
        self.at_step = resumed_at;
        self.trim()?;
        self.h
            .parameters
            .attr("status")?
            .write_scalar(&vlu("running"))?;
        self.h
            .parameters
            .attr("status_message")?
            .write_scalar(&vlu(&format!(
                "resumed at step {resumed_at}; the run has not finished"
            )))?;
        for name in ["scenario", "scenario_effective", "overrides", "derived"] {
            self.h.parameters.unlink(name)?;
        }
        write_parameter_data(&self.h.parameters, meta)?;
        self.wall_before = self
            .h
            .provenance
            .attr("wall_seconds")
            .and_then(|a| a.read_scalar::<f64>())
            .unwrap_or(0.0);
        let mut resumes: Vec<VarLenUnicode> = self
            .h
            .provenance
            .dataset("resumes")
            .and_then(|d| d.read_raw())
            .unwrap_or_default();
        let p = &meta.provenance;
        resumes.push(vlu(&format!(
            "{} at step {resumed_at}: mdca {} (commit {}), host {}, {} threads, command: {}",
            p.start_utc, p.version, p.commit, p.host, p.threads, p.command_line
        )));
        if self.h.provenance.link_exists("resumes") {
            self.h.provenance.unlink("resumes")?;
        }
        self.h
            .provenance
            .new_dataset_builder()
            .with_data(resumes.as_slice())
            .create("resumes")?;
        self.h.file.flush()
    }

    fn create_file(
        path: &Path,
        settings: &OutputSettings,
        meta: &RunMetadata,
        strong: bool,
    ) -> hdf5::Result<Parts> {
        // The temporary file was created exclusively by Target::prepare. SWMR needs the file
        // format of HDF5 1.10.
        let file = if settings.live {
            File::with_options()
                .with_fapl(|p| p.libver_v110())
                .create(path)?
        } else if strong {
            File::with_options()
                .with_fapl(|p| p.fclose_degree(hdf5::file::FileCloseDegree::Strong))
                .create(path)?
        } else {
            File::create(path)?
        };
        let n = meta.initial_position.len();
        let alloc = series_alloc(strong);

        let h5md = file.create_group("h5md")?;
        h5md.new_attr::<i32>()
            .shape(2)
            .create("version")?
            .write(&[1, 1])?;
        let author = h5md.create_group("author")?;
        let user = std::env::var("USER").unwrap_or_else(|_| "unknown".into());
        fixed_attr(&author, "name", &[&user], true)?;
        let creator = h5md.create_group("creator")?;
        fixed_attr(&creator, "name", &["mdca"], true)?;
        fixed_attr(&creator, "version", &[env!("CARGO_PKG_VERSION")], true)?;
        let units = h5md.create_group("modules/units")?;
        units
            .new_attr::<i32>()
            .shape(2)
            .create("version")?
            .write(&[1, 0])?;
        fixed_attr(&units, "system", &["SI"], true)?;

        let automata = file.create_group("particles/automata")?;
        let bx = automata.create_group("box")?;
        bx.new_attr::<i32>()
            .shape(())
            .create("dimension")?
            .write_scalar(&3)?;
        let boundary = meta.periodic.map(|p| if p { "periodic" } else { "none" });
        fixed_attr(&bx, "boundary", &boundary, false)?;
        let scale = settings.length_scale();
        if !settings.mdanalysis_compat {
            let edges = meta.box_hi - meta.box_lo;
            let e = bx.new_dataset::<f64>().shape(3).create("edges")?;
            e.write(&edges.to_array())?;
            length_unit(&e, settings)?;
        }
        let o = bx.new_dataset::<f64>().shape(3).create("offset")?;
        o.write(&(meta.box_lo * scale).to_array())?;
        length_unit(&o, settings)?;

        // Time series: the first field owns step/time, the others hard-link them.
        let first = settings.fields.first().copied().unwrap_or(Field::Position);
        let master = automata.create_group(first.name())?;
        master
            .new_dataset::<i64>()
            .shape((0..,))
            .alloc_time(alloc.0)
            .fill_time(alloc.1)
            .chunk(1024)
            .create("step")?;
        let time = master
            .new_dataset::<f64>()
            .shape((0..,))
            .alloc_time(alloc.0)
            .fill_time(alloc.1)
            .chunk(1024)
            .create("time")?;
        unit_attr(&time, "s", settings)?;
        for (k, &f) in settings.fields.iter().enumerate() {
            let g = if k == 0 {
                master.clone()
            } else {
                let g = automata.create_group(f.name())?;
                automata.link_hard(
                    &format!("{}/step", first.name()),
                    &format!("{}/step", f.name()),
                )?;
                automata.link_hard(
                    &format!("{}/time", first.name()),
                    &format!("{}/time", f.name()),
                )?;
                g
            };
            let c = f.components();
            let wide = settings.is_f64(f);
            let rows = chunk_rows(n, c, if wide { 8 } else { 4 });
            let builder = if wide {
                g.new_dataset::<f64>()
            } else {
                g.new_dataset::<f32>()
            };
            // No chunk cache for chunks of one frame: each is written by the call that
            // fills it, so a full disk fails that call (and trim() drops the partial frame)
            // rather than a later flush of several half-registered chunks.
            let mut builder = builder
                .shape((0.., n, c))
                .alloc_time(alloc.0)
                .fill_time(alloc.1)
                .chunk((1, rows, c))
                .chunk_cache(0, 0, 1.0);
            if settings.compression {
                builder = builder.shuffle().deflate(1);
            }
            let value = builder.create("value")?;
            if f.unit() == "m" {
                length_unit(&value, settings)?;
            } else {
                unit_attr(&value, f.unit(), settings)?;
            }
            if f == Field::Stress {
                str_attr(&value, "components", "xx yy zz xy xz yz (symmetric part)")?;
            }
        }

        if settings.mdanalysis_compat {
            // A time-dependent element sharing the frames' step and time.
            bx.create_group("edges")?;
            for clock in ["step", "time"] {
                automata.link_hard(
                    &format!("{}/{clock}", first.name()),
                    &format!("box/edges/{clock}"),
                )?;
            }
            let v = bx
                .new_dataset::<f64>()
                .shape((0.., 3))
                .alloc_time(alloc.0)
                .fill_time(alloc.1)
                .chunk((1024, 3))
                .create("edges/value")?;
            length_unit(&v, settings)?;
        }

        // Per-automaton constants.
        let flat: Vec<f64> = meta
            .initial_position
            .iter()
            .flat_map(|p| (*p * scale).to_array())
            .collect();
        let ip = automata
            .new_dataset_builder()
            .with_data(&ndarray::Array2::from_shape_vec((n, 3), flat).expect("shape"))
            .create("initial_position")?;
        length_unit(&ip, settings)?;
        let m = automata
            .new_dataset_builder()
            .with_data(&meta.mass)
            .create("mass")?;
        // 2D models are per unit thickness.
        let two_d = meta.dimension == 2;
        unit_attr(&m, if two_d { "kg m-1" } else { "kg" }, settings)?;
        let j = automata
            .new_dataset_builder()
            .with_data(&meta.inertia)
            .create("moment_of_inertia")?;
        unit_attr(&j, if two_d { "kg m" } else { "kg m+2" }, settings)?;
        let ids: Vec<i64> = (0..n as i64).collect();
        automata
            .new_dataset_builder()
            .with_data(&ids)
            .create("id")?;
        str_attr(&automata, "packing", &meta.packing)?;
        automata
            .new_attr::<i32>()
            .shape(())
            .create("dimension_of_model")?
            .write_scalar(&i32::from(meta.dimension))?;
        f64_attr(&automata, "size", meta.size)?;

        let pairs = |group: &Group, name: &str, list: &[[u32; 2]], what: &str| {
            let flat: Vec<i32> = list
                .iter()
                .flat_map(|b| [b[0] as i32, b[1] as i32])
                .collect();
            let arr = ndarray::Array2::from_shape_vec((list.len(), 2), flat).expect("shape");
            let ds = group.new_dataset_builder().with_data(&arr).create(name)?;
            particles_group_attr(&ds, &file)?;
            str_attr(&ds, "description", what)
        };
        pairs(
            &file.create_group("connectivity")?,
            "bonds",
            &meta.bonds,
            "bonds between automata (indices into /particles/automata)",
        )?;

        let obs = file.create_group("observables")?;
        for (name, unit) in OBSERVABLES {
            let g = obs.create_group(name)?;
            file.link_hard(
                &format!("particles/automata/{}/step", first.name()),
                &format!("observables/{name}/step"),
            )?;
            file.link_hard(
                &format!("particles/automata/{}/time", first.name()),
                &format!("observables/{name}/time"),
            )?;
            let v = g
                .new_dataset::<f64>()
                .shape((0..,))
                .alloc_time(alloc.0)
                .fill_time(alloc.1)
                .chunk(1024)
                .create("value")?;
            // Energies of a 2D model are per unit thickness.
            let unit = if meta.dimension == 2 && unit == "J" {
                "J m-1"
            } else {
                unit
            };
            if !unit.is_empty() {
                unit_attr(&v, unit, settings)?;
            }
        }

        for l in &meta.series {
            create_series(&obs, l, settings, alloc)?;
        }

        let parameters = file.create_group("parameters")?;
        // Not in /connectivity: a pair (i, i), an automaton bonded to its own mirror image,
        // would read there as a bond of an automaton to itself.
        pairs(
            &parameters,
            "mirror_bonds",
            &meta.mirror_bonds,
            "bonds to mirror images across symmetry planes: (automaton, automaton whose image it bonds to)",
        )?;
        str_attr(&parameters, "status", "running")?;
        str_attr(&parameters, "status_message", "the run has not finished")?;
        str_attr(&parameters, "title", &meta.title)?;
        write_parameter_data(&parameters, meta)?;
        let provenance = parameters.create_group("provenance")?;
        let p = &meta.provenance;
        for (name, value) in [
            ("mdca_version", p.version.as_str()),
            ("git_commit", &p.commit),
            ("command_line", &p.command_line),
            ("host", &p.host),
            ("start_utc", &p.start_utc),
            ("end_utc", ""),
            ("hdf5_version", &p.hdf5_version),
            ("run_id", &p.run_id),
        ] {
            str_attr(&provenance, name, value)?;
        }
        provenance
            .new_attr::<i64>()
            .shape(())
            .create("threads")?
            .write_scalar(&(p.threads as i64))?;
        provenance
            .new_attr::<i64>()
            .shape(())
            .create("mpi_ranks")?
            .write_scalar(&(p.ranks as i64))?;
        provenance
            .new_attr::<i64>()
            .shape(3)
            .create("mpi_grid")?
            .write(&p.grid.map(|g| g as i64))?;
        provenance
            .new_attr::<f64>()
            .shape(())
            .create("wall_seconds")?
            .write_scalar(&0.0)?;
        file.flush()?;
        open_parts(file, settings, &meta.series, meta.provenance.started())
    }

    /// Append the samples of a block to its series and flush.
    fn append_block(&mut self, b: &Block) -> hdf5::Result<()> {
        if let Some(&s) = b.steps.first() {
            self.at_step = s.max(0) as u64;
        }
        let s = &mut self.h.series[b.series];
        let k = b.steps.len();
        let t = s.samples + s.pending;
        s.step.resize(t + k)?;
        s.step.write_slice(&b.steps, t..t + k)?;
        s.time.resize(t + k)?;
        s.time.write_slice(&b.times, t..t + k)?;
        for ((ds, comps, narrow), v) in s.values.iter().zip(&b.values) {
            let (c, narrow) = (*comps, *narrow);
            if narrow {
                self.scratch.clear();
                self.scratch.extend(v.iter().map(|&x| x as f32));
            }
            match s.rows {
                Some(n) => {
                    ds.resize((t + k, n, c))?;
                    if narrow {
                        let a = ndarray::ArrayView3::from_shape((k, n, c), &self.scratch)
                            .expect("shape");
                        ds.write_slice(a, (t..t + k, .., ..))?;
                    } else {
                        let a = ndarray::ArrayView3::from_shape((k, n, c), v).expect("shape");
                        ds.write_slice(a, (t..t + k, .., ..))?;
                    }
                }
                None => {
                    ds.resize((t + k, c))?;
                    if narrow {
                        let a =
                            ndarray::ArrayView2::from_shape((k, c), &self.scratch).expect("shape");
                        ds.write_slice(a, (t..t + k, ..))?;
                    } else {
                        let a = ndarray::ArrayView2::from_shape((k, c), v).expect("shape");
                        ds.write_slice(a, (t..t + k, ..))?;
                    }
                }
            }
        }
        // Counted once on disk (the next frame's flush commits it); a per-block flush would
        // visit every open dataset, O(series²) per frame with many probes.
        self.h.series[b.series].pending += k;
        Ok(())
    }

    fn append(&mut self, f: &Frame) -> hdf5::Result<()> {
        self.at_step = f.step;
        let t = self.frames;
        self.h.step.resize(t + 1)?;
        self.h.step.write_slice(&[f.step as i64], t..t + 1)?;
        self.h.time.resize(t + 1)?;
        self.h.time.write_slice(&[f.time], t..t + 1)?;
        for (s, (data, &field)) in self
            .h
            .fields
            .iter()
            .zip(f.fields.iter().zip(&self.settings.fields))
        {
            let c = field.components();
            s.value.resize((t + 1, self.h.n, c))?;
            match data {
                FieldData::F64(v) => {
                    let a = ndarray::ArrayView3::from_shape((1, self.h.n, c), v).expect("shape");
                    s.value.write_slice(a, (t..t + 1, .., ..))?;
                }
                FieldData::F32(v) => {
                    let a = ndarray::ArrayView3::from_shape((1, self.h.n, c), v).expect("shape");
                    s.value.write_slice(a, (t..t + 1, .., ..))?;
                }
            }
        }
        for (ds, &v) in self.h.observables.iter().zip(&f.observables) {
            ds.resize(t + 1)?;
            ds.write_slice(&[v], t..t + 1)?;
        }
        if let Some(e) = &self.h.edges {
            e.resize((t + 1, 3))?;
            let row = ndarray::ArrayView2::from_shape((1, 3), &self.box_edges).expect("shape");
            e.write_slice(row, (t..t + 1, ..))?;
        }
        self.h.file.flush()?;
        self.frames += 1;
        self.commit_pending();
        Ok(())
    }

    /// The XDMF sidecars of the frames on disk, once the file has its final name. They are
    /// a view of the HDF5 file: a failure to write them is reported, and the run goes on.
    fn write_sidecars(&self) {
        if !self.target.is_published() {
            return;
        }
        if let Err(e) = super::xdmf::write_sidecars(&self.h.file, self.target.path()) {
            eprintln!("warning: {e}");
        }
    }

    fn commit_pending(&mut self) {
        for s in &mut self.h.series {
            s.samples += s.pending;
            s.pending = 0;
        }
    }

    /// The final figures of the energy balance as attributes of /observables.
    fn write_balance(&self, b: &Balance) -> hdf5::Result<()> {
        let obs = self.h.file.group("observables")?;
        for (name, v) in [
            ("energy_balance_error", b.error),
            ("energy_balance_relative_error", b.relative_error()),
            ("energy_balance_max_error", b.max_error),
            ("energy_balance_bound", b.bound()),
            ("energy_balance_bound_verlet", b.bound_verlet),
            ("energy_balance_bound_nonlinear", b.bound_nonlinear),
            ("energy_balance_max_bond_strain", b.max_bond_strain),
            ("energy_balance_scale", b.scale),
        ] {
            f64_attr(&obs, name, v)?;
        }
        // A resumed run that had finished once writes them again.
        let _ = obs.delete_attr("energy_balance_step");
        let _ = obs.delete_attr("energy_balance_met");
        obs.new_attr::<i64>()
            .shape(())
            .create("energy_balance_step")?
            .write_scalar(&(b.step as i64))?;
        obs.new_attr::<u8>()
            .shape(())
            .create("energy_balance_met")?
            .write_scalar(&u8::from(b.met))
    }

    fn finish(&mut self, status: &str, message: &str) -> hdf5::Result<()> {
        self.h
            .provenance
            .attr("end_utc")?
            .write_scalar(&vlu(&crate::provenance::utc_now()))?;
        self.h
            .provenance
            .attr("wall_seconds")?
            .write_scalar(&(self.wall_before + self.h.started.elapsed().as_secs_f64()))?;
        self.h
            .parameters
            .attr("status")?
            .write_scalar(&vlu(status))?;
        self.h
            .parameters
            .attr("status_message")?
            .write_scalar(&vlu(message))?;
        self.h.file.flush()?;
        self.commit_pending();
        Ok(())
    }

    /// Cut every time series back to its complete samples (a failed write may have
    /// extended some of them). Each dataset is tried even if another one fails; the
    /// first error is returned.
    fn trim(&self) -> hdf5::Result<()> {
        let mut first_error = None;
        let mut cut = |ds: &Dataset, keep: usize| {
            let mut shape = ds.shape();
            if shape.first().is_some_and(|&len| len > keep) {
                shape[0] = keep;
                if let Err(e) = ds.resize(shape) {
                    first_error.get_or_insert(e);
                }
            }
        };
        let t = self.frames;
        cut(&self.h.step, t);
        cut(&self.h.time, t);
        for s in &self.h.fields {
            cut(&s.value, t);
        }
        for ds in &self.h.observables {
            cut(ds, t);
        }
        if let Some(e) = &self.h.edges {
            cut(e, t);
        }
        for s in &self.h.series {
            cut(&s.step, s.samples);
            cut(&s.time, s.samples);
            for (ds, _, _) in &s.values {
                cut(ds, s.samples);
            }
        }
        first_error.map_or(Ok(()), Err)
    }

    /// After a write error: give the reserved space back, keep what is complete, record
    /// the status "failed", and say in one line what happened.
    fn fail(mut self, e: hdf5::Error) -> OutputError {
        let (no_space, why) = cause(&e);
        let path = self.target.path().display().to_string();
        let step = self.at_step;
        let what = if no_space {
            format!("no space left on device writing {path} at step {step}")
        } else {
            format!("cannot write {path} at step {step}: {why}")
        };
        self.target.release_reserve();
        let mut this = match self.plain() {
            Ok(s) => s,
            Err(e) => return OutputError::failed(format!("{what}; {}", e.message)),
        };
        let status = if no_space {
            format!("no space left on device at step {step}")
        } else {
            format!("write error at step {step}: {why}")
        };
        // A dataset that cannot be cut keeps a partial last sample; the status still says why.
        let trimmed = this.trim();
        let recorded = this.finish("failed", &status).and(trimmed);
        if recorded.is_ok() {
            this.write_sidecars();
        }
        let kept = if !this.target.is_published() {
            format!("{path} is left as it was")
        } else if recorded.is_ok() {
            match this.frames {
                1 => "the frame completed before is kept (status \"failed\")".to_string(),
                n => format!("the {n} frames completed before are kept (status \"failed\")"),
            }
        } else {
            format!(
                "the frames flushed before are kept (the status could not be recorded: {})",
                recorded.unwrap_err()
            )
        };
        OutputError::failed(format!("{what}; {kept}"))
    }
}

/// The box edges of the MDAnalysis mode, in its length unit.
fn compat_box_edges(meta: &RunMetadata, settings: &OutputSettings) -> [f64; 3] {
    ((meta.box_hi - meta.box_lo) * settings.length_scale()).to_array()
}

fn length_unit(ds: &Dataset, settings: &OutputSettings) -> hdf5::Result<()> {
    // MDAnalysis knows no metres: its mode stores lengths in nanometres (`length_scale`).
    let unit = if settings.mdanalysis_compat {
        "nm"
    } else {
        "m"
    };
    unit_attr(ds, unit, settings)
}

/// Open a file read-write. SWMR files need the 1.10 format bounds; `clear_flags` clears the
/// superblock's "open for writing" flags that a SWMR writer killed before closing leaves
/// (what `h5clear -s` does), which would refuse the open.
/// `strong`: as in `State::create`.
fn open_file(path: &Path, clear_flags: bool, strong: bool) -> hdf5::Result<File> {
    let degree = if strong {
        hdf5::file::FileCloseDegree::Strong
    } else {
        hdf5::file::FileCloseDegree::Default
    };
    if !clear_flags {
        return File::with_options()
            .with_fapl(|p| p.libver_v110().fclose_degree(degree))
            .open_rw(path);
    }
    use std::os::unix::ffi::OsStrExt;
    let fapl = hdf5::plist::FileAccess::build()
        .libver_v110()
        .fclose_degree(degree)
        .finish()?;
    let name = std::ffi::CString::new(path.as_os_str().as_bytes())
        .map_err(|_| hdf5::Error::from("a NUL in the file name"))?;
    let mut clear: hdf5_sys::h5::hbool_t = 1;
    // SAFETY: a property the library registers in every file access list (H5Pfapl.c), set
    // to a value of its type, and a file opened with that list; the handle owns the id. The
    // calls hold hdf5-metno's lock, as its own do.
    hdf5::sync::sync(|| unsafe {
        if hdf5_sys::h5p::H5Pset(
            fapl.id(),
            c"clear_status_flags".as_ptr(),
            (&raw mut clear).cast(),
        ) < 0
        {
            return Err("cannot ask HDF5 to clear the status flags".into());
        }
        let id = hdf5_sys::h5f::H5Fopen(name.as_ptr(), hdf5_sys::h5f::H5F_ACC_RDWR, fapl.id());
        if id < 0 {
            return Err(format!("cannot open {} for writing", path.display()).into());
        }
        hdf5::from_id::<File>(id)
    })
}

/// Open a dataset without a chunk cache (hdf5-metno opens with the default access list):
/// each chunk of one frame is written by the call that fills it, so a full disk fails that
/// call rather than a later flush of several half-registered chunks (see `create_file`).
fn open_uncached(file: &File, name: &str) -> hdf5::Result<Dataset> {
    let dapl = hdf5::plist::DatasetAccess::build()
        .chunk_cache(0, 0, 1.0)
        .finish()?;
    let c_name =
        std::ffi::CString::new(name).map_err(|_| hdf5::Error::from("a NUL in a dataset name"))?;
    // SAFETY: an open file, a NUL-terminated name and an access list; the handle owns the
    // id. The call holds hdf5-metno's lock.
    hdf5::sync::sync(|| unsafe {
        let id = hdf5_sys::h5d::H5Dopen2(file.id(), c_name.as_ptr(), dapl.id());
        if id < 0 {
            return Err(format!("cannot open the dataset {name}").into());
        }
        hdf5::from_id::<Dataset>(id)
    })
}

/// The scenario texts and the derived constants, counts and settings in /parameters (written
/// again on a resume, whose end time may differ).
fn write_parameter_data(parameters: &Group, meta: &RunMetadata) -> hdf5::Result<()> {
    let text = |name: &str, s: &str| -> hdf5::Result<()> {
        parameters
            .new_dataset::<VarLenUnicode>()
            .shape(())
            .create(name)?
            .write_scalar(&vlu(s))
    };
    text("scenario", &meta.scenario)?;
    text("scenario_effective", &meta.scenario_effective)?;
    text("overrides", &meta.overrides.join("\n"))?;
    let derived = parameters.create_group("derived")?;
    for (name, value, unit) in &meta.constants {
        let ds = derived
            .new_dataset::<f64>()
            .shape(())
            .create(name.as_str())?;
        ds.write_scalar(value)?;
        if !unit.is_empty() {
            fixed_attr(&ds, "unit", &[unit], true)?;
        }
    }
    for (name, value) in &meta.counts {
        derived
            .new_dataset::<i64>()
            .shape(())
            .create(name.as_str())?
            .write_scalar(value)?;
    }
    for (name, value) in &meta.settings {
        str_attr(&derived, name, value)?;
    }
    Ok(())
}

/// When the time series allocate space, and when they are filled.
type SeriesAlloc = (
    Option<hdf5::plist::dataset_create::AllocTime>,
    hdf5::plist::dataset_create::FillTime,
);

/// The allocation of the time series: early in a file that the ranks of a decomposed run
/// write together (`strong`), since the MPI-IO driver of HDF5 1.10 allocates space only
/// collectively, and never filled (every sample a series grows by is written at once; a fill
/// at allocation would write every frame twice); else as hdf5-metno creates datasets
/// (incremental, each chunk when it is written, filled at allocation).
fn series_alloc(strong: bool) -> SeriesAlloc {
    use hdf5::plist::dataset_create::{AllocTime, FillTime};
    if strong {
        (Some(AllocTime::Early), FillTime::Never)
    } else {
        (Some(AllocTime::Incr), FillTime::Alloc)
    }
}

/// Whether the time series of the file at `path` allocate their space early, as a file of a
/// decomposed run does (`series_alloc`): the ranks of a resume can then write it together.
pub fn allocates_early(path: &Path, settings: &OutputSettings) -> bool {
    hdf5::silence_errors(true);
    File::open(path)
        .and_then(|f| f.dataset(&format!("{}/step", frame_clock(settings))))
        .and_then(|d| d.create_plist())
        .is_ok_and(|p| p.alloc_time() == hdf5::plist::dataset_create::AllocTime::Early)
}

/// The path of the step (and time) dataset of the frames.
fn frame_clock(settings: &OutputSettings) -> String {
    let first = settings.fields.first().copied().unwrap_or(Field::Position);
    format!("particles/automata/{}", first.name())
}

/// The time series of a file, found by name: the same for a new file and a resumed one.
fn open_parts(
    file: File,
    settings: &OutputSettings,
    layouts: &[SeriesLayout],
    started: std::time::Instant,
) -> hdf5::Result<Parts> {
    let clock = frame_clock(settings);
    let step = file.dataset(&format!("{clock}/step"))?;
    let time = file.dataset(&format!("{clock}/time"))?;
    let fields = settings
        .fields
        .iter()
        .map(|f| {
            Ok(Series {
                value: open_uncached(&file, &format!("particles/automata/{}/value", f.name()))?,
            })
        })
        .collect::<hdf5::Result<Vec<_>>>()?;
    let observables = OBSERVABLES
        .iter()
        .map(|(name, _)| file.dataset(&format!("observables/{name}/value")))
        .collect::<hdf5::Result<Vec<_>>>()?;
    let mut series = Vec::new();
    for l in layouts {
        let first = l.elements.first().map_or("value", |e| e.name);
        let base = format!("observables/{}", l.name);
        let values = l
            .elements
            .iter()
            .map(|e| {
                let name = format!("{base}/{}/value", e.name);
                let bytes = if e.f32 { 4 } else { 8 };
                // As created: samples of 256 KiB or more without a chunk cache.
                let value = match l.rows {
                    Some(n) if n * e.comps * bytes >= 1 << 18 => open_uncached(&file, &name)?,
                    _ => file.dataset(&name)?,
                };
                Ok((value, e.comps, e.f32))
            })
            .collect::<hdf5::Result<Vec<_>>>()?;
        series.push(SampledSeries {
            samples: 0,
            pending: 0,
            rows: l.rows,
            step: file.dataset(&format!("{base}/{first}/step"))?,
            time: file.dataset(&format!("{base}/{first}/time"))?,
            values,
        });
    }
    let n = file
        .dataset("particles/automata/initial_position")?
        .shape()
        .first()
        .copied()
        .unwrap_or(0);
    let edges = if settings.mdanalysis_compat {
        Some(file.dataset("particles/automata/box/edges/value")?)
    } else {
        None
    };
    let parameters = file.group("parameters")?;
    let provenance = parameters.group("provenance")?;
    Ok(Parts {
        file,
        n,
        step,
        time,
        fields,
        observables,
        edges,
        parameters,
        provenance,
        started,
        series,
    })
}

/// The run id in /parameters/provenance of an output file (a checkpoint names its file by it).
pub fn output_run_id(path: &Path) -> Result<String, String> {
    hdf5::silence_errors(true);
    // A live run killed before it closed its file opens only as a SWMR reader.
    let file = File::open(path)
        .or_else(|_| File::open_as(path, hdf5::OpenMode::ReadSWMR))
        .map_err(|_| {
            format!(
                "{}: cannot open the output file to resume (missing or damaged)",
                path.display()
            )
        })?;
    file.group("parameters/provenance")
        .and_then(|g| g.attr("run_id"))
        .and_then(|a| a.read_scalar::<VarLenUnicode>())
        .map(|s| s.as_str().to_string())
        .map_err(|_| format!("{}: not an mdca output file with a run id", path.display()))
}

/// Create /observables/<name>: attributes, fixed datasets and one time-dependent element per
/// value, the first owning step/time and the others hard-linking them.
fn create_series(
    obs: &Group,
    l: &SeriesLayout,
    settings: &OutputSettings,
    alloc: SeriesAlloc,
) -> hdf5::Result<()> {
    let g = obs.create_group(&l.name)?;
    let file = obs.file()?;
    for (name, v) in &l.attrs {
        match v {
            AttrValue::ParticlesGroup => particles_group_attr(&g, &file)?,
            AttrValue::Text(t) => str_attr(&g, name, t)?,
            AttrValue::Float(x) => f64_attr(&g, name, *x)?,
            AttrValue::Int(i) => g
                .new_attr::<i64>()
                .shape(())
                .create(name.as_str())?
                .write_scalar(i)?,
        }
    }
    for (name, data) in &l.fixed {
        match data {
            FixedData::Automata(v) => {
                let ds = g
                    .new_dataset_builder()
                    .with_data(v.as_slice())
                    .create(name.as_str())?;
                particles_group_attr(&ds, &file)?;
            }
            FixedData::Float { data, shape, unit } => {
                let ds = g
                    .new_dataset::<f64>()
                    .shape(shape.as_slice())
                    .create(name.as_str())?;
                if shape.is_empty() {
                    ds.write_scalar(&data[0])?;
                } else {
                    ds.write_raw(data)?;
                }
                if *unit == "m" {
                    length_unit(&ds, settings)?;
                } else if !unit.is_empty() {
                    unit_attr(&ds, unit, settings)?;
                }
            }
        }
    }
    let first = l.elements.first().map_or("value", |e| e.name);
    let master = g.create_group(first)?;
    let t_chunk = l.time_chunk();
    master
        .new_dataset::<i64>()
        .shape((0..,))
        .alloc_time(alloc.0)
        .fill_time(alloc.1)
        .chunk(t_chunk)
        .create("step")?;
    let time = master
        .new_dataset::<f64>()
        .shape((0..,))
        .alloc_time(alloc.0)
        .fill_time(alloc.1)
        .chunk(t_chunk)
        .create("time")?;
    unit_attr(&time, "s", settings)?;
    let mut values = Vec::new();
    for (k, e) in l.elements.iter().enumerate() {
        let eg = if k == 0 {
            master.clone()
        } else {
            let eg = g.create_group(e.name)?;
            g.link_hard(&format!("{first}/step"), &format!("{}/step", e.name))?;
            g.link_hard(&format!("{first}/time"), &format!("{}/time", e.name))?;
            eg
        };
        let bytes = if e.f32 { 4 } else { 8 };
        let builder = if e.f32 {
            eg.new_dataset::<f32>()
        } else {
            eg.new_dataset::<f64>()
        };
        let value = match l.rows {
            Some(n) => {
                let per = n * e.comps * bytes;
                let one_sample = per >= 1 << 18;
                let chunk = if one_sample {
                    (1, chunk_rows(n, e.comps, bytes), e.comps)
                } else {
                    (
                        ((1 << 18) / per.max(1)).clamp(1, t_chunk),
                        n.max(1),
                        e.comps,
                    )
                };
                let mut b = builder
                    .shape((0.., n, e.comps))
                    .alloc_time(alloc.0)
                    .fill_time(alloc.1)
                    .chunk(chunk);
                if one_sample {
                    // As for the fields: written by the call that fills the chunk.
                    b = b.chunk_cache(0, 0, 1.0);
                }
                if settings.compression {
                    b = b.shuffle().deflate(1);
                }
                b.create("value")?
            }
            None => builder
                .shape((0.., e.comps))
                .alloc_time(alloc.0)
                .fill_time(alloc.1)
                .chunk((t_chunk, e.comps))
                .create("value")?,
        };
        if e.unit == "m" {
            length_unit(&value, settings)?;
        } else {
            unit_attr(&value, e.unit, settings)?;
        }
        if let Some(c) = e.components {
            str_attr(&value, "components", c)?;
        }
        values.push((value, e.comps, e.f32));
    }
    Ok(())
}

fn run(
    rx: Receiver<Msg>,
    mut state: State,
    returned: SyncSender<Block>,
    returned_frames: SyncSender<Frame>,
) -> Result<(), OutputError> {
    for msg in rx {
        match msg {
            Msg::Frame(f) => {
                if let Err(e) = state.append(&f) {
                    return Err(state.fail(e));
                }
                // Its buffers go back to the solver (fresh pages would cost page faults).
                let _ = returned_frames.try_send(f);
            }
            Msg::Block(b) => {
                if let Err(e) = state.append_block(&b) {
                    return Err(state.fail(e));
                }
                // Back to the solver for reuse; dropped if it has enough.
                let _ = returned.try_send(b);
            }
            Msg::Publish(done) => {
                state.target.publish()?;
                state.write_sidecars();
                let _ = done.send(());
            }
            Msg::Sync(reply) => {
                if let Err(e) = state.h.file.flush() {
                    return Err(state.fail(e));
                }
                state.commit_pending();
                state.write_sidecars();
                let _ = reply.send(OutputLengths {
                    frames: state.frames as u64,
                    samples: state.h.series.iter().map(|s| s.samples as u64).collect(),
                });
            }
            Msg::Finish {
                status,
                message,
                balance,
            } => {
                state.target.publish()?;
                let mut state = state.plain()?;
                let recorded = state
                    .write_balance(&balance)
                    .and_then(|()| state.finish(&status, &message));
                return match recorded {
                    Ok(()) => {
                        state.write_sidecars();
                        Ok(())
                    }
                    Err(e) => Err(state.fail(e)),
                };
            }
        }
    }
    // The sender went away without finishing (a panic upstream): leave the file as "running".
    Ok(())
}

impl H5mdWriter {
    /// Create the file under the temporary name of `target` and start the writer thread.
    pub fn create(
        target: Target,
        settings: &OutputSettings,
        meta: RunMetadata,
    ) -> Result<Self, OutputError> {
        let path = target.path().to_path_buf();
        let state = Self::created_state(target, settings, &meta, false)?;
        drop(meta);
        Self::spawn(state, path)
    }

    fn created_state(
        target: Target,
        settings: &OutputSettings,
        meta: &RunMetadata,
        strong: bool,
    ) -> Result<State, OutputError> {
        let path = target.path().to_path_buf();
        hdf5::silence_errors(true);
        State::create(target, settings, meta, strong).map_err(|(target, e)| {
            let (no_space, why) = cause(&e);
            drop(target);
            OutputError::failed(if no_space {
                format!(
                    "no space left on device writing {p} at step 0; {p} is left as it was",
                    p = path.display()
                )
            } else {
                format!("cannot create {}: {why}", path.display())
            })
        })
    }

    /// Open the output file of a checkpointed run and start the writer thread
    /// (`State::reopen`).
    pub fn reopen(
        target: Target,
        settings: &OutputSettings,
        meta: RunMetadata,
        lengths: &OutputLengths,
        resumed_at: u64,
    ) -> Result<Self, OutputError> {
        let path = target.path().to_path_buf();
        let state = Self::resumed_state(target, settings, &meta, lengths, resumed_at, false)?;
        Self::spawn(state, path)
    }

    fn resumed_state(
        target: Target,
        settings: &OutputSettings,
        meta: &RunMetadata,
        lengths: &OutputLengths,
        resumed_at: u64,
        strong: bool,
    ) -> Result<State, OutputError> {
        let path = target.path().to_path_buf();
        hdf5::silence_errors(true);
        State::reopen(target, settings, meta, lengths, resumed_at, strong).map_err(|(target, e)| {
            drop(target);
            let (_, why) = cause(&e);
            OutputError {
                message: format!("cannot resume {}: {why}", path.display()),
                bad_input: true,
            }
        })
    }

    /// The file of a decomposed run (`collective`), created (or, with `resume`, reopened) by
    /// rank 0 alone and then opened by every rank; the other ranks serve it with a
    /// `Follower`. Rank 0 only; `rows`: the automata it owns, ascending.
    #[cfg(feature = "mpi")]
    pub fn collective(
        target: Target,
        settings: &OutputSettings,
        meta: RunMetadata,
        resume: Option<(&OutputLengths, u64)>,
        rows: Vec<u32>,
    ) -> Result<Self, OutputError> {
        let path = target.path().to_path_buf();
        let state = match resume {
            None => Self::created_state(target, settings, &meta, true)?,
            Some((lengths, at)) => Self::resumed_state(target, settings, &meta, lengths, at, true)?,
        };
        drop(meta);
        let writer = collective::Writer::new(state, rows)?;
        let (_, returned) = sync_channel(1);
        let (_, returned_frames) = sync_channel(1);
        Ok(H5mdWriter {
            tx: None,
            handle: None,
            path,
            returned,
            returned_frames,
            collective: Some(Box::new(writer)),
        })
    }

    fn spawn(state: State, path: PathBuf) -> Result<Self, OutputError> {
        let (tx, rx) = sync_channel::<Msg>(2);
        let (ret_tx, ret_rx) = sync_channel::<Block>(64);
        let (frame_tx, frame_rx) = sync_channel::<Frame>(2);
        let handle = std::thread::Builder::new()
            .name("h5md-writer".into())
            .spawn(move || run(rx, state, ret_tx, frame_tx))
            .map_err(|e| {
                OutputError::failed(format!("{}: cannot start the writer: {e}", path.display()))
            })?;
        Ok(H5mdWriter {
            tx: Some(tx),
            handle: Some(handle),
            path,
            returned: ret_rx,
            returned_frames: frame_rx,
            #[cfg(feature = "mpi")]
            collective: None,
        })
    }

    /// Queue a block of probe or diagram samples.
    pub fn write_block(&mut self, block: Block) -> Result<(), OutputError> {
        #[cfg(feature = "mpi")]
        if let Some(w) = &mut self.collective {
            w.write_block(block);
            return Ok(());
        }
        let tx = self.tx.as_ref().expect("writer open");
        if tx.send(Msg::Block(block)).is_err() {
            return Err(self.join_error());
        }
        Ok(())
    }

    /// A written frame returned for the reuse of its buffers, if any.
    pub fn recycled_frame(&mut self) -> Option<Frame> {
        #[cfg(feature = "mpi")]
        if let Some(w) = &mut self.collective {
            return w.recycled_frame();
        }
        self.returned_frames.try_recv().ok()
    }

    /// A written block returned for reuse, if any.
    pub fn recycled(&mut self) -> Option<Block> {
        #[cfg(feature = "mpi")]
        if let Some(w) = &mut self.collective {
            return w.recycled();
        }
        self.returned.try_recv().ok()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Queue a frame; fails if the writer thread has stopped with an error.
    pub fn write(&mut self, frame: Frame) -> Result<(), OutputError> {
        #[cfg(feature = "mpi")]
        if let Some(w) = &mut self.collective {
            w.write(frame);
            return Ok(());
        }
        let tx = self.tx.as_ref().expect("writer open");
        if tx.send(Msg::Frame(frame)).is_err() {
            return Err(self.join_error());
        }
        Ok(())
    }

    /// Wait until every queued frame and block is on disk; what the file then holds.
    pub fn sync(&mut self) -> Result<OutputLengths, OutputError> {
        #[cfg(feature = "mpi")]
        if let Some(w) = &mut self.collective {
            return w.sync();
        }
        let tx = self.tx.as_ref().expect("writer open");
        let (reply, lengths) = sync_channel(1);
        if tx.send(Msg::Sync(reply)).is_err() {
            return Err(self.join_error());
        }
        lengths.recv().map_err(|_| self.join_error())
    }

    /// Wait until the first frame is on disk and the file has its final name.
    pub fn publish(&mut self) -> Result<(), OutputError> {
        #[cfg(feature = "mpi")]
        if let Some(w) = &mut self.collective {
            w.publish();
            return Ok(());
        }
        let tx = self.tx.as_ref().expect("writer open");
        let (done_tx, done) = sync_channel(1);
        if tx.send(Msg::Publish(done_tx)).is_err() || done.recv().is_err() {
            return Err(self.join_error());
        }
        Ok(())
    }

    /// The automata whose frame rows this process writes, when not all (`collective`).
    pub fn frame_rows(&self) -> Option<&[u32]> {
        #[cfg(feature = "mpi")]
        if let Some(w) = &self.collective {
            return Some(w.rows());
        }
        None
    }

    /// The end of an output session of a decomposed run (`collective::Writer`): what waits is
    /// written by every rank. Nothing to do for the writer thread.
    pub fn end_session(&mut self) -> Result<(), OutputError> {
        #[cfg(feature = "mpi")]
        if let Some(w) = &mut self.collective {
            return w.end_session();
        }
        Ok(())
    }

    fn join_error(&mut self) -> OutputError {
        self.tx = None;
        match self.handle.take().map(|h| h.join()) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => OutputError::failed(format!(
                "{}: the writer thread panicked",
                self.path.display()
            )),
            _ => OutputError::failed(format!(
                "{}: the writer thread stopped",
                self.path.display()
            )),
        }
    }

    /// Record the final status and energy balance and wait for every queued frame to be
    /// written.
    pub fn finish(
        mut self,
        status: &str,
        message: &str,
        balance: &Balance,
    ) -> Result<(), OutputError> {
        #[cfg(feature = "mpi")]
        if let Some(w) = self.collective.take() {
            return w.finish(status, message, balance);
        }
        if let Some(tx) = self.tx.take() {
            let _ = tx.send(Msg::Finish {
                status: status.into(),
                message: message.into(),
                balance: Box::new(balance.clone()),
            });
        }
        match self.handle.take().map(|h| h.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(OutputError::failed(format!(
                "{}: the writer thread panicked",
                self.path.display()
            ))),
            None => Ok(()),
        }
    }
}
