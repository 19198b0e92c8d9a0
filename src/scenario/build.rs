//! From a parsed scenario to a validated `Setup`, and from a `Setup` to a ready `Simulation`.
//! Every check names the key it is about.

use super::error::ScenarioError;
use super::extensions::{self, DampingRequest};
use super::quantity::Q;
use super::schema::*;
use crate::boundary::{Constraints, PrescribedMotion};
use crate::integrator::{Simulation, StabilityEstimate, stability_estimate};
use crate::lattice::{FaceTopology, Lattice, LatticeSpec, MAX_NODES, Packing};
use crate::loading::{ForceLoad, TimeFunction};
use crate::material::{self, Material, Plane};
use crate::output::{Field, OutputSettings};
use crate::probes::{self, LayerRequest, ProbeRequest, Reaction, Sampler};
use crate::rotation::{Inertia, Rotation, RotationMode};
use crate::surface::SurfaceTreatment;
use crate::system::{MemoryLimit, System};
use crate::units::{Dim, num};
use glam::DVec3;
use std::path::PathBuf;

/// A face condition after validation.
#[derive(Clone, Debug, PartialEq, Default)]
pub enum FaceCondition {
    #[default]
    Free,
    Symmetry,
    Periodic,
    Fixed,
    Velocity {
        velocity: DVec3,
        function: TimeFunction,
        start: f64,
        /// The prescribed components (x, y, z); the others are free.
        components: [bool; 3],
    },
}

impl FaceCondition {
    fn topology(&self) -> FaceTopology {
        match self {
            FaceCondition::Symmetry => FaceTopology::Symmetry,
            FaceCondition::Periodic => FaceTopology::Periodic,
            _ => FaceTopology::Open,
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            FaceCondition::Free => "free",
            FaceCondition::Symmetry => "symmetry",
            FaceCondition::Periodic => "periodic",
            FaceCondition::Fixed => "fixed",
            FaceCondition::Velocity { .. } => "velocity",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LoadKind {
    Force,
    Velocity,
    AngularVelocity,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    Point(DVec3),
    Face(usize, usize),
    Automaton(u32),
}

#[derive(Clone, Debug)]
pub struct LoadRequest {
    pub key: String,
    pub kind: LoadKind,
    pub target: Target,
    pub amplitude: f64,
    pub direction: DVec3,
    pub function: TimeFunction,
    pub start: f64,
}

/// Everything a run needs, validated.
#[derive(Clone, Debug)]
pub struct Setup {
    pub title: String,
    pub lattice: LatticeSpec,
    /// 2D packings: plane strain or plane stress; `None` in 3D.
    pub plane: Option<Plane>,
    pub material: Material,
    pub rotation: Rotation,
    pub faces: [[FaceCondition; 2]; 3],
    /// `boundary.surface`: the treatment of automata with missing neighbours.
    pub surface: SurfaceTreatment,
    pub loads: Vec<LoadRequest>,
    pub dt: f64,
    /// Which key set the time step ("time.dt" or "time.courant").
    pub dt_key: &'static str,
    pub courant: f64,
    pub steps: u64,
    pub output: OutputSettings,
    /// `[[probe]]` tables, resolved on the lattice in `build`.
    pub probes: Vec<ProbeRequest>,
    /// Steps between samples of the loading diagrams (`output.observables_interval`).
    pub observables_every: u64,
    pub damping: DampingRequest,
    /// `[checkpoint]`, if given.
    pub checkpoint: Option<CheckpointRequest>,
    /// The key that sets the specimen size ("specimen.layers" or "specimen.extent").
    pub size_key: &'static str,
    /// The memory `build` may use: the machine's available memory unless set otherwise
    /// (`MemoryLimit::Unlimited` for --ignore-memory-limit).
    pub memory_limit: MemoryLimit,
}

/// `[checkpoint]`: the file (default next to the output) and when to write.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CheckpointRequest {
    pub file: Option<PathBuf>,
    pub every: Option<u64>,
    pub wall: Option<std::time::Duration>,
}

/// Most automata a specimen may have.
pub const MAX_AUTOMATA: u64 = 1 << 30;
/// Process memory besides the model: code, the HDF5 library, thread stacks, chunk caches.
const BASE_BYTES: u64 = 20 << 20;
/// Memory per `[[load]]` entry: its request, its force or motion and its note.
const LOAD_BYTES: u64 = 512;

/// The memory a setup needs (`Setup::memory_estimate`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MemoryEstimate {
    pub automata: u64,
    /// The state, bond and adjacency arrays.
    pub state: u64,
    /// The peak of the build and the run: the largest of the written state with the lattice
    /// being built, with the run metadata, and the whole state with two frames in flight;
    /// plus the probe buffers, the loads and the base of the process.
    pub peak: u64,
}

/// Bytes in GB with three significant digits.
pub fn gigabytes(b: u64) -> String {
    format!("{:.3} GB", b as f64 / 1e9)
}

/// A built run: the simulation plus what output needs to describe it.
pub struct Built {
    pub sim: Simulation,
    pub stability: StabilityEstimate,
    pub box_lo: DVec3,
    pub box_hi: DVec3,
    pub mirror_planes: [[Option<f64>; 2]; 3],
    /// For each load and prescribed face: a description and the automata it acts on.
    pub load_notes: Vec<String>,
    /// Completed surface: the automata that lack a bond direction on both sides (they keep
    /// the paper's law there).
    pub surface_incomplete: usize,
    /// Probes and loading diagrams (written to /observables).
    pub samplers: Vec<Sampler>,
    /// Stability limit of the time step with damping (the undamped one without).
    pub dt_limit_damped: f64,
}

pub const FACE_KEYS: [[&str; 2]; 3] = [["x_min", "x_max"], ["y_min", "y_max"], ["z_min", "z_max"]];

fn positive(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ScenarioError::at(
            key,
            format!("must be positive, got {}", num(v)),
        ))
    }
}

/// Magnitudes of the material constants and the automaton size, in SI units. Far wider than
/// any solid (and than nondimensional values near 1), and narrow enough that masses ρd³,
/// moments of inertia ρd⁵ and stiffnesses stay far inside the range of f64.
const SI_RANGE: (f64, f64) = (1e-30, 1e30);

/// A positive value whose magnitude lies in `SI_RANGE`.
fn in_range(key: &str, v: f64, unit: &str) -> Result<f64, ScenarioError> {
    let v = positive(key, v)?;
    if v < SI_RANGE.0 || v > SI_RANGE.1 {
        return Err(ScenarioError::at(
            key,
            format!(
                "{} {unit} is outside the range {:e}..{:e} (SI units) that mdca accepts",
                num(v),
                SI_RANGE.0,
                SI_RANGE.1
            ),
        ));
    }
    Ok(v)
}

/// No wave is faster than light: a larger vp comes from a density far too small for the
/// moduli (or moduli far too large), and would make the time step absurdly small.
const SPEED_OF_LIGHT: f64 = 299_792_458.0;

/// f64 resolves positions to 2^-52 of their magnitude. Keeping that below `RESOLUTION` · d at
/// every corner of the box keeps each initial spacing (a difference of two positions) within
/// about 1e-6 of d; farther out the lattice itself is wrong (a 2.5 mm lattice at 1e13 m gets
/// spacings of 1.95 and 3.91 mm).
const RESOLUTION: f64 = 1e-6;

