//! The TOML scenario schema (version 1). Every table rejects unknown keys.
//! docs/scenario.md is the user reference; keep the two in step.

use super::quantity::{AnyQ, Density, Frequency, Length, Pressure, Q, Time, Velocity};
use serde::Deserialize;

pub const SCENARIO_VERSION: u32 = 1;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Format version; must be 1.
    pub version: u32,
    #[serde(default)]
    pub title: Option<String>,
    pub specimen: Specimen,
    pub material: MaterialSpec,
    pub rotation: RotationSpec,
    #[serde(default)]
    pub boundary: BoundarySpec,
    #[serde(default, rename = "load")]
    pub loads: Vec<LoadSpec>,
    pub time: TimeSpec,
    pub output: OutputSpec,
    /// Time series at chosen places (`[[probe]]`, scenario::extensions).
    #[serde(default, rename = "probe")]
    pub probes: Vec<super::extensions::ProbeSpec>,
    /// Damping for quasi-static tests (`[damping]`, scenario::extensions).
    #[serde(default)]
    pub damping: Option<super::extensions::DampingSpec>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PackingName {
    Cubic,
    Fcc,
    Square,
    Hexagonal,
}

/// Out-of-plane model of the 2D packings.
#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PlaneName {
    Strain,
    Stress,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Specimen {
    pub packing: PackingName,
    /// Automaton size d (nearest-neighbour distance).
    pub size: Q<Length>,
    /// Minimum corner of the specimen box (default: the origin). 3 values, or [x, y] in 2D.
    #[serde(default)]
    pub origin: Option<Vec<Q<Length>>>,
    /// Box lengths; the layer counts are rounded from extent / layer spacing. 3 values, or
    /// [x, y] in 2D.
    #[serde(default)]
    pub extent: Option<Vec<Q<Length>>>,
    /// Layer counts along x, y, z (instead of `extent`); [x, y] in 2D.
    #[serde(default)]
    pub layers: Option<Vec<usize>>,
    /// 2D packings: "strain" (plane strain, default) or "stress" (plane stress).
    #[serde(default)]
    pub plane: Option<PlaneName>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    pub preset: Option<String>,
    pub density: Option<Q<Density>>,
    #[serde(rename = "E")]
    pub young: Option<Q<Pressure>>,
    pub nu: Option<f64>,
    #[serde(rename = "K")]
    pub bulk: Option<Q<Pressure>>,
    #[serde(rename = "G")]
    pub shear: Option<Q<Pressure>>,
    pub vp: Option<Q<Velocity>>,
    pub vs: Option<Q<Velocity>>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RotationModeName {
    None,
    Independent,
    Averaged,
    Cosserat,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotationSpec {
    pub mode: RotationModeName,
    /// Torsion modulus of the relative-rotation moment (default G).
    pub c_t: Option<Q<Pressure>>,
    /// Bending modulus of the relative-rotation moment (default G).
    pub c_b: Option<Q<Pressure>>,
    /// Cosserat couple modulus α_c (`cosserat` only, required there).
    pub alpha_c: Option<Q<Pressure>>,
    /// "cube", "sphere", "disc" (default: cube for cubic, sphere for FCC, disc in 2D).
    pub inertia: Option<InertiaName>,
    /// An explicit moment of inertia per automaton (instead of `inertia`): kg m², or
    /// kg m per unit thickness in 2D.
    pub inertia_value: Option<AnyQ>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum InertiaName {
    Cube,
    Sphere,
    Disc,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    pub x_min: Option<FaceSpec>,
    pub x_max: Option<FaceSpec>,
    pub y_min: Option<FaceSpec>,
    pub y_max: Option<FaceSpec>,
    pub z_min: Option<FaceSpec>,
    pub z_max: Option<FaceSpec>,
}

/// A face condition: a name, or a table for a prescribed velocity.
#[derive(Debug)]
pub enum FaceSpec {
    Named(FaceName),
    Table(FaceTable),
}

impl<'de> Deserialize<'de> for FaceSpec {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = FaceSpec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "\"free\", \"symmetry\", \"periodic\", \"fixed\" or a table such as { type = \"velocity\", velocity = [...] }",
                )
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<FaceSpec, E> {
                FaceName::deserialize(serde::de::value::StrDeserializer::<E>::new(v))
                    .map(FaceSpec::Named)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<FaceSpec, A::Error> {
                FaceTable::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(FaceSpec::Table)
            }
        }
        de.deserialize_any(V)
    }
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FaceName {
    Free,
    Symmetry,
    Periodic,
    Fixed,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, tag = "type", rename_all = "snake_case")]
pub enum FaceTable {
    Free,
    Symmetry,
    Periodic,
    Fixed,
    /// The face layer moves with a prescribed velocity `velocity · f(t − start)`.
    Velocity {
        velocity: [Q<Velocity>; 3],
        #[serde(default)]
        function: Option<FunctionSpec>,
        #[serde(default)]
        start: Option<Q<Time>>,
        /// The prescribed components, any of "x", "y", "z" (default all): a roller grip.
        #[serde(default)]
        components: Option<Vec<String>>,
    },
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FaceId {
    XMin,
    XMax,
    YMin,
    YMax,
    ZMin,
    ZMax,
}

impl FaceId {
    pub fn axis_side(self) -> (usize, usize) {
        match self {
            FaceId::XMin => (0, 0),
            FaceId::XMax => (0, 1),
            FaceId::YMin => (1, 0),
            FaceId::YMax => (1, 1),
            FaceId::ZMin => (2, 0),
            FaceId::ZMax => (2, 1),
        }
    }
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields, tag = "type", rename_all = "snake_case")]
pub enum FunctionSpec {
    Constant,
    SineDome { duration: Q<Time> },
    Bell { duration: Q<Time> },
    Ramp { rise: Q<Time> },
    SmoothRamp { rise: Q<Time> },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, tag = "type", rename_all = "snake_case")]
