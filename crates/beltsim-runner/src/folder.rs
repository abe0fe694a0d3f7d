//! A study's output folder: its plan (written once; a folder that holds another study's plan
//! is refused) and the telemetry identity of each invocation, kept so that a resumed study can
//! clean up what a killed one left in shared memory.

use std::path::PathBuf;

use anyhow::Context;
use beltsim_output::atomic::write_atomic;
use beltsim_study::{load_plan, plan_bytes, Plan, PLAN_FILE};
use serde::{Deserialize, Serialize};

use crate::error::{RunError, RunResult};
use crate::options::RunArgs;

/// Telemetry identity of one invocation, kept in the output folder so that a resumed study can
/// clean up what a killed one left in shared memory.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct TelemetryInfo {
    /// iceoryx2 service prefix of the invocation.
    pub prefix: String,
    /// Random tag every message of the invocation carries.
    pub tag: u64,
    /// Process id of its coordinator.
    pub pid: u32,
}

/// A tag distinct across invocations: SplitMix64 of the time and the pid.
pub(crate) fn unique_tag() -> u64 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mut state = t ^ (u64::from(std::process::id()) << 32);
    beltsim_physics::rng::splitmix64(&mut state)
}

/// Prepare the output folder and the plan (new study, or resume): `plan.json` is written once,
/// and a folder that holds another study's plan is refused.
pub fn prepare(args: &RunArgs) -> RunResult<(PathBuf, Plan)> {
    if let Some(dir) = &args.resume {
        let plan = load_plan(dir).map_err(|e| RunError::Input(e.to_string()))?;
        return Ok((dir.clone(), plan));
    }
    let study = args
        .study
        .as_ref()
        .ok_or_else(|| RunError::Input("give a study file, or --resume DIR".into()))?;
    let plan = Plan::load(study, args.profile.as_deref())?;
    let dir = args
        .out
        .clone()
        .or_else(|| Plan::default_output(study))
        .unwrap_or_else(|| PathBuf::from("out").join(&plan.name));
    let plan_path = dir.join(PLAN_FILE);
    // A single run's folder: the study's files there would mix with its results.
    if !plan_path.exists() && dir.join("result.json").is_file() {
        return Err(RunError::Input(format!(
            "{} holds a single run's results (run-one's result.json); give the study another --out",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir.join("runs"))
        .with_context(|| format!("cannot create {}", dir.display()))?;
    if plan_path.exists() {
        let old = load_plan(&dir).map_err(anyhow::Error::from)?;
        if old.runs != plan.runs || old.points != plan.points || old.scene_file != plan.scene_file {
            return Err(RunError::Input(format!(
                "{} holds another study's results; use another --out, or --resume {} to finish it",
                dir.display(),
                dir.display()
            )));
        }
    } else {
        let bytes = plan_bytes(&plan).context("serialise the plan")?;
        write_atomic(&plan_path, &bytes)?;
    }
    Ok((dir, plan))
}

/// Whether the coordinator of an earlier invocation still runs (its pid names a beltsim process).
pub(crate) fn old_alive(pid: u32) -> bool {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|c| String::from_utf8_lossy(&c).contains("beltsim"))
        .unwrap_or(false)
}

/// The advisory lock that makes an output folder one invocation's (one per share for a study
/// run in shares): held for the invocation's life, released by the kernel when its process
/// ends, however it ends, so the lock of a dead process is simply taken over.
#[derive(Debug)]
pub(crate) struct FolderLock {
    _file: std::fs::File,
}

/// Path of the lock of an invocation of `dir` (with `share`: that share's).
pub fn lock_path(dir: &std::path::Path, share: Option<beltsim_study::Share>) -> PathBuf {
    match share {
        None => dir.join("beltsim.lock"),
        Some(s) => dir.join(format!("beltsim-task-{}.lock", s.index)),
    }
}

/// Take the lock of `dir` for this process, or refuse with the holder's pid.
pub(crate) fn lock_folder(
    dir: &std::path::Path,
    share: Option<beltsim_study::Share>,
) -> RunResult<FolderLock> {
    use std::io::{Read, Seek, Write};
    let path = lock_path(dir, share);
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("cannot open {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => {
            file.set_len(0)
                .and_then(|_| file.rewind())
                .and_then(|_| writeln!(file, "{}", std::process::id()))
                .and_then(|_| file.flush())
                .with_context(|| format!("cannot write {}", path.display()))?;
            Ok(FolderLock { _file: file })
        }
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            let holder = holder.trim();
            Err(RunError::Input(format!(
                "{} is in use by another beltsim invocation (pid {}, lock {}); wait for it to end, or give another --out",
                dir.display(),
                if holder.is_empty() { "unknown" } else { holder },
                path.display()
            )))
        }
        Err(std::fs::TryLockError::Error(e)) => Err(RunError::Internal(
            anyhow::Error::new(e).context(format!("cannot lock {}", path.display())),
        )),
    }
}
