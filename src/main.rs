//! `mdca`: command-line front end of the MCA engine.
//! Exit codes: 0 success, 2 bad input, 1 failure during the run (130 after an interrupt).

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use mdca::bench;
use mdca::lattice::Packing;
use mdca::output::target::{self, PathError, Target};
use mdca::rotation::RotationMode;
use mdca::run::{self, Outcome, Progress};
use mdca::scenario::{ScenarioError, ScenarioText};
use std::io::{IsTerminal, Read};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// A line on stdout. A closed or full stdout (EPIPE, ENOSPC) is ignored: the exit code
/// reports the run, not the terminal.
macro_rules! say {
    ($($arg:tt)*) => {if ranks::first() {
        use std::io::Write as _;
        let line = format!($($arg)*);
        let _ = writeln!(std::io::stdout().lock(), "{line}");
        log_line(&line);
    }};
}

/// A line on stderr; write errors are ignored as for `say!`.
macro_rules! warn {
    ($($arg:tt)*) => {if ranks::first() {
        use std::io::Write as _;
        let line = format!($($arg)*);
        let _ = writeln!(std::io::stderr().lock(), "{line}");
        log_line(&line);
    }};
}

/// The MPI ranks of this process (one rank without the `mpi` feature or without mpirun):
/// only rank 0 prints and writes files.
mod ranks {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static RANK: AtomicUsize = AtomicUsize::new(0);
    static RANKS: AtomicUsize = AtomicUsize::new(1);

    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    pub fn set(rank: usize, ranks: usize) {
        RANK.store(rank, Ordering::Relaxed);
        RANKS.store(ranks, Ordering::Relaxed);
    }
    pub fn first() -> bool {
        RANK.load(Ordering::Relaxed) == 0
    }
    /// More than one rank: the model is decomposed.
    pub fn decomposed() -> bool {
        RANKS.load(Ordering::Relaxed) > 1
    }
    pub fn count() -> usize {
        RANKS.load(Ordering::Relaxed)
    }
}

/// The file of `--log`: every line of `say!` and `warn!` is appended to it as well.
static LOG_FILE: std::sync::OnceLock<std::sync::Mutex<std::fs::File>> = std::sync::OnceLock::new();

fn log_line(line: &str) {
    use std::io::Write as _;
    if let Some(f) = LOG_FILE.get()
        && let Ok(mut f) = f.lock()
    {
        let _ = writeln!(f, "{line}");
    }
}

fn open_log(path: &Path) -> Result<(), Failure> {
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| Failure::BadInput(format!("--log `{}`: {e}", path.display())))?;
    let _ = LOG_FILE.set(std::sync::Mutex::new(f));
    Ok(())
}

/// Largest scenario file read (a TOML text of this size is far beyond any real scenario).
const MAX_SCENARIO_BYTES: u64 = 16 << 20;

