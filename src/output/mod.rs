//! Output: H5MD files written from a dedicated thread (`h5md`), and the frames captured
//! from the state. docs/output.md describes the layout for users.

pub mod h5md;
#[cfg(feature = "mpi")]
pub mod mpio;
pub mod target;
pub mod template;
pub mod xdmf;

use crate::energy::Books;
use crate::observables::{self, Energies};
use crate::system::System;
use rayon::prelude::*;
use std::path::PathBuf;

/// A per-automaton time series.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    Position,
    Velocity,
    AngularVelocity,
    Rotation,
    Displacement,
    Stress,
}

impl Field {
    pub fn name(self) -> &'static str {
        match self {
            Field::Position => "position",
            Field::Velocity => "velocity",
            Field::AngularVelocity => "angular_velocity",
            Field::Rotation => "rotation",
            Field::Displacement => "displacement",
            Field::Stress => "stress",
        }
    }
    pub fn unit(self) -> &'static str {
        match self {
            Field::Position | Field::Displacement => "m",
            Field::Velocity => "m s-1",
            Field::AngularVelocity => "rad s-1",
            Field::Rotation => "rad",
            Field::Stress => "Pa",
        }
    }
    /// Components per automaton (stress: xx, yy, zz, xy, xz, yz of the symmetric part).
    pub fn components(self) -> usize {
        match self {
            Field::Stress => 6,
            _ => 3,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct OutputSettings {
    pub file: PathBuf,
    /// Steps between frames.
    pub every: u64,
    pub fields: Vec<Field>,
    /// Store fields other than position as f64 (else f32).
    pub f64_fields: bool,
    pub f64_position: bool,
    pub compression: bool,
    pub mdanalysis_compat: bool,
    /// Write the file for single-writer/multiple-reader access (SWMR), so that h5py can read
    /// it while the run goes on (`output.live`).
    pub live: bool,
}

impl OutputSettings {
    pub fn is_f64(&self, f: Field) -> bool {
        if f == Field::Position {
            self.f64_position
        } else {
            self.f64_fields
        }
    }
    /// Factor from metres to the length unit of the file: the MDAnalysis mode writes
    /// nanometres, the smallest-scaled length its reader knows in common with SI.
    pub fn length_scale(&self) -> f64 {
        if self.mdanalysis_compat { 1e9 } else { 1.0 }
    }
    /// Bytes of one frame of the per-automaton fields.
    pub fn frame_bytes(&self, n: usize) -> usize {
        self.fields
            .iter()
            .map(|&f| n * f.components() * if self.is_f64(f) { 8 } else { 4 })
            .sum()
    }
}

/// Flattened values of one field.
#[derive(Clone, Debug)]
pub enum FieldData {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// Observables sampled with every frame (the last four are the `energy::Books`); "" is
/// dimensionless.
pub const OBSERVABLES: [(&str, &str); 8] = [
    ("kinetic_energy", "J"),
    ("rotational_energy", "J"),
    ("elastic_energy", "J"),
    ("total_energy", "J"),
    ("external_work", "J"),
    ("dissipated_work", "J"),
    ("shadow_correction", "J"),
    ("max_bond_strain", ""),
];

/// One output frame.
#[derive(Clone, Debug)]
pub struct Frame {
    pub step: u64,
    pub time: f64,
    pub fields: Vec<FieldData>,
    pub observables: [f64; 8],
}

fn flatten(
    n: usize,
    c: usize,
    f64_out: bool,
    value: impl Fn(usize, usize) -> f64 + Sync,
) -> FieldData {
    if f64_out {
        let mut v = vec![0.0f64; n * c];
        v.par_chunks_mut(c)
            .enumerate()
            .for_each(|(i, row)| (0..c).for_each(|k| row[k] = value(i, k)));
        FieldData::F64(v)
    } else {
        let mut v = vec![0.0f32; n * c];
        v.par_chunks_mut(c)
            .enumerate()
            .for_each(|(i, row)| (0..c).for_each(|k| row[k] = value(i, k) as f32));
        FieldData::F32(v)
    }
}

/// The first n vectors of `a` (minus those of `b`, if given) times `scale` as rows of 3
/// values, in the buffer of `spare` when it fits.
fn interleave(
    n: usize,
    wide: bool,
    a: &crate::soa::Soa3,
    b: Option<&crate::soa::Soa3>,
    scale: f64,
    spare: Option<FieldData>,
) -> FieldData {
    const ROWS: usize = 4096;
    let comps = |k: usize| -> (&[f64], Option<&[f64]>) {
        (&a.component(k)[..n], b.map(|b| &b.component(k)[..n]))
    };
    let (cx, cy, cz) = (comps(0), comps(1), comps(2));
    // A scale of 1 leaves every bit as it is.
    let value = |c: &(&[f64], Option<&[f64]>), i: usize| match c.1 {
        Some(b) => (c.0[i] - b[i]) * scale,
        None => c.0[i] * scale,
    };
    macro_rules! fill {
        ($t:ty, $spare:expr) => {{
            let mut v = match $spare {
                Some(v) if v.len() == 3 * n => v,
                _ => vec![0.0 as $t; 3 * n],
            };
            v.par_chunks_mut(3 * ROWS).enumerate().for_each(|(k, out)| {
                let first = k * ROWS;
                for (r, row) in out.chunks_exact_mut(3).enumerate() {
                    let i = first + r;
                    row[0] = value(&cx, i) as $t;
                    row[1] = value(&cy, i) as $t;
                    row[2] = value(&cz, i) as $t;
                }
            });
            v
        }};
    }
    if wide {
        let spare = match spare {
            Some(FieldData::F64(v)) => Some(v),
            _ => None,
        };
        FieldData::F64(fill!(f64, spare))
    } else {
        let spare = match spare {
            Some(FieldData::F32(v)) => Some(v),
            _ => None,
        };
        FieldData::F32(fill!(f32, spare))
    }
}

/// The frame fields of the automata `slots` of `sys`, in that order: the values that
/// `capture_into` gives them, bit for bit (a rank of a decomposed run writes its own rows).
pub fn capture_rows(sys: &System, settings: &OutputSettings, slots: &[u32]) -> Vec<FieldData> {
    let length = settings.length_scale();
    settings
        .fields
        .iter()
        .map(|&f| {
            let c = f.components();
            let value = |k: usize, comp: usize| -> f64 {
                let i = slots[k] as usize;
                match f {
                    Field::Position => sys.pos.component(comp)[i] * length,
                    Field::Velocity => sys.vel.component(comp)[i] * 1.0,
                    Field::AngularVelocity => sys.omega.component(comp)[i] * 1.0,
                    Field::Rotation => sys.theta.component(comp)[i] * 1.0,
                    Field::Displacement => {
                        (sys.pos.component(comp)[i] - sys.pos0.component(comp)[i]) * length
                    }
                    Field::Stress => observables::symmetric_stress(sys, i)[comp],
                }
            };
            flatten(slots.len(), c, settings.is_f64(f), value)
        })
        .collect()
}

/// Capture a frame of the real automata.
pub fn capture(
    sys: &System,
    settings: &OutputSettings,
    step: u64,
    time: f64,
    books: &Books,
) -> Frame {
    let e = observables::energies(sys);
    capture_into(sys, settings, step, time, books, &e, None, None)
}

/// Capture a frame with the energies `e` of the current state, reusing the buffers of a
/// written one. With `rows`, the fields hold only those automata (ascending; rank 0 of a
/// decomposed run writes its own rows, `capture_rows`).
#[allow(clippy::too_many_arguments)]
pub fn capture_into(
    sys: &System,
    settings: &OutputSettings,
    step: u64,
    time: f64,
    books: &Books,
    e: &Energies,
    spare: Option<Frame>,
    rows: Option<&[u32]>,
) -> Frame {
    let observables = [
        e.kinetic,
        e.rotational,
        e.elastic,
        e.total(),
        books.external_work,
        books.dissipated_work,
        books.shadow_correction,
        books.max_bond_strain,
    ];
    if let Some(rows) = rows {
        return Frame {
            step,
            time,
            fields: capture_rows(sys, settings, rows),
            observables,
        };
    }
    let n = sys.n_real;
    let length = settings.length_scale();
    let mut spare = spare.map(|f| f.fields.into_iter()).into_iter().flatten();
    let fields = settings
        .fields
        .iter()
        .map(|&f| {
            let spare = spare.next();
            let wide = settings.is_f64(f);
            match f {
                Field::Position => interleave(n, wide, &sys.pos, None, length, spare),
                Field::Velocity => interleave(n, wide, &sys.vel, None, 1.0, spare),
                Field::AngularVelocity => interleave(n, wide, &sys.omega, None, 1.0, spare),
                Field::Rotation => interleave(n, wide, &sys.theta, None, 1.0, spare),
                Field::Displacement => {
                    interleave(n, wide, &sys.pos, Some(&sys.pos0), length, spare)
                }
                Field::Stress => {
                    let s: Vec<[f64; 6]> = (0..n)
                        .into_par_iter()
                        .map(|i| observables::symmetric_stress(sys, i))
                        .collect();
                    flatten(n, 6, wide, |i, k| s[i][k])
                }
            }
        })
        .collect();
    Frame {
        step,
        time,
        fields,
        observables,
    }
}
