//! Schema and validation of the optional `[[probe]]` tables and the `[damping]` table
//! (docs/scenario.md). Kept apart from `schema` and `build` so that they stay small.

use super::error::ScenarioError;
use super::quantity::{Frequency, Length, Q, Time};
use super::schema::Precision;
use super::tagged::{self, FieldError, Tagged, Variant, given, raw_table};
use crate::damping::{Damping, PairViscosity};
use crate::output::{Field, OBSERVABLES};
use crate::probes::{ProbeRequest, ProbeShape};
use crate::rotation::RotationMode;
use crate::system::System;
use crate::units::num;
use glam::DVec3;
use serde::Deserialize;

/// Fields a probe can record.
#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ProbeField {
    Displacement,
    Velocity,
    AngularVelocity,
    Stress,
    Rotation,
}

impl From<ProbeField> for Field {
    fn from(f: ProbeField) -> Field {
        match f {
            ProbeField::Displacement => Field::Displacement,
            ProbeField::Velocity => Field::Velocity,
            ProbeField::AngularVelocity => Field::AngularVelocity,
            ProbeField::Stress => Field::Stress,
            ProbeField::Rotation => Field::Rotation,
        }
    }
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AxisName {
    X,
    Y,
    Z,
}

/// One `[[probe]]` table.
#[derive(Debug)]
pub enum ProbeSpec {
    /// Receivers at points: the nearest automaton of each.
    Points {
        name: String,
        points: Vec<[Q<Length>; 3]>,
        fields: Vec<ProbeField>,
        /// Default: every step.
        interval: Option<Q<Time>>,
        precision: Option<Precision>,
    },
    /// A segment: `n` evenly spaced receivers, or every automaton within half a layer.
    Line {
        name: String,
        from: [Q<Length>; 3],
        to: [Q<Length>; 3],
        n: Option<usize>,
        fields: Vec<ProbeField>,
        interval: Option<Q<Time>>,
        precision: Option<Precision>,
    },
    /// The layer of automata nearest to the plane `axis = at`.
    Plane {
        name: String,
        axis: AxisName,
        at: Q<Length>,
        fields: Vec<ProbeField>,
        interval: Option<Q<Time>>,
        precision: Option<Precision>,
    },
}

pub const PROBE: Tagged = Tagged {
    what: "probe",
    variants: &[
        Variant {
            name: "points",
            keys: &["name", "points", "fields", "interval", "precision"],
            required: &["name", "points", "fields"],
        },
        Variant {
            name: "line",
            keys: &["name", "from", "to", "n", "fields", "interval", "precision"],
            required: &["name", "from", "to", "fields"],
        },
        Variant {
            name: "plane",
            keys: &["name", "axis", "at", "fields", "interval", "precision"],
            required: &["name", "axis", "at", "fields"],
        },
    ],
};

raw_table!(ProbeRaw {
    name: String,
    points: Vec<[Q<Length>; 3]>,
    from: [Q<Length>; 3],
    to: [Q<Length>; 3],
    n: usize,
    axis: AxisName,
    at: Q<Length>,
    fields: Vec<ProbeField>,
    interval: Q<Time>,
    precision: Precision,
});

impl TryFrom<ProbeRaw> for ProbeSpec {
    type Error = FieldError;
    fn try_from(r: ProbeRaw) -> Result<Self, FieldError> {
        let kind = PROBE.variant(&r.kind, &r.present())?.name;
        let (name, fields) = (given(r.name), given(r.fields));
        let (interval, precision) = (r.interval, r.precision);
        Ok(match kind {
            "points" => ProbeSpec::Points {
                name,
                points: given(r.points),
                fields,
                interval,
                precision,
            },
            "line" => ProbeSpec::Line {
                name,
                from: given(r.from),
                to: given(r.to),
                n: r.n,
                fields,
                interval,
                precision,
            },
            _ => ProbeSpec::Plane {
                name,
                axis: given(r.axis),
                at: given(r.at),
                fields,
                interval,
                precision,
            },
        })
    }
}

impl<'de> Deserialize<'de> for ProbeSpec {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        tagged::deserialize_via::<D, ProbeRaw, ProbeSpec>(de)
    }
}