#[derive(Parser)]
#[command(
    name = "mdca",
    version,
    about = "Movable cellular automaton simulator for waves and deformation in solids"
)]
struct Cli {
    /// Build and run even if the estimated memory exceeds the available memory.
    #[arg(long, global = true)]
    ignore_memory_limit: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario and write its H5MD output.
    Run {
        scenario: PathBuf,
        /// Output file (overrides output.file).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(short = 'j', long)]
        threads: Option<usize>,
        /// Override a scenario key, e.g. --set material.density=7850 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Overwrite an existing output file.
        #[arg(long)]
        force: bool,
        /// No progress output.
        #[arg(short, long)]
        quiet: bool,
        /// Append the log lines (start, progress, summary, errors) to this file as well.
        #[arg(long, value_name = "FILE")]
        log: Option<PathBuf>,
        /// Continue the run of this checkpoint, appending to its output file (bit for bit
        /// the run that was stopped; `--set time.end=...` extends it).
        #[arg(long, value_name = "CHECKPOINT")]
        resume: Option<PathBuf>,
        /// Under mpirun: the process grid PXxPYxPZ, ranks along x, y and z, or
        /// "bisection" (a recursive bisection, for any rank count; default: the grid or
        /// bisection of least exchanged halo for the model).
        #[arg(long, value_name = "PXxPYxPZ|bisection")]
        grid: Option<String>,
        /// Under mpirun: every rank writes the output file through MPI-IO (parallel HDF5),
        /// each the frame rows of its own automata (default: rank 0 writes it, on a thread
        /// of its own). Not for a live run.
        #[arg(long)]
        mpi_io: bool,
        #[command(flatten)]
        checkpoint: CheckpointFlags,
    },
    /// Validate a scenario and print everything derived from it; writes nothing.
    Check {
        scenario: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Write the XDMF sidecars of an output file again (`run.xdmf`, `run.probes.xdmf`), for
    /// ParaView and VTK: for a file whose run was killed, or one that was moved or renamed.
    /// A run writes them itself when it ends and at each checkpoint.
    Xdmf {
        /// The H5MD output file.
        file: PathBuf,
    },
    /// Measure throughput (automaton-steps/s, bond-steps/s, bytes per automaton, bytes
    /// moved per automaton-step and the share of the memory bound from a STREAM triad
    /// measured in the same run) on periodic steel blocks.
    Bench {
        /// Small sizes and short timings (a smoke run).
        #[arg(long)]
        quick: bool,
        /// Thread counts to measure.
        #[arg(long, value_delimiter = ',', default_values_t = vec![1, 2])]
        threads: Vec<usize>,
        /// Block sizes (automata) of the independent-rotation cases.
        #[arg(long, value_delimiter = ',', default_values_t = vec![10_000, 100_000, 1_000_000])]
        sizes: Vec<usize>,
        /// Add 10^7 automata (about 4 GB of state).
        #[arg(long)]
        large: bool,
        /// Seconds to time each case (at least 5 steps).
        #[arg(long, default_value_t = 2.0)]
        min_time: f64,
        /// Print each case's stage times (ns of wall time per automaton-step).
        #[arg(long)]
        stages: bool,
        /// Also write the results as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

/// Checkpoint flags of `run` (they override `[checkpoint]`).
#[derive(clap::Args, Clone, Debug, Default)]
struct CheckpointFlags {
    /// Checkpoint file (default: checkpoint.file, else `<output name>.checkpoint.h5`).
    #[arg(long = "checkpoint", value_name = "FILE")]
    file: Option<PathBuf>,
    /// Simulated time between checkpoints, e.g. "5 us".
    #[arg(long = "checkpoint-every", value_name = "TIME")]
    every: Option<String>,
    /// Wall-clock time between checkpoints, e.g. "30 min".
    #[arg(long = "checkpoint-wall", value_name = "WALL")]
    wall: Option<String>,
}

/// Exit code of a run stopped by SIGTERM, SIGUSR1 or SIGHUP with its checkpoint written:
/// EX_TEMPFAIL of sysexits.h, "try again", so that a batch script can requeue it.
const EXIT_RESUMABLE: u8 = 75;

/// Set from --ignore-memory-limit before any scenario is loaded.
static IGNORE_MEMORY_LIMIT: AtomicBool = AtomicBool::new(false);
/// The options of `run` that shape how it goes, not what it computes.
struct Launch<'a> {
    quiet: bool,
    flags: &'a CheckpointFlags,
    /// Under mpirun: the process grid (None: the one of least halo).
    grid: Option<[usize; 3]>,
    /// Under mpirun: every rank writes the output file (`--mpi-io`).
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    mpi_io: bool,
}

enum Failure {
    BadInput(String),
    Run(String),
}

/// The scenario text: a regular file or a pipe of at most MAX_SCENARIO_BYTES, in UTF-8.
fn read_scenario(path: &Path) -> Result<String, String> {
    let name = path.display();
    if path.as_os_str() == "-" && !path.exists() {
        return Err(
            "`-`: mdca reads the scenario from a file, not from standard input (use /dev/stdin for a pipe)"
                .into(),
        );
    }
    let file =
        std::fs::File::open(path).map_err(|e| format!("{name}: cannot read the scenario: {e}"))?;
    let kind = file
        .metadata()
        .map_err(|e| format!("{name}: cannot read the scenario: {e}"))?
        .file_type();
    if kind.is_dir() {
        return Err(format!("{name}: is a folder, not a scenario file"));
    }
    // Devices read forever (/dev/zero) or wait for a terminal; pipes end.
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if kind.is_char_device() || kind.is_block_device() || kind.is_socket() {
            return Err(format!("{name}: is a device, not a scenario file"));
        }
    }
    let mut bytes = Vec::new();
    file.take(MAX_SCENARIO_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("{name}: cannot read the scenario: {e}"))?;
    if bytes.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(format!(
            "{name}: the scenario is larger than {} MiB, the limit for a scenario file",
            MAX_SCENARIO_BYTES >> 20
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        format!(
            "{name}: the scenario is not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        )
    })
}

fn load(path: &Path, set: &[String]) -> Result<(ScenarioText, mdca::scenario::Setup), Failure> {
    let name = path.display().to_string();
    let original = read_scenario(path).map_err(Failure::BadInput)?;
    let text =
        ScenarioText::new(original, set).map_err(|e| Failure::BadInput(e.render(&name, "")))?;
    let mut setup = text
        .setup()
        .map_err(|e| Failure::BadInput(text.render(&e, &name)))?;
    if IGNORE_MEMORY_LIMIT.load(Ordering::Relaxed) {
        setup.memory_limit = mdca::system::MemoryLimit::Unlimited;
    }
    Ok((text, setup))
}

fn bad(text: &ScenarioText, path: &Path, e: ScenarioError) -> Failure {
    Failure::BadInput(
        text.locate(e)
            .render(&path.display().to_string(), &text.effective),
    )
}

struct Bar(ProgressBar, u64);

impl Progress for Bar {
    fn start(&mut self, total: u64, _end: f64) {
        self.0.set_length(total);
        self.1 = total;
    }
    fn update(&mut self, step: u64, time: f64) {
        self.0.set_position(step);
        self.0.set_message(format!("t = {:.3} us", time * 1e6));
    }
    fn finish(&mut self) {
        self.0.finish_and_clear();
    }
}

/// Plain log lines for batch jobs (no TTY).
struct Log {
    total: u64,
    /// The step the run (or its resume) started from, for the rate.
    first: Option<u64>,
    t0: Instant,
    last: Instant,
}

impl Progress for Log {
    fn start(&mut self, total: u64, end: f64) {
        self.total = total;
        warn!("mdca: running {total} steps to t = {end:.6e} s");
    }
    fn update(&mut self, step: u64, time: f64) {
        let first = *self.first.get_or_insert(step);
        if self.last.elapsed().as_secs_f64() >= 10.0 || step == self.total {
            let el = self.t0.elapsed().as_secs_f64();
            let rate = (step - first) as f64 / el.max(1e-9);
            let eta = (self.total - step) as f64 / rate.max(1e-9);
            warn!(
                "mdca: step {step}/{} ({:.1}%), t = {time:.6e} s, {rate:.1} steps/s, ETA {eta:.0} s",
                self.total,
                100.0 * step as f64 / self.total.max(1) as f64
            );
            self.last = Instant::now();
        }
    }
    fn finish(&mut self) {}
}

/// The most worker threads accepted: 4 per core, and at least 1024. More only costs
/// memory and start-up time (100000 threads take 15 s to start and then fail).
fn max_threads() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (4 * cores).max(1024)
}

fn check_threads(option: &str, t: usize) -> Result<(), Failure> {
    if t == 0 {
        return Err(Failure::BadInput(format!("{option} must be at least 1")));
    }
    let max = max_threads();
    if t > max {
        return Err(Failure::BadInput(format!(
            "{option} {t} is too many: at most {max} (4 per core, at least 1024)"
        )));
    }
    Ok(())
}

fn set_threads(threads: Option<usize>) -> Result<(), Failure> {
    if let Some(t) = threads {
        check_threads("-j/--threads", t)?;
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
            .map_err(|e| Failure::Run(format!("cannot start {t} threads: {e}")))?;
    }
    Ok(())
}

/// The checkpoints of a run: the flags over `[checkpoint]`; a resume keeps writing to the
/// checkpoint it started from unless told otherwise.
fn checkpoint_plan(
    flags: &CheckpointFlags,
    setup: &mdca::scenario::Setup,
    output: &Path,
    resume: Option<&Path>,
) -> Result<(mdca::checkpoint::Plan, bool), Failure> {
    let from_scenario = setup.checkpoint.clone().unwrap_or_default();
    let every = match &flags.every {
        Some(t) => {
            let secs = mdca::units::parse_quantity(t, mdca::units::Dim::TIME)
                .map_err(|e| Failure::BadInput(format!("--checkpoint-every: {e}")))?;
            if secs.is_nan() || secs < setup.dt * (1.0 - 1e-9) {
                return Err(Failure::BadInput(format!(
                    "--checkpoint-every: {secs:e} s is shorter than the time step {:e} s",
                    setup.dt
                )));
            }
            Some(((secs / setup.dt).round() as u64).max(1))
        }
        None => from_scenario.every,
    };
    let wall = match &flags.wall {
        Some(w) => Some(
            mdca::checkpoint::parse_wall(w)
                .map_err(|m| Failure::BadInput(format!("--checkpoint-wall: {m}")))?,
        ),
        None => from_scenario.wall,
    };
    let file = flags
        .file
        .clone()
        .or(from_scenario.file)
        .or_else(|| resume.map(Path::to_path_buf))
        .unwrap_or_else(|| mdca::checkpoint::Plan::default_file(output));
    if file == output {
        return Err(Failure::BadInput(format!(
            "the checkpoint file `{}` is the output file",
            file.display()
        )));
    }
    let requested = setup.checkpoint.is_some()
        || flags.file.is_some()
        || flags.every.is_some()
        || flags.wall.is_some()
        || resume.is_some();
    Ok((mdca::checkpoint::Plan { file, every, wall }, requested))
}

/// Open the checkpoint of `--resume` and check it against the scenario and the output file.
fn open_resume(
    path: &Path,
    setup: &mdca::scenario::Setup,
    fingerprint: &[(String, String)],
    output: Option<&PathBuf>,
) -> Result<(mdca::checkpoint::Checkpoint, PathBuf), Failure> {
    let c = mdca::checkpoint::Checkpoint::open(path)
        .map_err(|m| Failure::BadInput(format!("--resume: {m}")))?;
    let diffs = mdca::checkpoint::differences(&c.header.fingerprint, fingerprint);
    if !diffs.is_empty() {
        return Err(Failure::BadInput(format!(
            "--resume: the scenario does not match the checkpoint {} in {} key(s); resume with the scenario it was taken of:\n  {}",
            path.display(),
            diffs.len(),
            diffs.join("\n  ")
        )));
    }
    if setup.steps < c.header.step {
        return Err(Failure::BadInput(format!(
            "--resume: time.end gives {} steps, fewer than the {} of the checkpoint {}",
            setup.steps,
            c.header.step,
            path.display()
        )));
    }
    let file = output.cloned().unwrap_or_else(|| c.header.output.clone());
    let id = mdca::output::h5md::output_run_id(&file)
        .map_err(|m| Failure::BadInput(format!("--resume: {m}")))?;
    if id != c.header.run_id {
        return Err(Failure::BadInput(format!(
            "--resume: {} is the output of another run than the checkpoint {} (run id {id}, the checkpoint's {})",
            file.display(),
            path.display(),
            c.header.run_id
        )));
    }
    Ok((c, file))
}

#[allow(clippy::too_many_arguments)]
fn cmd_run(
    scenario: &Path,
    output: Option<PathBuf>,
    threads: Option<usize>,
    set: &[String],
    force: bool,
    quiet: bool,
    resume: Option<PathBuf>,
    grid: Option<&str>,
    flags: &CheckpointFlags,
    mpi_io: bool,
) -> Result<ExitCode, Failure> {
    set_threads(threads)?;
    let grid = grid
        .map(|g| {
            mdca::domain::partition::parse_grid(g)
                .map_err(|m| Failure::BadInput(format!("--grid: {m}")))
        })
        .transpose()?;
    if let Some(g) = grid
        && g != mdca::domain::partition::BISECTION
        && g.iter().product::<usize>() != ranks::count()
    {
        return Err(Failure::BadInput(format!(
            "--grid {}: {} ranks, but the run has {} MPI ranks",
            mdca::domain::partition::show(g),
            g.iter().product::<usize>(),
            ranks::count()
        )));
    }
    let (text, mut setup) = load(scenario, set)?;
    let fingerprint = mdca::checkpoint::fingerprint(&text.effective, &setup);
    let (resume, target_rule) = match &resume {
        Some(path) => {
            if force {
                return Err(Failure::BadInput(
                    "--force and --resume: a resume appends to its output file".into(),
                ));
            }
            let (c, file) = open_resume(path, &setup, &fingerprint, output.as_ref())?;
            setup.output.file = file;
            (Some(c), (false, false))
        }
        None => {
            let from_option = output.is_some();
            if let Some(o) = output {
                setup.output.file = o;
            } else if setup.output.file.as_os_str().is_empty() {
                return Err(Failure::BadInput(format!(
                    "{}: `output.file` is missing: give it in [output] or name the file with -o",
                    scenario.display()
                )));
            }
            // Sweeps: {key} and {index} in the name (output/template.rs).
            let name = setup.output.file.to_string_lossy().into_owned();
            let env = |k: &str| std::env::var(k).ok();
            match mdca::output::template::expand(&name, &text.effective, &env) {
                Ok(expanded) => setup.output.file = PathBuf::from(expanded),
                Err(m) if from_option => {
                    return Err(Failure::BadInput(format!("-o/--output: {m}")));
                }
                Err(m) => return Err(bad(&text, scenario, ScenarioError::at("output.file", m))),
            }
            (None, (force, from_option))
        }
    };
    let launch = Launch {
        quiet,
        flags,
        grid,
        mpi_io,
    };
    run_prepared(
        scenario,
        text,
        setup,
        &launch,
        fingerprint,
        resume,
        target_rule,
    )
}

/// The temporary output file of a new run (`force`: overwrite; `from_option`: the path came
/// from -o, so errors name the option rather than output.file).
fn prepare_target(
    scenario: &Path,
    text: &ScenarioText,
    file: &Path,
    (force, from_option): (bool, bool),
) -> Result<Target, Failure> {
    for stale in mdca::output::target::remove_stale_partials(file) {
        warn!(
            "mdca: removed {}, the temporary output file of an earlier run on this host that \
             was killed before its first frame",
            stale.display()
        );
    }
    Target::prepare(file, force).map_err(|e| match e {
        PathError::Io(m) => Failure::Run(m),
        PathError::Exists(m) => Failure::BadInput(m),
        PathError::Bad(m) if from_option => Failure::BadInput(format!(
            "-o/--output `{}`: {m}",
            file.display().to_string().escape_debug()
        )),
        PathError::Bad(m) => bad(text, scenario, ScenarioError::at("output.file", m)),
    })
}

/// Run (or resume) a loaded scenario whose output file is settled.
fn run_prepared(
    scenario: &Path,
    text: ScenarioText,
    setup: mdca::scenario::Setup,
    launch: &Launch,
    fingerprint: Vec<(String, String)>,
    resume: Option<mdca::checkpoint::Checkpoint>,
    force_and_option: (bool, bool),
) -> Result<ExitCode, Failure> {
    let &Launch {
        quiet, flags, grid, ..
    } = launch;
    let file = setup.output.file.clone();
    let (plan, requested) = checkpoint_plan(
        flags,
        &setup,
        &file,
        resume.as_ref().map(|c| c.path.as_path()),
    )?;
    // Installed before the temporary file exists, so that a signal during the build removes it.
    let stop = stop_on_signals();
    // Before the lattice is built: a path that cannot be written costs nothing.
    // Rank 0 alone prepares the file; the others learn from it whether the run goes on.
    let target = if !ranks::first() {
        None
    } else if resume.is_some() {
        Some(Target::existing(&file).map_err(|e| Failure::Run(e.message().to_string())))
    } else {
        Some(prepare_target(scenario, &text, &file, force_and_option))
    };
    if let Some(Err(_)) = &target {
        decomposed_go(false);
    }
    let target = target.transpose()?;
    // Rank 0 alone builds the model and partitions it; the others receive their parts from
    // it (`Decomposed::join`), so that no other rank holds the whole model.
    let model = if ranks::first() {
        let built = setup.build().map_err(|e| bad(&text, scenario, e));
        let model = built.and_then(|built| {
            let partition = partition_of(&built.sim.sys, grid)?;
            Ok((built, partition))
        });
        if model.is_err() {
            decomposed_go(false);
        }
        Some(model?)
    } else {
        None
    };
    if ranks::decomposed() && !decomposed_go(true) {
        // Rank 0 could not prepare the output or build the model, and said why.
        return Ok(ExitCode::from(2));
    }
    #[cfg(feature = "mpi")]
    let mut model = model;
    #[cfg(feature = "mpi")]
    let mut engine: Box<dyn run::Engine> = if ranks::decomposed() {
        let mut d = match &mut model {
            Some((built, partition)) => {
                // Rank 0 sets the model from the checkpoint before it sends the parts, so
                // that a run continues on any number of ranks.
                if let Some(c) = &resume
                    && let Err(m) = c.restore(&mut built.sim)
                {
                    abort_all(&format!("error: --resume: {m}"), 2);
                }
                mdca::domain::mpi::Decomposed::lead(
                    &mut built.sim,
                    partition
                        .as_ref()
                        .expect("a decomposed run has a partition"),
                    &built.samplers,
                    resume.is_some(),
                )
            }
            None => mdca::domain::mpi::Decomposed::join(),
        }
        .unwrap_or_else(|m| abort_all(&format!("the decomposition failed: {m}"), 1));
        mdca::provenance::set_grid(d.grid());
        // With --mpi-io every rank writes the file, except a live one (SWMR does not work
        // over MPI-IO) and the file of a resume that a single process or rank 0 alone began
        // (its series allocate space incrementally, which the MPI-IO driver cannot do):
        // rank 0 decides.
        let parallel_file = || {
            resume.is_none()
                || mdca::output::h5md::allocates_early(&setup.output.file, &setup.output)
        };
        let collective = launch.mpi_io
            && !setup.output.live
            && mdca::domain::mpi::broadcast_flag(ranks::first() && parallel_file());
        if collective {
            d.write_output_collectively();
        }
        if !ranks::first() {
            let follower = collective.then(|| {
                mdca::output::h5md::Follower::new(&setup.output, d.series_layouts(), d.owned())
            });
            let code = d.follow(setup.steps, setup.output.every, plan.every, &stop, follower);
            return Ok(ExitCode::from(code));
        }
        Box::new(d)
    } else {
        Box::new(run::OneProcess)
    };
    #[cfg(not(feature = "mpi"))]
    let mut engine: Box<dyn run::Engine> = Box::new(run::OneProcess);
    let (built, _) = model.expect("rank 0 has the model");
    let target = target.expect("rank 0 has the output");
    if stop.requested() {
        warn!(
            "mdca: interrupted by {} before the run started; nothing was written",
            stop.signal()
                .map_or_else(|| "a request".into(), run::signal_name)
        );
        return Ok(interrupted_code(stop.signal()));
    }
    if !quiet {
        warn!(
            "mdca: {}",
            mdca::provenance::Provenance::now(rayon::current_num_threads()).line()
        );
        warn!(
            "mdca: {} automata, {} bonds, {} steps of {:.4e} s, {} threads -> {}",
            built.sim.sys.n_real,
            built.sim.sys.n_bonds(),
            setup.steps,
            setup.dt,
            rayon::current_num_threads(),
            file.display()
        );
    }
    let mut progress: Box<dyn Progress> = if quiet {
        Box::new(run::Silent)
    } else if std::io::stderr().is_terminal() {
        let pb = ProgressBar::new(setup.steps);
        pb.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} steps {msg} {per_sec} ETA {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Box::new(Bar(pb, 0))
    } else {
        Box::new(Log {
            total: 0,
            first: None,
            t0: Instant::now(),
            last: Instant::now(),
        })
    };
    let resumed_at = resume.as_ref().map(|c| c.header.step);
    let checkpoints = run::Checkpointing {
        plan,
        requested,
        fingerprint,
        resume,
    };
    if let Some(step) = resumed_at
        && !quiet
    {
        warn!(
            "mdca: resuming at step {step} from {}",
            checkpoints.plan.file.display()
        );
    }
    let report = run::execute(
        &text,
        &setup,
        built,
        target,
        progress.as_mut(),
        &stop,
        &checkpoints,
        engine.as_mut(),
    );
    let decomposition = report.is_ok().then(|| engine.summary()).flatten();
    let report = report.map_err(|e| {
        progress.finish();
        if ranks::decomposed() {
            abort_all(
                &format!("error: {}", e.message),
                if e.bad_input { 2 } else { 1 },
            );
        }
        if e.bad_input {
            Failure::BadInput(e.message)
        } else {
            Failure::Run(e.message)
        }
    })?;
    if !quiet {
        if ranks::decomposed() {
            say!(
                "{} on each of {} MPI ranks",
                report.performance_line(),
                ranks::count()
            );
        } else {
            say!("{}", report.performance_line());
        }
        say!("{}", report.counters);
        if let Some(line) = &decomposition {
            say!("{line}");
        }
        say!(
            "wrote {} frames to {}; ended {}",
            report.frames,
            file.display(),
            mdca::provenance::utc_now()
        );
        if !matches!(report.outcome, Outcome::Unstable(_)) {
            say!("{}", report.balance.line(report.dimension == 2));
        }
    }
    Ok(match report.outcome {
        Outcome::Completed => ExitCode::SUCCESS,
        Outcome::Unstable(e) => {
            warn!(
                "error: {e}; the {} frames written so far are kept in {}",
                report.frames,
                file.display()
            );
            ExitCode::from(1)
        }
        Outcome::Interrupted(signal) if report.checkpoint.is_none() => {
            warn!(
                "mdca: interrupted by {}; the {} frames written so far are kept in {}; no checkpoint was written",
                signal.map_or_else(|| "a request".into(), run::signal_name),
                report.frames,
                file.display(),
            );
            interrupted_code(signal)
        }
        Outcome::Interrupted(signal) => {
            let at = report.checkpoint.as_ref().map_or(0, |c| c.1);
            warn!(
                "mdca: interrupted by {} at step {at}; the {} frames written so far are kept in {}; checkpoint {}: resume with `mdca run {} --resume {}`",
                signal.map_or_else(|| "a request".into(), run::signal_name),
                report.frames,
                file.display(),
                checkpoints.plan.file.display(),
                scenario.display(),
                checkpoints.plan.file.display()
            );
            match signal {
                Some(s) if s != signal_hook::consts::SIGINT && report.checkpoint.is_some() => {
                    ExitCode::from(EXIT_RESUMABLE)
                }
                _ => interrupted_code(signal),
            }
        }
    })
}

/// SIGINT, SIGTERM, SIGUSR1 (what SLURM's `--signal` sends before the time limit) and SIGHUP
/// ask the run to stop after the current step; a second one ends the process at once.
fn stop_on_signals() -> run::StopRequest {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM, SIGUSR1};
    use signal_hook::flag;
    let stop = run::StopRequest::default();
    for sig in [SIGINT, SIGTERM, SIGUSR1, SIGHUP] {
        // The shutdown must be registered first: it acts only once the flag is set.
        let _ = flag::register_conditional_shutdown(sig, 128 + sig, stop.flag.clone());
        let _ = flag::register_usize(sig, stop.signal.clone(), sig as usize);
        let _ = flag::register(sig, stop.flag.clone());
    }
    stop
}