/// A unit vector along a user direction: scaled by its largest component first, so that
/// [1e200, 1e200, 0] does not overflow to infinity (and [1e-200, 0, 0] not to zero).
pub fn unit_vector(key: &str, v: [f64; 3]) -> Result<DVec3, ScenarioError> {
    let d = DVec3::from_array(v);
    let m = d.abs().max_element();
    if !(d.is_finite() && m > 0.0) {
        return Err(ScenarioError::at(
            key,
            format!(
                "must be a non-zero vector of finite numbers, got [{}, {}, {}]",
                num(v[0]),
                num(v[1]),
                num(v[2])
            ),
        ));
    }
    Ok((d / m).normalize())
}

/// The time function of a load or a prescribed face must act during the run: not start at or
/// after its end, and last at least one time step (a pulse or ramp shorter than dt is not
/// resolved: it falls between the steps or acts as a step).
fn acts_in_run(
    key: &str,
    start_key: &str,
    f: &TimeFunction,
    start: f64,
    dt: f64,
    end: f64,
) -> Result<(), ScenarioError> {
    if start < 0.0 {
        return Err(ScenarioError::at(
            start_key,
            format!("must be zero or positive, got {} s", num(start)),
        ));
    }
    if start >= end {
        return Err(ScenarioError::at(
            start_key,
            format!(
                "the load starts at {} s, at or after the end of the run at {} s: it never acts",
                num(start),
                num(end)
            ),
        ));
    }
    let (what, length) = match *f {
        TimeFunction::Constant => return Ok(()),
        TimeFunction::SineDome { duration } | TimeFunction::Bell { duration } => {
            ("duration", duration)
        }
        TimeFunction::Ramp { rise } | TimeFunction::SmoothRamp { rise } => ("rise", rise),
    };
    if length < dt {
        return Err(ScenarioError::at(
            format!("{key}.{what}"),
            format!(
                "{} s is shorter than the time step {} s: the function is not resolved{}",
                num(length),
                num(dt),
                if what == "rise" {
                    " (for a step, use type = \"constant\")"
                } else {
                    " and may act in no step at all"
                }
            ),
        ));
    }
    Ok(())
}

/// A prescribed speed must stay below vp/2: a face driven at v launches a wave of particle
/// velocity v (strain v/vp), reflections can double it, and the run stops as a runaway at vp.
fn below_runaway(key: &str, speed: f64, what: &str, vp: f64) -> Result<(), ScenarioError> {
    if speed >= 0.5 * vp {
        return Err(ScenarioError::at(
            key,
            format!(
                "{what} {} m/s is not below vp/2 = {} m/s: it imposes a strain of order v/vp = {:.3} \
                 (far beyond the elastic range), and reflections reach the runaway limit vp",
                num(speed),
                num(0.5 * vp),
                speed / vp
            ),
        ));
    }
    Ok(())
}

fn function(key: &str, f: &FunctionSpec) -> Result<TimeFunction, ScenarioError> {
    Ok(match *f {
        FunctionSpec::Constant => TimeFunction::Constant,
        FunctionSpec::SineDome { duration } => TimeFunction::SineDome {
            duration: positive(&format!("{key}.duration"), duration.si)?,
        },
        FunctionSpec::Bell { duration } => TimeFunction::Bell {
            duration: positive(&format!("{key}.duration"), duration.si)?,
        },
        FunctionSpec::Ramp { rise } => TimeFunction::Ramp {
            rise: positive(&format!("{key}.rise"), rise.si)?,
        },
        FunctionSpec::SmoothRamp { rise } => TimeFunction::SmoothRamp {
            rise: positive(&format!("{key}.rise"), rise.si)?,
        },
    })
}

fn vec3<D>(q: &[Q<D>; 3]) -> DVec3 {
    DVec3::new(q[0].si, q[1].si, q[2].si)
}

fn material(m: &MaterialSpec) -> Result<Material, ScenarioError> {
    let mat = material_unchecked(m)?;
    // Blame the density when it was given (a tiny density is the usual cause), else the
    // elastic pair.
    let key = if m.density.is_some() {
        "material.density"
    } else if m.young.is_some() {
        "material.E"
    } else if m.bulk.is_some() {
        "material.K"
    } else if m.vp.is_some() {
        "material.vp"
    } else {
        "material.preset"
    };
    let (vp, vs) = (mat.vp(), mat.vs());
    if !(vp.is_finite() && vp < SPEED_OF_LIGHT && vs > 0.0) {
        return Err(ScenarioError::at(
            key,
            format!(
                "density {} kg/m^3 with P-wave modulus {} Pa gives vp = {} m/s, faster than light: \
                 the density is far too small for these moduli",
                num(mat.density),
                num(mat.p_wave_modulus()),
                num(vp)
            ),
        ));
    }
    Ok(mat)
}

fn material_unchecked(m: &MaterialSpec) -> Result<Material, ScenarioError> {
    let base = match &m.preset {
        Some(name) => Some(material::preset(name).ok_or_else(|| {
            let names: Vec<&str> = material::PRESETS.iter().map(|p| p.0).collect();
            ScenarioError::at(
                "material.preset",
                format!(
                    "unknown preset `{name}`; known presets: {}",
                    names.join(", ")
                ),
            )
        })?),
        None => None,
    };
    let density = match (m.density, base) {
        (Some(d), _) => in_range("material.density", d.si, "kg/m^3")?,
        (None, Some(b)) => b.density,
        (None, None) => {
            return Err(ScenarioError::at(
                "material.density",
                "missing: give `density` or a `preset`",
            ));
        }
    };
    let pairs = [
        ("E", m.young.is_some(), "nu", m.nu.is_some()),
        ("K", m.bulk.is_some(), "G", m.shear.is_some()),
        ("vp", m.vp.is_some(), "vs", m.vs.is_some()),
    ];
    let mut given = Vec::new();
    for (a, ha, b, hb) in pairs {
        match (ha, hb) {
            (true, true) => given.push((a, b)),
            (true, false) => {
                return Err(ScenarioError::at(
                    format!("material.{a}"),
                    format!(
                        "`{a}` needs its partner `{b}` (give one complete pair: E and nu, K and G, or vp and vs)"
                    ),
                ));
            }
            (false, true) => {
                return Err(ScenarioError::at(
                    format!("material.{b}"),
                    format!(
                        "`{b}` needs its partner `{a}` (give one complete pair: E and nu, K and G, or vp and vs)"
                    ),
                ));
            }
            _ => {}
        }
    }
    if given.len() > 1 {
        return Err(ScenarioError::at(
            format!("material.{}", given[1].0),
            format!(
                "over-determined: both ({}, {}) and ({}, {}) are given; keep one elastic pair",
                given[0].0, given[0].1, given[1].0, given[1].1
            ),
        ));
    }
    let err = |key: &'static str| move |e: material::MaterialError| ScenarioError::at(key, e.0);
    // Check signs key by key, so that an error names the constant that is wrong.
    for (key, v, unit) in [
        ("material.E", m.young.map(|q| q.si), "Pa"),
        ("material.K", m.bulk.map(|q| q.si), "Pa"),
        ("material.G", m.shear.map(|q| q.si), "Pa"),
        ("material.vp", m.vp.map(|q| q.si), "m/s"),
        ("material.vs", m.vs.map(|q| q.si), "m/s"),
    ] {
        if let Some(v) = v {
            in_range(key, v, unit)?;
        }
    }
    match given.first().map(|p| p.0) {
        Some("E") => {
            let nu = m.nu.unwrap_or(0.0);
            if !(nu > -1.0 && nu < 0.5) {
                return Err(ScenarioError::at(
                    "material.nu",
                    format!(
                        "Poisson's ratio must satisfy -1 < nu < 0.5, got {}",
                        num(nu)
                    ),
                ));
            }
            Material::from_e_nu(density, m.young.unwrap().si, nu).map_err(err("material.E"))
        }
        Some("K") => Material::from_k_g(density, m.bulk.unwrap().si, m.shear.unwrap().si)
            .map_err(err("material.K")),
        Some(_) => Material::from_vp_vs(density, m.vp.unwrap().si, m.vs.unwrap().si)
            .map_err(err("material.vp")),
        None => match base {
            // A preset keeps its moduli when only the density is overridden.
            Some(b) => Material::from_k_g(density, b.bulk_modulus, b.shear_modulus)
                .map_err(err("material.density")),
            None => Err(ScenarioError::at(
                "material",
                "no elastic constants: give a `preset` or one pair of (E, nu), (K, G) or (vp, vs)",
            )),
        },
    }
}

