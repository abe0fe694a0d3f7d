//! The error of the scene layer: which file, which key, and why.

/// A scene error: where (file, key) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {}{reason}", key_part(.key))]
pub struct SceneError {
    /// The scene file (or `--set` for an override).
    pub file: String,
    /// Dotted key, e.g. `belt.frequency_hz`; empty when the file as a whole is at fault.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

/// `key: `, or nothing where the file as a whole is at fault.
fn key_part(key: &str) -> String {
    if key.is_empty() {
        String::new()
    } else {
        format!("{key}: ")
    }
}
