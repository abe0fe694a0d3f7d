//! `beltsim aggregate DIR`: merge the partial aggregates of a study run in shares (Slurm array
//! tasks) into the results a local run of the study writes: `results.{json,csv}`, the plots and
//! `study.rrd`.
//!
//! The partials are checked (this plan's digest, one share count, no task twice, each run in its
//! task's share and in one partial only). The statistics are rebuilt from the runs'
//! contributions, all partials together, in run order: the arithmetic of a local study, so the
//! results equal a local run's bit for bit (merging the tasks' [`PointStats`] with
//! [`PointStats::merge`] gives the same figures only to rounding, which for a sum of squared
//! deviations much smaller than the squared mean reaches 1e-9 relative and more). They are checked
//! against the run records (each covered run has its record, and the statistics recomputed from
//! the records are the same bits) and against the merged [`PointStats`] (to
//! [`MERGE_TOLERANCE`]). Runs without a record are reported per task, with the command that
//! finishes them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use beltsim_stats::Running;
use beltsim_study::{load_plan, plan_digest, Plan, Share, PLAN_FILE};
use beltsim_telemetry::Counters;

use crate::figures::study_figures;
use crate::partial::{self, Partial, PARTIALS_DIR};
use crate::point_stats::{Contribution, PointStats};
use crate::record::RunRecord;
use crate::recorder::Recorder;
use crate::results::{self, Results};
use crate::study_log::log_finished;

/// Largest relative difference allowed between the tasks' statistics merged with
/// [`PointStats::merge`] and those rebuilt from the runs' contributions in run order (merging
/// rounds differently from adding one run at a time: means are compared on the scale of the
/// larger of the mean and the spread, sums of squared deviations on that of `1e-6 n mean^2`).
pub const MERGE_TOLERANCE: f64 = 1e-9;

/// A task (share) that did not finish all its runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Incomplete {
    /// The share index (Slurm array task id).
    pub task: u32,
    /// Whether the task wrote its partial aggregate at all.
    pub has_partial: bool,
    /// Its runs without a record that did not fail.
    pub missing: Vec<u32>,
}

/// What `beltsim aggregate` found and wrote.
#[derive(Debug)]
pub struct Merged {
    /// Output folder.
    pub dir: PathBuf,
    /// The results written.
    pub results: Results,
    /// Number of shares (tasks) of the study.
    pub tasks: u32,
    /// Partial aggregates merged.
    pub partials: usize,
    /// Tasks with missing runs, in task order.
    pub incomplete: Vec<Incomplete>,
    /// Largest relative difference between the tasks' statistics merged with
    /// [`PointStats::merge`] and the results (rebuilt in run order, equal to a local study's bit
    /// for bit): what merging alone would have rounded differently.
    pub max_rel_diff_merge: f64,
}

impl Merged {
    /// Whether every run of the study has a record or failed after its retries.
    pub fn complete(&self) -> bool {
        self.incomplete.is_empty()
    }
}

/// Read every `partials/task-*.bin` of `dir`, in task order, and check them against the plan.
pub fn load_partials(dir: &Path, plan: &Plan) -> Result<Vec<Partial>> {
    let pdir = dir.join(PARTIALS_DIR);
    let entries = match std::fs::read_dir(&pdir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if dir.join("results.json").is_file() {
                // A study run on one machine writes its results itself, and no partials.
                bail!(
                    "{} does not exist: this study was not run in shares (--launcher slurm, \
                     --share) but on one machine, which writes its results itself; \
                     `beltsim run --resume {}` finishes it where runs are missing, \
                     `beltsim report {}` writes its report again",
                    pdir.display(),
                    dir.display(),
                    dir.display()
                )
            }
            bail!(
                "{} does not exist: no task of this study has written its partial aggregate yet",
                pdir.display()
            )
        }
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", pdir.display())),
    };
    let mut paths: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "bin")
                && p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("task-"))
        })
        .collect();
    paths.sort();
    if paths.is_empty() {
        bail!(
            "{} holds no partial aggregate (task-NNNN.bin): no task of this study has finished yet",
            pdir.display()
        );
    }
    let digest = plan_digest(dir)?;
    let mut out: Vec<(PathBuf, Partial)> = Vec::new();
    let mut owner: BTreeMap<u32, PathBuf> = BTreeMap::new();
    for path in paths {
        let p = Partial::load(&path)?;
        let name = path.display();
        if p.plan_digest != digest || p.stats.len() != plan.points.len() {
            bail!(
                "{name}: partial aggregate of another plan (study `{}`, plan digest {:016x}; {} has digest {digest:016x})",
                p.study,
                p.plan_digest,
                dir.join(PLAN_FILE).display()
            );
        }
        if let Some((first, q)) = out.first() {
            if q.share.count != p.share.count {
                bail!(
                    "{name}: share {} of a study split into {} tasks, but {} is share {} (one study, one split)",
                    p.share,
                    p.share.count,
                    first.display(),
                    q.share
                );
            }
        }
        if partial::partial_path(dir, p.share.index) != path {
            bail!(
                "{name}: holds share {}, expected at {}",
                p.share,
                partial::partial_path(dir, p.share.index).display()
            );
        }
        let ids = p
            .runs()
            .chain(p.failed.iter().copied())
            .chain(p.missing.iter().copied());
        for id in ids {
            if id as usize >= plan.runs.len() || !p.share.contains(id) {
                bail!("{name}: run {id} is not in share {}", p.share);
            }
            if let Some(other) = owner.insert(id, path.clone()) {
                bail!(
                    "run {id} is in two partial aggregates: {} and {name}",
                    other.display()
                );
            }
        }
        out.push((path, p));
    }
    Ok(out.into_iter().map(|(_, p)| p).collect())
}

