//! The coordinator: expands a study, creates its telemetry services, starts the aggregator and
//! the workers (at most `jobs` at once), supervises them (retries crashed runs with the same
//! seed), and ends the study. `--resume DIR` runs only what has no record yet.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use beltsim_telemetry::{any_alive, remove_leftovers, remove_stale, Capacity, Owner};
use serde::{Deserialize, Serialize};

use crate::aggregator;
use crate::partial::{self, Partial, Share};
use crate::results::{write_atomic, Results};
use crate::stats::{record_path, RunRecord};
use crate::study::Plan;
use crate::worker::{failure_path, EXIT_ABORTED};

/// A study that cannot start: a bad study or scene file, or a refused point (its message names
/// the file, the key and the reason).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct StudyInputError(pub String);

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

/// Telemetry identity of one invocation, kept in the output folder so that a resumed study can
/// clean up what a killed one left in shared memory.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct TelemetryInfo {
    prefix: String,
    tag: u64,
    pid: u32,
}

/// Outcome of a study.
#[derive(Debug)]
pub struct Outcome {
    /// Output folder.
    pub dir: PathBuf,
    /// The results.
    pub results: Results,
    /// Whether the study was interrupted (Ctrl-C).
    pub interrupted: bool,
}

fn unique_tag() -> u64 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    // SplitMix64 of time and pid: distinct across invocations.
    let mut z = t ^ (u64::from(std::process::id()) << 32) ^ 0x9E37_79B9_7F4A_7C15;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

struct Running {
    pid: u32,
    run: u32,
    attempt: u32,
}

/// A worker's exit, from its waiter thread.
struct Exit {
    pid: u32,
    status: std::io::Result<std::process::ExitStatus>,
}

/// Wait for `child` in a thread, so that the coordinator sleeps until something happens instead
/// of polling its children.
fn watch(mut child: Child, tx: std::sync::mpsc::Sender<Exit>) -> u32 {
    let pid = child.id();
    std::thread::spawn(move || {
        let status = child.wait();
        let _ = tx.send(Exit { pid, status });
    });
    pid
}

fn kill(pid: u32) {
    let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
}

struct Aggregator {
    child: Child,
    stdin: Option<ChildStdin>,
}

impl Aggregator {
    fn tell(&mut self, line: &str) {
        if let Some(s) = self.stdin.as_mut() {
            if writeln!(s, "{line}").and_then(|_| s.flush()).is_err() {
                self.stdin = None;
            }
        }
    }
}

/// Prepare the output folder and the plan (new study, or resume): `plan.json` is written once,
/// and a folder that holds another study's plan is refused.
pub fn prepare(args: &RunArgs) -> Result<(PathBuf, Plan)> {
    if let Some(dir) = &args.resume {
        let plan = crate::load_plan(dir)?;
        return Ok((dir.clone(), plan));
    }
    let study = args
        .study
        .as_ref()
        .ok_or_else(|| StudyInputError("give a study file, or --resume DIR".into()))?;
    let plan =
        Plan::load(study, args.profile.as_deref()).map_err(|e| StudyInputError(e.to_string()))?;
    let dir = args
        .out
        .clone()
        .or_else(|| Plan::default_output(study))
        .unwrap_or_else(|| PathBuf::from("out").join(&plan.name));
    std::fs::create_dir_all(dir.join("runs"))
        .with_context(|| format!("cannot create {}", dir.display()))?;
    let plan_path = dir.join(crate::PLAN_FILE);
    if plan_path.exists() {
        let old = crate::load_plan(&dir)?;
        if old.runs != plan.runs || old.points != plan.points || old.scene_file != plan.scene_file {
            return Err(StudyInputError(format!(
                "{} holds another study's results; use another --out, or --resume {} to finish it",
                dir.display(),
                dir.display()
            ))
            .into());
        }
    } else {
        write_atomic(&plan_path, &serde_json::to_vec_pretty(&plan)?)?;
    }
    Ok((dir, plan))
}

