//! `[output]`: the frame interval or count, the fields and their precision, and the
//! interval of the loading diagrams.

use super::{OutputSpec, Precision, ScenarioError, extensions, positive};
use crate::output::{Field, OutputSettings};
use crate::rotation::RotationMode;
use std::path::PathBuf;

/// The output settings and the steps between samples of the loading diagrams.
pub(super) fn output(
    o: &OutputSpec,
    mode: RotationMode,
    dt: f64,
    steps: u64,
) -> Result<(OutputSettings, u64), ScenarioError> {
    let every = match (o.interval, o.frames) {
        (Some(_), Some(_)) => {
            return Err(ScenarioError::at(
                "output.frames",
                "give either `interval` or `frames`, not both",
            ));
        }
        (Some(iv), None) => {
            let iv = positive("output.interval", iv.si)?;
            if iv < dt * (1.0 - 1e-9) {
                return Err(ScenarioError::at(
                    "output.interval",
                    format!("{iv:e} s is shorter than the time step {dt:e} s"),
                ));
            }
            // An interval beyond the run gives the frames at t = 0 and at the end.
            ((iv / dt).round() as u64).clamp(1, steps)
        }
        (None, Some(n)) => {
            if n == 0 {
                return Err(ScenarioError::at("output.frames", "must be at least 1"));
            }
            if n > steps {
                return Err(ScenarioError::at(
                    "output.frames",
                    format!(
                        "{n} frames is more than the {steps} steps of the run (at most one frame per step)"
                    ),
                ));
            }
            steps.div_ceil(n).max(1)
        }
        (None, None) => steps.div_ceil(40).max(1),
    };
    let fields: Vec<Field> = match &o.fields {
        Some(list) if list.is_empty() => {
            return Err(ScenarioError::at(
                "output.fields",
                "the list is empty: give at least one field (leave the key out for the default position, velocity and angular velocity)",
            ));
        }
        Some(list) => {
            let mut v = Vec::new();
            for f in list {
                let field = Field::from(*f);
                if matches!(field, Field::AngularVelocity | Field::Rotation)
                    && mode == RotationMode::None
                {
                    return Err(ScenarioError::at(
                        "output.fields",
                        format!(
                            "`{}` is always zero in rotation mode \"none\"; remove it",
                            field.name()
                        ),
                    ));
                }
                if !v.contains(&field) {
                    v.push(field);
                }
            }
            v
        }
        None => {
            let mut v = vec![Field::Position, Field::Velocity];
            if mode != RotationMode::None {
                v.push(Field::AngularVelocity);
            }
            v
        }
    };
    // Precision keys that no written field would use have no effect: refuse them.
    if o.position_precision.is_some() && !fields.contains(&Field::Position) {
        return Err(ScenarioError::at(
            "output.position_precision",
            "has no effect: `output.fields` does not write the position",
        ));
    }
    if o.precision.is_some() && fields.iter().all(|&f| f == Field::Position) {
        return Err(ScenarioError::at(
            "output.precision",
            "has no effect: it sets the precision of the fields other than the position, and `output.fields` writes only the position",
        ));
    }
    if o.file.as_ref().is_some_and(|f| f.trim().is_empty()) {
        return Err(ScenarioError::at("output.file", "is empty"));
    }
    let output = OutputSettings {
        // Empty: not given; `mdca run` then needs -o.
        file: o.file.as_deref().map(PathBuf::from).unwrap_or_default(),
        every,
        fields,
        f64_fields: o.precision == Some(Precision::F64),
        f64_position: o.position_precision != Some(Precision::F32),
        compression: o.compression.unwrap_or(false),
        mdanalysis_compat: o.mdanalysis_compat.unwrap_or(false),
        live: o.live.unwrap_or(false),
    };
    let observables_every = extensions::interval_steps(
        "output.observables_interval",
        o.observables_interval,
        dt,
        every,
    )?;
    Ok((output, observables_every))
}

#[cfg(test)]
mod tests {
    use super::super::tests::{error_with, setup_with};

    #[test]
    fn an_empty_field_list_names_the_key() {
        let e = error_with("quick.toml", &["output.fields=[]"]);
        assert_eq!(e.key.as_deref(), Some("output.fields"), "{e}");
        assert!(e.message.starts_with("the list is empty"), "{e}");
    }

    #[test]
    fn interval_and_frames_together_are_refused() {
        let e = error_with("quick.toml", &["output.frames=4"]);
        assert_eq!(e.key.as_deref(), Some("output.frames"), "{e}");
    }

    #[test]
    fn a_rotation_field_without_rotation_is_refused() {
        let e = error_with(
            "quick.toml",
            &["rotation.mode=\"none\"", "output.fields=[\"rotation\"]"],
        );
        assert_eq!(
            e.to_string(),
            "`output.fields`: `rotation` is always zero in rotation mode \"none\"; remove it"
        );
    }

    #[test]
    fn the_interval_is_in_steps() {
        let s = setup_with("quick.toml", &[]).unwrap();
        assert_eq!(s.output.every, (0.5e-6 / s.dt).round() as u64);
    }
}