/// The `components` of a velocity face: distinct names among "x", "y", "z", at least one.
fn face_components(key: &str, c: &Option<Vec<String>>) -> Result<[bool; 3], ScenarioError> {
    let Some(names) = c else {
        return Ok(crate::boundary::ALL_COMPONENTS);
    };
    if names.is_empty() {
        return Err(ScenarioError::at(
            key,
            "the list is empty: give at least one of \"x\", \"y\", \"z\" (leave the key out to prescribe all three)",
        ));
    }
    let mut out = [false; 3];
    for n in names {
        let a = match n.as_str() {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => {
                return Err(ScenarioError::at(
                    key,
                    format!("unknown component `{n}`; expected \"x\", \"y\" or \"z\""),
                ));
            }
        };
        if out[a] {
            return Err(ScenarioError::at(
                key,
                format!("component `{n}` is listed twice"),
            ));
        }
        out[a] = true;
    }
    Ok(out)
}

fn face(key: &str, f: &Option<FaceSpec>) -> Result<FaceCondition, ScenarioError> {
    Ok(match f {
        None => FaceCondition::Free,
        Some(FaceSpec::Named(n)) => match n {
            FaceName::Free => FaceCondition::Free,
            FaceName::Symmetry => FaceCondition::Symmetry,
            FaceName::Periodic => FaceCondition::Periodic,
            FaceName::Fixed => FaceCondition::Fixed,
        },
        Some(FaceSpec::Table(t)) => match t {
            FaceTable::Free => FaceCondition::Free,
            FaceTable::Symmetry => FaceCondition::Symmetry,
            FaceTable::Periodic => FaceCondition::Periodic,
            FaceTable::Fixed => FaceCondition::Fixed,
            FaceTable::Velocity {
                velocity,
                function: fun,
                start,
                components,
            } => FaceCondition::Velocity {
                components: {
                    let c = face_components(&format!("{key}.components"), components)?;
                    for (a, name) in ["x", "y", "z"].into_iter().enumerate() {
                        if !c[a] && velocity[a].si != 0.0 {
                            return Err(ScenarioError::at(
                                format!("{key}.velocity"),
                                format!(
                                    "the {name} component {} m/s has no effect: `components` leaves {name} free; set it to 0 or list \"{name}\"",
                                    num(velocity[a].si)
                                ),
                            ));
                        }
                    }
                    c
                },
                velocity: vec3(velocity),
                function: match fun {
                    Some(f) => function(&format!("{key}.function"), f)?,
                    None => TimeFunction::Constant,
                },
                start: start.map_or(0.0, |s| s.si),
            },
        },
    })
}