/// The `[damping]` table.
#[derive(Debug)]
pub enum DampingSpec {
    None,
    /// Pair viscosity with damping ratios ξ (docs/theory.md §7.3).
    Pair {
        /// ξ for every part not given separately.
        ratio: Option<f64>,
        normal: Option<f64>,
        tangential: Option<f64>,
        /// Relative rotation (rotation mode "independent" only).
        rotational: Option<f64>,
    },
    /// Cundall local non-viscous damping.
    Local {
        alpha: f64,
    },
    /// Global mass-proportional damping −c m v.
    Global {
        c: Q<Frequency>,
    },
}

pub const DAMPING: Tagged = Tagged {
    what: "damping",
    variants: &[
        Variant {
            name: "none",
            keys: &[],
            required: &[],
        },
        Variant {
            name: "pair",
            keys: &["ratio", "normal", "tangential", "rotational"],
            required: &[],
        },
        Variant {
            name: "local",
            keys: &["alpha"],
            required: &["alpha"],
        },
        Variant {
            name: "global",
            keys: &["c"],
            required: &["c"],
        },
    ],
};

raw_table!(DampingRaw {
    ratio: f64,
    normal: f64,
    tangential: f64,
    rotational: f64,
    alpha: f64,
    c: Q<Frequency>,
});

impl TryFrom<DampingRaw> for DampingSpec {
    type Error = FieldError;
    fn try_from(r: DampingRaw) -> Result<Self, FieldError> {
        Ok(match DAMPING.variant(&r.kind, &r.present())?.name {
            "none" => DampingSpec::None,
            "pair" => DampingSpec::Pair {
                ratio: r.ratio,
                normal: r.normal,
                tangential: r.tangential,
                rotational: r.rotational,
            },
            "local" => DampingSpec::Local {
                alpha: given(r.alpha),
            },
            _ => DampingSpec::Global { c: given(r.c) },
        })
    }
}

impl<'de> Deserialize<'de> for DampingSpec {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        tagged::deserialize_via::<D, DampingRaw, DampingSpec>(de)
    }
}

/// Damping after validation; the per-bond coefficients are computed in `Setup::build`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum DampingRequest {
    #[default]
    None,
    Pair {
        normal: f64,
        tangential: f64,
        rotational: f64,
    },
    Local {
        alpha: f64,
    },
    Global {
        c: f64,
    },
}

impl DampingRequest {
    /// Give the system its damping (the pair coefficients need its bonds and masses).
    pub fn apply(&self, mut sys: System) -> System {
        sys.damping = match *self {
            DampingRequest::None => Damping::None,
            DampingRequest::Pair {
                normal,
                tangential,
                rotational,
            } => Damping::Pair(PairViscosity::new(&sys, normal, tangential, rotational)),
            DampingRequest::Local { alpha } => Damping::Local { alpha },
            DampingRequest::Global { c } => Damping::Global { c },
        };
        sys
    }
}

fn vec3(q: &[Q<Length>; 3]) -> DVec3 {
    DVec3::new(q[0].si, q[1].si, q[2].si)
}

fn every_of(key: &str, interval: f64, dt: f64) -> Result<u64, ScenarioError> {
    if !(interval.is_finite() && interval > 0.0) {
        return Err(ScenarioError::at(
            key,
            format!("must be positive, got {}", num(interval)),
        ));
    }
    if interval < dt * (1.0 - 1e-9) {
        return Err(ScenarioError::at(
            key,
            format!("{interval:e} s is shorter than the time step {dt:e} s"),
        ));
    }
    Ok(((interval / dt).round() as u64).max(1))
}

/// Steps between samples of an optional interval (`None` → `default`).
pub fn interval_steps(
    key: &str,
    interval: Option<Q<Time>>,
    dt: f64,
    default: u64,
) -> Result<u64, ScenarioError> {
    match interval {
        Some(q) => every_of(key, q.si, dt),
        None => Ok(default),
    }
}