fn spawn_worker(
    exe: &Path,
    dir: &Path,
    info: &TelemetryInfo,
    run: u32,
    attempt: u32,
) -> Result<Child> {
    Command::new(exe)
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

/// Run a study to its end.
pub fn run(args: &RunArgs) -> Result<Outcome> {
    let (dir, plan) = prepare(args)?;
    let jobs = args.jobs.max(1);
    // What a killed earlier invocation left in shared memory.
    let info_path = partial::telemetry_path(&dir, args.share);
    let earlier: Option<TelemetryInfo> = std::fs::read_to_string(&info_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    if let Some(old) = &earlier {
        let n = remove_stale(&old.prefix).unwrap_or(0);
        if n > 0 && !args.quiet {
            eprintln!("cleaned up {n} stale telemetry nodes of an earlier run");
        }
    }
    let tag = unique_tag();
    let info = TelemetryInfo {
        prefix: format!("bs{:x}_", tag & 0xffff_ffff_ffff),
        tag,
        pid: std::process::id(),
    };
    write_atomic(&info_path, &serde_json::to_vec_pretty(&info)?)?;
    let owner = Owner::create(&info.prefix, Capacity::for_ensemble(jobs, plan.bins))
        .map_err(|e| anyhow!("{e}"))?;

    let mut queue: VecDeque<(u32, u32)> = VecDeque::new();
    for r in plan
        .runs
        .iter()
        .filter(|r| partial::in_share(args.share, r.id))
    {
        match RunRecord::load(&dir, r) {
            Ok(Some(_)) => {}
            Ok(None) => queue.push_back((r.id, 0)),
            Err(e) => {
                eprintln!("warning: {e:#}; the run is redone");
                let _ = std::fs::remove_file(record_path(&dir, r.id));
                queue.push_back((r.id, 0));
            }
        }
        let _ = std::fs::remove_file(failure_path(&dir, r.id));
    }

    let exe = std::env::current_exe().context("cannot find the beltsim executable")?;
    let mut agg_cmd = Command::new(&exe);
    agg_cmd.arg("aggregator").arg("--dir").arg(&dir).args([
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
    // Wait until the aggregator subscribes: messages sent before would be lost.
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

    let mut running: Vec<Running> = Vec::new();
    let mut failed: Vec<u32> = Vec::new();
    let mut interrupted = false;
    let started = Instant::now();
    let (exit_tx, exits) = std::sync::mpsc::channel::<Exit>();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < jobs {
            let Some((run, attempt)) = queue.pop_front() else {
                break;
            };
            agg.tell(&format!("start {run} {attempt}"));
            let child = spawn_worker(&exe, &dir, &info, run, attempt)?;
            let pid = watch(child, exit_tx.clone());
            running.push(Running { pid, run, attempt });
        }
        // Sleep until a worker ends (at most 100 ms), then look for Ctrl-C / SIGTERM.
        let exit = exits.recv_timeout(Duration::from_millis(100)).ok();
        if !owner.wait(Duration::ZERO) {
            interrupted = true;
            break;
        }
        let Some(Exit { pid, status }) = exit else {
            continue;
        };
        let status = status.context("waiting for a worker")?;
        let Some(k) = running.iter().position(|r| r.pid == pid) else {
            continue;
        };
        let Running { run, attempt, .. } = running.swap_remove(k);
        let spec = &plan.runs[run as usize];
        let has_record = matches!(RunRecord::load(&dir, spec), Ok(Some(_)));
        if status.success() && has_record {
            agg.tell(&format!("finished {run}"));
        } else if status.code() == Some(EXIT_ABORTED) {
            failed.push(run);
            agg.tell(&format!("failed {run}"));
        } else {
            owner.cleanup_dead();
            if attempt < plan.retries {
                if !args.quiet {
                    eprintln!(
                        "run {run} (point {}, seed {}) ended with {status}; retrying ({}/{})",
                        spec.point,
                        spec.seed,
                        attempt + 1,
                        plan.retries
                    );
                }
                queue.push_front((run, attempt + 1));
            } else {
                eprintln!(
                    "run {run} ended with {status} after {} retries; reported failed",
                    plan.retries
                );
                let _ = std::fs::write(
                    failure_path(&dir, run),
                    format!("run {run}: worker ended with {status} on every attempt\n"),
                );
                failed.push(run);
                agg.tell(&format!("failed {run}"));
            }
        }
    }
    if interrupted {
        eprintln!(
            "interrupted: stopping the workers; `beltsim run --resume {}` finishes the study",
            dir.display()
        );
        for r in &running {
            kill(r.pid);
        }
        for _ in &running {
            let _ = exits.recv_timeout(Duration::from_secs(5));
        }
        owner.cleanup_dead();
    }
    agg.tell("done");
    agg.stdin = None;
    let status = agg.child.wait().context("waiting for the aggregator")?;
    drop(owner);
    remove_leftovers(&info.prefix);
    // An earlier, killed invocation's files go once none of its processes is left (its
    // aggregator may still have been finishing when this one started).
    if let Some(old) = &earlier {
        let _ = remove_stale(&old.prefix);
        if !old_alive(old.pid) && !any_alive(&old.prefix) {
            remove_leftovers(&old.prefix);
        }
    }
    failed.sort_unstable();
    // The aggregator wrote the results (it was told of every failed run); only if it did not,
    // they are computed here from the same records.
    let results = if let Some(share) = args.share {
        // A share's aggregator wrote its partial aggregate, not the results.
        let p = match status.success() {
            true => Partial::load(&partial::partial_path(&dir, share.index))?,
            false => {
                eprintln!("warning: the aggregator ended with {status}; computing the partial aggregate from the run records");
                Partial::write(&dir, &plan, share, failed.clone(), None)?
            }
        };
        p.to_results(&plan, &dir)?
    } else if status.success() {
        crate::results::read(&dir)?
    } else {
        eprintln!("warning: the aggregator ended with {status}; computing the results from the run records");
        aggregator::write_results(&dir, &plan, failed.clone(), None)?
    };
    if !args.quiet {
        eprintln!(
            "study {} finished in {:.1} s",
            plan.name,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(Outcome {
        dir,
        results,
        interrupted,
    })
}

/// Whether the coordinator of an earlier invocation still runs (its pid names a beltsim process).
fn old_alive(pid: u32) -> bool {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|c| String::from_utf8_lossy(&c).contains("beltsim"))
        .unwrap_or(false)
}
