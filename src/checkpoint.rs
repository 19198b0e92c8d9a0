//! Checkpoints: the whole evolving state of a run in one HDF5 file, written atomically, so
//! that `mdca run --resume` continues the run bit for bit (docs/output.md, "Checkpoints").
//!
//! A checkpoint holds every array that a step reads from the steps before it
//! (`Simulation::state_slots`), the step, the running energy balance, how many frames and
//! samples of each series the output file held when it was taken, the output file's run id,
//! and the fingerprint of the scenario: every key that shapes the results, so that a resume
//! with other physics is refused by name.

use crate::energy::Balance;
use crate::integrator::Simulation;
use crate::output::h5md::{read_text_attr, str_attr as text_attr, vlu};
use crate::scenario::Setup;
use hdf5::types::VarLenUnicode;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Format name and version in the file's attributes (2: the dissipated work per automaton,
/// `state/dissipated`, where version 1 kept one number).
pub const FORMAT: &str = "mdca checkpoint";
pub const FORMAT_VERSION: i64 = 2;

/// When to write checkpoints (`[checkpoint]` and the CLI flags).
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub file: PathBuf,
    /// Steps between checkpoints (`checkpoint.interval`).
    pub every: Option<u64>,
    /// Wall time between checkpoints (`checkpoint.wall`).
    pub wall: Option<Duration>,
}

impl Plan {
    /// The default checkpoint file of an output: `run.h5` → `run.checkpoint.h5`.
    pub fn default_file(output: &Path) -> PathBuf {
        let stem = output
            .file_stem()
            .map_or_else(|| "run".into(), |s| s.to_string_lossy().into_owned());
        output.with_file_name(format!("{stem}.checkpoint.h5"))
    }
}

/// A wall-clock interval: a positive number and `s`, `min` or `h` ("30 min", "2h", "90 s").
pub fn parse_wall(text: &str) -> Result<Duration, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| c.is_ascii_alphabetic())
        .ok_or_else(|| format!("`{t}` has no unit: write e.g. \"30 min\", \"2 h\" or \"90 s\""))?;
    let (number, unit) = t.split_at(split);
    let x: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("`{t}` is not a number followed by s, min or h"))?;
    let scale = match unit.trim() {
        "s" => 1.0,
        "min" => 60.0,
        "h" => 3600.0,
        u => return Err(format!("`{u}` is not a wall-time unit: use s, min or h")),
    };
    let secs = x * scale;
    if !(secs.is_finite() && secs > 0.0) {
        return Err(format!("`{t}` must be positive"));
    }
    if secs > 1e9 {
        return Err(format!("`{t}` is longer than 30 years"));
    }
    Ok(Duration::from_secs_f64(secs))
}

/// The output file's state when a checkpoint was taken.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OutputLengths {
    pub frames: u64,
    /// Samples on disk per probe or diagram series, in the order of the samplers.
    pub samples: Vec<u64>,
}

/// What a checkpoint says besides the arrays.
#[derive(Clone, Debug)]
pub struct Header {
    pub step: u64,
    pub lengths: OutputLengths,
    pub balance: Balance,
    pub fingerprint: Vec<(String, String)>,
    /// The output file the run writes (absolute when it could be made so).
    pub output: PathBuf,
    /// The id in the output file's /parameters/provenance, which a resume checks.
    pub run_id: String,
    /// `layout_hash` of the model: the arrays are in its storage order.
    pub layout: u64,
    pub created_utc: String,
    /// For the checkpoint at the end of a completed run: the lengths and the balance
    /// without the frame and samples that only the last step got (off the grids of
    /// `output.interval` and the sampling intervals). A resume with a later end time starts
    /// from these, so that the extended file equals a run that had the later end.
    pub extend: Option<(OutputLengths, Balance)>,
}

fn i64_attr(loc: &hdf5::Location, name: &str, value: i64) -> hdf5::Result<()> {
    loc.new_attr::<i64>()
        .shape(())
        .create(name)?
        .write_scalar(&value)
}

fn read_text(loc: &hdf5::Location, name: &str) -> hdf5::Result<String> {
    read_text_attr(&loc.attr(name)?)
}

