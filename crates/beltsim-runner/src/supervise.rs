//! The coordinator's children: workers (one thread waits on each, so the coordinator sleeps
//! until one ends) and the aggregator, whose stdin carries the coordinator's [`Command`]s.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command as Process, Stdio};
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};

use crate::command::Command;
use crate::folder::TelemetryInfo;
use crate::options::RunArgs;

/// A worker under way.
pub(crate) struct Running {
    /// Its process id.
    pub pid: u32,
    /// Its run.
    pub run: u32,
    /// Its attempt.
    pub attempt: u32,
}

/// A worker's exit, from its waiter thread.
pub(crate) struct Exit {
    /// Process id of the worker.
    pub pid: u32,
    /// How it ended.
    pub status: std::io::Result<std::process::ExitStatus>,
}

/// Wait for `child` in a thread, so that the coordinator sleeps until something happens instead
/// of polling its children.
pub(crate) fn watch(mut child: Child, tx: std::sync::mpsc::Sender<Exit>) -> u32 {
    let pid = child.id();
    std::thread::spawn(move || {
        let status = child.wait();
        let _ = tx.send(Exit { pid, status });
    });
    pid
}

pub(crate) fn kill(pid: u32) {
    let _ = Process::new("kill").args(["-9", &pid.to_string()]).status();
}

/// The aggregator process and the pipe its commands go through.
pub(crate) struct Aggregator {
    /// The process.
    pub child: Child,
    /// Its stdin; `None` once closed or broken (the aggregator died).
    pub stdin: Option<ChildStdin>,
}

impl Aggregator {
    /// Send a command; a broken pipe closes it (the coordinator finishes the study alone).
    pub fn tell(&mut self, cmd: Command) {
        if let Some(s) = self.stdin.as_mut() {
            if writeln!(s, "{cmd}").and_then(|_| s.flush()).is_err() {
                self.stdin = None;
            }
        }
    }
}

/// Start worker for attempt `attempt` of run `run`.
pub(crate) fn spawn_worker(
    exe: &Path,
    dir: &Path,
    info: &TelemetryInfo,
    run: u32,
    attempt: u32,
) -> Result<Child> {
    Process::new(exe)
        .arg("worker")
        .arg("--dir")
        .arg(dir)
        .args(["--run", &run.to_string(), "--attempt", &attempt.to_string()])
        .args(["--prefix", &info.prefix, "--tag", &info.tag.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start worker for run {run}"))
}

/// Start the aggregator of the invocation and wait (at most 60 s) until it has subscribed:
/// messages sent before would be lost.
pub(crate) fn start_aggregator(
    exe: &Path,
    dir: &Path,
    info: &TelemetryInfo,
    args: &RunArgs,
) -> Result<Aggregator> {
    let mut agg_cmd = Process::new(exe);
    agg_cmd.arg("aggregator").arg("--dir").arg(dir).args([
        "--prefix",
        &info.prefix,
        "--tag",
        &info.tag.to_string(),
    ]);
    if let Some(c) = &args.connect {
        agg_cmd.args(["--connect", c]);
    }
    if args.quiet {
        agg_cmd.arg("--quiet");
    }
    if let Some(s) = args.share {
        agg_cmd.args(["--share", &s.to_string()]);
    }
    let mut child = agg_cmd
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("cannot start the aggregator")?;
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| anyhow!("aggregator stdout"))?;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let ok = BufReader::new(stdout).read_line(&mut line).is_ok() && line.trim() == "ready";
        let _ = ready_tx.send(ok);
    });
    let ready = ready_rx
        .recv_timeout(Duration::from_secs(60))
        .unwrap_or(false);
    let stdin = child.stdin.take();
    let mut agg = Aggregator { child, stdin };
    if !ready {
        let _ = agg.child.kill();
        bail!("the aggregator did not start");
    }
    Ok(agg)
}
