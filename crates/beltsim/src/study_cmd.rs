//! `beltsim run`: a study through the coordinator, and a summary table at the end.

use std::path::Path;

use anyhow::Result;
use beltsim_ensemble::coordinator::{self, RunArgs};
use beltsim_ensemble::results::Results;

use crate::Failure;

pub fn run(args: RunArgs) -> Result<()> {
    let quiet = args.quiet;
    let o = coordinator::run(&args).map_err(input_error)?;
    if !quiet {
        print_table(&o.results, &o.dir);
    }
    if !o.results.failed_runs.is_empty() {
        eprintln!(
            "{} runs failed: {:?}",
            o.results.failed_runs.len(),
            o.results.failed_runs
        );
    }
    if o.interrupted {
        return Err(Failure::Aborted("study interrupted".into()).into());
    }
    Ok(())
}

/// A study that cannot start is invalid input (exit code 2).
pub fn input_error(e: anyhow::Error) -> anyhow::Error {
    match e.downcast_ref::<coordinator::StudyInputError>() {
        Some(input) => anyhow::Error::new(Failure::Input(input.0.clone())),
        None => e,
    }
}

/// The summary table of a study's V_x rows, and where its results are.
pub fn print_table(results: &Results, dir: &Path) {
    println!(
        "{:<6} {:<40} {:>14} {:>12} {:>12} {:>6}",
        "point", "parameters", "V_x [m/s]", "sem", "sem within", "seeds"
    );
    for r in results.rows.iter().filter(|r| r.observable == "vx") {
        println!(
            "{:<6} {:<40} {:>14.6} {:>12.6} {:>12.6} {:>6}",
            r.point,
            r.params.join(" "),
            r.mean,
            r.sem,
            r.sem_within.unwrap_or(f64::NAN),
            r.n
        );
    }
    println!(
        "results in {} (results.csv, results.json, vx.png, profile_*.png, study.rrd)",
        dir.display()
    );
}
