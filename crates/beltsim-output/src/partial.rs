//! Shares of a study and their partial aggregates.
//!
//! A study can be split into `count` shares (one per Slurm array task): share `index` holds the
//! runs whose id satisfies `id % count == index`. Each share is run by its own coordinator, with
//! its own aggregator and telemetry, in the study's (shared) output folder; at its end the share's
//! aggregator writes `partials/task-NNNN.bin` instead of `results.*`: the mergeable per-point
//! statistics of the share's runs ([`PointStats`], computed from the run records as a local study
//! computes them), what each run contributes to them ([`Contribution`]), the run ids covered, its
//! failed and missing runs, its telemetry counters, and the identity of the plan (a digest of
//! `plan.json`). `beltsim aggregate` ([`crate::merge`]) merges them.
//!
//! Files of share `K` in the output folder: `telemetry-task-K.json` (its telemetry identity, for
//! the clean-up of a killed task), `partials/task-NNNN.rrd` (its live Rerun recording) and
//! `partials/task-NNNN.bin` (bincode 2, written atomically).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use beltsim_study::{plan_digest, Plan, Share};
use beltsim_telemetry::Counters;

use crate::envelope;
use crate::point_stats::{Contribution, PointStats};
use crate::results::{self, Results};

/// Format version of the partial aggregates (4: the runs' size draws and the co-moments of
/// the adjusted means; 3: sealed with a checksum of the payload, [`crate::envelope`]; 2: the
/// runs covered are those of the contributions).
pub const PARTIAL_VERSION: u32 = 4;

/// Folder of the partial aggregates and the per-task recordings, in a study's output folder.
pub const PARTIALS_DIR: &str = "partials";

/// Path of share `index`'s partial aggregate in `dir`.
pub fn partial_path(dir: &Path, index: u32) -> PathBuf {
    dir.join(PARTIALS_DIR).join(format!("task-{index:04}.bin"))
}

/// Path of the Rerun recording of an invocation: `study.rrd`, or the share's own.
pub fn rrd_path(dir: &Path, share: Option<Share>) -> PathBuf {
    match share {
        None => dir.join("study.rrd"),
        Some(s) => dir
            .join(PARTIALS_DIR)
            .join(format!("task-{:04}.rrd", s.index)),
    }
}

/// Path of the telemetry identity of an invocation: `telemetry.json`, or the share's own.
pub fn telemetry_path(dir: &Path, share: Option<Share>) -> PathBuf {
    match share {
        None => dir.join("telemetry.json"),
        Some(s) => dir.join(format!("telemetry-task-{}.json", s.index)),
    }
}

/// The partial aggregate of one share.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Partial {
    /// [`PARTIAL_VERSION`].
    pub version: u32,
    /// Study name.
    pub study: String,
    /// [`plan_digest`] of the plan it was computed for.
    pub plan_digest: u64,
    /// The share.
    pub share: Share,
    /// Statistics per point (every point of the plan; empty where the share has no run).
    pub stats: Vec<PointStats>,
    /// What each of the share's runs with a record adds to its point's statistics, in run
    /// order: replayed in run order over all partials, they give the statistics a local study
    /// computes, bit for bit.
    pub contributions: Vec<Contribution>,
    /// The share's runs that failed: stopped by a guard, or lost (crashed, killed, stalled) on
    /// every attempt.
    pub failed: Vec<u32>,
    /// The share's runs without a record that did not fail (the task was interrupted).
    pub missing: Vec<u32>,
    /// Telemetry counters of the share's aggregator, if it ran.
    pub telemetry: Option<Counters>,
}

impl Partial {
    /// Compute share `share`'s partial aggregate from the run records in `dir` and write it
    /// atomically to [`partial_path`].
    pub fn write(
        dir: &Path,
        plan: &Plan,
        share: Share,
        mut failed: Vec<u32>,
        telemetry: Option<Counters>,
    ) -> Result<Partial> {
        let mut stats = vec![PointStats::default(); plan.points.len()];
        let mut contributions = Vec::new();
        let mut missing = Vec::new();
        for r in plan.runs.iter().filter(|r| share.contains(r.id)) {
            match results::load_record(plan, dir, r)? {
                Some(rec) => {
                    let c = Contribution::of(&rec);
                    stats[r.point as usize].add_contribution(&c);
                    contributions.push(c);
                }
                None => missing.push(r.id),
            }
        }
        failed.retain(|&r| share.contains(r));
        failed.sort_unstable();
        let missing = missing
            .into_iter()
            .filter(|m| !failed.contains(m))
            .collect();
        let p = Partial {
            version: PARTIAL_VERSION,
            study: plan.name.clone(),
            plan_digest: plan_digest(dir)?,
            share,
            stats,
            contributions,
            failed,
            missing,
            telemetry,
        };
        envelope::save(
            &partial_path(dir, share.index),
            &p,
            PARTIAL_VERSION,
            "partial aggregate",
        )?;
        Ok(p)
    }

    /// Read a partial aggregate (any plan; [`crate::merge`] checks that it is this one's).
    pub fn load(path: &Path) -> Result<Partial> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        let p: Partial = envelope::open(&bytes, PARTIAL_VERSION, path, "partial aggregate")?;
        if p.version != PARTIAL_VERSION {
            bail!(
                "{}: partial aggregate of format version {}, this beltsim reads version {}",
                path.display(),
                p.version,
                PARTIAL_VERSION
            );
        }
        Ok(p)
    }

    /// The share's runs with a record (those the statistics cover), in run order.
    pub fn runs(&self) -> impl Iterator<Item = u32> + '_ {
        self.contributions.iter().map(|c| c.run)
    }

    /// The share's own results (its rows only), as a local study reports them; the per-run rows
    /// are read from the records in `dir`.
    pub fn to_results(&self, plan: &Plan, dir: &Path) -> Result<Results> {
        let covered: std::collections::HashSet<u32> = self.runs().collect();
        let (_, runs, _) = results::collect_runs(plan, dir, |r| covered.contains(&r.id))?;
        Ok(Results {
            study: plan.name.clone(),
            axes: plan.axes.clone(),
            seeds: plan.seeds,
            rows: results::rows(plan, &self.stats),
            runs,
            failed_runs: self.failed.clone(),
            missing_runs: self.missing.clone(),
            telemetry: self
                .telemetry
                .as_ref()
                .map(serde_json::to_value)
                .transpose()?,
        })
    }
}
