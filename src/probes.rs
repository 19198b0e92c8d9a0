//! Probes and loading diagrams: time series sampled at chosen places, each at its own
//! interval, written to `/observables/<name>/...` (docs/output.md).
//!
//! * **Probes** (`[[probe]]`): the fields of chosen automata — receivers at points (the
//!   nearest automaton of each), the automata along a segment, or the layer nearest to a
//!   plane.
//! * **Loading diagrams**: for every fixed or prescribed-velocity face (and every `[[load]]`
//!   of type `velocity`) the reaction force of the constraint and the mean displacement of
//!   its layer; for every free face its mean displacement.
//!
//! Capture runs in the step loop without allocating: every series fills a preallocated
//! `Block`, which is handed to the H5MD writer thread when it is full, before every frame and
//! at the end of the run, and comes back empty through a return channel.
//!
//! **Reaction force.** The constraint resets the velocity of its automata after each half
//! kick. Over the dual cell [t − Δt/2, t + Δt/2] around a full step it adds the impulse
//! `m (v(t + Δt/2) − v(t − Δt/2)) − Δt F(t)` per automaton (two half kicks use the same
//! F(t)), so the force the boundary exerts on the body at step t is
//! `R = Σ w_i [m_i a_i − F_i]`, `a_i = (v(t + Δt/2) − v(t − Δt/2))/Δt` of the prescribed
//! motion (0 for a fixed layer; one-sided `(v(Δt/2) − v(0))/(Δt/2)` at t = 0, where v(0) is an
//! initial condition). `F_i` is everything in `System::force`: internal (elastic and viscous)
//! forces and the `[[load]]` forces on those automata. Kick damping (local, global) is not
//! part of F and does not act on constrained automata in effect (the constraint undoes it).
//! `w_i` is the symmetry weight (½ per symmetry plane the automaton lies on), so R is the
//! force on the modelled part of the body.
//! A roller grip (`PrescribedMotion::components`) exerts no force along its free components:
//! R is 0 there.

use crate::integrator::Simulation;
use crate::lattice::Lattice;
use crate::observables;
use crate::output::Field;
use crate::system::System;
use glam::DVec3;
use rayon::prelude::*;

/// Where a probe samples, after validation (before the lattice exists).
#[derive(Clone, Debug, PartialEq)]
pub enum ProbeShape {
    Points(Vec<DVec3>),
    Line {
        from: DVec3,
        to: DVec3,
        n: Option<usize>,
    },
    Plane {
        axis: usize,
        at: f64,
    },
}

/// A validated `[[probe]]` table.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeRequest {
    /// `probe[k]`, for errors.
    pub key: String,
    pub name: String,
    pub shape: ProbeShape,
    pub fields: Vec<Field>,
    /// Steps between samples.
    pub every: u64,
    /// Store values as f32 (default f64).
    pub f32: bool,
}

/// What a constrained layer's reaction is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reaction {
    /// A free face: displacement only.
    None,
    /// Held at rest.
    Fixed,
    /// Moves with `Constraints::prescribed[k]`.
    Prescribed(usize),
}

/// A probe resolved on the lattice.
#[derive(Clone, Debug)]
pub struct Probe {
    pub automata: Vec<u32>,
    pub fields: Vec<Field>,
}

/// A face layer (or velocity-load target) whose loading diagram is recorded.
#[derive(Clone, Debug)]
pub struct Layer {
    pub automata: Vec<u32>,
    /// Symmetry weights of `automata`.
    pub weights: Vec<f64>,
    pub reaction: Reaction,
}

#[derive(Clone, Debug)]
pub enum What {
    Probe(Probe),
    Layer(Layer),
}

/// Time-independent data of a sampled group.
#[derive(Clone, Debug, PartialEq)]
pub enum FixedData {
    /// Indices into /particles/automata (the file names the group with `particles_group`).
    Automata(Vec<i64>),
    /// Values with their shape (empty shape: a scalar) and unit.
    Float {
        data: Vec<f64>,
        shape: Vec<usize>,
        unit: &'static str,
    },
}

#[derive(Clone, Debug, PartialEq)]
pub enum AttrValue {
    Text(String),
    Float(f64),
    Int(i64),
    /// The group of the automata the series samples (H5MD's `particles_group`, an object
    /// reference in the file).
    ParticlesGroup,
}

