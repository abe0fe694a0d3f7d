//! # beltsim-analysis
//!
//! Analyses of the model rather than studies of the belt: a scene's derived numbers and
//! stability margins ([`check`]), error against run time (statistical and integration error,
//! [`convergence`]), and the kernel's speed ([`mod@bench`]). Each runs in one process, with
//! threads where seeds are independent.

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

/// A command line's count of workers or threads: a whole number of at least 1.
pub fn at_least_one(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(e) => Err(format!("not a whole number: {e}")),
    }
}

/// A command line's positive, finite number.
pub fn positive_number(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(v) => Err(format!("must be a positive number, not {v}")),
        Err(e) => Err(format!("not a number: {e}")),
    }
}
