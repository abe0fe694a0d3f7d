//! The one way beltsim writes a file that others read while it runs: to a temporary name in the
//! target's folder, then renamed over the target, so that a killed process leaves the whole
//! file or the previous one, never half of it.

use std::path::Path;

use anyhow::{Context, Result};

/// Write `bytes` to `path` through a temporary file (`path` with the extension
/// `partial-PID`) and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension(format!("partial-{}", std::process::id()));
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
}
