//! The coordinator's children: workers, each held by its `Child` handle (polled, stopped and
//! reaped through it alone, so that no reused process id can ever be hit), and the aggregator,
//! whose stdin carries the coordinator's [`Command`]s and whose stdout its [`Report`]s.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command as Process, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};

use crate::command::{Command, Heartbeat, Report};
use crate::folder::TelemetryInfo;
use crate::options::RunArgs;

/// A worker under way.
#[derive(Debug)]
pub(crate) struct Worker {
    /// Its process.
    pub child: Child,
    /// Its run.
    pub run: u32,
    /// Its attempt.
    pub attempt: u32,
    /// When it started, or when the aggregator last heard from it.
    pub last_heard: Instant,
    /// Its latest message, as the aggregator reported it (none yet).
    pub last: Option<Heartbeat>,
}

impl Worker {
    /// Start attempt `attempt` of run `run`.
    pub fn start(
        exe: &Path,
        dir: &Path,
        info: &TelemetryInfo,
        run: u32,
        attempt: u32,
    ) -> Result<Self> {
        let child = Process::new(exe)
            .arg("worker")
            .arg("--dir")
            .arg(dir)
            .args(["--run", &run.to_string(), "--attempt", &attempt.to_string()])
            .args(["--prefix", &info.prefix, "--tag", &info.tag.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("cannot start worker for run {run}"))?;
        Ok(Self {
            child,
            run,
            attempt,
            last_heard: Instant::now(),
            last: None,
        })
    }

    /// Seconds since the worker started or was last heard from.
    pub fn silent_s(&self) -> f64 {
        self.last_heard.elapsed().as_secs_f64()
    }

    /// Stop the worker with SIGKILL (a stopped or hung process ends too) and reap it.
    pub fn kill(&mut self) -> std::io::Result<ExitStatus> {
        // An error here means the process has already ended; `wait` reaps it either way.
        let _ = self.child.kill();
        self.child.wait()
    }

    /// What its latest message said, for a report.
    pub fn last_progress(&self) -> String {
        match self.last {
            None => "no message since it started".into(),
            Some(h) if h.cycle == 0 => {
                format!("last heard while settling, t = {:.4} s", h.sim_time_s)
            }
            Some(h) => format!(
                "last heard at cycle {} (t = {:.4} s)",
                h.cycle, h.sim_time_s
            ),
        }
    }
}

/// The aggregator process, the pipe its commands go through, and what it reports.
pub(crate) struct Aggregator {
    /// The process.
    pub child: Child,
    /// Its stdin; `None` once closed or broken (the aggregator died).
    pub stdin: Option<ChildStdin>,
    /// Its reports, read from its stdout by a thread; `None` once its stdout has closed.
    pub reports: mpsc::Receiver<Option<Report>>,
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
    // The reader runs for the aggregator's whole life: a full pipe would block it.
    let (tx, reports) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            match line.parse::<Report>() {
                Ok(r) => {
                    if tx.send(Some(r)).is_err() {
                        return;
                    }
                }
                Err(e) => eprintln!("coordinator: {e}"),
            }
        }
        let _ = tx.send(None);
    });
    let ready = matches!(
        reports.recv_timeout(Duration::from_secs(60)),
        Ok(Some(Report::Ready))
    );
    let stdin = child.stdin.take();
    let mut agg = Aggregator {
        child,
        stdin,
        reports,
    };
    if !ready {
        let _ = agg.child.kill();
        let _ = agg.child.wait();
        bail!("the aggregator did not start");
    }
    Ok(agg)
}