impl Setup {
    pub fn from_file(f: &ScenarioFile) -> Result<Setup, ScenarioError> {
        if f.version != SCENARIO_VERSION {
            return Err(ScenarioError::at(
                "version",
                format!(
                    "unsupported scenario version {}; this mdca reads version {SCENARIO_VERSION}",
                    f.version
                ),
            ));
        }
        let material = material(&f.material)?;

        // Specimen.
        let sp = &f.specimen;
        let packing = match sp.packing {
            PackingName::Cubic => Packing::Cubic,
            PackingName::Fcc => Packing::Fcc,
            PackingName::Square => Packing::Square,
            PackingName::Hexagonal => Packing::Hexagonal,
        };
        let two_d = packing.is_2d();
        let plane = match (two_d, sp.plane) {
            (true, None | Some(PlaneName::Strain)) => Some(Plane::Strain),
            (true, Some(PlaneName::Stress)) => Some(Plane::Stress),
            (false, None) => None,
            (false, Some(_)) => {
                return Err(ScenarioError::at(
                    "specimen.plane",
                    format!(
                        "plane strain or stress applies only to the 2D packings \"square\" and \"hexagonal\", not \"{}\"",
                        packing.name()
                    ),
                ));
            }
        };
        let d = in_range("specimen.size", sp.size.si, "m")?;
        let dims = packing.dimension();
        for (key, len) in [
            ("specimen.extent", sp.extent.as_ref().map(Vec::len)),
            ("specimen.layers", sp.layers.as_ref().map(Vec::len)),
            ("specimen.origin", sp.origin.as_ref().map(Vec::len)),
        ] {
            if let Some(len) = len
                && len != dims
            {
                return Err(ScenarioError::at(
                    key,
                    if two_d {
                        format!(
                            "a 2D {} packing takes 2 values [x, y] (the plane z = 0, per unit thickness), got {len}",
                            packing.name()
                        )
                    } else {
                        format!("expected 3 values [x, y, z], got {len}")
                    },
                ));
            }
        }
        let layers = match (&sp.extent, &sp.layers) {
            (Some(_), Some(_)) => {
                return Err(ScenarioError::at(
                    "specimen.layers",
                    "give either `extent` or `layers`, not both",
                ));
            }
            (None, None) => {
                return Err(ScenarioError::at(
                    "specimen",
                    "missing the specimen size: give `extent` (lengths) or `layers` (counts)",
                ));
            }
            (Some(e), None) => {
                let mut n = [1usize; 3];
                for a in 0..dims {
                    let h = packing.layer_spacing_along(a, d);
                    let l = positive(&format!("specimen.extent[{a}]"), e[a].si)?;
                    let k = (l / h).round();
                    if !k.is_finite() || k > MAX_NODES as f64 {
                        return Err(ScenarioError::at(
                            format!("specimen.extent[{a}]"),
                            format!(
                                "{l:e} m is {k:.3e} layers of spacing {h:.6e} m, more than the {MAX_NODES} lattice nodes this build supports"
                            ),
                        ));
                    }
                    if k < 2.0 {
                        return Err(ScenarioError::at(
                            format!("specimen.extent[{a}]"),
                            format!(
                                "{} m holds fewer than 2 layers of spacing {h:.6e} m (automaton size {} m)",
                                num(l),
                                num(d)
                            ),
                        ));
                    }
                    n[a] = k as usize;
                }
                n
            }
            (None, Some(n)) => {
                for (a, &k) in n.iter().enumerate() {
                    if k < 1 {
                        return Err(ScenarioError::at(
                            format!("specimen.layers[{a}]"),
                            "must be at least 1",
                        ));
                    }
                }
                let mut out = [1usize; 3];
                out[..dims].copy_from_slice(n);
                out
            }
        };
        // Checked counts before anything is sized from them.
        let size_key = if sp.layers.is_some() {
            "specimen.layers"
        } else {
            "specimen.extent"
        };
        let counts = LatticeSpec {
            packing,
            size: d,
            origin: DVec3::ZERO,
            layers,
            faces: [[FaceTopology::Open; 2]; 3],
        }
        .counts()
        .map_err(|e| ScenarioError::at(size_key, e.0))?;
        if counts.automata > MAX_AUTOMATA {
            return Err(ScenarioError::at(
                size_key,
                format!(
                    "{} automata is more than this build supports ({MAX_AUTOMATA})",
                    counts.automata
                ),
            ));
        }
        let origin = sp.origin.as_ref().map_or(DVec3::ZERO, |o| {
            let mut v = DVec3::ZERO;
            for (a, q) in o.iter().enumerate() {
                v[a] = q.si;
            }
            v
        });
        // The far corner, with a layer of margin, must keep positions resolved to RESOLUTION·d.
        for a in 0..dims {
            let length = (layers[a] as f64 + 1.0) * packing.layer_spacing_along(a, d);
            let far = origin[a].abs() + length;
            let limit = RESOLUTION * d / f64::EPSILON;
            if far > limit {
                let (key, what) = if origin[a].abs() > length {
                    (format!("specimen.origin[{a}]"), "the origin")
                } else {
                    (size_key.to_string(), "the extent")
                };
                return Err(ScenarioError::at(
                    key,
                    format!(
                        "{what} puts automata {} m from 0 along {}: f64 positions there are rounded to {} m, more than {RESOLUTION:e} of the size d = {} m; \
                         keep every coordinate within {} m (d · {RESOLUTION:e} / 2^-52), e.g. by moving the origin near 0",
                        num(far),
                        ["x", "y", "z"][a],
                        num(far * f64::EPSILON),
                        num(d),
                        num(limit)
                    ),
                ));
            }
        }

        // Rotation.
        let r = &f.rotation;
        let mode = match r.mode {
            RotationModeName::None => RotationMode::None,
            RotationModeName::Independent => RotationMode::Independent,
            RotationModeName::Averaged => RotationMode::Averaged,
            RotationModeName::Cosserat => RotationMode::Cosserat,
        };
        let g = material.shear_modulus;
        // The default moduli of the relative-rotation moment: "two discs" (G, G), or a bar of
        // the contact's square section S and length r: E I/r and G J_t/r with I = S²/12 and
        // J_t = 0.1406 S² (2D, per unit thickness: E/12; no torsion).
        let (c_t_default, c_b_default) = match r.moduli {
            Some(ModuliName::Bar) => {
                let s_over_r2 = if two_d {
                    1.0
                } else {
                    packing.contact_area(d) / (d * d)
                };
                (
                    0.1406 * g * s_over_r2,
                    material.young_modulus() * s_over_r2 / 12.0,
                )
            }
            _ => (g, g),
        };
        let c_t = match r.c_t {
            Some(q) => in_range("rotation.c_t", q.si, "Pa")?,
            None => c_t_default,
        };
        let c_b = match r.c_b {
            Some(q) => in_range("rotation.c_b", q.si, "Pa")?,
            None => c_b_default,
        };
        if r.moduli.is_some() && !mode.has_relative_rotation_moment() {
            return Err(ScenarioError::at(
                "rotation.moduli",
                format!(
                    "the relative-rotation moduli act only in modes \"independent\" and \"cosserat\", not \"{}\"",
                    mode.name()
                ),
            ));
        }
        // Without an own rotational degree of freedom nothing uses the moment of inertia.
        if !mode.has_own_dof() && (r.inertia.is_some() || r.inertia_value.is_some()) {
            return Err(ScenarioError::at(
                if r.inertia.is_some() {
                    "rotation.inertia"
                } else {
                    "rotation.inertia_value"
                },
                format!(
                    "the moment of inertia acts only in modes with an own rotation (\"independent\" and \"cosserat\"), not \"{}\"; remove it",
                    mode.name()
                ),
            ));
        }
        let inertia = match (r.inertia, &r.inertia_value) {
            (Some(_), Some(_)) => {
                return Err(ScenarioError::at(
                    "rotation.inertia_value",
                    "give either `inertia` or `inertia_value`, not both",
                ));
            }
            (Some(InertiaName::Cube), None) => Inertia::Cube,
            (Some(InertiaName::Sphere), None) if two_d => {
                return Err(ScenarioError::at(
                    "rotation.inertia",
                    format!(
                        "\"sphere\" is a 3D inertia; a 2D {} automaton takes \"disc\" (m d^2/8, default) or \"cube\" (a square cell, m d^2/6)",
                        packing.name()
                    ),
                ));
            }
            (Some(InertiaName::Sphere), None) => Inertia::Sphere,
            (Some(InertiaName::Disc), None) if !two_d => {
                return Err(ScenarioError::at(
                    "rotation.inertia",
                    format!(
                        "\"disc\" is the inertia of the 2D packings; a 3D {} automaton takes \"cube\" or \"sphere\"",
                        packing.name()
                    ),
                ));
            }
            (Some(InertiaName::Disc), None) => Inertia::Disc,
            (None, Some(j)) => {
                let (dim, per) = if two_d {
                    (Dim::INERTIA_PER_LENGTH, " per unit thickness")
                } else {
                    (Dim::MOMENT_OF_INERTIA, "")
                };
                let v = j.expect(dim).map_err(|e| {
                    ScenarioError::at(
                        "rotation.inertia_value",
                        format!("{e} (the moment of inertia of one automaton{per})"),
                    )
                })?;
                let v = positive("rotation.inertia_value", v)?;
                // J = m d²/6 for a cube: far from that, the rotational step limit or the
                // rotation itself is meaningless.
                let m_d2 = material.density * packing.cell_volume(d) * d * d;
                if !(1e-12..=1e12).contains(&(v / m_d2)) {
                    return Err(ScenarioError::at(
                        "rotation.inertia_value",
                        format!(
                            "{} {unit} is {:.3e} times m d^2 = {} {unit} of one automaton; a solid automaton has about 1/6 (allowed: 1e-12..1e12 times)",
                            num(v),
                            v / m_d2,
                            num(m_d2),
                            unit = if two_d { "kg m" } else { "kg m^2" }
                        ),
                    ));
                }
                Inertia::Value(v)
            }
            (None, None) => Inertia::default_for(packing),
        };
        if two_d && r.c_t.is_some() {
            return Err(ScenarioError::at(
                "rotation.c_t",
                "the torsion modulus is 3D-only: in a 2D packing every rotation is about z, perpendicular to every pair axis, so only the bending modulus `c_b` acts",
            ));
        }
        if !mode.has_relative_rotation_moment() && (r.c_t.is_some() || r.c_b.is_some()) {
            return Err(ScenarioError::at(
                if r.c_t.is_some() {
                    "rotation.c_t"
                } else {
                    "rotation.c_b"
                },
                format!(
                    "the relative-rotation moduli act only in modes \"independent\" and \"cosserat\", not \"{}\"",
                    mode.name()
                ),
            ));
        }
        let alpha_c = match (mode, r.alpha_c) {
            (RotationMode::Cosserat, Some(q)) => {
                let a = q.si;
                if !a.is_finite() || a < 0.0 || a > SI_RANGE.1 {
                    return Err(ScenarioError::at(
                        "rotation.alpha_c",
                        format!("the couple modulus must be zero or positive, got {a:e} Pa"),
                    ));
                }
                a
            }
            (RotationMode::Cosserat, None) => {
                return Err(ScenarioError::at(
                    "rotation",
                    format!(
                        "mode \"cosserat\" needs the couple modulus `alpha_c` (α_c = G = {:.4} GPa is mode \"independent\", α_c = 0 decouples the micro-rotation)",
                        g * 1e-9
                    ),
                ));
            }
            (_, Some(_)) => {
                return Err(ScenarioError::at(
                    "rotation.alpha_c",
                    format!(
                        "the couple modulus acts only in mode \"cosserat\", not \"{}\"",
                        mode.name()
                    ),
                ));
            }
            (_, None) => g,
        };
        let conservative = match r.conservative {
            Some(_) if !mode.uses_average() => {
                return Err(ScenarioError::at(
                    "rotation.conservative",
                    format!(
                        "the choice of force law applies only to modes \"averaged\" and \"cosserat\" (Ω taken from the surroundings); mode \"{}\" is conservative as it is",
                        mode.name()
                    ),
                ));
            }
            Some(c) => c,
            None => true,
        };
        if conservative && mode == RotationMode::Cosserat && alpha_c > g {
            return Err(ScenarioError::at(
                "rotation.alpha_c",
                format!(
                    "{} GPa exceeds G = {} GPa: the conservative cosserat pair energy (S/r)[(G − α_c)|l_Ω|² + α_c|l_φ|²] is then indefinite and the lattice unstable; use α_c ≤ G, or `conservative = false` for the paper's (non-conservative) force law",
                    num(alpha_c * 1e-9),
                    num(g * 1e-9)
                ),
            ));
        }
        let rotation = Rotation {
            mode,
            c_t,
            c_b,
            inertia,
            alpha_c,
            conservative,
        };

        // Boundaries.
        let b = &f.boundary;
        let specs = [
            [&b.x_min, &b.x_max],
            [&b.y_min, &b.y_max],
            [&b.z_min, &b.z_max],
        ];
        let mut faces: [[FaceCondition; 2]; 3] = Default::default();
        for a in 0..3 {
            for s in 0..2 {
                let key = format!("boundary.{}", FACE_KEYS[a][s]);
                faces[a][s] = face(&key, specs[a][s])?;
                if two_d && a == 2 && faces[a][s] != FaceCondition::Free {
                    return Err(ScenarioError::at(
                        key,
                        format!(
                            "a 2D {} packing has no z faces (the model is per unit thickness); `{}` can only be \"free\"",
                            packing.name(),
                            FACE_KEYS[a][s]
                        ),
                    ));
                }
                if let (
                    true,
                    FaceCondition::Velocity {
                        components: [_, _, true],
                        ..
                    },
                ) = (two_d, &faces[a][s])
                    && specs[a][s].as_ref().is_some_and(|f| {
                        matches!(
                            f,
                            FaceSpec::Table(FaceTable::Velocity {
                                components: Some(_),
                                ..
                            })
                        )
                    })
                {
                    return Err(ScenarioError::at(
                        format!("{key}.components"),
                        "a 2D packing has no z component: list only \"x\" and \"y\"",
                    ));
                }
                if let (true, FaceCondition::Velocity { velocity, .. }) = (two_d, &faces[a][s])
                    && velocity.z != 0.0
                {
                    return Err(ScenarioError::at(
                        format!("{key}.velocity"),
                        "a 2D packing moves in the plane z = 0: the z component must be 0",
                    ));
                }
            }
            if two_d && a == 2 {
                continue;
            }
            let per = [
                faces[a][0] == FaceCondition::Periodic,
                faces[a][1] == FaceCondition::Periodic,
            ];
            if per[0] != per[1] {
                // Name the face that says "periodic": it is the one in the file.
                let bad = if per[0] { 0 } else { 1 };
                return Err(ScenarioError::at(
                    format!("boundary.{}", FACE_KEYS[a][bad]),
                    format!(
                        "axis {} is periodic on one face only: set both `{}` and `{}` to \"periodic\"",
                        ["x", "y", "z"][a],
                        FACE_KEYS[a][0],
                        FACE_KEYS[a][1]
                    ),
                ));
            }
            if per[0] && packing.alternating() && layers[a] % 2 != 0 {
                return Err(ScenarioError::at(
                    "specimen",
                    format!(
                        "a periodic {} axis needs an even number of layers; axis {} has {}",
                        if packing == Packing::Fcc {
                            "FCC"
                        } else {
                            "hexagonal"
                        },
                        ["x", "y", "z"][a],
                        layers[a]
                    ),
                ));
            }
            if per[0] && layers[a] < 3 {
                return Err(ScenarioError::at(
                    "specimen",
                    format!(
                        "a periodic axis needs at least 3 layers; axis {} has {}",
                        ["x", "y", "z"][a],
                        layers[a]
                    ),
                ));
            }
        }
        let lattice = LatticeSpec {
            packing,
            size: d,
            origin,
            layers,
            faces: [0, 1, 2].map(|a| [faces[a][0].topology(), faces[a][1].topology()]),
        };

        // Loads.
        let mut loads = Vec::new();
        for (k, l) in f.loads.iter().enumerate() {
            loads.push(load(k, l, mode, packing)?);
        }

        // Time.
        let t = &f.time;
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

        // Loads and prescribed faces must act during the run, at speeds an elastic solid can take.
        let vp = material.vp();
        for l in &loads {
            acts_in_run(
                &format!("{}.function", l.key),
                &format!("{}.start", l.key),
                &l.function,
                l.start,
                dt,
                run_end,
            )?;
            // The largest value the time function reaches before the end of the run.
            let peak = l.function.peak_until(run_end - l.start);
            match l.kind {
                LoadKind::Velocity => below_runaway(
                    &format!("{}.amplitude", l.key),
                    l.amplitude.abs() * peak,
                    "a prescribed speed",
                    vp,
                )?,
                LoadKind::AngularVelocity => below_runaway(
                    &format!("{}.amplitude", l.key),
                    l.amplitude.abs() * peak * 0.5 * d,
                    "the rim speed |ω| d/2 of",
                    vp,
                )?,
                LoadKind::Force => {
                    // The stress F/S on the loaded cross-section S, as a strain of the
                    // P-wave modulus: from 0.5 on it is as absurd as a speed of vp/2.
                    let area = match l.target {
                        Target::Face(a, _) => (0..dims)
                            .filter(|&b| b != a)
                            .map(|b| layers[b] as f64 * packing.layer_spacing_along(b, d))
                            .product(),
                        _ => d.powi(dims as i32 - 1),
                    };
                    let strain = l.amplitude.abs() * peak / (material.p_wave_modulus() * area);
                    if strain >= 0.5 {
                        return Err(ScenarioError::at(
                            format!("{}.amplitude", l.key),
                            format!(
                                "{} {} on a cross-section of {} {} is a strain of about {:.3e} of the P-wave modulus: far beyond the elastic range (refused from 0.5)",
                                num(l.amplitude.abs() * peak),
                                if two_d { "N/m" } else { "N" },
                                num(area),
                                if two_d { "m" } else { "m^2" },
                                strain
                            ),
                        ));
                    }
                }
            }
        }
        for a in 0..3 {
            for s in 0..2 {
                if let FaceCondition::Velocity {
                    velocity,
                    function,
                    start,
                    components,
                } = &faces[a][s]
                {
                    let key = format!("boundary.{}", FACE_KEYS[a][s]);
                    acts_in_run(
                        &format!("{key}.function"),
                        &format!("{key}.start"),
                        function,
                        *start,
                        dt,
                        run_end,
                    )?;
                    let prescribed = DVec3::from_array(
                        [0, 1, 2].map(|c| if components[c] { velocity[c] } else { 0.0 }),
                    );
                    below_runaway(
                        &format!("{key}.velocity"),
                        prescribed.length() * function.peak_until(run_end - start),
                        "the prescribed face speed",
                        vp,
                    )?;
                }
            }
        }

        // Output.
        let o = &f.output;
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
        let probes = extensions::probes(&f.probes, dt, mode, output.mdanalysis_compat)?;
        probes::check_request_counts(&probes)?;
        let damping = extensions::damping(&f.damping, mode, dt)?;
        let checkpoint = match &f.checkpoint {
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
        };

        Ok(Setup {
            title: f.title.clone().unwrap_or_default(),
            lattice,
            plane,
            material,
            rotation,
            faces,
            surface: match f.boundary.surface {
                Some(super::schema::SurfaceName::Completed) => SurfaceTreatment::Completed,
                _ => SurfaceTreatment::Paper,
            },
            loads,
            dt,
            dt_key,
            courant,
            steps,
            output,
            probes,
            observables_every,
            damping,
            checkpoint,
            size_key,
            memory_limit: MemoryLimit::default(),
        })
    }

