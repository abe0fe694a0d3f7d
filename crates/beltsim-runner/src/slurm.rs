//! `beltsim run STUDY --launcher slurm`: a study as a Slurm job array.
//!
//! The output folder is prepared as for a local study (`plan.json`), then two jobs are
//! submitted with `sbatch`:
//! - a job array, `slurm/array.sh`: task `K` of `N` runs `beltsim run --resume DIR --share K/N`
//!   on its node (a local coordinator, its workers, iceoryx2 telemetry and aggregator, all on that
//!   node), which writes the share's run records and its partial aggregate
//!   (`partials/task-NNNN.bin`, see [`beltsim_output::partial`]);
//! - an aggregate job, `slurm/aggregate.sh`, that depends on the array (`afterany`: it runs even
//!   when tasks failed) and runs `beltsim aggregate DIR` ([`beltsim_output::merge`]).
//!
//! The split `N` of a folder is kept in `slurm/jobs.json` with every submission's job ids: a
//! resumed submission (`beltsim run --resume DIR --launcher slurm`) keeps it, so the partial
//! aggregates of finished tasks stay valid, and resubmits only the tasks that have runs without a
//! record or no partial aggregate. Array tasks are submitted with `--requeue`, so that Slurm
//! requeues those its nodes fail under; a task that fails otherwise is reported by the
//! aggregate job, and the resumed submission finishes it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use beltsim_output::atomic::write_atomic;
use beltsim_output::partial::{self, Partial};
use beltsim_output::record::RunRecord;
use beltsim_study::{plan_digest, Plan, Share};

use crate::error::{RunError, RunResult};
use crate::folder::prepare;
use crate::options::RunArgs;

/// Folder of the job scripts, `jobs.json` and the jobs' logs, in a study's output folder.
pub const SLURM_DIR: &str = "slurm";

/// Seconds before an array task's time limit at which Slurm sends its coordinator SIGTERM
/// (`--signal=B:TERM@90`; Slurm may send it up to a minute earlier): time for the workers to
/// save their checkpoints and for the coordinator to end before the limit.
pub const SIGNAL_LEAD_S: u32 = 90;

/// Array tasks of a new submission without `--tasks` (at most one per run).
pub const DEFAULT_TASKS: u32 = 4;

/// Options of the Slurm launcher.
#[derive(Clone, Debug, Default)]
pub struct SlurmArgs {
    /// Array tasks (shares) to split a new study into (default [`DEFAULT_TASKS`], at most the
    /// number of runs). A folder keeps the split of its first submission.
    pub tasks: Option<u32>,
    /// Extra `sbatch` arguments, given to both the array and the aggregate job (e.g.
    /// `--partition=debug`, `--time=1:00:00`, `--cpus-per-task=8`).
    pub sbatch_args: Vec<String>,
    /// Block until the aggregate job has ended (polling `squeue` every 2 s).
    pub wait: bool,
    /// No messages on stderr beyond errors.
    pub quiet: bool,
}

/// One submission, as kept in `slurm/jobs.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    /// Job id of the array (`None`: every task had finished; only the aggregate job ran).
    pub array_job: Option<String>,
    /// Array task ids submitted.
    pub array_tasks: Vec<u32>,
    /// Job id of the aggregate job.
    pub aggregate_job: String,
    /// Time of the submission (s since the Unix epoch).
    pub submitted_unix_s: u64,
}

/// `slurm/jobs.json`: the split of the folder and its submissions, oldest first.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobsFile {
    /// Number of shares (array tasks) the study is split into.
    pub tasks: u32,
    /// Every submission.
    pub submissions: Vec<Submission>,
}

/// What [`submit`] did.
#[derive(Debug)]
pub struct Submitted {
    /// Output folder (absolute).
    pub dir: PathBuf,
    /// The plan.
    pub plan: Plan,
    /// Number of shares.
    pub tasks: u32,
    /// This submission.
    pub submission: Submission,
}

fn jobs_path(dir: &Path) -> PathBuf {
    dir.join(SLURM_DIR).join("jobs.json")
}

/// Read `slurm/jobs.json` of `dir`, if the folder was submitted before.
pub fn load_jobs(dir: &Path) -> Result<Option<JobsFile>> {
    let p = jobs_path(dir);
    match std::fs::read_to_string(&p) {
        Ok(t) => Ok(Some(serde_json::from_str(&t).with_context(|| {
            format!("{}: not a beltsim Slurm jobs file", p.display())
        })?)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("cannot read {}", p.display())),
    }
}

