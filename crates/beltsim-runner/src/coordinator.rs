//! The coordinator: expands a study, creates its telemetry services, starts the aggregator and
//! the workers (at most `jobs` at once), supervises them (retries crashed runs with the same
//! seed, from the run's last checkpoint), and ends the study. On SIGTERM or SIGINT it asks its
//! workers to save a checkpoint and stop, waits for them, and ends with the signal's exit code.
//! `--resume DIR` runs only what has no record yet, each run from its checkpoint if it has one.

use std::collections::VecDeque;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use beltsim_output::atomic::write_atomic;
use beltsim_output::checkpoint;
use beltsim_output::partial::{self, Partial};
use beltsim_output::record::{failure_path, record_path, RunRecord};
use beltsim_output::results::{self, Results};
use beltsim_study::in_share;
use beltsim_study::Plan;
use beltsim_telemetry::{
    any_alive, ask_to_stop, remove_leftovers, remove_stale, Capacity, Owner, StopSignal,
};

use crate::adaptive::Adaptive;
use crate::aggregator;
use crate::command::{Command, Report};
use crate::error::{RunError, RunResult};
use crate::folder::{lock_folder, old_alive, prepare, unique_tag, TelemetryInfo};
pub use crate::options::RunArgs;
use crate::supervise::{start_aggregator, Aggregator, Worker};
use crate::worker::EXIT_ABORTED;

/// Outcome of a study.
#[derive(Debug)]
pub struct Outcome {
    /// Output folder.
    pub dir: PathBuf,
    /// The results.
    pub results: Results,
    /// The signal that interrupted the study (Ctrl-C, SIGTERM), if one did.
    pub interrupted: Option<StopSignal>,
}

/// Longest sleep of the coordinator's loop between two looks at its workers (s): a worker's
/// end is noticed within it.
const POLL: Duration = Duration::from_millis(20);

/// Path of run `run`'s notes on its attempts that did not give a record.
pub fn attempts_path(dir: &Path, run: u32) -> PathBuf {
    record_path(dir, run).with_extension("attempts.txt")
}

/// Append why attempt `attempt` of run `run` gave no record (a crash, a kill, a stall).
fn note_attempt(dir: &Path, run: u32, attempt: u32, why: &str) {
    let path = attempts_path(dir, run);
    let written = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| writeln!(f, "attempt {attempt}: {why}"));
    if let Err(e) = written {
        eprintln!("warning: cannot write {}: {e}", path.display());
    }
}

/// How long a worker asked to stop (SIGTERM) has to save its checkpoint and exit before it is
/// killed: well inside Slurm's default 30 s between a time limit's SIGTERM and its SIGKILL.
const STOP_GRACE: Duration = Duration::from_secs(20);

/// Whether a worker exited because SIGTERM or SIGINT asked it to (after its checkpoint).
fn stopped_by_signal(status: ExitStatus) -> bool {
    [StopSignal::Terminate, StopSignal::Interrupt]
        .iter()
        .any(|s| status.code() == Some(i32::from(s.exit_code())))
}

/// Ask a worker to stop (SIGTERM: it saves a checkpoint at its run's next boundary and exits),
/// wait for it at most [`STOP_GRACE`], kill it past that, and note how its attempt ended.
fn stop_worker(w: &mut Worker, dir: &Path, plan: &Plan, sig: StopSignal, agg: &mut Aggregator) {
    // An error means that it has ended already; `try_wait` below reaps it.
    let _ = ask_to_stop(w.child.id());
    let deadline = Instant::now() + STOP_GRACE;
    let status = loop {
        match w.child.try_wait() {
            Ok(Some(status)) => break Some(status),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(POLL),
            _ => break None,
        }
    };
    let spec = &plan.runs[w.run as usize];
    let why = match status {
        Some(s) if s.success() && matches!(RunRecord::load(dir, spec), Ok(Some(_))) => {
            agg.tell(Command::Finished { run: w.run });
            return;
        }
        Some(s) => format!(
            "stopped by {} ({s}); its checkpoint continues it",
            sig.name()
        ),
        None => {
            let _ = w.kill();
            format!(
                "did not stop within {} s of SIGTERM and was killed; it continues from its last checkpoint",
                STOP_GRACE.as_secs()
            )
        }
    };
    note_attempt(dir, w.run, w.attempt, &why);
}

