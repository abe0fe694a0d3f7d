//! `beltsim aggregate DIR`: the partial aggregates of a study's array tasks merged into its
//! results; missing runs reported by task, with the command that finishes them.

use std::path::Path;

use anyhow::Result;
use beltsim_ensemble::aggregate::{self, Aggregated};

use crate::study_cmd::print_table;
use crate::Failure;

/// Runs listed in a report before it says "and N more".
const SHOWN: usize = 12;

fn list(ids: &[u32]) -> String {
    let mut s: Vec<String> = ids.iter().take(SHOWN).map(u32::to_string).collect();
    if ids.len() > SHOWN {
        s.push(format!("and {} more", ids.len() - SHOWN));
    }
    s.join(", ")
}

/// Report what is missing, by task; `Err` (exit code 3) if the study is incomplete.
pub fn report(a: &Aggregated) -> Result<()> {
    let r = &a.results;
    if !r.failed_runs.is_empty() {
        eprintln!(
            "{} runs failed after their retries: {} (see runs/run-NNNNN.failed.txt)",
            r.failed_runs.len(),
            list(&r.failed_runs)
        );
    }
    if a.complete() {
        return Ok(());
    }
    for t in &a.incomplete {
        if t.has_partial {
            eprintln!(
                "task {} of {}: {} runs without a record: {}",
                t.task,
                a.tasks,
                t.missing.len(),
                list(&t.missing)
            );
        } else {
            eprintln!(
                "task {} of {}: no partial aggregate (the task failed, was cancelled or has not run); its {} runs: {}",
                t.task,
                a.tasks,
                t.missing.len(),
                list(&t.missing)
            );
        }
    }
    eprintln!(
        "to finish the study: beltsim run --resume {} --launcher slurm (resubmits only these tasks), \
         or on one machine: beltsim run --resume {}",
        a.dir.display(),
        a.dir.display()
    );
    Err(Failure::Aborted(format!(
        "study incomplete: {} of {} runs missing",
        r.missing_runs.len(),
        r.missing_runs.len() + r.runs.len() + r.failed_runs.len()
    ))
    .into())
}

pub fn run(dir: &Path, quiet: bool) -> Result<()> {
    let a = aggregate::aggregate(dir)?;
    if !quiet {
        print_table(&a.results, dir);
        eprintln!(
            "merged {} partial aggregates of {} tasks (checked against the run records; \
             the tasks' statistics merged directly agree to {:.1e} relative)",
            a.partials, a.tasks, a.max_rel_diff_merge
        );
    }
    report(&a)
}