/// Relative difference of two values (0 when both are equal, NaN included).
fn rel(a: f64, b: f64) -> f64 {
    if a == b || (a.is_nan() && b.is_nan()) {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

fn rel_running(a: &Running, b: &Running) -> f64 {
    if a.n != b.n {
        return f64::INFINITY;
    }
    // Rounding moves the mean on the scale of the spread when the mean is near zero, and the sum
    // of squared deviations on the scale of n mean^2 when the spread is tiny against the mean.
    let n = a.n.max(1) as f64;
    let mean = a.mean.abs().max(b.mean.abs());
    let sd = (a.m2.abs().max(b.m2.abs()) / n).sqrt();
    let dm = if a.mean == b.mean {
        0.0
    } else {
        (a.mean - b.mean).abs() / mean.max(sd).max(1e-300)
    };
    let d2 = if a.m2 == b.m2 {
        0.0
    } else {
        (a.m2 - b.m2).abs()
            / a.m2
                .abs()
                .max(b.m2.abs())
                .max(1e-6 * n * mean * mean)
                .max(1e-300)
    };
    dm.max(d2)
}

/// Largest relative difference between two sets of point statistics (infinite where their
/// counts differ).
pub fn max_rel_diff(a: &[PointStats], b: &[PointStats]) -> f64 {
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        if x.samples != y.samples
            || x.run_ids != y.run_ids
            || x.rho.len() != y.rho.len()
            || x.ux.len() != y.ux.len()
        {
            return f64::INFINITY;
        }
        worst = worst
            .max(rel_running(&x.vx, &y.vx))
            .max(rel(x.vx_within_var_sum, y.vx_within_var_sum));
        for (u, v) in x.rho.iter().zip(&y.rho).chain(x.ux.iter().zip(&y.ux)) {
            worst = worst.max(rel_running(u, v));
        }
    }
    worst
}

/// Merge the partial aggregates of `dir` and write the study's results, plots and `study.rrd`.
pub fn merge_partials(dir: &Path) -> Result<Merged> {
    let plan = load_plan(dir)?;
    let partials = load_partials(dir, &plan)?;
    let count = partials.first().map_or(1, |p| p.share.count).max(1);
    // Merge in task order.
    let mut merged = vec![PointStats::default(); plan.points.len()];
    let mut contributions: Vec<&Contribution> = Vec::new();
    let mut failed: Vec<u32> = Vec::new();
    let mut telemetry: Option<Counters> = None;
    for p in &partials {
        for (s, q) in merged.iter_mut().zip(&p.stats) {
            *s = s.merge(q);
        }
        contributions.extend(&p.contributions);
        failed.extend(&p.failed);
        if let Some(c) = &p.telemetry {
            *telemetry.get_or_insert_with(Counters::default) += c;
        }
    }
    failed.sort_unstable();
    // The statistics: every run's contribution in run order, the arithmetic of a local study.
    contributions.sort_by_key(|c| c.run);
    let covered: std::collections::HashSet<u32> = contributions.iter().map(|c| c.run).collect();
    let mut stats = vec![PointStats::default(); plan.points.len()];
    for c in &contributions {
        let point = plan.runs[c.run as usize].point;
        if c.point != point {
            bail!(
                "run {}: contribution to point {}, the plan has it at point {point}",
                c.run,
                c.point
            );
        }
        stats[point as usize].add_contribution(c);
    }
    // Cross-check with the records: every covered run has its record, and the statistics
    // recomputed from them in run order agree with the merged ones.
    let (from_records, runs, lost) =
        results::collect_runs(&plan, dir, |r| covered.contains(&r.id))?;
    if !lost.is_empty() {
        bail!(
            "runs {lost:?} are covered by a partial aggregate but have no record in {}: records were removed after their task ended; rerun the tasks with `beltsim run --resume {} --launcher slurm`",
            dir.join("runs").display(),
            dir.display()
        );
    }
    let bits =
        |s: &[PointStats]| bincode::serde::encode_to_vec(s, bincode::config::standard()).ok();
    if bits(&stats) != bits(&from_records) {
        bail!(
            "the partial aggregates disagree with the run records in {} (max relative difference {:e}): records changed after their task ended; rerun the tasks with `beltsim run --resume {} --launcher slurm`",
            dir.join("runs").display(),
            max_rel_diff(&stats, &from_records),
            dir.display()
        );
    }
    // The tasks' mergeable statistics, merged, agree with them to rounding.
    let max_rel = max_rel_diff(&merged, &stats);
    if max_rel > MERGE_TOLERANCE {
        bail!(
            "the merged partial statistics differ from the runs' contributions by {max_rel:e} (relative), more than {MERGE_TOLERANCE:e}: a partial aggregate is inconsistent"
        );
    }
    // Missing runs, by task: those of tasks without a partial, and those a partial lists.
    let mut incomplete = Vec::new();
    let mut missing = Vec::new();
    for index in 0..count {
        let share = Share { index, count };
        let (has_partial, m): (bool, Vec<u32>) =
            match partials.iter().find(|p| p.share.index == index) {
                Some(p) => (true, p.missing.clone()),
                None => (
                    false,
                    plan.runs
                        .iter()
                        .map(|r| r.id)
                        .filter(|&id| share.contains(id))
                        .collect(),
                ),
            };
        if !has_partial || !m.is_empty() {
            missing.extend(&m);
            incomplete.push(Incomplete {
                task: index,
                has_partial,
                missing: m,
            });
        }
    }
    missing.sort_unstable();
    let out = Results {
        study: plan.name.clone(),
        axes: plan.axes.clone(),
        seeds: plan.seeds,
        rows: results::rows(&plan, &stats),
        runs,
        failed_runs: failed.clone(),
        missing_runs: missing,
        telemetry: telemetry.as_ref().map(serde_json::to_value).transpose()?,
    };
    results::write(dir, &plan, &out)?;
    study_figures(dir, &plan, &stats)?;
    // The recording: what a local study's aggregator logs by its end, from the records and the
    // merged statistics (the per-task live recordings stay in partials/).
    let rec = Recorder::open_study(&dir.join("study.rrd"), &plan, None)?;
    let done: Vec<u32> = out.runs.iter().map(|r| r.run).collect();
    for &r in &done {
        if let Some(record) = RunRecord::load(dir, &plan.runs[r as usize])? {
            log_blocks(&rec, r, &record)?;
        }
    }
    let c = telemetry.clone().unwrap_or_default();
    log_finished(
        &rec,
        &plan,
        dir,
        &done,
        &failed,
        stats,
        &Recorder::study_counters(done.len(), failed.len(), &c),
    )?;
    rec.finish()?;
    Ok(Merged {
        dir: dir.to_path_buf(),
        results: out,
        tasks: count,
        partials: partials.len(),
        incomplete,
        max_rel_diff_merge: max_rel,
    })
}

/// A run's block diagnostics, as its worker published them (kinetic energy and largest overlap
/// of each block, at the block's end on `sim_time`).
fn log_blocks(rec: &Recorder, run: u32, r: &RunRecord) -> Result<()> {
    let period_s = r.output.steps_per_cycle as f64 * r.output.dt_s;
    for b in &r.output.blocks {
        rec.block(
            run,
            (b.first_cycle + b.cycles) as f64 * period_s,
            b.kinetic_sum / b.samples.max(1) as f64,
            b.max_overlap,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats_of(values: &[f64]) -> PointStats {
        PointStats {
            vx: Running::of(values),
            ..PointStats::default()
        }
    }

    #[test]
    fn merging_rounds_differently_and_the_check_allows_it() {
        // Six values spread by 1e-6 of their mean, in two shares: the merge's sum of squares
        // differs from the sequential one far beyond 1e-12 relative, within the check's scale.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut worst_raw, mut worst_checked) = (0.0f64, 0.0f64);
        for _ in 0..500 {
            let v: Vec<f64> = (0..6).map(|_| 0.8 + 1e-6 * uniform()).collect();
            let whole = stats_of(&v);
            let even: Vec<f64> = v.iter().step_by(2).copied().collect();
            let odd: Vec<f64> = v.iter().skip(1).step_by(2).copied().collect();
            let merged = stats_of(&even).merge(&stats_of(&odd));
            worst_raw = worst_raw.max((merged.vx.m2 - whole.vx.m2).abs() / whole.vx.m2);
            worst_checked = worst_checked.max(max_rel_diff(&[merged], &[whole]));
        }
        eprintln!(
            "m2: merge against push up to {worst_raw:e} relative; {worst_checked:e} as checked"
        );
        assert!(worst_raw > 1e-10, "{worst_raw}");
        assert!(worst_checked <= MERGE_TOLERANCE, "{worst_checked}");
        // A different count is no rounding.
        let v = [1.0, 2.0, 3.0];
        assert_eq!(
            max_rel_diff(&[stats_of(&v[..2])], &[stats_of(&v)]),
            f64::INFINITY
        );
    }
}