    /// The memory a build and run of this setup will need, from the counts alone.
    pub fn memory_estimate(&self) -> MemoryEstimate {
        let c = self.lattice.counts().unwrap_or_default();
        let keep_theta = self.wants_rotation();
        let pair = matches!(self.damping, DampingRequest::Pair { .. });
        let state = System::estimate_bytes(&c, self.rotation.mode, keep_theta, pair);
        // Zeroed arrays take physical pages only when the first step writes them: while
        // the lattice and then the run metadata exist, only the rest of the state does.
        let written = state - System::estimate_zero_bytes(&c, self.rotation.mode, keep_theta);
        let lattice = c.lattice_bytes(self.lattice.packing);
        // The run's metadata (initial positions, masses, inertia, ids and bonds, with the
        // flat copies handed to HDF5) and two frames in flight to the writer thread.
        let metadata = 72 * c.automata + 16 * c.bonds();
        let frames = 2 * self.output.frame_bytes(c.automata as usize) as u64;
        let transient = (written + lattice)
            .max(written + metadata)
            .max(state + frames);
        let series: u64 = self
            .probes
            .iter()
            .map(|p| {
                probes::estimate_request_bytes(p, &self.lattice, self.steps, self.output.every)
            })
            .sum();
        let loads = LOAD_BYTES * self.loads.len() as u64;
        let peak = transient + series + loads + BASE_BYTES;
        MemoryEstimate {
            automata: c.automata,
            state,
            peak,
        }
    }

