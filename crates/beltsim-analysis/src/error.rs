//! The failures of the analyses, by what the user should do about them (the binary maps each
//! to an exit code).

/// Why an analysis did not succeed.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// Invalid input: a bad scene or study file, a refused time step. The message names the
    /// file, the key and the reason.
    #[error("{0}")]
    Input(String),
    /// Anything else: I/O, a run that aborted where the analysis needs it.
    #[error(transparent)]
    Internal(#[from] anyhow::Error),
}

impl From<beltsim_scene::SceneError> for AnalysisError {
    fn from(e: beltsim_scene::SceneError) -> Self {
        AnalysisError::Input(e.to_string())
    }
}

/// Result of the analyses.
pub type AnalysisResult<T> = Result<T, AnalysisError>;