/// The sibling name a checkpoint is written under before the rename.
fn temporary(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "checkpoint".into(), |s| s.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Write the checkpoint of `sim` to `path` atomically: a temporary file in the same folder,
/// fsync, rename over `path`, fsync of the folder. A kill at any moment leaves either the
/// previous checkpoint or the new one.
pub fn write(path: &Path, sim: &mut Simulation, header: &Header) -> Result<(), String> {
    let tmp = temporary(path);
    let result = write_file(&tmp, sim, header)
        .map_err(|e| e.to_string())
        .and_then(|()| {
            let f = std::fs::File::open(&tmp).map_err(|e| e.to_string())?;
            f.sync_all().map_err(|e| e.to_string())?;
            kill_here_for_a_test(header.step);
            std::fs::rename(&tmp, path).map_err(|e| e.to_string())?;
            let folder = match path.parent() {
                Some(p) if !p.as_os_str().is_empty() => p,
                _ => Path::new("."),
            };
            if let Ok(d) = std::fs::File::open(folder) {
                let _ = d.sync_all();
            }
            Ok(())
        });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|e| format!("cannot write the checkpoint {}: {e}", path.display()))
}

/// `MDCA_TEST_KILL_IN_CHECKPOINT=N`: the process kills itself (SIGKILL) in the write of the
/// first checkpoint at step N or later, when the new file is complete under its temporary
/// name and not yet renamed: the worst moment for a kill, which tests/checkpoint.rs needs to
/// hit for sure.
fn kill_here_for_a_test(step: u64) {
    let at = std::env::var("MDCA_TEST_KILL_IN_CHECKPOINT")
        .ok()
        .and_then(|v| v.parse::<u64>().ok());
    if at.is_some_and(|n| step >= n) {
        let _ = std::process::Command::new("kill")
            .args(["-KILL", &std::process::id().to_string()])
            .status();
        std::process::abort();
    }
}

fn write_file(path: &Path, sim: &mut Simulation, h: &Header) -> hdf5::Result<()> {
    let file = hdf5::File::create(path)?;
    text_attr(&file, "format", FORMAT)?;
    i64_attr(&file, "format_version", FORMAT_VERSION)?;
    text_attr(&file, "mdca_version", env!("CARGO_PKG_VERSION"))?;
    text_attr(&file, "git_commit", env!("MDCA_GIT_COMMIT"))?;
    text_attr(&file, "created_utc", &h.created_utc)?;
    text_attr(&file, "output_file", &h.output.to_string_lossy())?;
    text_attr(&file, "run_id", &h.run_id)?;
    text_attr(&file, "layout_hash", &format!("{:016x}", h.layout))?;
    i64_attr(&file, "step", h.step as i64)?;
    i64_attr(&file, "frames", h.lengths.frames as i64)?;
    let samples: Vec<i64> = h.lengths.samples.iter().map(|&s| s as i64).collect();
    file.new_dataset_builder()
        .with_data(samples.as_slice())
        .create("series_samples")?;
    write_balance(&file.create_group("balance")?, &h.balance)?;
    if let Some((lengths, balance)) = &h.extend {
        i64_attr(&file, "extend_frames", lengths.frames as i64)?;
        let samples: Vec<i64> = lengths.samples.iter().map(|&s| s as i64).collect();
        file.new_dataset_builder()
            .with_data(samples.as_slice())
            .create("extend_series_samples")?;
        write_balance(&file.create_group("extend_balance")?, balance)?;
    }
    let lines: Vec<VarLenUnicode> = h
        .fingerprint
        .iter()
        .map(|(k, v)| vlu(&format!("{k} = {v}")))
        .collect();
    file.new_dataset_builder()
        .with_data(lines.as_slice())
        .create("fingerprint")?;
    let state = file.create_group("state")?;
    for (name, slot) in sim.state_slots() {
        let flat = slot.flat();
        state
            .new_dataset_builder()
            .with_data(flat.as_slice())
            .create(name.as_str())?;
    }
    file.flush()?;
    Ok(())
}

fn write_balance(g: &hdf5::Group, b: &Balance) -> hdf5::Result<()> {
    for (name, v) in b.state() {
        g.new_attr::<f64>()
            .shape(())
            .create(name)?
            .write_scalar(&v)?;
    }
    Ok(())
}

fn read_balance(g: &hdf5::Group) -> hdf5::Result<Balance> {
    let mut values = Vec::new();
    for n in g.attr_names()? {
        let v: f64 = g.attr(&n)?.read_scalar()?;
        values.push((n, v));
    }
    Ok(Balance::from_state(&values))
}

fn read_counts(file: &hdf5::File, name: &str) -> hdf5::Result<Vec<u64>> {
    let v: Vec<i64> = file.dataset(name)?.read_raw()?;
    Ok(v.iter().map(|&s| s.max(0) as u64).collect())
}

