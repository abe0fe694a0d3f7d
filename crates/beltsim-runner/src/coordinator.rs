//! The coordinator: expands a study, creates its telemetry services, starts the aggregator and
//! the workers (at most `jobs` at once), supervises them (retries crashed runs with the same
//! seed), and ends the study. `--resume DIR` runs only what has no record yet.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use beltsim_output::atomic::write_atomic;
use beltsim_output::partial::{self, Partial};
use beltsim_output::record::{failure_path, record_path, RunRecord};
use beltsim_output::results::{self, Results};
use beltsim_study::in_share;
use beltsim_telemetry::{any_alive, remove_leftovers, remove_stale, Capacity, Owner};

use crate::adaptive::Adaptive;
use crate::aggregator;
use crate::command::Command;
use crate::error::{RunError, RunResult};
use crate::folder::{old_alive, prepare, unique_tag, TelemetryInfo};
pub use crate::options::RunArgs;
use crate::supervise::{kill, spawn_worker, start_aggregator, watch, Exit, Running};
use crate::worker::EXIT_ABORTED;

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

/// Run a study to its end.
pub fn run(args: &RunArgs) -> RunResult<Outcome> {
    let (dir, plan) = prepare(args)?;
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
    for r in plan.runs.iter().filter(|r| in_share(args.share, r.id)) {
        let _ = std::fs::remove_file(failure_path(&dir, r.id));
        if !adaptive.scheduled(&plan, r.id) {
            continue;
        }
        match RunRecord::load(&dir, r) {
            Ok(Some(_)) => {}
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

    let exe = std::env::current_exe().context("cannot find the beltsim executable")?;
    let mut agg = start_aggregator(&exe, &dir, &info, args)?;

    let mut running: Vec<Running> = Vec::new();
    let mut failed: Vec<u32> = Vec::new();
    let mut interrupted = false;
    let (exit_tx, exits) = std::sync::mpsc::channel::<Exit>();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < jobs {
            let Some((run, attempt)) = queue.pop_front() else {
                break;
            };
            agg.tell(Command::Start { run, attempt });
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
        let mut ended = true;
        if status.success() && has_record {
            agg.tell(Command::Finished { run });
        } else if status.code() == Some(EXIT_ABORTED) {
            failed.push(run);
            agg.tell(Command::Failed { run });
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
                ended = false;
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
                agg.tell(Command::Failed { run });
            }
        }
        if ended {
            let p = spec.point as usize;
            adaptive.outstanding[p] = adaptive.outstanding[p].saturating_sub(1);
            if adaptive.outstanding[p] == 0 {
                for r in adaptive.settle_point(&dir, &plan, p, started) {
                    queue.push_back((r, 0));
                }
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
