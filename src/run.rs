//! The run loop: steps, output frames, progress, interruption and the final status.

use crate::counters::{Counters, Stage};
use crate::energy::Balance;
use crate::integrator::{Instability, Simulation};
use crate::observables::FrameSums;
use crate::output::h5md::{H5mdWriter, OutputError};
use crate::output::target::Target;
use crate::output::{self};
use crate::probes::Sampling;
use crate::report;
use crate::scenario::{Built, ScenarioText, Setup};
use crate::system::System;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug)]
pub enum Outcome {
    Completed,
    Unstable(Instability),
    /// Stopped between two steps at a request, by the signal named if there was one.
    Interrupted(Option<i32>),
}

/// A request to stop the run, set from a signal handler (or a test): the flag, and the
/// number of the last signal that set it (0 if none).
#[derive(Clone, Debug, Default)]
pub struct StopRequest {
    pub flag: Arc<AtomicBool>,
    pub signal: Arc<AtomicUsize>,
}

impl StopRequest {
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    pub fn signal(&self) -> Option<i32> {
        match self.signal.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }
}

/// "SIGTERM" for 15; the number for a signal without a name here.
pub fn signal_name(signal: i32) -> String {
    match signal {
        1 => "SIGHUP".into(),
        2 => "SIGINT".into(),
        10 => "SIGUSR1".into(),
        12 => "SIGUSR2".into(),
        15 => "SIGTERM".into(),
        s => format!("signal {s}"),
    }
}

/// What a run did and how fast.
#[derive(Debug)]
pub struct RunReport {
    pub outcome: Outcome,
    pub steps: u64,
    pub frames: u64,
    pub wall: Duration,
    pub counters: Counters,
    pub n_automata: usize,
    pub n_bonds: usize,
    /// The energy balance at the frames and at the end (the last frame for an unstable run).
    pub balance: Balance,
    /// Dimension of the model (2D energies are per unit thickness).
    pub dimension: usize,
    /// The last checkpoint written: its file and step.
    pub checkpoint: Option<(std::path::PathBuf, u64)>,
}

impl RunReport {
    pub fn steps_per_second(&self) -> f64 {
        self.steps as f64 / self.wall.as_secs_f64().max(1e-12)
    }
    /// One-line performance summary.
    pub fn performance_line(&self) -> String {
        let s = self.steps_per_second();
        format!(
            "performance: {} steps in {:.3} s: {:.1} steps/s, {:.3e} automaton-steps/s, {:.3e} bond-steps/s ({} threads)",
            self.steps,
            self.wall.as_secs_f64(),
            s,
            s * self.n_automata as f64,
            s * self.n_bonds as f64,
            rayon::current_num_threads()
        )
    }
}

/// Progress callbacks (outside the hot loop).
pub trait Progress {
    fn start(&mut self, total_steps: u64, end_time: f64);
    fn update(&mut self, step: u64, time: f64);
    fn finish(&mut self);
}

/// No progress output.
pub struct Silent;
impl Progress for Silent {
    fn start(&mut self, _: u64, _: f64) {}
    fn update(&mut self, _: u64, _: f64) {}
    fn finish(&mut self) {}
}

