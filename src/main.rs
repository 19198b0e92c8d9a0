//! `mdca`: command-line front end of the MCA engine.
//! Exit codes: 0 success, 2 bad input, 1 failure during the run (130 after an interrupt).

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use mdca::bench;
use mdca::lattice::Packing;
use mdca::rotation::RotationMode;
use mdca::run::{self, Outcome, Progress};
use mdca::scenario::{ScenarioError, ScenarioText};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "mdca",
    version,
    about = "Movable cellular automaton simulator for waves, deformation and fracture in solids"
)]
struct Cli {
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
    },
    /// Validate a scenario and print everything derived from it; writes nothing.
    Check {
        scenario: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Measure throughput (automaton-steps/s, bond-steps/s, bytes per automaton).
    Bench {
        /// Small sizes and few steps (a smoke run).
        #[arg(long)]
        quick: bool,
        /// Thread counts to measure.
        #[arg(long, value_delimiter = ',', default_values_t = vec![1, 2])]
        threads: Vec<usize>,
    },
}

enum Failure {
    BadInput(String),
    Run(String),
}

fn load(path: &Path, set: &[String]) -> Result<(ScenarioText, mdca::scenario::Setup), Failure> {
    let name = path.display().to_string();
    let original = std::fs::read_to_string(path)
        .map_err(|e| Failure::BadInput(format!("{name}: cannot read the scenario: {e}")))?;
    let text =
        ScenarioText::new(original, set).map_err(|e| Failure::BadInput(e.render(&name, "")))?;
    let setup = text
        .setup()
        .map_err(|e| Failure::BadInput(text.render(&e, &name)))?;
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
    t0: Instant,
    last: Instant,
}

impl Progress for Log {
    fn start(&mut self, total: u64, end: f64) {
        self.total = total;
        eprintln!("mdca: running {total} steps to t = {end:.6e} s");
    }
    fn update(&mut self, step: u64, time: f64) {
        if self.last.elapsed().as_secs_f64() >= 10.0 || step == self.total {
            let el = self.t0.elapsed().as_secs_f64();
            let rate = step as f64 / el.max(1e-9);
            let eta = (self.total - step) as f64 / rate.max(1e-9);
            eprintln!(
                "mdca: step {step}/{} ({:.1}%), t = {time:.6e} s, {rate:.1} steps/s, ETA {eta:.0} s",
                self.total,
                100.0 * step as f64 / self.total.max(1) as f64
            );
            self.last = Instant::now();
        }
    }
    fn finish(&mut self) {}
}

fn set_threads(threads: Option<usize>) -> Result<(), Failure> {
    if let Some(t) = threads {
        if t == 0 {
            return Err(Failure::BadInput("-j/--threads must be at least 1".into()));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
            .map_err(|e| Failure::Run(format!("cannot start {t} threads: {e}")))?;
    }
    Ok(())
}

fn cmd_run(
    scenario: &Path,
    output: Option<PathBuf>,
    threads: Option<usize>,
    set: &[String],
    force: bool,
    quiet: bool,
) -> Result<ExitCode, Failure> {
    set_threads(threads)?;
    let (text, mut setup) = load(scenario, set)?;
    if let Some(o) = output {
        setup.output.file = o;
    }
    let file = setup.output.file.clone();
    let parent = file
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !parent.is_dir() {
        return Err(bad(
            &text,
            scenario,
            ScenarioError::at(
                "output.file",
                format!(
                    "the folder `{}` of the output file does not exist",
                    parent.display()
                ),
            ),
        ));
    }
    if file.exists() && !force {
        return Err(Failure::BadInput(format!(
            "{}: the output file exists; use --force to overwrite it",
            file.display()
        )));
    }
    let built = setup.build().map_err(|e| bad(&text, scenario, e))?;
    if file.exists() {
        std::fs::remove_file(&file)
            .map_err(|e| Failure::Run(format!("{}: cannot remove: {e}", file.display())))?;
    }

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed));
    }
    if !quiet {
        eprintln!(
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
            t0: Instant::now(),
            last: Instant::now(),
        })
    };
    let report = run::execute(&text, &setup, built, progress.as_mut(), &stop)
        .map_err(|e| Failure::Run(format!("output failed: {e}")))?;
    if !quiet {
        println!("{}", report.performance_line());
        println!("{}", report.counters);
        println!("wrote {} frames to {}", report.frames, file.display());
    }
    Ok(match report.outcome {
        Outcome::Completed => ExitCode::SUCCESS,
        Outcome::Unstable(e) => {
            eprintln!(
                "error: {e}; the {} frames written so far are kept in {}",
                report.frames,
                file.display()
            );
            ExitCode::from(1)
        }
        Outcome::Interrupted => {
            eprintln!(
                "mdca: interrupted at step {}; the {} frames written so far are kept in {}",
                report.steps,
                report.frames,
                file.display()
            );
            ExitCode::from(130)
        }
    })
}

fn cmd_check(scenario: &Path, set: &[String]) -> Result<ExitCode, Failure> {
    let (text, setup) = load(scenario, set)?;
    let built = setup.build().map_err(|e| bad(&text, scenario, e))?;
    print!("{}", mdca::report::check_report(&text, &setup, &built));
    println!("ok: the scenario is valid");
    Ok(ExitCode::SUCCESS)
}

fn cmd_bench(quick: bool, threads: &[usize]) -> Result<ExitCode, Failure> {
    let cases: Vec<(Packing, RotationMode, usize, u64)> = if quick {
        vec![
            (Packing::Cubic, RotationMode::Independent, 22, 200),
            (Packing::Fcc, RotationMode::Independent, 22, 100),
        ]
    } else {
        vec![
            (Packing::Cubic, RotationMode::Independent, 22, 400),
            (Packing::Cubic, RotationMode::Independent, 47, 60),
            (Packing::Cubic, RotationMode::Independent, 100, 12),
            (Packing::Cubic, RotationMode::None, 100, 12),
            (Packing::Cubic, RotationMode::Averaged, 100, 12),
            (Packing::Cubic, RotationMode::Cosserat, 100, 12),
            (Packing::Fcc, RotationMode::Independent, 28, 200),
            (Packing::Fcc, RotationMode::Independent, 126, 8),
        ]
    };
    println!("{}", bench::header());
    for (p, m, n, steps) in cases {
        for &t in threads {
            let r = bench::run_one(p, m, n, t, steps);
            println!("{}", bench::row(&r));
            if std::env::var_os("MDCA_BENCH_STAGES").is_some() {
                println!("  ns/automaton-step: {}", bench::stage_line(&r));
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run {
            scenario,
            output,
            threads,
            set,
            force,
            quiet,
        } => cmd_run(&scenario, output, threads, &set, force, quiet),
        Command::Check { scenario, set } => cmd_check(&scenario, &set),
        Command::Bench { quick, threads } => cmd_bench(quick, &threads),
    };
    match result {
        Ok(code) => code,
        Err(Failure::BadInput(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(2)
        }
        Err(Failure::Run(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(1)
        }
    }
}
