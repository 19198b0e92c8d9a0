//! `[checkpoint]`: the checkpoint file and when to write it.

use super::{CheckpointRequest, CheckpointSpec, ScenarioError, extensions};
use std::path::PathBuf;

pub(super) fn checkpoint(
    c: &Option<CheckpointSpec>,
    dt: f64,
) -> Result<Option<CheckpointRequest>, ScenarioError> {
    Ok(match c {
        None => None,
        Some(c) => {
            let file = match &c.file {
                Some(name) if name.trim().is_empty() => {
                    return Err(ScenarioError::at("checkpoint.file", "is empty"));
                }
                Some(name) => Some(PathBuf::from(name)),
                None => None,
            };
            let every = match c.interval {
                Some(q) => Some(extensions::interval_steps(
                    "checkpoint.interval",
                    Some(q),
                    dt,
                    1,
                )?),
                None => None,
            };
            let wall = match &c.wall {
                Some(w) => Some(
                    crate::checkpoint::parse_wall(w)
                        .map_err(|m| ScenarioError::at("checkpoint.wall", m))?,
                ),
                None => None,
            };
            if every.is_none() && wall.is_none() && file.is_none() {
                return Err(ScenarioError::at(
                    "checkpoint",
                    "is empty: give `interval` (simulated time) and/or `wall` (wall-clock time)",
                ));
            }
            Some(CheckpointRequest { file, every, wall })
        }
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::{error_with, setup_with};

    #[test]
    fn an_empty_file_name_is_refused() {
        let e = error_with("quick.toml", &["checkpoint.file=\"  \""]);
        assert_eq!(e.to_string(), "`checkpoint.file`: is empty");
    }

    #[test]
    fn the_interval_is_in_steps() {
        let s = setup_with("quick.toml", &["checkpoint.interval=\"1 us\""]).unwrap();
        let c = s.checkpoint.unwrap();
        assert_eq!(c.every, Some((1e-6 / s.dt).round() as u64));
    }
}
