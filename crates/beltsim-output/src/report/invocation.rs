//! The invocations of a study kept in its folder (`invocations.json`): the command line, the
//! working directory, beltsim's version and commit, and when it started and ended, one entry
//! per `beltsim run` or `beltsim aggregate` of the folder, in order.

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::atomic::write_atomic;

/// File name of the invocation list in a study's folder.
pub const INVOCATIONS_FILE: &str = "invocations.json";

/// beltsim's version (the workspace's).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The commit beltsim was built from (`git rev-parse HEAD` at build time), or "unknown".
pub const COMMIT: &str = env!("BELTSIM_COMMIT");

/// One invocation of beltsim on a study folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Invocation {
    /// The command line, program first.
    pub command: Vec<String>,
    /// Working directory it ran in.
    pub cwd: String,
    /// beltsim version.
    pub version: String,
    /// Commit of the build, or "unknown".
    pub commit: String,
    /// Start (s since the Unix epoch).
    pub started_unix_s: f64,
    /// End (s since the Unix epoch).
    pub finished_unix_s: f64,
}

impl Invocation {
    /// Wall time of the invocation (s).
    pub fn wall_s(&self) -> f64 {
        self.finished_unix_s - self.started_unix_s
    }
}

/// Path of the invocation list of `dir`.
pub fn path(dir: &Path) -> PathBuf {
    dir.join(INVOCATIONS_FILE)
}

/// Seconds since the Unix epoch of `t` (0 before it).
pub fn unix_s(t: SystemTime) -> f64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The invocations recorded in `dir` (none when the file is absent).
pub fn read(dir: &Path) -> Result<Vec<Invocation>> {
    let p = path(dir);
    match std::fs::read_to_string(&p) {
        Ok(text) => serde_json::from_str(&text)
            .with_context(|| format!("{}: not a list of invocations", p.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(vec![]),
        Err(e) => Err(e).with_context(|| format!("cannot read {}", p.display())),
    }
}

/// Append this process' invocation, started at `started` and ending now, to `dir`'s list.
pub fn record(dir: &Path, started: SystemTime) -> Result<()> {
    let mut all = read(dir)?;
    all.push(Invocation {
        command: std::env::args().collect(),
        cwd: std::env::current_dir().map_or_else(|_| String::new(), |d| d.display().to_string()),
        version: VERSION.into(),
        commit: COMMIT.into(),
        started_unix_s: unix_s(started),
        finished_unix_s: unix_s(SystemTime::now()),
    });
    let json = serde_json::to_vec_pretty(&all).context("serialise the invocations")?;
    write_atomic(&path(dir), &json)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invocations_append_in_order() {
        let d = tempfile::tempdir().expect("tempdir");
        assert!(read(d.path()).expect("absent is empty").is_empty());
        let t0 = UNIX_EPOCH + std::time::Duration::from_secs(1_000);
        record(d.path(), t0).expect("first");
        record(d.path(), t0 + std::time::Duration::from_secs(5)).expect("second");
        let all = read(d.path()).expect("read");
        assert_eq!(all.len(), 2);
        assert_eq!(all[0].started_unix_s, 1_000.0);
        assert_eq!(all[1].started_unix_s, 1_005.0);
        assert!(all[1].finished_unix_s > all[1].started_unix_s);
        assert_eq!(all[0].version, VERSION);
        assert!(!all[0].command.is_empty());
    }
}
