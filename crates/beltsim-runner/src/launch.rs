//! The runner's front doors, one per user command: a study on this machine, a study on Slurm,
//! and the merge of a study run in shares. Each prints its summary and returns a typed error.

use std::path::Path;
use std::time::SystemTime;

use anyhow::Context;
use beltsim_output::merge::merge_partials;
use beltsim_output::report::{self, invocation, NotAStudy};
use beltsim_output::results;
use beltsim_output::table::{print_failed, print_missing, print_table};

use crate::coordinator;
use crate::error::{RunError, RunResult};
use crate::options::RunArgs;
use crate::slurm::{self, SlurmArgs};

/// `beltsim run STUDY`: the study through the coordinator, and a summary table at the end.
pub fn study(args: RunArgs) -> RunResult<()> {
    let quiet = args.quiet;
    let started = SystemTime::now();
    let o = coordinator::run(&args)?;
    if !quiet {
        print_table(&o.results, &o.dir);
    }
    // A share writes no results: the report waits for `beltsim aggregate`.
    if args.share.is_none() {
        finish(&o.dir, started, quiet);
    }
    print_failed(&o.results);
    if let Some(signal) = o.interrupted {
        return Err(RunError::Interrupted(signal));
    }
    Ok(())
}

/// `beltsim aggregate DIR`: the partial aggregates of a study's array tasks merged into its
/// results; missing runs reported by task, with the command that finishes them.
pub fn merge(dir: &Path, quiet: bool) -> RunResult<()> {
    let started = SystemTime::now();
    let a = merge_partials(dir)?;
    finish(dir, started, quiet);
    if !quiet {
        print_table(&a.results, dir);
        eprintln!(
            "merged {} partial aggregates of {} tasks (checked against the run records; \
             the tasks' statistics merged directly agree to {:.1e} relative)",
            a.partials, a.tasks, a.max_rel_diff_merge
        );
    }
    print_missing(&a);
    if a.complete() {
        return Ok(());
    }
    let r = &a.results;
    Err(RunError::Aborted(format!(
        "study incomplete: {} of {} runs missing",
        r.missing_runs.len(),
        r.missing_runs.len() + r.runs.len() + r.failed_runs.len()
    )))
}

/// The end of a study's invocation: record it in `invocations.json` and write the report. The
/// results are written by then, so a failure here is reported and does not fail the study.
fn finish(dir: &Path, started: SystemTime, quiet: bool) {
    if let Err(e) = invocation::record(dir, started) {
        eprintln!("warning: the invocation is not recorded: {e:#}");
    }
    match report::write(dir) {
        Ok(p) if !quiet => eprintln!("report: {}", p.display()),
        Ok(_) => {}
        Err(e) => eprintln!("warning: no report: {e:#}"),
    }
}

/// `beltsim report DIR`: write `DIR/report.html` from what the study's folder holds.
pub fn report(dir: &Path) -> RunResult<()> {
    match report::write(dir) {
        Ok(p) => {
            println!("{}", p.display());
            Ok(())
        }
        Err(e) if e.is::<NotAStudy>() => Err(RunError::Input(format!("{e:#}"))),
        Err(e) => Err(RunError::Internal(e)),
    }
}

/// `beltsim run STUDY --launcher slurm`: submit the study as a Slurm job array and a dependent
/// aggregate job; with `--wait`, wait for them and print the results.
pub fn slurm_study(args: RunArgs, opts: SlurmArgs) -> RunResult<()> {
    let s = slurm::submit(&args, &opts)?;
    let dir = s.dir.display().to_string();
    let sub = &s.submission;
    let mut ids: Vec<&str> = sub.array_job.iter().map(String::as_str).collect();
    ids.push(&sub.aggregate_job);
    match &sub.array_job {
        Some(job) => println!(
            "submitted study {} to Slurm: array job {job} (tasks {} of {}), aggregate job {}",
            s.plan.name,
            slurm::array_spec(&sub.array_tasks),
            s.tasks,
            sub.aggregate_job
        ),
        None => println!(
            "every task of study {} has finished: submitted aggregate job {} only",
            s.plan.name, sub.aggregate_job
        ),
    }
    if !opts.quiet {
        println!(
            "  follow:  squeue -j {}   (logs in {dir}/slurm/)",
            ids.join(",")
        );
        println!(
            "  results: {dir}/results.json once job {} has ended (or: beltsim aggregate {dir})",
            sub.aggregate_job
        );
        println!("  resume:  beltsim run --resume {dir} --launcher slurm");
    }
    if !opts.wait {
        return Ok(());
    }
    slurm::wait(sub)?;
    // The aggregate job wrote results.json, unless it failed before.
    let path = s.dir.join("results.json");
    let fresh = std::fs::metadata(&path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .is_some_and(|t| t.as_secs() + 60 >= sub.submitted_unix_s);
    if !fresh {
        return Err(RunError::Internal(anyhow::anyhow!(
            "the aggregate job {} ended without writing {}: see {dir}/slurm/aggregate-{}.log",
            sub.aggregate_job,
            path.display(),
            sub.aggregate_job
        )));
    }
    let r = results::read(&s.dir).context("the aggregate job's results")?;
    if !args.quiet {
        print_table(&r, &s.dir);
    }
    if !r.missing_runs.is_empty() {
        return Err(RunError::Aborted(format!(
            "study incomplete: {} runs missing (see {dir}/slurm/aggregate-{}.log); finish it with: beltsim run --resume {dir} --launcher slurm",
            r.missing_runs.len(),
            sub.aggregate_job
        )));
    }
    Ok(())
}