/// An open checkpoint: its header, and the file from which `restore` reads the arrays.
pub struct Checkpoint {
    pub header: Header,
    pub path: PathBuf,
    file: hdf5::File,
}

impl Checkpoint {
    pub fn open(path: &Path) -> Result<Checkpoint, String> {
        let name = path.display();
        if !path.exists() {
            return Err(format!("{name}: no such checkpoint file"));
        }
        hdf5::silence_errors(true);
        let file = hdf5::File::open(path)
            .map_err(|_| format!("{name}: not an HDF5 file (or a damaged one)"))?;
        let bad = |what: &str| format!("{name}: not an mdca checkpoint ({what})");
        let format = read_text(&file, "format").map_err(|_| bad("no `format` attribute"))?;
        if format != FORMAT {
            return Err(bad(&format!("its format is `{format}`")));
        }
        let version: i64 = file
            .attr("format_version")
            .and_then(|a| a.read_scalar())
            .map_err(|_| bad("no format_version"))?;
        if version != FORMAT_VERSION {
            return Err(format!(
                "{name}: checkpoint format version {version}; this mdca reads version {FORMAT_VERSION}"
            ));
        }
        let read = || -> hdf5::Result<Header> {
            let int = |n: &str| -> hdf5::Result<u64> {
                Ok(file.attr(n)?.read_scalar::<i64>()?.max(0) as u64)
            };
            let extend = if file.attr("extend_frames").is_ok() {
                Some((
                    OutputLengths {
                        frames: int("extend_frames")?,
                        samples: read_counts(&file, "extend_series_samples")?,
                    },
                    read_balance(&file.group("extend_balance")?)?,
                ))
            } else {
                None
            };
            let lines: Vec<VarLenUnicode> = file.dataset("fingerprint")?.read_raw()?;
            let fingerprint = lines
                .iter()
                .map(|l| {
                    let (k, v) = l.as_str().split_once(" = ").unwrap_or((l.as_str(), ""));
                    (k.to_string(), v.to_string())
                })
                .collect();
            Ok(Header {
                step: int("step")?,
                lengths: OutputLengths {
                    frames: int("frames")?,
                    samples: read_counts(&file, "series_samples")?,
                },
                balance: read_balance(&file.group("balance")?)?,
                fingerprint,
                output: PathBuf::from(read_text(&file, "output_file")?),
                run_id: read_text(&file, "run_id")?,
                layout: u64::from_str_radix(&read_text(&file, "layout_hash")?, 16)
                    .map_err(|_| hdf5::Error::from("a layout_hash that is not hex"))?,
                created_utc: read_text(&file, "created_utc")?,
                extend,
            })
        };
        let header = read().map_err(|e| format!("{name}: damaged checkpoint: {e}"))?;
        Ok(Checkpoint {
            header,
            path: path.to_path_buf(),
            file,
        })
    }

    /// The output lengths and the balance to continue from: those without the last step's
    /// off-grid outputs when a finished run is extended to `steps`.
    pub fn continue_from(&self, steps: u64) -> (OutputLengths, Balance) {
        match &self.header.extend {
            Some(e) if steps > self.header.step => e.clone(),
            _ => (self.header.lengths.clone(), self.header.balance.clone()),
        }
    }

    /// Set the state of `sim` (built from the same scenario) to the checkpoint's.
    pub fn restore(&self, sim: &mut Simulation) -> Result<(), String> {
        let name = self.path.display();
        if layout_hash(sim) != self.header.layout {
            return Err(format!(
                "{name} was written by a build of mdca that stores the automata or bonds in another order (mdca {}, commit {}); resume it with that build",
                read_text(&self.file, "mdca_version").unwrap_or_default(),
                read_text(&self.file, "git_commit").unwrap_or_default()
            ));
        }
        let state = self
            .file
            .group("state")
            .map_err(|e| format!("{name}: damaged checkpoint: {e}"))?;
        for (key, mut slot) in sim.state_slots() {
            let values: Vec<f64> = state
                .dataset(&key)
                .and_then(|d| d.read_raw())
                .map_err(|e| format!("{name}: damaged checkpoint: `state/{key}`: {e}"))?;
            slot.set(&values).map_err(|e| {
                format!("{name}: `state/{key}` does not fit the model built from the scenario: {e}")
            })?;
        }
        sim.step = self.header.step;
        Ok(())
    }
}

