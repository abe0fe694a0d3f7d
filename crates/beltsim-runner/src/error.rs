//! The failures of the runner's entry points, by what the user should do about them (the
//! binary maps each to an exit code).

/// Why a run, a study or a merge did not succeed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Invalid input: a bad scene or study file, a refused point or time step, an output
    /// folder that holds another study. The message names the file, the key and the reason.
    #[error("{0}")]
    Input(String),
    /// A run stopped by a guard, or a study that ended without all its runs.
    #[error("{0}")]
    Aborted(String),
    /// The study was interrupted by a signal (Ctrl-C or SIGTERM); `--resume` finishes it.
    #[error("study interrupted by {}", .0.name())]
    Interrupted(beltsim_telemetry::StopSignal),
    /// Anything else: I/O, a process that could not start, a corrupt file.
    #[error(transparent)]
    Internal(#[from] anyhow::Error),
}

impl From<beltsim_scene::SceneError> for RunError {
    fn from(e: beltsim_scene::SceneError) -> Self {
        RunError::Input(e.to_string())
    }
}

/// Result of the runner's entry points.
pub type RunResult<T> = Result<T, RunError>;
