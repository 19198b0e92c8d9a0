// Axis loops (for a in 0..3) index several arrays at once; iterators would obscure them.
#![allow(clippy::needless_range_loop)]

//! mdca: the movable cellular automaton (MCA) method for waves and deformation in solids.
//! The engine is a library over flat arrays; the `mdca` binary is a thin CLI.

pub mod bench;
pub mod boundary;
pub mod checkpoint;
pub mod counters;
pub mod damping;
pub mod domain;
pub mod energy;
pub mod exact_sum;
pub mod integrator;
pub mod interaction;
pub mod lattice;
pub mod loading;
pub mod material;
pub mod messages;
pub mod observables;
pub mod output;
pub mod probes;
pub mod provenance;
pub mod report;
pub mod rotation;
pub mod run;
pub mod scenario;
pub mod simd;
pub mod soa;
pub mod surface;
pub mod system;
pub mod units;