/// FNV-1a over the storage order of a model: the counts, the ends and periodic images of the
/// bonds, and the sources of the ghosts. The arrays of a checkpoint are in this order.
pub fn layout_hash(sim: &Simulation) -> u64 {
    let s = &sim.sys;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(s.n_real as u64);
    eat(s.pos.x.len() as u64);
    eat(s.ends().len() as u64);
    for (&[i, j], &k) in s.ends().iter().zip(s.image()) {
        eat(u64::from(i) | u64::from(j) << 32);
        eat(u64::from(k));
    }
    for g in &s.ghosts {
        eat(u64::from(g.source));
    }
    h
}

/// The keys of the effective scenario that shape the results, flattened ("material.density"
/// = "7800 kg/m3"), and the derived step counts that fix the file's layout. Left out: the
/// end time (a resume may extend a run), the output file, the title and `[checkpoint]`.
pub fn fingerprint(effective: &str, setup: &Setup) -> Vec<(String, String)> {
    let mut out = Vec::new();
    if let Ok(table) = effective.parse::<toml::Table>() {
        flatten("", &toml::Value::Table(table), &mut out);
    }
    out.retain(|(k, _)| {
        !(k == "time.end"
            || k == "output.file"
            || k == "output.live"
            || k == "title"
            || k.starts_with("checkpoint."))
    });
    out.push(("(derived) time step".into(), format!("{:e} s", setup.dt)));
    out.push((
        "(derived) steps between frames".into(),
        setup.output.every.to_string(),
    ));
    out.push((
        "(derived) steps between diagram samples".into(),
        setup.observables_every.to_string(),
    ));
    out.sort();
    out
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
    let key = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        toml::Value::Table(t) => t.iter().for_each(|(k, v)| flatten(&key(k), v, out)),
        toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), x, out);
            }
            out.push((format!("{prefix} (count)"), a.len().to_string()));
        }
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

/// One line per key whose value differs between the checkpoint and the scenario.
pub fn differences(saved: &[(String, String)], now: &[(String, String)]) -> Vec<String> {
    use std::collections::BTreeMap;
    let a: BTreeMap<_, _> = saved.iter().cloned().collect();
    let b: BTreeMap<_, _> = now.iter().cloned().collect();
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| {
            let show =
                |v: Option<&String>| v.map_or_else(|| "(not set)".to_string(), String::clone);
            format!(
                "`{k}`: {} in the checkpoint, {} in the scenario",
                show(a.get(k)),
                show(b.get(k))
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_times_take_s_min_and_h() {
        assert_eq!(parse_wall("30 min"), Ok(Duration::from_secs(1800)));
        assert_eq!(parse_wall("2h"), Ok(Duration::from_secs(7200)));
        assert_eq!(parse_wall(" 1.5 s "), Ok(Duration::from_millis(1500)));
        for bad in ["30", "min", "-1 min", "0 s", "3 days", "nan s", "1e30 h"] {
            assert!(parse_wall(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn default_file_sits_next_to_the_output() {
        assert_eq!(
            Plan::default_file(Path::new("runs/lamb.h5")),
            PathBuf::from("runs/lamb.checkpoint.h5")
        );
    }

    #[test]
    fn differences_name_changed_added_and_removed_keys() {
        let a = vec![
            ("material.density".to_string(), "\"7800 kg/m3\"".to_string()),
            ("rotation.mode".to_string(), "\"independent\"".to_string()),
        ];
        let b = vec![
            ("material.density".to_string(), "\"7900 kg/m3\"".to_string()),
            ("damping.type".to_string(), "\"local\"".to_string()),
        ];
        let d = differences(&a, &b);
        assert_eq!(d.len(), 3, "{d:?}");
        assert!(
            d.iter()
                .any(|l| l.contains("`material.density`") && l.contains("7900"))
        );
        assert!(
            d.iter()
                .any(|l| l.contains("`rotation.mode`") && l.contains("(not set)"))
        );
        assert!(d.iter().any(|l| l.contains("`damping.type`")));
        assert!(differences(&a, &a).is_empty());
    }

    #[test]
    fn flatten_numbers_tables_of_arrays() {
        let t: toml::Table = "[[load]]\nkind = \"a\"\n[[load]]\nkind = \"b\"\n[x]\ny = 1"
            .parse()
            .unwrap();
        let mut out = Vec::new();
        flatten("", &toml::Value::Table(t), &mut out);
        assert!(out.contains(&("load[1].kind".to_string(), "\"b\"".to_string())));
        assert!(out.contains(&("load (count)".to_string(), "2".to_string())));
        assert!(out.contains(&("x.y".to_string(), "1".to_string())));
    }
}
