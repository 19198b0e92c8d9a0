//! Always-on per-stage timers and the performance summary (Rapier-style counters).

use std::fmt;
use std::time::{Duration, Instant};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Pass A: volumetric strain and averaged rotation.
    Strain,
    /// Passes B+C fused: bond state update and bond forces.
    Bonds,
    /// Pass C alone: the forces and moments of a state (initial evaluation).
    Forces,
    /// Kicks and drift.
    Integrate,
    /// Constraints, ghosts (halo) and loads.
    Boundary,
    /// Observables and output frames.
    Output,
}

pub const STAGES: [Stage; 6] = [
    Stage::Strain,
    Stage::Bonds,
    Stage::Forces,
    Stage::Integrate,
    Stage::Boundary,
    Stage::Output,
];

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Strain => "strain (pass A)",
            Stage::Bonds => "bonds+forces (B+C)",
            Stage::Forces => "forces (pass C)",
            Stage::Integrate => "integration",
            Stage::Boundary => "boundary/halo",
            Stage::Output => "output",
        }
    }
}

#[derive(Clone, Debug, Default)]
pub struct Counters {
    totals: [Duration; 6],
}

impl Counters {
    pub fn time<R>(&mut self, stage: Stage, f: impl FnOnce() -> R) -> R {
        let t0 = Instant::now();
        let r = f();
        self.totals[stage as usize] += t0.elapsed();
        r
    }
    pub fn add(&mut self, stage: Stage, d: Duration) {
        self.totals[stage as usize] += d;
    }
    pub fn get(&self, stage: Stage) -> Duration {
        self.totals[stage as usize]
    }
    pub fn total(&self) -> Duration {
        self.totals.iter().sum()
    }
}

impl fmt::Display for Counters {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let total = self.total().as_secs_f64().max(1e-12);
        writeln!(f, "{:<18} {:>10} {:>7}", "stage", "time (s)", "share")?;
        for s in STAGES {
            let t = self.get(s).as_secs_f64();
            writeln!(
                f,
                "{:<18} {:>10.3} {:>6.1}%",
                s.name(),
                t,
                100.0 * t / total
            )?;
        }
        write!(f, "{:<18} {:>10.3}", "total", total)
    }
}