/// 128 + the signal number, as a shell reports a process ended by it (130 for Ctrl-C).
fn interrupted_code(signal: Option<i32>) -> ExitCode {
    ExitCode::from(signal.map_or(130, |s| (128 + s).clamp(0, 255) as u8))
}

fn cmd_check(scenario: &Path, set: &[String]) -> Result<ExitCode, Failure> {
    let (text, setup) = load(scenario, set)?;
    // The folder is checked by `run` (-o may redirect the output); a name can be checked here.
    if !setup.output.file.as_os_str().is_empty() {
        target::check_name(&setup.output.file)
            .map_err(|m| bad(&text, scenario, ScenarioError::at("output.file", m)))?;
    }
    let built = setup.build().map_err(|e| bad(&text, scenario, e))?;
    {
        use std::io::Write as _;
        let _ = write!(
            std::io::stdout().lock(),
            "{}",
            mdca::report::check_report(&text, &setup, &built)
        );
    }
    say!("ok: the scenario is valid");
    Ok(ExitCode::SUCCESS)
}

struct BenchOptions {
    quick: bool,
    threads: Vec<usize>,
    sizes: Vec<usize>,
    large: bool,
    min_time: f64,
    stages: bool,
    json: Option<PathBuf>,
}

fn cmd_bench(o: BenchOptions) -> Result<ExitCode, Failure> {
    if o.threads.is_empty() || o.threads.contains(&0) || o.sizes.contains(&0) {
        return Err(Failure::BadInput(
            "--threads and --sizes take positive numbers".into(),
        ));
    }
    for &t in &o.threads {
        check_threads("--threads", t)?;
    }
    if !(o.min_time.is_finite() && o.min_time >= 0.0) {
        return Err(Failure::BadInput(format!(
            "--min-time must be a number of seconds >= 0, got {}",
            o.min_time
        )));
    }
    let mut sizes = if o.quick {
        vec![10_000]
    } else {
        o.sizes.clone()
    };
    if o.large {
        sizes.push(10_000_000);
    }
    let min_time = if o.quick { 0.2 } else { o.min_time };
    // Independent rotation at every size for both 3D packings, the other modes at the
    // largest size up to 10^6.
    let mut cases: Vec<(Packing, RotationMode, usize)> = Vec::new();
    for &n in &sizes {
        cases.push((Packing::Cubic, RotationMode::Independent, n));
    }
    let mid = sizes
        .iter()
        .copied()
        .filter(|&n| n <= 1_000_000)
        .max()
        .unwrap_or(sizes[0]);
    for m in [
        RotationMode::None,
        RotationMode::Averaged,
        RotationMode::Cosserat,
    ] {
        cases.push((Packing::Cubic, m, mid));
    }
    for &n in &sizes {
        cases.push((Packing::Fcc, RotationMode::Independent, n));
    }
    let triad_len = if o.quick { 1 << 22 } else { 1 << 25 };
    let triads: Vec<(usize, f64)> = o
        .threads
        .iter()
        .map(|&t| (t, bench::triad_with(t, triad_len)))
        .collect();
    for (t, gb) in &triads {
        say!("STREAM triad, {t} thread(s): {gb:.1} GB/s");
    }
    say!("SIMD backend: {}", mdca::simd::backend_name());
    say!("{}", bench::header());
    let mut results = Vec::new();
    for (p, m, n) in cases {
        for &(t, gb) in &triads {
            let r = bench::run_case(p, m, n, t, min_time, gb);
            say!("{}", bench::row(&r));
            if o.stages {
                say!("  ns per automaton-step: {}", bench::stage_line(&r));
            }
            results.push(r);
        }
    }
    if let Some(path) = &o.json {
        let text = serde_json::to_string_pretty(&results).expect("bench results serialise");
        std::fs::write(path, text + "\n")
            .map_err(|e| Failure::Run(format!("{}: {e}", path.display())))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The number of ranks that a launcher (mpirun, srun) started, from its environment.
#[cfg(not(feature = "mpi"))]
fn launched_ranks() -> Option<usize> {
    [
        "OMPI_COMM_WORLD_SIZE",
        "PMI_SIZE",
        "PMIX_SIZE",
        "MPI_LOCALNRANKS",
    ]
    .iter()
    .find_map(|k| std::env::var(k).ok()?.parse().ok())
}

/// The partition of a model over the MPI ranks (None in one process): the process grid
/// `grid`, or the one of least halo.
fn partition_of(
    sys: &mdca::system::System,
    grid: Option<[usize; 3]>,
) -> Result<Option<mdca::domain::Partition>, Failure> {
    if !ranks::decomposed() {
        return Ok(None);
    }
    if sys.n_real < ranks::count() {
        return Err(Failure::BadInput(format!(
            "{} MPI ranks for {} automata: each rank needs at least one automaton",
            ranks::count(),
            sys.n_real
        )));
    }
    Ok(Some(match grid {
        Some(g) => mdca::domain::Partition::given(sys, g, ranks::count())
            .map_err(|m| Failure::BadInput(format!("--grid: {m}")))?,
        None => mdca::domain::Partition::auto(sys, ranks::count()),
    }))
}

/// Rank 0 tells every rank whether the run goes on (`ok`); returns the answer. One rank:
/// `ok` itself.
fn decomposed_go(ok: bool) -> bool {
    #[cfg(feature = "mpi")]
    if ranks::decomposed() {
        return mdca::domain::mpi::broadcast_flag(ok);
    }
    ok
}

/// A failure on one rank of a decomposed run ends every rank (MPI_Abort), so that none waits.
fn abort_all(message: &str, code: i32) -> ! {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr().lock(), "{message}");
    #[cfg(feature = "mpi")]
    if ranks::decomposed() {
        mdca::domain::mpi::abort(code);
    }
    std::process::exit(code)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Under mpirun (feature `mpi`): MPI for `run`; a panic on any rank ends the job.
    #[cfg(feature = "mpi")]
    let _universe = match &cli.command {
        Command::Run { .. } => {
            let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Funneled)
                .unwrap_or_else(|| abort_all("error: MPI could not be initialised", 1));
            let (rank, n) = mdca::domain::mpi::rank_and_size();
            ranks::set(rank, n);
            mdca::provenance::set_ranks(n);
            if n > 1 {
                let default = std::panic::take_hook();
                std::panic::set_hook(Box::new(move |info| {
                    default(info);
                    mdca::domain::mpi::abort(101);
                }));
            }
            Some(universe)
        }
        _ => None,
    };
    // A build without MPI started as several ranks would run the whole model on each and
    // write one file from all of them.
    #[cfg(not(feature = "mpi"))]
    if let Command::Run { .. } = &cli.command
        && let Some(n) = launched_ranks()
        && n > 1
    {
        warn!(
            "error: mdca was started as {n} MPI ranks, but this build has no MPI: build it with `cargo build --release --features mpi`, or run one process"
        );
        return ExitCode::from(2);
    }
    IGNORE_MEMORY_LIMIT.store(cli.ignore_memory_limit, Ordering::Relaxed);
    let result = match cli.command {
        Command::Run {
            scenario,
            output,
            threads,
            set,
            force,
            quiet,
            log,
            resume,
            grid,
            mpi_io,
            checkpoint,
        } => log.as_deref().map(open_log).transpose().and_then(|_| {
            cmd_run(
                &scenario,
                output,
                threads,
                &set,
                force,
                quiet,
                resume,
                grid.as_deref(),
                &checkpoint,
                mpi_io,
            )
        }),
        Command::Check { scenario, set } => cmd_check(&scenario, &set),
        Command::Xdmf { file } => mdca::output::xdmf::write_for(&file)
            .map(|written| {
                for path in written {
                    say!("wrote {}", path.display());
                }
                ExitCode::SUCCESS
            })
            .map_err(Failure::BadInput),
        Command::Bench {
            quick,
            threads,
            sizes,
            large,
            min_time,
            stages,
            json,
        } => cmd_bench(BenchOptions {
            quick,
            threads,
            sizes,
            large,
            min_time,
            stages,
            json,
        }),
    };
    match result {
        Ok(code) => code,
        Err(Failure::BadInput(m)) => {
            warn!("error: {m}");
            ExitCode::from(2)
        }
        Err(Failure::Run(m)) => {
            warn!("error: {m}");
            ExitCode::from(1)
        }
    }
}
