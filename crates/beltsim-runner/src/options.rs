//! The options of one `beltsim run` invocation, as the coordinator, the output folder and the
//! Slurm launcher read them.

use std::path::PathBuf;

use beltsim_study::Share;

/// Options of `beltsim run`.
#[derive(Clone, Debug, Default)]
pub struct RunArgs {
    /// Study file (absent with `resume`).
    pub study: Option<PathBuf>,
    /// Resume the study in this folder.
    pub resume: Option<PathBuf>,
    /// Concurrent workers.
    pub jobs: usize,
    /// Output folder (default: the study's `output_dir`, else `out/<name>`).
    pub out: Option<PathBuf>,
    /// Rerun viewer URL to stream to.
    pub connect: Option<String>,
    /// Study profile (e.g. "quick").
    pub profile: Option<String>,
    /// No progress output.
    pub quiet: bool,
    /// Run only this share of the runs (a Slurm array task) and write its partial aggregate
    /// (`partials/task-NNNN.bin`) instead of `results.*`; `None`: the whole study.
    pub share: Option<Share>,
}
