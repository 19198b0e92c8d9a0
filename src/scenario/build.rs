//! From a parsed scenario to a validated `Setup`, and from a `Setup` to a ready `Simulation`.
//! Every check names the key it is about.

use super::error::ScenarioError;
use super::extensions::{self, DampingRequest};
use super::quantity::Q;
use super::schema::*;
use crate::boundary::{Constraints, PrescribedMotion};
use crate::integrator::{Simulation, StabilityEstimate, stability_estimate};
use crate::lattice::{FaceTopology, Lattice, LatticeSpec};
use crate::loading::{ForceLoad, TimeFunction};
use crate::material::{Material, Plane};
use crate::output::{Field, OutputSettings};
use crate::probes::{self, LayerRequest, ProbeRequest, Reaction, Sampler};
use crate::rotation::Rotation;
use crate::surface::SurfaceTreatment;
use crate::system::{DampingStore, MemoryLimit, System};
use crate::units::num;
use glam::DVec3;
use std::path::PathBuf;

// One file per scenario section, called by `Setup::from_file` in the order of its checks.
mod check_boundary;
mod check_checkpoint;
mod check_loads;
mod check_material;
mod check_output;
mod check_probes;
mod check_rotation;
mod check_specimen;
mod check_time;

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
        // The order of the sections decides which error is reported first.
        let material = check_material::material(&f.material)?;
        let geometry = check_specimen::specimen(&f.specimen)?;
        let rotation = check_rotation::rotation(&f.rotation, &material, &geometry)?;
        let mode = rotation.mode;
        let faces = check_boundary::faces(&f.boundary, &geometry)?;
        let lattice = geometry.lattice(&faces);
        let loads = check_loads::loads(&f.loads, mode, geometry.packing)?;
        let stepping = check_time::time(&f.time, &material, geometry.d)?;
        check_loads::act_in_run(&loads, &faces, &material, &geometry, &stepping)?;
        let dt = stepping.dt;
        let (output, observables_every) =
            check_output::output(&f.output, mode, dt, stepping.steps)?;
        let probes = check_probes::probes(&f.probes, dt, mode, output.mdanalysis_compat)?;
        let damping = extensions::damping(&f.damping, mode, dt)?;
        let checkpoint = check_checkpoint::checkpoint(&f.checkpoint, dt)?;

        Ok(Setup {
            title: f.title.clone().unwrap_or_default(),
            lattice,
            plane: geometry.plane,
            material,
            rotation,
            faces,
            surface: match f.boundary.surface {
                Some(super::schema::SurfaceName::Completed) => SurfaceTreatment::Completed,
                _ => SurfaceTreatment::Paper,
            },
            loads,
            dt,
            dt_key: stepping.dt_key,
            courant: stepping.courant,
            steps: stepping.steps,
            output,
            probes,
            observables_every,
            damping,
            checkpoint,
            size_key: geometry.size_key,
            memory_limit: MemoryLimit::default(),
        })
    }

    /// The memory a build and run of this setup will need, from the counts alone.
    pub fn memory_estimate(&self) -> MemoryEstimate {
        let c = self.lattice.counts().unwrap_or_default();
        let keep_theta = self.wants_rotation();
        let damping = match self.damping {
            DampingRequest::None => DampingStore::None,
            DampingRequest::Pair { .. } => DampingStore::Pair,
            DampingRequest::Local { .. } | DampingRequest::Global { .. } => DampingStore::Kicks,
        };
        let state = System::estimate_bytes(&c, self.rotation.mode, keep_theta, damping);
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
        let dt_limit_damped = sys.damped_dt_limit(omega_max).min(limit);
        if self.dt > dt_limit_damped {
            let msg = format!(
                "with this damping ({}) the time step {:.4e} s is above the damped stability limit {:.4e} s \
                 (damping rates up to {:.4e} 1/s on ω_max ≤ {:.4e} rad/s); use dt ≤ {:.4e} s, courant ≤ {:.3} or less damping",
                sys.damping.describe(),
                self.dt,
                dt_limit_damped,
                sys.damping_rate_bound(),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The error of `scenarios/<file>` with `--set` overrides; panics if the setup is valid.
    pub(super) fn error_with(file: &str, set: &[&str]) -> ScenarioError {
        match setup_with(file, set) {
            Ok(_) => panic!("{file} with {set:?} was accepted"),
            Err(e) => e,
        }
    }

    pub(super) fn setup_with(file: &str, set: &[&str]) -> Result<Setup, ScenarioError> {
        let path = format!("{}/scenarios/{file}", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(path).unwrap();
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        super::super::ScenarioText::new(text, &set)?.setup()
    }

    #[test]
    fn the_shipped_quick_scenarios_are_valid() {
        for f in ["quick.toml", "quick_2d.toml", "quick_probes.toml"] {
            setup_with(f, &[]).unwrap();
        }
    }

    #[test]
    fn an_unsupported_version_is_refused_first() {
        // The version is checked before any section, even a broken one.
        let e = error_with("quick.toml", &["version=2", "material.E=1"]);
        assert_eq!(e.key.as_deref(), Some("version"), "{e}");
    }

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
}