/// Run a study to its end.
pub fn run(args: &RunArgs) -> RunResult<Outcome> {
    let (dir, plan) = prepare(args)?;
    // One invocation per folder (per share): a second one is refused with the holder's pid.
    let _lock = lock_folder(&dir, args.share)?;
    if args.share.is_some() && plan.target.is_some() {
        return Err(RunError::Input(format!(
            "{}: adaptive studies ([study.target]) decide seeds from every run of a point, so \
             they run on one machine; a share of the runs (--share, --launcher slurm) is refused",
            plan.study_file.display()
        )));
    }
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
    write_atomic(
        &info_path,
        &serde_json::to_vec_pretty(&info).context("serialise the telemetry identity")?,
    )?;
    let owner = Owner::create(&info.prefix, Capacity::for_ensemble(jobs, plan.bins))
        .map_err(|e| anyhow!("{e}"))?;

    let mut queue: VecDeque<(u32, u32)> = VecDeque::new();
    let mut adaptive = Adaptive::new(&plan);
    // Runs with a record already (a resumed study): kept, not run again.
    let mut recorded = 0usize;
    for r in plan.runs.iter().filter(|r| in_share(args.share, r.id)) {
        let _ = std::fs::remove_file(failure_path(&dir, r.id));
        if !adaptive.scheduled(&plan, r.id) {
            continue;
        }
        match RunRecord::load(&dir, r) {
            // A worker killed after its record and before it removed its checkpoint left it.
            Ok(Some(_)) => {
                recorded += 1;
                checkpoint::remove(&dir, r.id);
            }
            Ok(None) => {
                queue.push_back((r.id, 0));
                adaptive.outstanding[r.point as usize] += 1;
            }
            Err(e) => {
                eprintln!("warning: {e:#}; the run is redone");
                let _ = std::fs::remove_file(record_path(&dir, r.id));
                queue.push_back((r.id, 0));
                adaptive.outstanding[r.point as usize] += 1;
            }
        }
    }
    let started = Instant::now();
    // Points whose scheduled runs are all done already (a resumed adaptive study).
    for p in 0..plan.points.len() {
        if adaptive.outstanding[p] == 0 {
            for run in adaptive.settle_point(&dir, &plan, p, started) {
                queue.push_back((run, 0));
            }
        }
    }

    if recorded > 0 && !args.quiet {
        eprintln!(
            "{}: {recorded} runs have their records already and are kept; {} to run",
            plan.name,
            queue.len()
        );
    }
    let exe = std::env::current_exe().context("cannot find the beltsim executable")?;
    let mut agg = start_aggregator(&exe, &dir, &info, args)?;

    let mut running: Vec<Worker> = Vec::new();
    let mut failed: Vec<u32> = Vec::new();
    let mut stop: Option<StopSignal> = None;
    // The watchdog needs the aggregator's reports; without them it cannot judge a run.
    let mut watchdog = true;
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < jobs {
            let Some((run, attempt)) = queue.pop_front() else {
                break;
            };
            agg.tell(Command::Start { run, attempt });
            running.push(Worker::start(&exe, &dir, &info, run, attempt)?);
        }
        // Sleep until the aggregator reports (at most POLL), then look at the workers and for
        // Ctrl-C / SIGTERM.
        let mut next = agg.reports.recv_timeout(POLL);
        loop {
            match next {
                Ok(Some(Report::Alive(h))) => {
                    if let Some(w) = running
                        .iter_mut()
                        .find(|w| w.run == h.run && w.attempt == h.attempt)
                    {
                        w.last_heard = Instant::now();
                        w.last = Some(h);
                    }
                }
                Ok(Some(Report::Ready)) => {}
                Ok(None) | Err(mpsc::RecvTimeoutError::Disconnected) => {
                    if watchdog {
                        eprintln!(
                            "warning: the aggregator's reports ended; stalled runs are no longer detected"
                        );
                    }
                    watchdog = false;
                    break;
                }
                Err(mpsc::RecvTimeoutError::Timeout) => break,
            }
            next = agg.reports.recv_timeout(Duration::ZERO);
        }
        if let Some(sig) = owner.stop_requested() {
            stop = Some(sig);
            break;
        }
        let mut ended: Vec<(Worker, ExitStatus, Option<String>)> = Vec::new();
        let mut k = 0;
        while k < running.len() {
            let w = &mut running[k];
            if let Some(status) = w.child.try_wait().context("waiting for a worker")? {
                ended.push((running.swap_remove(k), status, None));
                continue;
            }
            if watchdog && w.silent_s() > plan.stall_timeout_s {
                let why = format!(
                    "stalled: no progress for {:.0} s (stall_timeout_s = {}), {}",
                    w.silent_s(),
                    plan.stall_timeout_s,
                    w.last_progress()
                );
                let status = w.kill().context("stopping a stalled worker")?;
                ended.push((running.swap_remove(k), status, Some(why)));
                continue;
            }
            k += 1;
        }
        for (w, status, stalled) in ended {
            let (run, attempt) = (w.run, w.attempt);
            let spec = &plan.runs[run as usize];
            let has_record = matches!(RunRecord::load(&dir, spec), Ok(Some(_)));
            let mut done = true;
            if stalled.is_none() && status.success() && has_record {
                agg.tell(Command::Finished { run });
            } else if stalled.is_none() && status.code() == Some(EXIT_ABORTED) {
                failed.push(run);
                agg.tell(Command::Failed { run });
            } else if stalled.is_none() && stopped_by_signal(status) {
                // Asked to stop from outside (a scheduler signals every process of a job): it
                // saved a checkpoint; that is no failure of the run, so it costs no retry. If the
                // study itself is being stopped, the next look at the signals sees it.
                owner.cleanup_dead();
                note_attempt(
                    &dir,
                    run,
                    attempt,
                    &format!("stopped by a signal ({status}); continued from its checkpoint"),
                );
                queue.push_front((run, attempt + 1));
                done = false;
            } else {
                owner.cleanup_dead();
                let why = stalled.unwrap_or_else(|| format!("worker ended with {status}"));
                note_attempt(&dir, run, attempt, &why);
                if attempt < plan.retries {
                    if !args.quiet {
                        eprintln!(
                            "run {run} (point {}, seed {}): {why}; retrying ({}/{})",
                            spec.point,
                            spec.seed,
                            attempt + 1,
                            plan.retries
                        );
                    }
                    queue.push_front((run, attempt + 1));
                    done = false;
                } else {
                    eprintln!(
                        "run {run}: {why}, after {} retries; reported failed",
                        plan.retries
                    );
                    let _ = write_atomic(
                        &failure_path(&dir, run),
                        format!("run {run}: {why}, on every attempt\n").as_bytes(),
                    );
                    failed.push(run);
                    agg.tell(Command::Failed { run });
                }
            }
            if done {
                let p = spec.point as usize;
                adaptive.outstanding[p] = adaptive.outstanding[p].saturating_sub(1);
                if adaptive.outstanding[p] == 0 {
                    for r in adaptive.settle_point(&dir, &plan, p, started) {
                        queue.push_back((r, 0));
                    }
                }
            }
        }
    }
    let interrupted = stop.is_some();
    if let Some(sig) = stop {
        eprintln!(
            "{}: the workers save a checkpoint and stop; `beltsim run --resume {}` continues the study",
            sig.name(),
            dir.display()
        );
        for w in &mut running {
            stop_worker(w, &dir, &plan, sig, &mut agg);
        }
        owner.cleanup_dead();
    }
    let skipped = adaptive.write(&dir, &plan, started, interrupted, args.quiet)?;
    for r in &skipped {
        agg.tell(Command::Skip { run: *r });
    }
    agg.tell(Command::Done);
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
        results::read(&dir)?
    } else {
        eprintln!("warning: the aggregator ended with {status}; computing the results from the run records");
        aggregator::write_results(&dir, &plan, failed.clone(), &skipped, None)?
    };
    if !args.quiet {
        let elapsed = started.elapsed().as_secs_f64();
        match stop {
            // The table that follows holds the runs done so far: say so, and how to go on.
            Some(sig) => eprintln!(
                "study {} stopped by {} after {elapsed:.1} s: {} runs done, {} to go (the table \
                 holds the runs done); `beltsim run --resume {}` finishes it",
                plan.name,
                sig.name(),
                results.runs.len(),
                results.missing_runs.len(),
                dir.display()
            ),
            None => eprintln!("study {} finished in {elapsed:.1} s", plan.name),
        }
    }
    Ok(Outcome {
        dir,
        results,
        interrupted: stop,
    })
}