/// Quote `s` for bash (single quotes).
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// `0-3,5,7-8`: task ids as a Slurm array range list.
pub fn array_spec(ids: &[u32]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < ids.len() {
        let mut j = k;
        while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
            j += 1;
        }
        parts.push(if j == k {
            ids[k].to_string()
        } else {
            format!("{}-{}", ids[k], ids[j])
        });
        k = j + 1;
    }
    parts.join(",")
}

/// Whether share `share` of the study in `dir` still has work: a run without a record, or no
/// readable partial aggregate of this plan.
fn needs_run(dir: &Path, plan: &Plan, share: Share, digest: u64) -> bool {
    let has_partial = Partial::load(&partial::partial_path(dir, share.index))
        .is_ok_and(|p| p.plan_digest == digest && p.share == share);
    !has_partial
        || plan
            .runs
            .iter()
            .filter(|r| share.contains(r.id))
            .any(|r| !matches!(RunRecord::load(dir, r), Ok(Some(_))))
}

/// Run `sbatch --parsable ARGS`, returning the job id.
fn sbatch(args: &[String]) -> Result<String> {
    let o = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .output()
        .context("cannot run `sbatch` (is Slurm installed and on PATH?)")?;
    if !o.status.success() {
        bail!(
            "sbatch {} failed ({}): {}",
            args.join(" "),
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    let out = String::from_utf8_lossy(&o.stdout);
    let id = out
        .trim()
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        bail!("sbatch printed no job id (stdout `{}`)", out.trim());
    }
    Ok(id)
}

/// Job ids among `ids` that Slurm still has pending or running (`squeue`).
pub fn queued(ids: &[String]) -> Result<Vec<String>> {
    if ids.is_empty() {
        return Ok(Vec::new());
    }
    let o = Command::new("squeue")
        .args(["-h", "-o", "%A", "-j", &ids.join(",")])
        .output()
        .context("cannot run `squeue` (is Slurm installed and on PATH?)")?;
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        // Jobs long gone are unknown to Slurm.
        if err.contains("Invalid job id") {
            return Ok(Vec::new());
        }
        bail!("squeue failed ({}): {}", o.status, err.trim());
    }
    let mut out: Vec<String> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| l.trim().to_string())
        .filter(|l| !l.is_empty())
        .collect();
    out.sort();
    out.dedup();
    Ok(out)
}

fn write_script(path: &Path, body: &str) -> Result<()> {
    write_atomic(path, body.as_bytes())?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755))
        .with_context(|| format!("cannot make {} executable", path.display()))
}

/// Prepare the study's output folder and submit its job array and aggregate job.
pub fn submit(run: &RunArgs, slurm: &SlurmArgs) -> RunResult<Submitted> {
    if run.share.is_some() {
        return Err(RunError::Input(
            "--share is what the Slurm array tasks run; it does not go with --launcher slurm"
                .into(),
        ));
    }
    let (dir, plan) = prepare(run)?;
    if plan.target.is_some() {
        return Err(RunError::Input(format!(
            "{}: adaptive studies ([study.target]) decide seeds from every run of a point and \
             run on one machine; drop [study.target] to run it on Slurm",
            plan.study_file.display()
        )));
    }
    Ok(submit_prepared(dir, plan, slurm)?)
}

