//! Pair interaction laws. Each law lives in its own file with its doc comment, its kernels
//! and its golden-force tests. The law is stated in docs/theory.md; what mdca implements is in
//! docs/physics-notes.md ("The pair law").

pub mod kernels;
pub mod mca_elastic;
pub mod reference;

pub use kernels::StepKernels;
pub use mca_elastic::ElasticParams;
