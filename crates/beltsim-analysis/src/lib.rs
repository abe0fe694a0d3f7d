//! # beltsim-analysis
//!
//! Analyses of the model rather than studies of the belt: a scene's derived numbers and
//! stability margins ([`check`]), error against run time (statistical and integration error,
//! [`convergence`]), and the kernel's speed ([`bench`]). Each runs in one process, with threads
//! where seeds are independent.

#![forbid(unsafe_code)]

pub mod bench;
pub mod check;
pub mod convergence;
pub mod error;

pub use error::{AnalysisError, AnalysisResult};

/// Default number of concurrent threads: the number of cores.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}
