//! Pair interaction laws. Each law lives in its own file with its doc comment, its kernels
//! and its golden-force tests (docs/interaction.md describes them for users).

pub mod kernels;
pub mod mca_elastic;
pub mod reference;

pub use kernels::StepKernels;
pub use mca_elastic::ElasticParams;
