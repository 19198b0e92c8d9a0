//! `[time]`: the end of the run and the time step (`dt` or `courant`).

use super::{ScenarioError, TimeSpec, positive};
use crate::material::Material;
use crate::units::num;

/// The validated time stepping.
#[derive(Clone, Copy, Debug)]
pub(super) struct Stepping {
    pub dt: f64,
    /// Which key set the time step ("time.dt" or "time.courant").
    pub dt_key: &'static str,
    pub courant: f64,
    pub steps: u64,
    /// The end of the last step (steps · dt).
    pub run_end: f64,
}

/// `d` is the automaton size: the Courant number is dt · vp / d.
pub(super) fn time(t: &TimeSpec, material: &Material, d: f64) -> Result<Stepping, ScenarioError> {
    let end = positive("time.end", t.end.si)?;
    let (dt, dt_key, courant) = match (t.dt, t.courant) {
        (Some(_), Some(_)) => {
            return Err(ScenarioError::at(
                "time.courant",
                "give either `dt` or `courant`, not both",
            ));
        }
        (Some(dt), None) => {
            let dt = positive("time.dt", dt.si)?;
            (dt, "time.dt", dt * material.vp() / d)
        }
        (None, c) => {
            let c = c.unwrap_or(0.2);
            positive("time.courant", c)?;
            (c * d / material.vp(), "time.courant", c)
        }
    };
    let steps_f = (end / dt - 1e-9).ceil();
    if steps_f > 1e10 {
        return Err(ScenarioError::at(
            dt_key,
            format!(
                "{steps_f:.3e} steps of {} s to reach time.end = {} s (vp = {} m/s, d = {} m); at most 1e10 steps are allowed",
                num(dt),
                num(end),
                num(material.vp()),
                num(d)
            ),
        ));
    }
    let steps = steps_f.max(1.0) as u64;
    let run_end = steps as f64 * dt;
    Ok(Stepping {
        dt,
        dt_key,
        courant,
        steps,
        run_end,
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::{error_with, setup_with};

    #[test]
    fn dt_and_courant_together_are_refused() {
        let e = error_with("quick.toml", &["time.dt=\"1 ns\"", "time.courant=0.1"]);
        assert_eq!(
            e.to_string(),
            "`time.courant`: give either `dt` or `courant`, not both"
        );
    }

    #[test]
    fn a_negative_end_names_the_key() {
        let e = error_with("quick.toml", &["time.end=\"-1 us\""]);
        assert_eq!(e.key.as_deref(), Some("time.end"), "{e}");
    }

    #[test]
    fn the_steps_cover_the_end() {
        let s = setup_with("quick.toml", &["time.dt=\"0.3 us\""]).unwrap();
        // 8 us in steps of 0.3 us: 27 steps, the last ending after 8 us.
        assert_eq!((s.steps, s.dt_key), (27, "time.dt"));
    }
}
