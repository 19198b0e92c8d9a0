//! How an output file was made: the mdca version and git commit of the build, the command
//! line, the host, the dates (UTC), the thread and MPI rank counts, the wall time and the
//! HDF5 library.
//! Written to `/parameters/provenance` (docs/output.md) and to the log.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// MPI ranks of this run (1 for one process); set once by the CLI under mpirun.
static RANKS: AtomicUsize = AtomicUsize::new(1);

pub fn set_ranks(ranks: usize) {
    RANKS.store(ranks.max(1), Ordering::Relaxed);
}

/// The process grid of a decomposed run (ranks along x, y, z); set by the CLI.
static GRID: [AtomicUsize; 3] = [
    AtomicUsize::new(1),
    AtomicUsize::new(1),
    AtomicUsize::new(1),
];

pub fn set_grid(grid: [usize; 3]) {
    for (g, v) in GRID.iter().zip(grid) {
        g.store(v, Ordering::Relaxed);
    }
}

/// Facts fixed when the run starts; the end date and wall time are added when it ends.
#[derive(Clone, Debug)]
pub struct Provenance {
    pub version: String,
    pub commit: String,
    pub command_line: String,
    pub host: String,
    pub start_utc: String,
    /// Threads per rank.
    pub threads: usize,
    /// MPI ranks (1 for one process).
    pub ranks: usize,
    /// Ranks along x, y and z ([1, 1, 1] for one process; [0, 0, 0] for a bisection).
    pub grid: [usize; 3],
    pub hdf5_version: String,
    /// Names this run's output file; a checkpoint carries it so that a resume finds its file.
    pub run_id: String,
    started: Instant,
}

impl Provenance {
    pub fn now(threads: usize) -> Self {
        let (a, b, c) = hdf5::library_version();
        Provenance {
            version: env!("CARGO_PKG_VERSION").to_string(),
            commit: env!("MDCA_GIT_COMMIT").to_string(),
            command_line: command_line(std::env::args()),
            host: host_name(),
            start_utc: utc_now(),
            threads,
            ranks: RANKS.load(Ordering::Relaxed),
            grid: GRID.each_ref().map(|g| g.load(Ordering::Relaxed)),
            hdf5_version: format!("{a}.{b}.{c}"),
            run_id: run_id(),
            started: Instant::now(),
        }
    }

    /// When the run started (the wall time is measured from it).
    pub fn started(&self) -> Instant {
        self.started
    }

    /// One line for the log.
    pub fn line(&self) -> String {
        let workers = if self.ranks > 1 {
            format!(
                "{} MPI ranks ({}) × {} threads",
                self.ranks,
                crate::domain::partition::layout(self.grid),
                self.threads
            )
        } else {
            format!("{} threads", self.threads)
        };
        format!(
            "mdca {} (commit {}), HDF5 {}, host {}, {workers}, started {}",
            self.version, self.commit, self.hdf5_version, self.host, self.start_utc
        )
    }
}

/// The arguments as a shell would need them typed again: each one quoted when it holds
/// anything but safe characters.
pub fn command_line(args: impl IntoIterator<Item = String>) -> String {
    let quote = |a: String| {
        let safe = !a.is_empty()
            && a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c));
        if safe {
            a
        } else {
            format!("'{}'", a.replace('\'', r"'\''"))
        }
    };
    args.into_iter().map(quote).collect::<Vec<_>>().join(" ")
}

/// Host, process id and the time in nanoseconds: unique enough to tell two runs apart.
fn run_id() -> String {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("{}-{}-{nanos:x}", host_name(), std::process::id())
}

pub fn host_name() -> String {
    for path in ["/proc/sys/kernel/hostname", "/etc/hostname"] {
        if let Ok(s) = std::fs::read_to_string(path) {
            let s = s.trim();
            if !s.is_empty() {
                return s.to_string();
            }
        }
    }
    std::env::var("HOSTNAME").unwrap_or_else(|_| "unknown".to_string())
}

/// The current date and time, UTC, ISO 8601 to the second: "2026-12-18T01:51:19Z".
pub fn utc_now() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    utc(secs)
}

/// ISO 8601 UTC of a Unix time (days to a civil date: H. Hinnant's algorithm).
pub fn utc(secs: i64) -> String {
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc(1_798_160_479), "2026-12-25T01:01:19Z");
        assert_eq!(utc(-1), "1969-12-31T23:59:59Z");
    }

    #[test]
    fn command_lines_quote_what_a_shell_would_split() {
        let args = ["mdca", "run", "a b.toml", "--set", "x=\"y\"", "it's"].map(String::from);
        assert_eq!(
            command_line(args),
            r#"mdca run 'a b.toml' --set 'x="y"' 'it'\''s'"#
        );
    }
}