/// A time-dependent element `<group>/<name>/{step, time, value}`.
#[derive(Clone, Debug, PartialEq)]
pub struct ElementLayout {
    pub name: &'static str,
    pub unit: &'static str,
    pub comps: usize,
    pub f32: bool,
    pub components: Option<&'static str>,
}

/// Everything the writer needs to create `/observables/<name>`.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesLayout {
    pub name: String,
    /// `Some(n)`: values are `[T, n, comps]` (one row per automaton); `None`: `[T, comps]`.
    pub rows: Option<usize>,
    pub elements: Vec<ElementLayout>,
    pub fixed: Vec<(String, FixedData)>,
    pub attrs: Vec<(String, AttrValue)>,
    /// Samples the run will take (`sample_count`), when known: sizes the chunks.
    pub samples: Option<u64>,
}

/// File metadata of a series (its groups, attributes, fixed and step/time datasets) and of
/// each further element (group, dataset, links), measured on runs with 1,000 probes.
const SERIES_METADATA_BYTES: u64 = 8 << 10;
const ELEMENT_METADATA_BYTES: u64 = 5 << 10;

/// Most samples per chunk along time (step, time and small value datasets).
pub const TIME_CHUNK: usize = 1024;

impl SeriesLayout {
    /// Samples per chunk along time: no more than the run takes, so that a short run's
    /// chunks are not mostly empty (HDF5 writes whole chunks).
    pub fn time_chunk(&self) -> usize {
        self.samples
            .map_or(TIME_CHUNK, |s| (s as usize).clamp(1, TIME_CHUNK))
    }
    /// Values per sample of element e.
    pub fn values_per_sample(&self, e: usize) -> usize {
        self.rows.unwrap_or(1) * self.elements[e].comps
    }
    /// Bytes this series takes in the file after `samples` samples: the chunks HDF5
    /// allocates (whole chunks, sized as `h5md::create_series` sizes them), the fixed data
    /// and the metadata of its groups, datasets and attributes (measured: about 8 kB per
    /// series and 5 kB per element with the HDF5 1.8 file format).
    pub fn file_bytes(&self, samples: u64) -> u64 {
        let chunked =
            |per_sample: u64, t_chunk: u64| samples.div_ceil(t_chunk.max(1)) * t_chunk * per_sample;
        let t_chunk = self.time_chunk() as u64;
        let mut bytes = SERIES_METADATA_BYTES + chunked(16, t_chunk);
        for e in &self.elements {
            let per = self.rows.unwrap_or(1) as u64 * e.comps as u64 * if e.f32 { 4 } else { 8 };
            bytes += ELEMENT_METADATA_BYTES
                + match self.rows {
                    // A large probe is chunked by rows of one sample: no waste along time.
                    Some(_) if per >= 1 << 18 => samples * per,
                    Some(_) => chunked(per, ((1 << 18) / per.max(1)).clamp(1, t_chunk)),
                    None => chunked(per, t_chunk),
                };
        }
        for (_, d) in &self.fixed {
            bytes += match d {
                FixedData::Automata(v) => 8 * v.len() as u64,
                FixedData::Float { data, .. } => 8 * data.len() as u64,
            };
        }
        bytes
    }

    /// Bytes per sample as stored (values plus step and time).
    pub fn sample_bytes(&self) -> usize {
        16 + (0..self.elements.len())
            .map(|e| self.values_per_sample(e) * if self.elements[e].f32 { 4 } else { 8 })
            .sum::<usize>()
    }
}

impl Sampler {
    /// A series is sampled at step 0, every `every` steps and at the last step.
    pub fn due(&self, step: u64, last_step: u64) -> bool {
        due_every(self.every, step, last_step)
    }

    /// Whether a sample reads the neighbours of its automata (the stress).
    pub fn reads_neighbours(&self) -> bool {
        matches!(&self.what, What::Probe(p) if p.fields.contains(&Field::Stress))
    }

    /// The automata whose state a sample reads.
    pub fn automata(&self) -> &[u32] {
        match &self.what {
            What::Probe(p) => &p.automata,
            What::Layer(l) => &l.automata,
        }
    }
}

/// Whether a series sampled every `every` steps is due at `step` of a run of `last_step`
/// steps.
pub fn due_every(every: u64, step: u64, last_step: u64) -> bool {
    step.is_multiple_of(every) || step == last_step
}

