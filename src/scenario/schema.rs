//! The TOML scenario schema (version 1). Every table rejects unknown keys; the tables chosen
//! by a `type` key are read through scenario::tagged.
//! docs/scenario.md is the user reference; keep the two in step.

use super::quantity::{AnyQ, Density, Frequency, Length, Pressure, Q, Time, Velocity};
use super::tagged::{self, FieldError, Tagged, Variant, given, raw_table};
use crate::units::Dim;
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
    /// Checkpoints for resuming the run (`[checkpoint]`, docs/output.md).
    #[serde(default)]
    pub checkpoint: Option<CheckpointSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointSpec {
    /// Checkpoint file (default: `<output name>.checkpoint.h5` next to the output).
    pub file: Option<String>,
    /// Simulated time between checkpoints.
    pub interval: Option<Q<Time>>,
    /// Wall-clock time between checkpoints: "90 s", "30 min", "2 h".
    pub wall: Option<String>,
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
    /// The analogy that sets the default c_t and c_b: "disc" (G, G) or "bar" (a bar of the
    /// contact's square section: E S/(12 r²), 0.1406 G S/r²).
    pub moduli: Option<ModuliName>,
    /// Cosserat couple modulus α_c (`cosserat` only, required there).
    pub alpha_c: Option<Q<Pressure>>,
    /// `averaged`, `cosserat`: forces as the gradient of the shear energy (default true);
    /// false is the paper's law.
    pub conservative: Option<bool>,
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
    /// How the law treats automata with missing neighbours (`crate::surface`).
    pub surface: Option<SurfaceName>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ModuliName {
    Disc,
    Bar,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceName {
    Paper,
    Completed,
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
                tagged::map_via::<A, FaceRaw, FaceTable>(map).map(FaceSpec::Table)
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

/// A face condition written as a table (`{ type = "velocity", ... }`).
#[derive(Debug)]
pub enum FaceTable {
    Free,
    Symmetry,
    Periodic,
    Fixed,
    /// The face layer moves with a prescribed velocity `velocity · f(t − start)`.
    Velocity {
        velocity: [Q<Velocity>; 3],
        function: Option<FunctionSpec>,
        start: Option<Q<Time>>,
        /// The prescribed components, any of "x", "y", "z" (default all): a roller grip.
        components: Option<Vec<String>>,
    },
}

pub const FACE: Tagged = Tagged {
    what: "face condition",
    variants: &[
        Variant {
            name: "free",
            keys: &[],
            required: &[],
        },
        Variant {
            name: "symmetry",
            keys: &[],
            required: &[],
        },
        Variant {
            name: "periodic",
            keys: &[],
            required: &[],
        },
        Variant {
            name: "fixed",
            keys: &[],
            required: &[],
        },
        Variant {
            name: "velocity",
            keys: &["velocity", "function", "start", "components"],
            required: &["velocity"],
        },
    ],
};

raw_table!(FaceRaw {
    velocity: [Q<Velocity>; 3],
    function: FunctionSpec,
    start: Q<Time>,
    components: Vec<String>,
});

impl TryFrom<FaceRaw> for FaceTable {
    type Error = FieldError;
    fn try_from(r: FaceRaw) -> Result<Self, FieldError> {
        Ok(match FACE.variant(&r.kind, &r.present())?.name {
            "free" => FaceTable::Free,
            "symmetry" => FaceTable::Symmetry,
            "periodic" => FaceTable::Periodic,
            "fixed" => FaceTable::Fixed,
            _ => FaceTable::Velocity {
                velocity: given(r.velocity),
                function: r.function,
                start: r.start,
                components: r.components,
            },
        })
    }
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

#[derive(Debug, Clone, Copy)]
pub enum FunctionSpec {
    Constant,
    SineDome { duration: Q<Time> },
    Bell { duration: Q<Time> },
    Ramp { rise: Q<Time> },
    SmoothRamp { rise: Q<Time> },
}

pub const FUNCTION: Tagged = Tagged {
    what: "time function",
    variants: &[
        Variant {
            name: "constant",
            keys: &[],
            required: &[],
        },
        Variant {
            name: "sine_dome",
            keys: &["duration"],
            required: &["duration"],
        },
        Variant {
            name: "bell",
            keys: &["duration"],
            required: &["duration"],
        },
        Variant {
            name: "ramp",
            keys: &["rise"],
            required: &["rise"],
        },
        Variant {
            name: "smooth_ramp",
            keys: &["rise"],
            required: &["rise"],
        },
    ],
};

raw_table!(FunctionRaw {
    duration: Q<Time>,
    rise: Q<Time>,
});

impl TryFrom<FunctionRaw> for FunctionSpec {
    type Error = FieldError;
    fn try_from(r: FunctionRaw) -> Result<Self, FieldError> {
        Ok(match FUNCTION.variant(&r.kind, &r.present())?.name {
            "constant" => FunctionSpec::Constant,
            "sine_dome" => FunctionSpec::SineDome {
                duration: given(r.duration),
            },
            "bell" => FunctionSpec::Bell {
                duration: given(r.duration),
            },
            "ramp" => FunctionSpec::Ramp {
                rise: given(r.rise),
            },
            _ => FunctionSpec::SmoothRamp {
                rise: given(r.rise),
            },
        })
    }
}

impl<'de> Deserialize<'de> for FunctionSpec {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        tagged::deserialize_via::<D, FunctionRaw, FunctionSpec>(de)
    }
}

/// One `[[load]]` table. The three types take the same keys; the unit of `amplitude` differs.
#[derive(Debug)]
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

const LOAD_KEYS: &[&str] = &[
    "at",
    "face",
    "automaton",
    "amplitude",
    "direction",
    "function",
    "start",
];
const LOAD_REQUIRED: &[&str] = &["amplitude", "direction", "function"];

pub const LOAD: Tagged = Tagged {
    what: "load",
    variants: &[
        Variant {
            name: "force",
            keys: LOAD_KEYS,
            required: LOAD_REQUIRED,
        },
        Variant {
            name: "velocity",
            keys: LOAD_KEYS,
            required: LOAD_REQUIRED,
        },
        Variant {
            name: "angular_velocity",
            keys: LOAD_KEYS,
            required: LOAD_REQUIRED,
        },
    ],
};

raw_table!(LoadRaw {
    at: [Q<Length>; 3],
    face: FaceId,
    automaton: u32,
    amplitude: AnyQ,
    direction: [f64; 3],
    function: FunctionSpec,
    start: Q<Time>,
});

impl TryFrom<LoadRaw> for LoadSpec {
    type Error = FieldError;
    fn try_from(r: LoadRaw) -> Result<Self, FieldError> {
        let kind = LOAD.variant(&r.kind, &r.present())?.name;
        let amplitude = given(r.amplitude);
        let (at, face, automaton) = (r.at, r.face, r.automaton);
        let direction = given(r.direction);
        let function = given(r.function);
        let start = r.start;
        // A fixed-dimension amplitude: a string is parsed as a `Q` of that dimension would be.
        let fixed = |dim: Dim| match &amplitude.unit {
            None => Ok(amplitude.si),
            Some((_, text)) => crate::units::parse_quantity(text, dim)
                .map_err(|e| FieldError::at("amplitude", e.to_string())),
        };
        Ok(match kind {
            "force" => LoadSpec::Force {
                at,
                face,
                automaton,
                amplitude,
                direction,
                function,
                start,
            },
            "velocity" => LoadSpec::Velocity {
                at,
                face,
                automaton,
                amplitude: Q::new(fixed(Dim::VELOCITY)?),
                direction,
                function,
                start,
            },
            _ => LoadSpec::AngularVelocity {
                at,
                face,
                automaton,
                amplitude: Q::new(fixed(Dim::FREQUENCY)?),
                direction,
                function,
                start,
            },
        })
    }
}

impl<'de> Deserialize<'de> for LoadSpec {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        tagged::deserialize_via::<D, LoadRaw, LoadSpec>(de)
    }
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
    /// Output file (HDF5, H5MD layout); may be left out when `-o` gives it.
    pub file: Option<String>,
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
    /// SWMR file, readable by h5py while the run writes it (default false).
    pub live: Option<bool>,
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
