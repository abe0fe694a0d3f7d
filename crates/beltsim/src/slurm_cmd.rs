//! `beltsim run STUDY --launcher slurm`: submit the study as a Slurm job array and a dependent
//! aggregate job; with `--wait`, wait for them and print the results.

use anyhow::{bail, Context, Result};
use beltsim_ensemble::coordinator::RunArgs;
use beltsim_ensemble::results;
use beltsim_ensemble::slurm::{self, SlurmArgs};

use crate::study_cmd::{input_error, print_table};
use crate::Failure;

pub fn run(args: RunArgs, opts: SlurmArgs) -> Result<()> {
    let s = slurm::submit(&args, &opts).map_err(input_error)?;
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
        bail!(
            "the aggregate job {} ended without writing {}: see {dir}/slurm/aggregate-{}.log",
            sub.aggregate_job,
            path.display(),
            sub.aggregate_job
        );
    }
    let r = results::read(&s.dir).context("the aggregate job's results")?;
    if !args.quiet {
        print_table(&r, &s.dir);
    }
    if !r.missing_runs.is_empty() {
        return Err(Failure::Aborted(format!(
            "study incomplete: {} runs missing (see {dir}/slurm/aggregate-{}.log); finish it with: beltsim run --resume {dir} --launcher slurm",
            r.missing_runs.len(),
            sub.aggregate_job
        ))
        .into());
    }
    Ok(())
}