/// Whether any of `samplers` is due at `step` of a run of `last_step` steps.
pub fn any_due(samplers: &[Sampler], step: u64, last_step: u64) -> bool {
    samplers.iter().any(|s| s.due(step, last_step))
}

/// A sampled series: a probe or a loading diagram.
#[derive(Clone, Debug)]
pub struct Sampler {
    pub name: String,
    pub every: u64,
    pub what: What,
    pub layout: SeriesLayout,
    /// One line for `mdca check`.
    pub description: String,
}

/// Samples of one series, handed to the writer thread.
#[derive(Debug)]
pub struct Block {
    pub series: usize,
    pub steps: Vec<i64>,
    pub times: Vec<f64>,
    /// Per element: samples × values per sample, sample-major.
    pub values: Vec<Vec<f64>>,
}

/// A probe request that does not fit the scenario or the lattice: the scenario key it is
/// about and what is wrong. Its own type so that probes does not depend on scenario, which
/// turns it into a `ScenarioError` with the same key and message.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeError {
    pub key: String,
    pub message: String,
}

impl ProbeError {
    fn at(key: impl Into<String>, message: impl Into<String>) -> Self {
        ProbeError {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for ProbeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}`: {}", self.key, self.message)
    }
}

impl std::error::Error for ProbeError {}

/// Most points (receivers, or points of a line with `n`) one probe may have: each costs
/// about 100 bytes to resolve and a row in every sample.
pub const MAX_PROBE_POINTS: usize = 10_000_000;

/// Refuse probes with more points than `MAX_PROBE_POINTS`, before anything is allocated.
pub fn check_request_counts(requests: &[ProbeRequest]) -> Result<(), ProbeError> {
    for r in requests {
        let (key, n) = match &r.shape {
            ProbeShape::Points(p) => (format!("{}.points", r.key), p.len()),
            ProbeShape::Line { n: Some(n), .. } => (format!("{}.n", r.key), *n),
            _ => continue,
        };
        if n > MAX_PROBE_POINTS {
            return Err(ProbeError::at(
                key,
                format!("{n} points is more than a probe may have ({MAX_PROBE_POINTS})"),
            ));
        }
    }
    Ok(())
}

/// Rows (sampled automata) of a probe, estimated before the lattice exists: exact for
/// points, an upper bound for a plane (a full layer) and a line without `n` (the longest
/// row of the grid, twice on the alternating packings).
pub fn estimate_rows(req: &ProbeRequest, spec: &crate::lattice::LatticeSpec) -> u64 {
    let nodes: u64 = spec.layers.iter().map(|&n| n as u64).product();
    match &req.shape {
        ProbeShape::Points(p) => p.len() as u64,
        ProbeShape::Line { n: Some(n), .. } => *n as u64,
        ProbeShape::Line { n: None, .. } => {
            let longest = spec.layers.iter().copied().max().unwrap_or(1) as u64;
            longest * if spec.packing.alternating() { 2 } else { 1 }
        }
        ProbeShape::Plane { axis, .. } => nodes / spec.layers[*axis].max(1) as u64,
    }
}

/// Bytes a probe holds at most: its automata, fixed data and points (about 100 bytes a
/// row), and three sample blocks of the `Sampling` buffers (values are captured as f64).
pub fn estimate_request_bytes(
    req: &ProbeRequest,
    spec: &crate::lattice::LatticeSpec,
    steps: u64,
    frame_every: u64,
) -> u64 {
    let rows = estimate_rows(req, spec);
    let comps: u64 = req.fields.iter().map(|f| f.components() as u64).sum();
    let sample = 16 + rows * comps * 8;
    let between = frame_every / req.every + 2;
    let by_bytes = (BLOCK_BYTES as u64 / sample).max(1);
    let capacity = between
        .min(sample_count(steps, req.every))
        .min(by_bytes)
        .max(1);
    100 * rows + 3 * capacity * sample
}

/// Number of samples of a series over a run of `steps` steps: step 0, every `every`, the last.
pub fn sample_count(steps: u64, every: u64) -> u64 {
    steps / every + 1 + u64::from(!steps.is_multiple_of(every))
}

fn fmt_point(p: DVec3) -> String {
    format!("({:.6e}, {:.6e}, {:.6e})", p.x, p.y, p.z)
}

const AXES: [&str; 3] = ["x", "y", "z"];

fn probe_layout(
    req: &ProbeRequest,
    lat: &Lattice,
    automata: &[u32],
    points: Option<&[DVec3]>,
    kind: &str,
    dt: f64,
    extra: Vec<(String, AttrValue)>,
) -> SeriesLayout {
    let n = automata.len();
    let x0: Vec<f64> = automata
        .iter()
        .flat_map(|&i| lat.positions[i as usize].to_array())
        .collect();
    let mut fixed = vec![
        (
            "automaton".to_string(),
            FixedData::Automata(automata.iter().map(|&i| i as i64).collect()),
        ),
        (
            "initial_position".to_string(),
            FixedData::Float {
                data: x0,
                shape: vec![n, 3],
                unit: "m",
            },
        ),
    ];
    if let Some(p) = points {
        let dist = p
            .iter()
            .zip(automata)
            .map(|(q, &i)| (lat.positions[i as usize] - *q).length())
            .collect();
        fixed.push((
            "point".to_string(),
            FixedData::Float {
                data: p.iter().flat_map(|q| q.to_array()).collect(),
                shape: vec![n, 3],
                unit: "m",
            },
        ));
        fixed.push((
            "distance".to_string(),
            FixedData::Float {
                data: dist,
                shape: vec![n],
                unit: "m",
            },
        ));
    }
    let mut attrs = vec![
        ("type".to_string(), AttrValue::Text(kind.to_string())),
        (
            "fields".to_string(),
            AttrValue::Text(
                req.fields
                    .iter()
                    .map(|f| f.name())
                    .collect::<Vec<_>>()
                    .join(" "),
            ),
        ),
        ("every".to_string(), AttrValue::Int(req.every as i64)),
        (
            "interval".to_string(),
            AttrValue::Float(req.every as f64 * dt),
        ),
        ("particles_group".to_string(), AttrValue::ParticlesGroup),
    ];
    attrs.extend(extra);
    SeriesLayout {
        name: req.name.clone(),
        rows: Some(n),
        elements: req
            .fields
            .iter()
            .map(|&f| ElementLayout {
                name: f.name(),
                unit: f.unit(),
                comps: f.components(),
                f32: req.f32,
                components: (f == Field::Stress).then_some("xx yy zz xy xz yz (symmetric part)"),
            })
            .collect(),
        fixed,
        attrs,
        samples: None,
    }
}

fn check_inside(key: &str, p: DVec3, lat: &Lattice) -> Result<(), ProbeError> {
    let d = lat.size;
    let inside = (0..3).all(|a| p[a] >= lat.box_lo[a] - d && p[a] <= lat.box_hi[a] + d);
    if inside {
        Ok(())
    } else {
        Err(ProbeError::at(
            key,
            format!(
                "the point {} m is outside the specimen box ({:e}..{:e}, {:e}..{:e}, {:e}..{:e}) m",
                fmt_point(p),
                lat.box_lo.x,
                lat.box_hi.x,
                lat.box_lo.y,
                lat.box_hi.y,
                lat.box_lo.z,
                lat.box_hi.z
            ),
        ))
    }
}

/// Resolve a probe on the lattice: which automata it samples.
pub fn resolve_probe(req: &ProbeRequest, lat: &Lattice, dt: f64) -> Result<Sampler, ProbeError> {
    let h = lat.packing.layer_spacing(lat.size);
    let x = &lat.positions[..lat.n_real];
    let (automata, layout, description) = match &req.shape {
        ProbeShape::Points(points) => {
            for (j, p) in points.iter().enumerate() {
                check_inside(&format!("{}.points[{j}]", req.key), *p, lat)?;
            }
            let automata: Vec<u32> = points.iter().map(|&p| lat.nearest(p)).collect();
            let layout = probe_layout(req, lat, &automata, Some(points), "points", dt, vec![]);
            let worst = points
                .iter()
                .zip(&automata)
                .map(|(p, &i)| (x[i as usize] - *p).length())
                .fold(0.0, f64::max);
            let list: Vec<String> = automata
                .iter()
                .take(4)
                .map(|&i| format!("#{i} at {}", fmt_point(x[i as usize])))
                .collect();
            let d = format!(
                "{} receivers ({}{}), farthest {:.3e} m from its point",
                automata.len(),
                list.join(", "),
                if automata.len() > 4 { ", ..." } else { "" },
                worst
            );
            (automata, layout, d)
        }
        ProbeShape::Line { from, to, n } => {
            check_inside(&format!("{}.from", req.key), *from, lat)?;
            check_inside(&format!("{}.to", req.key), *to, lat)?;
            match n {
                Some(n) => {
                    let pts: Vec<DVec3> = (0..*n)
                        .map(|k| *from + (*to - *from) * (k as f64 / (*n - 1) as f64))
                        .collect();
                    let automata: Vec<u32> = pts.iter().map(|&p| lat.nearest(p)).collect();
                    let mut distinct = automata.clone();
                    distinct.sort_unstable();
                    distinct.dedup();
                    let layout = probe_layout(
                        req,
                        lat,
                        &automata,
                        Some(&pts),
                        "line",
                        dt,
                        vec![
                            ("from".into(), AttrValue::Text(fmt_point(*from))),
                            ("to".into(), AttrValue::Text(fmt_point(*to))),
                        ],
                    );
                    let d = format!(
                        "{n} points from {} to {} m, nearest automata ({} distinct)",
                        fmt_point(*from),
                        fmt_point(*to),
                        distinct.len()
                    );
                    (automata, layout, d)
                }
                None => {
                    // A square tube of side h about the segment, aligned with the lattice axes:
                    // |offset_a| ≤ h/2 in every axis from the nearest point of the segment.
                    let seg = *to - *from;
                    let l2 = seg.length_squared();
                    let tol = 1e-9 * h;
                    let mut picked: Vec<(f64, u32)> = x
                        .iter()
                        .enumerate()
                        .filter_map(|(i, p)| {
                            let t = ((*p - *from).dot(seg) / l2).clamp(0.0, 1.0);
                            let off = *p - (*from + seg * t);
                            (off.abs().max_element() <= 0.5 * h + tol).then_some((t, i as u32))
                        })
                        .collect();
                    if picked.is_empty() {
                        let i = lat.nearest(*from);
                        return Err(ProbeError::at(
                            format!("{}.from", req.key),
                            format!(
                                "no automaton lies within half a layer ({:.3e} m) of the segment; the automaton nearest to `from` is at {} m: move the line onto a row of automata or give `n`",
                                0.5 * h,
                                fmt_point(x[i as usize])
                            ),
                        ));
                    }
                    picked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                    let automata: Vec<u32> = picked.iter().map(|p| p.1).collect();
                    let layout = probe_layout(
                        req,
                        lat,
                        &automata,
                        None,
                        "line",
                        dt,
                        vec![
                            ("from".into(), AttrValue::Text(fmt_point(*from))),
                            ("to".into(), AttrValue::Text(fmt_point(*to))),
                        ],
                    );
                    let d = format!(
                        "{} automata within half a layer of the segment {} to {} m",
                        automata.len(),
                        fmt_point(*from),
                        fmt_point(*to)
                    );
                    (automata, layout, d)
                }
            }
        }
        ProbeShape::Plane { axis, at } => {
            let a = *axis;
            if !(*at >= lat.box_lo[a] - h && *at <= lat.box_hi[a] + h) {
                return Err(ProbeError::at(
                    format!("{}.at", req.key),
                    format!(
                        "{} = {:e} m is outside the specimen ({:e}..{:e} m)",
                        AXES[a], at, lat.box_lo[a], lat.box_hi[a]
                    ),
                ));
            }
            // The layer nearest to the plane; a plane exactly between two layers takes the lower.
            let tol = 1e-9 * h;
            let mut best = (f64::INFINITY, u32::MAX, 0.0);
            for (i, p) in x.iter().enumerate() {
                let d = (p[a] - at).abs();
                let g = lat.grid[i][a];
                if d < best.0 - tol || (d <= best.0 + tol && g < best.1) {
                    best = (d, g, p[a]);
                }
            }
            let automata: Vec<u32> = (0..lat.n_real)
                .filter(|&i| lat.grid[i][a] == best.1)
                .map(|i| i as u32)
                .collect();
            let layout = probe_layout(
                req,
                lat,
                &automata,
                None,
                "plane",
                dt,
                vec![
                    ("axis".into(), AttrValue::Text(AXES[a].into())),
                    ("at".into(), AttrValue::Float(*at)),
                    ("layer_coordinate".into(), AttrValue::Float(best.2)),
                    ("layer_index".into(), AttrValue::Int(best.1 as i64)),
                ],
            );
            let d = format!(
                "{} automata of layer {} at {} = {:.6e} m (nearest to {} = {:e} m)",
                automata.len(),
                best.1,
                AXES[a],
                best.2,
                AXES[a],
                at
            );
            (automata, layout, d)
        }
    };
    Ok(Sampler {
        name: req.name.clone(),
        every: req.every,
        what: What::Probe(Probe {
            automata,
            fields: req.fields.clone(),
        }),
        layout,
        description,
    })
}

/// A loading diagram to record, before ownership is resolved.
#[derive(Clone, Debug)]
pub struct LayerRequest {
    /// `boundary_<face>` or `load_<k>`.
    pub name: String,
    /// "fixed", "velocity" or "free".
    pub condition: &'static str,
    pub automata: Vec<u32>,
    pub reaction: Reaction,
    /// Axis and side when the target is a face.
    pub face: Option<(usize, usize)>,
}

/// Loading diagrams of constrained and free layers. An automaton held by several constraints
/// belongs to the one applied last (`Constraints::apply`: prescribed motions in order after
/// the fixed layers); free faces leave out constrained automata.
pub fn resolve_layers(
    requests: &[LayerRequest],
    lat: &Lattice,
    sys: &System,
    every: u64,
    dt: f64,
) -> Vec<Sampler> {
    // Owner of each constrained automaton: index into `requests`.
    let mut owner = vec![usize::MAX; lat.n_real];
    for pass in [0, 1] {
        for (k, r) in requests.iter().enumerate() {
            let applies = matches!(
                (pass, r.reaction),
                (0, Reaction::Fixed) | (1, Reaction::Prescribed(_))
            );
            if !applies {
                continue;
            }
            for &i in &r.automata {
                let o = &mut owner[i as usize];
                // Among fixed layers the first keeps the automaton; prescribed ones override.
                if pass == 1 || *o == usize::MAX {
                    *o = k;
                }
            }
        }
    }
    let weight = |i: u32| sys.automaton_weight(i);
    let extent = lat.box_hi - lat.box_lo;
    let mut out = Vec::new();
    for (k, r) in requests.iter().enumerate() {
        let automata: Vec<u32> = r
            .automata
            .iter()
            .copied()
            .filter(|&i| match r.reaction {
                Reaction::None => owner[i as usize] == usize::MAX,
                _ => owner[i as usize] == k,
            })
            .collect();
        if automata.is_empty() {
            continue;
        }
        let weights: Vec<f64> = automata.iter().map(|&i| weight(i)).collect();
        let mut fixed = vec![(
            "automaton".to_string(),
            FixedData::Automata(automata.iter().map(|&i| i as i64).collect()),
        )];
        let mut attrs = vec![
            (
                "condition".to_string(),
                AttrValue::Text(r.condition.to_string()),
            ),
            ("every".to_string(), AttrValue::Int(every as i64)),
            ("interval".to_string(), AttrValue::Float(every as f64 * dt)),
            ("particles_group".to_string(), AttrValue::ParticlesGroup),
        ];
        let mut area_note = String::new();
        if let Some((a, s)) = r.face {
            // 2D models are per unit thickness: the face "area" is its length times 1 m.
            let area = if lat.packing.is_2d() {
                extent[1 - a]
            } else {
                let (b, c) = ((a + 1) % 3, (a + 2) % 3);
                extent[b] * extent[c]
            };
            let mut normal = [0.0; 3];
            normal[a] = if s == 0 { -1.0 } else { 1.0 };
            fixed.push((
                "area".to_string(),
                FixedData::Float {
                    data: vec![area],
                    shape: vec![],
                    unit: "m+2",
                },
            ));
            fixed.push((
                "outward_normal".to_string(),
                FixedData::Float {
                    data: normal.to_vec(),
                    shape: vec![3],
                    unit: "",
                },
            ));
            attrs.push((
                "face".to_string(),
                AttrValue::Text(format!("{}_{}", AXES[a], ["min", "max"][s])),
            ));
            area_note = format!(", area {area:.6e} m^2");
        }
        let mut elements = Vec::new();
        if r.reaction != Reaction::None {
            elements.push(ElementLayout {
                name: "force",
                // 2D forces are per unit thickness.
                unit: if lat.packing.is_2d() { "N m-1" } else { "N" },
                comps: 3,
                f32: false,
                components: Some("force of the boundary on the body (x y z)"),
            });
        }
        elements.push(ElementLayout {
            name: "displacement",
            unit: "m",
            comps: 3,
            f32: false,
            components: Some("mean displacement of the layer (x y z)"),
        });
        let description = format!(
            "{} layer of {} automata{}{}",
            r.condition,
            automata.len(),
            if automata.len() < r.automata.len() {
                format!(
                    " ({} shared with other constraints left out)",
                    r.automata.len() - automata.len()
                )
            } else {
                String::new()
            },
            area_note
        );
        out.push(Sampler {
            name: r.name.clone(),
            every,
            what: What::Layer(Layer {
                automata,
                weights,
                reaction: r.reaction,
            }),
            layout: SeriesLayout {
                name: r.name.clone(),
                rows: None,
                elements,
                fixed,
                attrs,
                samples: None,
            },
            description,
        });
    }
    out
}

/// One row of a field for automaton i.
#[inline]
fn field_row(sys: &System, f: Field, i: usize, row: &mut [f64]) {
    let v = match f {
        Field::Position => sys.pos.get(i),
        Field::Velocity => sys.vel.get(i),
        Field::AngularVelocity => sys.omega.get(i),
        Field::Rotation => sys.theta.get(i),
        Field::Displacement => sys.pos.get(i) - sys.pos0.get(i),
        Field::Stress => {
            row.copy_from_slice(&observables::symmetric_stress(sys, i));
            return;
        }
    };
    row.copy_from_slice(&v.to_array());
}

/// Rows per task of the parallel fill of large probes.
const PAR_ROWS: usize = 2048;

impl Sampler {
    /// Append one sample of every element (values only) to `values`.
    pub fn capture(&self, sim: &Simulation, values: &mut [Vec<f64>]) {
        let sys = &sim.sys;
        match &self.what {
            What::Probe(p) => {
                for (e, &f) in p.fields.iter().enumerate() {
                    let c = f.components();
                    let v = &mut values[e];
                    let start = v.len();
                    // Within the reserved capacity: no allocation.
                    v.resize(start + p.automata.len() * c, 0.0);
                    let rows = &mut v[start..];
                    if p.automata.len() >= 2 * PAR_ROWS {
                        rows.par_chunks_mut(c)
                            .zip(p.automata.par_iter())
                            .with_min_len(PAR_ROWS)
                            .for_each(|(row, &i)| field_row(sys, f, i as usize, row));
                    } else {
                        for (row, &i) in rows.chunks_mut(c).zip(&p.automata) {
                            field_row(sys, f, i as usize, row);
                        }
                    }
                }
            }
            What::Layer(l) => {
                let (force, disp) = layer_sample(sim, l);
                let mut e = 0;
                if l.reaction != Reaction::None {
                    values[0].extend_from_slice(&force.to_array());
                    e = 1;
                }
                values[e].extend_from_slice(&disp.to_array());
            }
        }
    }
}

/// Reaction force (module docs) and weighted mean displacement of a layer at the current step.
pub fn layer_sample(sim: &Simulation, l: &Layer) -> (DVec3, DVec3) {
    let sys = &sim.sys;
    // `mask`: the components the constraint prescribes; a roller grip exerts no force along
    // its free components.
    let (acc, mask) = match l.reaction {
        Reaction::Prescribed(k) => {
            let p = &sim.constraints.prescribed[k];
            let (t, dt) = (sim.time, sim.dt);
            let acc = if sim.step == 0 {
                (p.value_at(t + 0.5 * dt) - p.value_at(t)) / (0.5 * dt)
            } else {
                (p.value_at(t + 0.5 * dt) - p.value_at(t - 0.5 * dt)) / dt
            };
            let [x, y, z] = p.components.map(|c| if c { 1.0 } else { 0.0 });
            (acc, DVec3::new(x, y, z))
        }
        _ => (DVec3::ZERO, DVec3::ONE),
    };
    let mut force = DVec3::ZERO;
    let mut disp = DVec3::ZERO;
    let mut wsum = 0.0;
    for (&i, &w) in l.automata.iter().zip(&l.weights) {
        let i = i as usize;
        disp += (sys.pos.get(i) - sys.pos0.get(i)) * w;
        wsum += w;
        if l.reaction != Reaction::None {
            force += (acc / sys.inv_mass[i] - sys.force.get(i)) * w;
        }
    }
    (force * mask, disp / wsum)
}

/// Bytes of sample buffers per series at most (a block is sent when full).
const BLOCK_BYTES: usize = 8 << 20;

/// The series of a run and their buffers.
pub struct Sampling {
    samplers: Vec<Sampler>,
    last_step: u64,
    capacity: Vec<usize>,
    current: Vec<Block>,
    spare: Vec<Vec<Block>>,
    /// Scratch of `due_mask`.
    due: Vec<bool>,
}

impl Sampling {
    /// Buffers for a run of `last_step` steps with frames every `frame_every` steps: a block
    /// holds the samples between two frames (bounded by 8 MiB).
    pub fn new(samplers: Vec<Sampler>, last_step: u64, frame_every: u64) -> Self {
        let capacity: Vec<usize> = samplers
            .iter()
            .map(|s| {
                let between = frame_every / s.every + 2;
                let total = sample_count(last_step, s.every);
                let by_bytes = (BLOCK_BYTES / s.layout.sample_bytes()).max(1) as u64;
                between.min(total).min(by_bytes).max(1) as usize
            })
            .collect();
        let mut sampling = Sampling {
            spare: samplers.iter().map(|_| Vec::new()).collect(),
            due: vec![false; samplers.len()],
            current: Vec::new(),
            samplers,
            last_step,
            capacity,
        };
        sampling.current = (0..sampling.samplers.len())
            .map(|k| sampling.new_block(k))
            .collect();
        sampling
    }

    fn new_block(&self, k: usize) -> Block {
        let cap = self.capacity[k];
        let l = &self.samplers[k].layout;
        Block {
            series: k,
            steps: Vec::with_capacity(cap),
            times: Vec::with_capacity(cap),
            values: (0..l.elements.len())
                .map(|e| Vec::with_capacity(cap * l.values_per_sample(e)))
                .collect(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.samplers.is_empty()
    }

    pub fn samplers(&self) -> &[Sampler] {
        &self.samplers
    }

    /// Whether a series is due at `step`.
    pub fn due(&self, step: u64) -> bool {
        any_due(&self.samplers, step, self.last_step)
    }

    /// Which samplers are due at `step`, in their order.
    pub fn due_mask(&mut self, step: u64) -> &[bool] {
        for (d, s) in self.due.iter_mut().zip(&self.samplers) {
            *d = s.due(step, self.last_step);
        }
        &self.due
    }

    /// Capture every series due at the current step. Returns whether a block is full.
    pub fn sample(&mut self, sim: &Simulation) -> bool {
        let step = sim.step;
        let mut full = false;
        for (k, s) in self.samplers.iter().enumerate() {
            if !s.due(step, self.last_step) {
                continue;
            }
            let b = &mut self.current[k];
            if b.steps.last() == Some(&(step as i64)) {
                continue;
            }
            b.steps.push(step as i64);
            b.times.push(sim.time);
            s.capture(sim, &mut b.values);
            full |= b.steps.len() >= self.capacity[k];
        }
        full
    }

    /// Hand over the blocks that hold samples (only the full ones with `only_full`).
    pub fn drain<E>(
        &mut self,
        only_full: bool,
        mut send: impl FnMut(Block) -> Result<(), E>,
    ) -> Result<(), E> {
        for k in 0..self.current.len() {
            let n = self.current[k].steps.len();
            if n == 0 || (only_full && n < self.capacity[k]) {
                continue;
            }
            let fresh = match self.spare[k].pop() {
                Some(b) => b,
                None => self.new_block(k),
            };
            let full = std::mem::replace(&mut self.current[k], fresh);
            send(full)?;
        }
        Ok(())
    }

    /// Take back an emptied block for reuse.
    pub fn recycle(&mut self, mut b: Block) {
        let k = b.series;
        if k >= self.spare.len() || self.spare[k].len() >= 4 {
            return;
        }
        b.steps.clear();
        b.times.clear();
        b.values.iter_mut().for_each(Vec::clear);
        self.spare[k].push(b);
    }
}