    /// Refuse a setup whose estimated peak memory exceeds `memory_limit`.
    pub fn check_memory(&self) -> Result<MemoryEstimate, ScenarioError> {
        let e = self.memory_estimate();
        if let Some((limit, what)) = self.memory_limit.resolve()
            && e.peak > limit
        {
            return Err(ScenarioError::at(
                self.size_key,
                format!(
                    "the run needs about {} of memory ({} automata, {:.0} bytes each in the state) but {} {} ({}); \
                     reduce the specimen, or pass --ignore-memory-limit to try anyway",
                    gigabytes(e.peak),
                    e.automata,
                    e.state as f64 / e.automata.max(1) as f64,
                    gigabytes(limit),
                    if what == "memory_limit" {
                        "is allowed"
                    } else {
                        "is available"
                    },
                    what,
                ),
            ));
        }
        Ok(e)
    }

    /// Whether θ is integrated: a frame field or a probe asks for the rotation.
    fn wants_rotation(&self) -> bool {
        self.output.fields.contains(&Field::Rotation)
            || self
                .probes
                .iter()
                .any(|p| p.fields.contains(&Field::Rotation))
    }

    pub fn end_time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    pub fn automata_count(&self) -> usize {
        Lattice::count(&self.lattice)
    }

    /// Build the lattice, the system, the constraints and the loads; check the time step.
    pub fn build(&self) -> Result<Built, ScenarioError> {
        // Before anything is allocated.
        self.check_memory()?;
        let lat =
            Lattice::build(&self.lattice).map_err(|e| ScenarioError::at(self.size_key, e.0))?;
        let mut sys = System::from_lattice(&lat, self.material, self.rotation);
        sys.plane = self.plane;
        let surface_incomplete = if self.surface == SurfaceTreatment::Completed {
            crate::surface::complete(&mut sys)
        } else {
            0
        };
        // θ is output only: kept when a frame field or a probe asks for it.
        if !self.wants_rotation() {
            sys.theta = crate::soa::Soa3::default();
        }
        let stability = stability_estimate(&sys);
        let limit = stability.dt_limit();
        if self.dt > limit {
            let msg = format!(
                "the time step {:.4e} s is above the stability limit {:.4e} s estimated for this packing and rotation mode \
                 (Gershgorin bound, ω_max ≤ {:.4e} rad/s); use dt ≤ {:.4e} s or courant ≤ {:.3}",
                self.dt,
                limit,
                stability.omega_translation.max(stability.omega_rotation),
                limit,
                limit * self.material.vp() / self.lattice.size
            );
            return Err(ScenarioError::at(self.dt_key, msg));
        }
        // Damping (scenario::extensions) and its stability limit.
        let sys = self.damping.apply(sys);
        let omega_max = stability.omega_translation.max(stability.omega_rotation);
        let dt_limit_damped = crate::damping::dt_limit(&sys, omega_max).min(limit);
        if self.dt > dt_limit_damped {
            let msg = format!(
                "with this damping ({}) the time step {:.4e} s is above the damped stability limit {:.4e} s \
                 (damping rates up to {:.4e} 1/s on ω_max ≤ {:.4e} rad/s); use dt ≤ {:.4e} s, courant ≤ {:.3} or less damping",
                sys.damping.describe(),
                self.dt,
                dt_limit_damped,
                crate::damping::damping_rate_bound(&sys),
                omega_max,
                dt_limit_damped,
                dt_limit_damped * self.material.vp() / self.lattice.size
            );
            return Err(ScenarioError::at("damping", msg));
        }

        let mut constraints = Constraints {
            on_plane: lat.on_plane.clone(),
            ..Default::default()
        };
        let mut notes = Vec::new();
        let mut layers = Vec::new();
        // Each face layer is found once (a pass over all automata), not once per load.
        let face_layers: [[Vec<u32>; 2]; 3] = std::array::from_fn(|a| {
            std::array::from_fn(|s| {
                if a < lat.packing.dimension() {
                    lat.face_layer(a, s)
                } else {
                    Vec::new()
                }
            })
        });
        // 2D models have no z faces.
        for a in 0..lat.packing.dimension() {
            for s in 0..2 {
                let diagram = |condition, automata, reaction| LayerRequest {
                    name: format!("boundary_{}", FACE_KEYS[a][s]),
                    condition,
                    automata,
                    reaction,
                    face: Some((a, s)),
                };
                match &self.faces[a][s] {
                    FaceCondition::Free => {
                        layers.push(diagram("free", face_layers[a][s].clone(), Reaction::None));
                    }
                    FaceCondition::Fixed => {
                        let l = face_layers[a][s].clone();
                        layers.push(diagram("fixed", l.clone(), Reaction::Fixed));
                        notes.push(format!(
                            "boundary.{}: fixed layer of {} automata",
                            FACE_KEYS[a][s],
                            l.len()
                        ));
                        constraints.fixed.extend(l);
                    }
                    FaceCondition::Velocity {
                        velocity,
                        function,
                        start,
                        components,
                    } => {
                        let l = face_layers[a][s].clone();
                        layers.push(diagram(
                            "velocity",
                            l.clone(),
                            Reaction::Prescribed(constraints.prescribed.len()),
                        ));
                        let free: Vec<&str> = ["x", "y", "z"]
                            .into_iter()
                            .zip(components)
                            .filter(|(_, c)| !**c)
                            .map(|(n, _)| n)
                            .collect();
                        notes.push(format!(
                            "boundary.{}: {} automata move at ({:e}, {:e}, {:e}) m/s × {}{}",
                            FACE_KEYS[a][s],
                            l.len(),
                            velocity.x,
                            velocity.y,
                            velocity.z,
                            function.describe(),
                            if free.is_empty() || lat.packing.is_2d() {
                                String::new()
                            } else {
                                format!(" (roller grip: {} free)", free.join(", "))
                            }
                        ));
                        constraints.prescribed.push(PrescribedMotion {
                            automata: l,
                            value: *velocity,
                            function: *function,
                            start: *start,
                            angular: false,
                            components: *components,
                        });
                    }
                    _ => {}
                }
            }
        }
        let mut loads = Vec::new();
        for l in &self.loads {
            let (automata, share) = self.resolve_target(l, &lat, &face_layers)?;
            let per = match (l.kind, l.target) {
                (LoadKind::Force, Target::Face(..)) => l.amplitude / automata.len() as f64,
                (LoadKind::Force, _) => l.amplitude * share,
                _ => l.amplitude,
            };
            let value = l.direction * per;
            notes.push(format!(
                "{}: {} on {} automata ({}), each ({:e}, {:e}, {:e}) {} × {}",
                l.key,
                match l.kind {
                    LoadKind::Force => "force",
                    LoadKind::Velocity => "prescribed velocity",
                    LoadKind::AngularVelocity => "prescribed angular velocity",
                },
                automata.len(),
                match l.target {
                    Target::Point(_) if share != 1.0 => format!("point, symmetry share {share}"),
                    Target::Point(_) => "point".into(),
                    Target::Face(a, s) => format!("face {}", FACE_KEYS[a][s]),
                    Target::Automaton(i) => format!("automaton {i}"),
                },
                value.x,
                value.y,
                value.z,
                match l.kind {
                    LoadKind::Force if lat.packing.is_2d() => "N/m",
                    LoadKind::Force => "N",
                    LoadKind::Velocity => "m/s",
                    LoadKind::AngularVelocity => "rad/s",
                },
                l.function.describe()
            ));
            match l.kind {
                LoadKind::Force => loads.push(ForceLoad {
                    automata,
                    force: value,
                    function: l.function,
                    start: l.start,
                }),
                _ => {
                    if l.kind == LoadKind::Velocity {
                        layers.push(LayerRequest {
                            name: l.key.replace('[', "_").replace(']', ""),
                            condition: "velocity",
                            automata: automata.clone(),
                            reaction: Reaction::Prescribed(constraints.prescribed.len()),
                            face: match l.target {
                                Target::Face(a, s) => Some((a, s)),
                                _ => None,
                            },
                        });
                    }
                    constraints.prescribed.push(PrescribedMotion {
                        automata,
                        value,
                        function: l.function,
                        start: l.start,
                        angular: l.kind == LoadKind::AngularVelocity,
                        components: crate::boundary::ALL_COMPONENTS,
                    })
                }
            }
        }
        let mut samplers = Vec::new();
        for p in &self.probes {
            samplers.push(probes::resolve_probe(p, &lat, self.dt)?);
        }
        let sim = Simulation::new(sys, constraints, loads, self.dt);
        // MDAnalysis reads /observables/<name>/value at every frame: no diagrams in compat mode.
        if !self.output.mdanalysis_compat {
            samplers.extend(probes::resolve_layers(
                &layers,
                &lat,
                &sim.sys,
                self.observables_every,
                self.dt,
            ));
        }
        for s in &mut samplers {
            s.layout.samples = Some(probes::sample_count(self.steps, s.every));
        }
        Ok(Built {
            sim,
            stability,
            box_lo: lat.box_lo,
            box_hi: lat.box_hi,
            mirror_planes: lat.mirror_planes,
            load_notes: notes,
            surface_incomplete,
            samplers,
            dt_limit_damped,
        })
    }

