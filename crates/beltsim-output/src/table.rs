//! What a study prints at its end: the V_x table and where its files are; and, for a study run
//! in shares, what is missing by task.

use std::path::Path;

use crate::merge::Merged;
use crate::results::Results;

/// Runs listed in a report before it says "and N more".
const SHOWN: usize = 12;

/// `1, 2, 3` for at most [`SHOWN`] ids, then "and N more".
pub fn id_list(ids: &[u32]) -> String {
    let mut s: Vec<String> = ids.iter().take(SHOWN).map(u32::to_string).collect();
    if ids.len() > SHOWN {
        s.push(format!("and {} more", ids.len() - SHOWN));
    }
    s.join(", ")
}

/// Print the summary table of a study's V_x rows, and where its results are.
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

/// Print (to stderr) the failed runs and, by task, the missing ones with the command that
/// finishes them.
pub fn print_missing(a: &Merged) {
    let r = &a.results;
    if !r.failed_runs.is_empty() {
        eprintln!(
            "{} runs failed after their retries: {} (see runs/run-NNNNN.failed.txt)",
            r.failed_runs.len(),
            id_list(&r.failed_runs)
        );
    }
    if a.complete() {
        return;
    }
    for t in &a.incomplete {
        if t.has_partial {
            eprintln!(
                "task {} of {}: {} runs without a record: {}",
                t.task,
                a.tasks,
                t.missing.len(),
                id_list(&t.missing)
            );
        } else {
            eprintln!(
                "task {} of {}: no partial aggregate (the task failed, was cancelled or has not run); its {} runs: {}",
                t.task,
                a.tasks,
                t.missing.len(),
                id_list(&t.missing)
            );
        }
    }
    eprintln!(
        "to finish the study: beltsim run --resume {} --launcher slurm (resubmits only these tasks), \
         or on one machine: beltsim run --resume {}",
        a.dir.display(),
        a.dir.display()
    );
}