pub enum LoadSpec {
    /// A force: at a point it is the full-space load (shared by symmetry); on a face it is
    /// the total force on the face layer.
    Force {
        at: Option<[Q<Length>; 3]>,
        face: Option<FaceId>,
        automaton: Option<u32>,
        /// N, or N/m (per unit thickness) in 2D.
        amplitude: AnyQ,
        direction: [f64; 3],
        function: FunctionSpec,
        start: Option<Q<Time>>,
    },
    /// A prescribed velocity of the target automata.
    Velocity {
        at: Option<[Q<Length>; 3]>,
        face: Option<FaceId>,
        automaton: Option<u32>,
        amplitude: Q<Velocity>,
        direction: [f64; 3],
        function: FunctionSpec,
        start: Option<Q<Time>>,
    },
    /// A prescribed angular velocity of the target automata (independent mode).
    AngularVelocity {
        at: Option<[Q<Length>; 3]>,
        face: Option<FaceId>,
        automaton: Option<u32>,
        amplitude: Q<Frequency>,
        direction: [f64; 3],
        function: FunctionSpec,
        start: Option<Q<Time>>,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    pub end: Q<Time>,
    /// Explicit time step (instead of `courant`).
    pub dt: Option<Q<Time>>,
    /// Δt = courant · d / vp (default 0.2).
    pub courant: Option<f64>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FieldName {
    Position,
    Velocity,
    AngularVelocity,
    Rotation,
    Displacement,
    Stress,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    F32,
    F64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Output file (HDF5, H5MD layout).
    pub file: String,
    /// Time between frames (instead of `frames`).
    pub interval: Option<Q<Time>>,
    /// Number of frames after the initial one (instead of `interval`).
    pub frames: Option<u64>,
    /// Time-series fields per automaton (default position, velocity, angular_velocity).
    pub fields: Option<Vec<FieldName>>,
    /// Precision of every field but the position (default f32).
    pub precision: Option<Precision>,
    /// Precision of the position (default f64: wave displacements are nanometres).
    pub position_precision: Option<Precision>,
    /// Deflate level 1 with shuffle (default false: uncompressed is ~20× faster).
    pub compression: Option<bool>,
    /// Leave out the length unit attribute, which MDAnalysis cannot parse.
    pub mdanalysis_compat: Option<bool>,
    /// Time between samples of the loading diagrams (default: with the frames).
    pub observables_interval: Option<Q<Time>>,
}

impl From<FieldName> for crate::output::Field {
    fn from(f: FieldName) -> Self {
        match f {
            FieldName::Position => crate::output::Field::Position,
            FieldName::Velocity => crate::output::Field::Velocity,
            FieldName::AngularVelocity => crate::output::Field::AngularVelocity,
            FieldName::Rotation => crate::output::Field::Rotation,
            FieldName::Displacement => crate::output::Field::Displacement,
            FieldName::Stress => crate::output::Field::Stress,
        }
    }
}