    /// The automata of a load target and, for a point force, its symmetry share: a point on
    /// a symmetry plane is shared with the mirror images of an automaton that is off the plane.
    fn resolve_target(
        &self,
        l: &LoadRequest,
        lat: &Lattice,
        face_layers: &[[Vec<u32>; 2]; 3],
    ) -> Result<(Vec<u32>, f64), ScenarioError> {
        match l.target {
            Target::Automaton(i) => {
                if (i as usize) < lat.n_real {
                    Ok((vec![i], 1.0))
                } else {
                    Err(ScenarioError::at(
                        format!("{}.automaton", l.key),
                        format!(
                            "index {i} is out of range: the specimen has {} automata",
                            lat.n_real
                        ),
                    ))
                }
            }
            Target::Face(a, s) => Ok((face_layers[a][s].clone(), 1.0)),
            Target::Point(p) => {
                let d = lat.size;
                let inside = (0..3).all(|a| p[a] >= lat.box_lo[a] - d && p[a] <= lat.box_hi[a] + d);
                if !inside {
                    return Err(ScenarioError::at(
                        format!("{}.at", l.key),
                        format!(
                            "the point ({:e}, {:e}, {:e}) m is outside the specimen box ({:e}..{:e}, {:e}..{:e}, {:e}..{:e}) m",
                            p.x,
                            p.y,
                            p.z,
                            lat.box_lo.x,
                            lat.box_hi.x,
                            lat.box_lo.y,
                            lat.box_hi.y,
                            lat.box_lo.z,
                            lat.box_hi.z
                        ),
                    ));
                }
                let i = lat.nearest(p);
                let x = lat.positions[i as usize];
                let tol = 1e-9 * d;
                let mut share = 1.0;
                for a in 0..3 {
                    for s in 0..2 {
                        if let Some(c) = lat.mirror_planes[a][s]
                            && (p[a] - c).abs() < tol
                            && (x[a] - c).abs() > tol
                        {
                            share *= 0.5;
                        }
                    }
                }
                Ok((vec![i], share))
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn load_parts(
    k: usize,
    kind: LoadKind,
    at: &Option<[Q<super::quantity::Length>; 3]>,
    face: &Option<FaceId>,
    automaton: &Option<u32>,
    amplitude: f64,
    direction: &[f64; 3],
    fun: &FunctionSpec,
    start: &Option<Q<super::quantity::Time>>,
) -> Result<LoadRequest, ScenarioError> {
    let key = format!("load[{k}]");
    let targets = at.is_some() as u8 + face.is_some() as u8 + automaton.is_some() as u8;
    if targets != 1 {
        return Err(ScenarioError::at(
            key,
            "give exactly one target: `at` (a point), `face` or `automaton`",
        ));
    }
    let target = if let Some(p) = at {
        Target::Point(vec3(p))
    } else if let Some(f) = face {
        let (a, s) = f.axis_side();
        Target::Face(a, s)
    } else {
        Target::Automaton(automaton.unwrap())
    };
    let dir = unit_vector(&format!("{key}.direction"), *direction)?;
    if !amplitude.is_finite() {
        return Err(ScenarioError::at(
            format!("{key}.amplitude"),
            "must be finite",
        ));
    }
    Ok(LoadRequest {
        key: key.clone(),
        kind,
        target,
        amplitude,
        direction: dir,
        function: function(&format!("{key}.function"), fun)?,
        start: start.map_or(0.0, |s| s.si),
    })
}

/// A 2D packing lies in the plane z = 0 and moves in it: points and translations have no z
/// component, rotations are about z, and there are no z faces.
fn check_planar(r: &LoadRequest, at_z: Option<f64>, packing: Packing) -> Result<(), ScenarioError> {
    if !packing.is_2d() {
        return Ok(());
    }
    let name = packing.name();
    if let Target::Face(2, s) = r.target {
        return Err(ScenarioError::at(
            format!("{}.face", r.key),
            format!(
                "a 2D {name} packing has no z faces; `{}` is not a face of the model",
                FACE_KEYS[2][s]
            ),
        ));
    }
    if let Some(z) = at_z
        && z != 0.0
    {
        return Err(ScenarioError::at(
            format!("{}.at", r.key),
            format!("a 2D {name} packing lies in the plane z = 0: the z coordinate must be 0"),
        ));
    }
    let d = r.direction;
    if r.kind == LoadKind::AngularVelocity {
        if d.x != 0.0 || d.y != 0.0 {
            return Err(ScenarioError::at(
                format!("{}.direction", r.key),
                format!(
                    "in a 2D {name} packing automata rotate about z only: use [0, 0, 1] or [0, 0, -1]"
                ),
            ));
        }
    } else if d.z != 0.0 {
        return Err(ScenarioError::at(
            format!("{}.direction", r.key),
            format!("a 2D {name} packing moves in the plane z = 0: the z component must be 0"),
        ));
    }
    Ok(())
}

fn load(
    k: usize,
    l: &LoadSpec,
    mode: RotationMode,
    packing: Packing,
) -> Result<LoadRequest, ScenarioError> {
    let at_z = match l {
        LoadSpec::Force { at, .. }
        | LoadSpec::Velocity { at, .. }
        | LoadSpec::AngularVelocity { at, .. } => at.as_ref().map(|p| p[2].si),
    };
    let r = load_unchecked(k, l, mode, packing)?;
    check_planar(&r, at_z, packing)?;
    Ok(r)
}

fn load_unchecked(
    k: usize,
    l: &LoadSpec,
    mode: RotationMode,
    packing: Packing,
) -> Result<LoadRequest, ScenarioError> {
    match l {
        LoadSpec::Force {
            at,
            face,
            automaton,
            amplitude,
            direction,
            function,
            start,
        } => {
            let (dim, what) = if packing.is_2d() {
                (
                    Dim::FORCE_PER_LENGTH,
                    format!(
                        "a 2D {} model is per unit thickness: give the force per unit thickness, e.g. \"4 MN/m\"",
                        packing.name()
                    ),
                )
            } else {
                (Dim::FORCE, "give a force, e.g. \"10 kN\"".to_string())
            };
            let amplitude = amplitude.expect(dim).map_err(|e| {
                ScenarioError::at(format!("load[{k}].amplitude"), format!("{e}; {what}"))
            })?;
            load_parts(
                k,
                LoadKind::Force,
                at,
                face,
                automaton,
                amplitude,
                direction,
                function,
                start,
            )
        }
        LoadSpec::Velocity {
            at,
            face,
            automaton,
            amplitude,
            direction,
            function,
            start,
        } => load_parts(
            k,
            LoadKind::Velocity,
            at,
            face,
            automaton,
            amplitude.si,
            direction,
            function,
            start,
        ),
        LoadSpec::AngularVelocity {
            at,
            face,
            automaton,
            amplitude,
            direction,
            function,
            start,
        } => {
            if !mode.has_own_dof() {
                return Err(ScenarioError::at(
                    format!("load[{k}].type"),
                    format!(
                        "a prescribed angular velocity needs an own rotational degree of freedom (rotation.mode = \"independent\"), not \"{}\"",
                        mode.name()
                    ),
                ));
            }
            load_parts(
                k,
                LoadKind::AngularVelocity,
                at,
                face,
                automaton,
                amplitude.si,
                direction,
                function,
                start,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_vectors_do_not_overflow() {
        let u = unit_vector("k", [1e200, 1e200, 0.0]).unwrap();
        assert!(
            (u - DVec3::new(1.0, 1.0, 0.0) / 2f64.sqrt()).length() < 1e-15,
            "{u}"
        );
        let u = unit_vector("k", [0.0, -1e-310, 0.0]).unwrap();
        assert_eq!(u, DVec3::new(0.0, -1.0, 0.0));
        assert!(unit_vector("k", [0.0; 3]).is_err());
        assert!(unit_vector("k", [f64::INFINITY, 0.0, 0.0]).is_err());
        assert!(unit_vector("k", [f64::NAN, 1.0, 0.0]).is_err());
    }

    #[test]
    fn a_huge_direction_is_normalised() {
        let text =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/quick.toml"))
                .unwrap();
        let set = ["load[0].direction=[1e200,1e200,0]".to_string()];
        let setup = super::super::ScenarioText::new(text, &set)
            .unwrap()
            .setup()
            .unwrap();
        let u = setup.loads[0].direction;
        assert!(
            (u - DVec3::new(1.0, 1.0, 0.0) / 2f64.sqrt()).length() < 1e-15,
            "{u}"
        );
    }
}