/// Checkpoints of a run (`checkpoint`): where they go, when, and what they carry.
/// What advances the model of a run: the simulation itself (one process), or the ranks of
/// a decomposed model, which bring into it the state that the output reads before it reads
/// it (`domain::mpi`). The run loop calls each method at the same steps on every rank.
pub trait Engine {
    /// Advance one step (the model, its step, time and books).
    fn step(&mut self, sim: &mut Simulation) -> Result<(), Instability>;
    /// Whether the run is to stop before the next step (`local`: a signal reached this
    /// process).
    fn stop_requested(&mut self, local: bool) -> bool;
    /// Before series are sampled at the current step: the state of the automata of those
    /// that `due` marks (in the order of the samplers).
    fn before_samples(&mut self, sim: &mut Simulation, due: &[bool]);
    /// Before a frame: the whole state, unless every rank writes its own rows.
    fn before_frame(&mut self, sim: &mut Simulation);
    /// At the end: the whole state.
    fn before_end(&mut self, sim: &mut Simulation) {
        self.before_frame(sim)
    }
    /// The sums of a frame (energies and books): of `sim`, or merged from the ranks' parts
    /// when the state is not gathered for frames.
    fn frame_sums(&mut self, sim: &Simulation) -> FrameSums {
        sim.frame_sums(None)
    }
    /// Rank 0 of a run whose every rank writes its own frame rows: its system and the slots
    /// of those rows (`H5mdWriter::frame_rows`), which it captures its frame from.
    fn own_rows(&self) -> Option<(&System, &[u32])> {
        None
    }
    /// Whether checkpoints can be written.
    fn checkpoints(&self) -> bool;
    /// Whether a checkpoint is written after this step: `scheduled` (its step is on the
    /// checkpoint grid) or `wall_due` (the wall-clock interval has passed).
    fn checkpoint_due(&mut self, scheduled: bool, wall_due: bool) -> bool {
        scheduled || wall_due
    }
    /// Bring `sim` up to date for a checkpoint.
    fn before_checkpoint(&mut self, _sim: &mut crate::integrator::Simulation) {}
    /// After the run, on every rank: a line about the decomposition for the log (rank 0).
    /// The output file is written by every rank (`H5mdWriter::collective`): the automata of
    /// this rank, ascending, whose frame rows it writes.
    fn collective_output(&self) -> Option<Vec<u32>> {
        None
    }
    /// Every rank took part in a gather at this step and now serves the output's commands
    /// until the writer ends the session (`H5mdWriter::end_session`); asking clears it.
    fn output_session(&mut self) -> bool {
        false
    }
    fn summary(&mut self) -> Option<String> {
        None
    }
}

/// One process: the simulation steps itself.
pub struct OneProcess;

impl Engine for OneProcess {
    fn step(&mut self, sim: &mut Simulation) -> Result<(), Instability> {
        sim.step()
    }
    fn stop_requested(&mut self, local: bool) -> bool {
        local
    }
    fn before_samples(&mut self, _: &mut Simulation, _: &[bool]) {}
    fn before_frame(&mut self, _: &mut Simulation) {}
    fn checkpoints(&self) -> bool {
        true
    }
}

pub struct Checkpointing {
    pub plan: crate::checkpoint::Plan,
    /// Whether checkpoints were asked for (`[checkpoint]` or a flag): then one is also
    /// written at the end. A stop by a signal writes one in any case.
    pub requested: bool,
    pub fingerprint: Vec<(String, String)>,
    /// The checkpoint this run continues, if it is a resume.
    pub resume: Option<crate::checkpoint::Checkpoint>,
}