/// Validate the `[[probe]]` tables.
pub fn probes(
    specs: &[ProbeSpec],
    dt: f64,
    mode: RotationMode,
    mdanalysis_compat: bool,
) -> Result<Vec<ProbeRequest>, ScenarioError> {
    let mut out: Vec<ProbeRequest> = Vec::new();
    for (k, spec) in specs.iter().enumerate() {
        let key = format!("probe[{k}]");
        if mdanalysis_compat {
            return Err(ScenarioError::at(
                format!("{key}.name"),
                "probes are written as /observables/<name>/<field>, which MDAnalysis cannot read \
                 (it expects /observables/<name>/value at every frame); remove \
                 output.mdanalysis_compat or the [[probe]] tables",
            ));
        }
        let (name, fields, interval, precision) = match spec {
            ProbeSpec::Points {
                name,
                fields,
                interval,
                precision,
                ..
            }
            | ProbeSpec::Line {
                name,
                fields,
                interval,
                precision,
                ..
            }
            | ProbeSpec::Plane {
                name,
                fields,
                interval,
                precision,
                ..
            } => (name, fields, interval, precision),
        };
        check_name(&format!("{key}.name"), name)?;
        if out.iter().any(|p| &p.name == name) {
            return Err(ScenarioError::at(
                format!("{key}.name"),
                format!("a probe named `{name}` is already defined"),
            ));
        }
        if fields.is_empty() {
            return Err(ScenarioError::at(
                format!("{key}.fields"),
                "give at least one field: displacement, velocity, angular_velocity, stress or rotation",
            ));
        }
        let mut list: Vec<Field> = Vec::new();
        for &f in fields {
            let f = Field::from(f);
            if matches!(f, Field::AngularVelocity | Field::Rotation) && mode == RotationMode::None {
                return Err(ScenarioError::at(
                    format!("{key}.fields"),
                    format!(
                        "`{}` is always zero in rotation mode \"none\"; remove it",
                        f.name()
                    ),
                ));
            }
            if !list.contains(&f) {
                list.push(f);
            }
        }
        let shape = match spec {
            ProbeSpec::Points { points, .. } => {
                if points.is_empty() {
                    return Err(ScenarioError::at(
                        format!("{key}.points"),
                        "give at least one point",
                    ));
                }
                ProbeShape::Points(points.iter().map(vec3).collect())
            }
            ProbeSpec::Line { from, to, n, .. } => {
                let (a, b) = (vec3(from), vec3(to));
                if (b - a).length() == 0.0 {
                    return Err(ScenarioError::at(
                        format!("{key}.to"),
                        "the line has zero length (`from` = `to`)",
                    ));
                }
                if let Some(n) = n
                    && *n < 2
                {
                    return Err(ScenarioError::at(
                        format!("{key}.n"),
                        format!("a line needs at least 2 points, got {n}"),
                    ));
                }
                ProbeShape::Line {
                    from: a,
                    to: b,
                    n: *n,
                }
            }
            ProbeSpec::Plane { axis, at, .. } => ProbeShape::Plane {
                axis: match axis {
                    AxisName::X => 0,
                    AxisName::Y => 1,
                    AxisName::Z => 2,
                },
                at: at.si,
            },
        };
        let every = match (interval, &shape) {
            (Some(q), _) => every_of(&format!("{key}.interval"), q.si, dt)?,
            (None, ProbeShape::Points(_)) => 1,
            (None, _) => {
                return Err(ScenarioError::at(
                    key.clone(),
                    format!(
                        "a {} probe needs an `interval` (only point receivers default to every step)",
                        if matches!(shape, ProbeShape::Line { .. }) {
                            "line"
                        } else {
                            "plane"
                        }
                    ),
                ));
            }
        };
        out.push(ProbeRequest {
            key,
            name: name.clone(),
            shape,
            fields: list,
            every,
            f32: *precision == Some(Precision::F32),
        });
    }
    Ok(out)
}

