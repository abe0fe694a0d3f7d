//! # beltsim-study
//!
//! A study file names a scene, sweep axes (a grid of parameter points) and an ensemble of seeds
//! per point; this crate reads it ([`schema`]), expands it into a [`Plan`] of runs with every
//! point's scene loaded and checked ([`expand`]), splits the runs into [`Share`]s for a job
//! array ([`share`]), and reads and writes the plan file of a study's output folder. It knows
//! nothing of processes, telemetry or results.

#![forbid(unsafe_code)]

pub mod expand;
pub mod plan;
pub mod schema;
pub mod share;

use std::path::{Path, PathBuf};

pub use expand::StudyError;
pub use plan::{describe, Plan, Point, RunSpec};
pub use schema::{Axis, ProfileSpec, StudyFile, StudyMeta, Target};
pub use share::{in_share, Share};

/// File name of the expanded plan in a study's output folder.
pub const PLAN_FILE: &str = "plan.json";

/// A plan file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum PlanFileError {
    /// The file is missing or unreadable.
    #[error("cannot read {} (is this a study output folder?): {cause}", path.display())]
    Read {
        /// `DIR/plan.json`.
        path: PathBuf,
        /// Why (in the message, not a source: an error chain would print it twice).
        cause: std::io::Error,
    },
    /// The folder is a single run's (`beltsim run-one`): its `result.json`, no plan.
    #[error(
        "{}: a run-one folder (result.json, no plan.json), not a study's: the study commands \
         (run --resume, aggregate, report) take a study's output folder; `beltsim run-one ... \
         --figures` draws a single run's figures",
        dir.display()
    )]
    RunOneFolder {
        /// The folder.
        dir: PathBuf,
    },
    /// The file is not a plan of this beltsim.
    #[error("{}: not a study plan: {cause}", path.display())]
    Parse {
        /// `DIR/plan.json`.
        path: PathBuf,
        /// Why (in the message, not a source: an error chain would print it twice).
        cause: serde_json::Error,
    },
}

/// Read the plan of the study in `dir`.
pub fn load_plan(dir: &Path) -> Result<Plan, PlanFileError> {
    let path = dir.join(PLAN_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(_) if !path.exists() && dir.join("result.json").is_file() => {
            return Err(PlanFileError::RunOneFolder {
                dir: dir.to_path_buf(),
            })
        }
        Err(cause) => return Err(PlanFileError::Read { path, cause }),
    };
    serde_json::from_str(&text).map_err(|cause| PlanFileError::Parse { path, cause })
}

/// The bytes of `plan.json` for `plan` (pretty JSON).
pub fn plan_bytes(plan: &Plan) -> Result<Vec<u8>, serde_json::Error> {
    serde_json::to_vec_pretty(plan)
}

/// Identity of the plan in `dir`: the 64-bit FNV-1a digest of the bytes of its `plan.json`
/// (written once when the study is prepared, never rewritten).
pub fn plan_digest(dir: &Path) -> Result<u64, PlanFileError> {
    let path = dir.join(PLAN_FILE);
    let bytes = std::fs::read(&path).map_err(|cause| PlanFileError::Read {
        path: path.clone(),
        cause,
    })?;
    Ok(fnv1a(&bytes))
}

/// 64-bit FNV-1a of `bytes`.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}