/// Run a built setup to the end, writing the H5MD file to `target` (see
/// output::target: the file gets its final name once the first frame is on disk). With a
/// checkpoint to resume from, the state is set from it and the existing file is continued.
#[allow(clippy::too_many_arguments)]
pub fn execute(
    text: &ScenarioText,
    setup: &Setup,
    mut built: Built,
    target: Target,
    progress: &mut dyn Progress,
    stop: &StopRequest,
    checkpoints: &Checkpointing,
    engine: &mut dyn Engine,
) -> Result<RunReport, OutputError> {
    let meta = report::run_metadata(text, setup, &built);
    let output_path = std::path::absolute(target.path()).unwrap_or(target.path().to_path_buf());
    let run_id;
    let mut frames = 0u64;
    let mut balance = Balance::default();
    #[cfg_attr(not(feature = "mpi"), allow(unused_variables))]
    let collective = engine.collective_output();
    let mut writer = match &checkpoints.resume {
        #[cfg(feature = "mpi")]
        None if collective.is_some() => {
            run_id = meta.provenance.run_id.clone();
            let rows = collective.expect("checked");
            H5mdWriter::collective(target, &setup.output, meta, None, rows)?
        }
        None => {
            run_id = meta.provenance.run_id.clone();
            H5mdWriter::create(target, &setup.output, meta)?
        }
        Some(c) => {
            c.restore(&mut built.sim).map_err(|message| OutputError {
                message,
                bad_input: true,
            })?;
            run_id = c.header.run_id.clone();
            let lengths;
            (lengths, balance) = c.continue_from(setup.steps);
            frames = lengths.frames;
            #[cfg(feature = "mpi")]
            if let Some(rows) = collective {
                H5mdWriter::collective(
                    target,
                    &setup.output,
                    meta,
                    Some((&lengths, c.header.step)),
                    rows,
                )?
            } else {
                H5mdWriter::reopen(target, &setup.output, meta, &lengths, c.header.step)?
            }
            #[cfg(not(feature = "mpi"))]
            H5mdWriter::reopen(target, &setup.output, meta, &lengths, c.header.step)?
        }
    };
    let every = setup.output.every;
    // Probes and loading diagrams: preallocated buffers, sent before every frame and at the end.
    let mut sampling = Sampling::new(std::mem::take(&mut built.samplers), setup.steps, every);
    let sim = &mut built.sim;
    let flush_samples = |sampling: &mut Sampling,
                         writer: &mut H5mdWriter,
                         only_full: bool|
     -> Result<(), OutputError> {
        while let Some(b) = writer.recycled() {
            sampling.recycle(b);
        }
        sampling.drain(only_full, |b| writer.write_block(b))
    };
    let mut output_time = Duration::ZERO;
    // `sums` from one pass over the automata and one over the bonds; `own`: the system and
    // slots that rank 0 of a collectively written file takes its rows from.
    let write_frame = |sim: &crate::integrator::Simulation,
                       sums: FrameSums,
                       own: Option<(&System, &[u32])>,
                       writer: &mut H5mdWriter,
                       balance: &mut Balance|
     -> Result<(), OutputError> {
        let spare = writer.recycled_frame();
        let (energies, books) = (sums.energies(), sim.books_of(&sums));
        let (sys, rows) = match own {
            Some((sys, slots)) => (sys, Some(slots)),
            None => (&sim.sys, writer.frame_rows()),
        };
        let f = output::capture_into(
            sys,
            &setup.output,
            sim.step,
            sim.time,
            &books,
            &energies,
            spare,
            rows,
        );
        balance.record(sim.step, f.observables[3], &books);
        writer.write(f)
    };
    // The whole state, once the file holds everything up to this step.
    let mut last_checkpoint: Option<u64> = None;
    let checkpoint = |sim: &mut crate::integrator::Simulation,
                      sampling: &mut Sampling,
                      writer: &mut H5mdWriter,
                      balance: &Balance,
                      extend: Option<Balance>|
     -> Result<u64, OutputError> {
        flush_samples(sampling, writer, false)?;
        let lengths = writer.sync()?;
        // Without what only the last step wrote: a frame and samples off their grids.
        let extend = extend.map(|b| {
            let off = |every: u64| u64::from(!sim.step.is_multiple_of(every));
            let samples = (lengths.samples.iter().zip(sampling.samplers()))
                .map(|(&n, s)| n - off(s.every).min(n))
                .collect();
            let frames = lengths.frames - off(every).min(lengths.frames);
            (crate::checkpoint::OutputLengths { frames, samples }, b)
        });
        let header = crate::checkpoint::Header {
            step: sim.step,
            lengths,
            balance: balance.clone(),
            fingerprint: checkpoints.fingerprint.clone(),
            output: output_path.clone(),
            run_id: run_id.clone(),
            layout: crate::checkpoint::layout_hash(sim),
            created_utc: crate::provenance::utc_now(),
            extend,
        };
        crate::checkpoint::write(&checkpoints.plan.file, sim, &header)
            .map_err(OutputError::failed)?;
        Ok(sim.step)
    };
    if checkpoints.resume.is_none() {
        let t0 = Instant::now();
        sampling.sample(sim);
        flush_samples(&mut sampling, &mut writer, false)?;
        // The model at its start: every rank holds its values.
        let sums = sim.frame_sums(None);
        write_frame(sim, sums, None, &mut writer, &mut balance)?;
        frames += 1;
        output_time += t0.elapsed();
    }
    writer.publish()?;
    writer.end_session()?;
    progress.start(setup.steps, setup.end_time());
    progress.update(sim.step, sim.time);
    let wall0 = Instant::now();
    let steps0 = sim.step;
    let mut outcome = Outcome::Completed;
    let mut last_update = Instant::now();
    let mut last_wall_checkpoint = Instant::now();
    // The balance before the last step's off-grid frame, for the extension of a finished run.
    let mut balance_on_grid: Option<Balance> = None;
    while sim.step < setup.steps {
        if engine.stop_requested(stop.requested()) {
            outcome = Outcome::Interrupted(stop.signal());
            break;
        }
        if let Err(e) = engine.step(sim) {
            outcome = Outcome::Unstable(e);
            break;
        }
        let frame = sim.step.is_multiple_of(every) || sim.step == setup.steps;
        if !sampling.is_empty() {
            let t0 = Instant::now();
            let full = sampling.due(sim.step) && {
                engine.before_samples(sim, sampling.due_mask(sim.step));
                sampling.sample(sim)
            };
            if full || frame {
                flush_samples(&mut sampling, &mut writer, !frame)?;
            }
            output_time += t0.elapsed();
        }
        if frame {
            let t0 = Instant::now();
            engine.before_frame(sim);
            if !sim.step.is_multiple_of(every) {
                balance_on_grid = Some(balance.clone());
            }
            let sums = engine.frame_sums(sim);
            write_frame(sim, sums, engine.own_rows(), &mut writer, &mut balance)?;
            frames += 1;
            output_time += t0.elapsed();
        }
        let scheduled = checkpoints
            .plan
            .every
            .is_some_and(|k| sim.step.is_multiple_of(k));
        let wall_due = checkpoints
            .plan
            .wall
            .is_some_and(|w| last_wall_checkpoint.elapsed() >= w);
        if engine.checkpoint_due(scheduled, wall_due)
            && sim.step < setup.steps
            && engine.checkpoints()
        {
            let t0 = Instant::now();
            engine.before_checkpoint(sim);
            last_checkpoint = Some(checkpoint(sim, &mut sampling, &mut writer, &balance, None)?);
            last_wall_checkpoint = Instant::now();
            output_time += t0.elapsed();
        }
        if engine.output_session() {
            let t0 = Instant::now();
            writer.end_session()?;
            output_time += t0.elapsed();
        }
        if last_update.elapsed() > Duration::from_millis(100) || sim.step == setup.steps {
            progress.update(sim.step, sim.time);
            last_update = Instant::now();
        }
    }
    progress.finish();
    let t0 = Instant::now();
    engine.before_end(sim);
    // A stop by a signal always leaves a checkpoint; a completed run leaves one when
    // checkpoints were asked for (a resume with a later end time extends it).
    let final_checkpoint = match outcome {
        Outcome::Interrupted(_) => true,
        Outcome::Completed => checkpoints.requested,
        Outcome::Unstable(_) => false,
    };
    if final_checkpoint && last_checkpoint != Some(sim.step) && engine.checkpoints() {
        let extend = matches!(outcome, Outcome::Completed)
            .then(|| balance_on_grid.clone().unwrap_or_else(|| balance.clone()));
        last_checkpoint = Some(checkpoint(
            sim,
            &mut sampling,
            &mut writer,
            &balance,
            extend,
        )?);
    }
    let (status, message) = match &outcome {
        Outcome::Completed => (
            "completed",
            format!("reached t = {:e} s in {} steps", sim.time, sim.step),
        ),
        Outcome::Unstable(e) => ("unstable", e.to_string()),
        Outcome::Interrupted(signal) => (
            "interrupted",
            format!(
                "stopped by {} at step {} (t = {:e} s); {}",
                signal.map_or_else(|| "a request".to_string(), signal_name),
                sim.step,
                sim.time,
                if last_checkpoint.is_some() {
                    format!("checkpoint {}", checkpoints.plan.file.display())
                } else {
                    "no checkpoint".to_string()
                }
            ),
        ),
    };
    // The balance at the last step (an interrupted run may end between frames); an unstable
    // state is not worth it: its last frame stands.
    if balance.step != sim.step && !matches!(outcome, Outcome::Unstable(_)) {
        let sums = sim.frame_sums(None);
        balance.record(sim.step, sums.energies().total(), &sim.books_of(&sums));
    }
    // Whatever was sampled after the last frame (an interrupted or unstable run).
    flush_samples(&mut sampling, &mut writer, false)?;
    writer.finish(status, &message, &balance)?;
    output_time += t0.elapsed();
    let wall = wall0.elapsed();
    let mut counters = sim.counters.clone();
    counters.add(Stage::Output, output_time);
    Ok(RunReport {
        outcome,
        steps: sim.step - steps0,
        frames,
        wall,
        counters,
        n_automata: sim.sys.n_real,
        n_bonds: sim.sys.n_bonds(),
        balance,
        dimension: sim.sys.dimension(),
        checkpoint: last_checkpoint.map(|s| (checkpoints.plan.file.clone(), s)),
    })
}