fn check_name(key: &str, name: &str) -> Result<(), ScenarioError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if !ok {
        return Err(ScenarioError::at(
            key,
            format!(
                "`{name}` is not a valid probe name: use 1 to 64 letters, digits, `_` or `-` (it becomes /observables/<name>)"
            ),
        ));
    }
    let reserved = OBSERVABLES.iter().any(|(o, _)| *o == name)
        || name.starts_with("boundary_")
        || name.starts_with("load_");
    if reserved {
        return Err(ScenarioError::at(
            key,
            format!(
                "`{name}` is reserved: the energies and the `boundary_*` and `load_*` loading diagrams use these names in /observables"
            ),
        ));
    }
    Ok(())
}

fn ratio(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(ScenarioError::at(
            key,
            format!(
                "a damping ratio must lie in [0, 1] (0.05–0.3 is typical for quasi-static tests), got {}",
                num(v)
            ),
        ))
    }
}

/// Damping that would do nothing is refused like any key without effect.
fn no_damping(key: &str) -> ScenarioError {
    ScenarioError::at(
        key,
        "is zero, so the damping has no effect; remove [damping] or give `type = \"none\"`",
    )
}

/// Validate the `[damping]` table.
pub fn damping(
    spec: &Option<DampingSpec>,
    mode: RotationMode,
    dt: f64,
) -> Result<DampingRequest, ScenarioError> {
    Ok(match spec {
        None | Some(DampingSpec::None) => DampingRequest::None,
        Some(DampingSpec::Pair {
            ratio: r,
            normal,
            tangential,
            rotational,
        }) => {
            if r.is_none() && normal.is_none() && tangential.is_none() {
                return Err(ScenarioError::at(
                    "damping",
                    "pair viscosity needs `ratio` (ξ for all parts) or `normal` and `tangential`",
                ));
            }
            if rotational.is_some() && !mode.has_own_dof() {
                return Err(ScenarioError::at(
                    "damping.rotational",
                    format!(
                        "the rotational viscosity acts on relative own rotations (mode \"independent\"), not \"{}\"",
                        mode.name()
                    ),
                ));
            }
            let base = match r {
                Some(v) => ratio("damping.ratio", *v)?,
                None => 0.0,
            };
            let pick = |key: &str, v: &Option<f64>| match v {
                Some(v) => ratio(key, *v),
                None => Ok(base),
            };
            let (normal, tangential) = (
                pick("damping.normal", normal)?,
                pick("damping.tangential", tangential)?,
            );
            let rotational = if mode.has_own_dof() {
                pick("damping.rotational", rotational)?
            } else {
                0.0
            };
            if normal == 0.0 && tangential == 0.0 && rotational == 0.0 {
                return Err(no_damping(if r.is_some() {
                    "damping.ratio"
                } else {
                    "damping.normal"
                }));
            }
            DampingRequest::Pair {
                normal,
                tangential,
                rotational,
            }
        }
        Some(DampingSpec::Local { alpha }) => {
            if !(alpha.is_finite() && (0.0..1.0).contains(alpha)) {
                return Err(ScenarioError::at(
                    "damping.alpha",
                    format!(
                        "must satisfy 0 <= alpha < 1 (0.7 is usual), got {}",
                        num(*alpha)
                    ),
                ));
            }
            if *alpha == 0.0 {
                return Err(no_damping("damping.alpha"));
            }
            DampingRequest::Local { alpha: *alpha }
        }
        Some(DampingSpec::Global { c }) => {
            let c = c.si;
            if !(c.is_finite() && c >= 0.0) {
                return Err(ScenarioError::at(
                    "damping.c",
                    format!("must be non-negative, got {} 1/s", num(c)),
                ));
            }
            if c * dt >= 1.0 {
                return Err(ScenarioError::at(
                    "damping.c",
                    format!(
                        "c dt = {:.3} ≥ 1 over-damps the explicit update; use c ≈ 2ξω₁ (ξ ≈ 0.1–1, ω₁ the fundamental angular frequency)",
                        c * dt
                    ),
                ));
            }
            if c == 0.0 {
                return Err(no_damping("damping.c"));
            }
            if c == 0.0 {
                return Err(no_damping("damping.c"));
            }
            DampingRequest::Global { c }
        }
    })
}