/// [`submit`] of a prepared folder.
fn submit_prepared(dir: PathBuf, plan: Plan, slurm: &SlurmArgs) -> Result<Submitted> {
    let dir = std::path::absolute(&dir)
        .with_context(|| format!("cannot make {} absolute", dir.display()))?;
    let exe = std::env::current_exe().context("cannot find the beltsim executable")?;
    let sdir = dir.join(SLURM_DIR);
    std::fs::create_dir_all(&sdir).with_context(|| format!("cannot create {}", sdir.display()))?;
    let previous = load_jobs(&dir)?;
    let runs = plan.runs.len().max(1) as u32;
    let count = match (&previous, slurm.tasks) {
        (Some(j), Some(t)) if t != j.tasks => bail!(
            "{} is split into {} tasks (slurm/jobs.json), not {t}: the partial aggregates of finished tasks hold their shares; omit --tasks",
            dir.display(),
            j.tasks
        ),
        (Some(j), _) => j.tasks,
        (None, Some(0)) => bail!("--tasks: give at least 1 array task"),
        (None, t) => t.unwrap_or(DEFAULT_TASKS).min(runs),
    };
    if let Some(j) = &previous {
        let ids: Vec<String> = j
            .submissions
            .iter()
            .flat_map(|s| s.array_job.iter().chain(std::iter::once(&s.aggregate_job)))
            .cloned()
            .collect();
        let active = queued(&ids)?;
        if !active.is_empty() {
            bail!(
                "jobs {} of an earlier submission of {} are still pending or running: wait for them (squeue -j {}) or cancel them (scancel {}) before resubmitting",
                active.join(","),
                dir.display(),
                active.join(","),
                active.join(" ")
            );
        }
    }
    let digest = plan_digest(&dir).map_err(anyhow::Error::from)?;
    let todo: Vec<u32> = (0..count)
        .filter(|&index| needs_run(&dir, &plan, Share { index, count }, digest))
        .collect();

    let q = |p: &Path| sh_quote(&p.display().to_string());
    let array_sh = sdir.join("array.sh");
    write_script(
        &array_sh,
        &format!(
            "#!/bin/bash\n\
             # One task of the Slurm job array of study `{name}`, written by `beltsim run --launcher slurm`.\n\
             # Task K runs the runs with id % {count} == K on its node (coordinator, workers, telemetry and\n\
             # aggregator all on the node) and writes partials/task-NNNN.bin into the output folder.\n\
             set -eu\n\
             exec {exe} run --resume {dir} --share \"${{SLURM_ARRAY_TASK_ID}}/{count}\" \\\n    \
             --jobs \"${{SLURM_CPUS_ON_NODE:-1}}\" --quiet\n",
            name = plan.name,
            exe = q(&exe),
            dir = q(&dir),
        ),
    )?;
    let aggregate_sh = sdir.join("aggregate.sh");
    write_script(
        &aggregate_sh,
        &format!(
            "#!/bin/bash\n\
             # The aggregate job of study `{name}`: merges the array tasks' partial aggregates into\n\
             # results.json, results.csv, the plots and study.rrd, and reports missing runs by task.\n\
             set -eu\n\
             exec {exe} aggregate {dir}\n",
            name = plan.name,
            exe = q(&exe),
            dir = q(&dir),
        ),
    )?;
    // The user's arguments come last, so that they override these (sbatch takes the last).
    let common = |name: String, log: &str, ours: &[String]| -> Vec<String> {
        let mut a = vec![
            format!("--job-name={name}"),
            format!("--chdir={}", dir.display()),
            format!("--output={}", sdir.join(log).display()),
        ];
        a.extend(ours.iter().cloned());
        a.extend(slurm.sbatch_args.iter().cloned());
        a
    };
    let array_job = if todo.is_empty() {
        None
    } else {
        // Ahead of a time limit, SIGTERM to the task's coordinator (the batch shell: the script
        // `exec`s it), whose workers save their checkpoints; `--resume` continues them.
        let signal = [format!("--signal=B:TERM@{SIGNAL_LEAD_S}")];
        let mut a = common(format!("beltsim-{}", plan.name), "task-%A_%a.log", &signal);
        a.push(format!("--array={}", array_spec(&todo)));
        a.push("--requeue".into());
        a.push(array_sh.display().to_string());
        Some(sbatch(&a)?)
    };
    let mut a = common(
        format!("beltsim-{}-aggregate", plan.name),
        "aggregate-%j.log",
        &[],
    );
    if let Some(id) = &array_job {
        a.push(format!("--dependency=afterany:{id}"));
    }
    a.push(aggregate_sh.display().to_string());
    let aggregate_job = sbatch(&a)?;
    let submission = Submission {
        array_job,
        array_tasks: todo,
        aggregate_job,
        submitted_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    };
    let mut jobs = previous.unwrap_or(JobsFile {
        tasks: count,
        submissions: Vec::new(),
    });
    jobs.submissions.push(submission.clone());
    write_atomic(&jobs_path(&dir), &serde_json::to_vec_pretty(&jobs)?)?;
    Ok(Submitted {
        dir,
        plan,
        tasks: count,
        submission,
    })
}

/// Wait until none of the submission's jobs is pending or running.
pub fn wait(s: &Submission) -> Result<()> {
    let ids: Vec<String> = s
        .array_job
        .iter()
        .chain(std::iter::once(&s.aggregate_job))
        .cloned()
        .collect();
    while !queued(&ids)?.is_empty() {
        std::thread::sleep(Duration::from_secs(2));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_specs_compress_ranges() {
        assert_eq!(array_spec(&[0, 1, 2, 3]), "0-3");
        assert_eq!(array_spec(&[1, 3, 4, 5, 9]), "1,3-5,9");
        assert_eq!(array_spec(&[7]), "7");
        assert_eq!(sh_quote("/a b/it's"), r"'/a b/it'\''s'");
    }
}
