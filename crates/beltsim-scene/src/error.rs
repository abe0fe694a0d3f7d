//! The error of the scene layer: which file, which key, and why.

/// A scene error: where (file, key) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {key}: {reason}")]
pub struct SceneError {
    /// The scene file (or `--set` for an override).
    pub file: String,
    /// Dotted key, e.g. `belt.frequency_hz`; empty when the file as a whole is at fault.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}
