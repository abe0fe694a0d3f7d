//! The study's tidy results: one row per point, observable and bin, with the ensemble mean, its
//! standard error across seeds, the within-run (time-averaging) error, and the counts behind
//! them. Written as `results.json` and `results.csv`, from the persisted run records.

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use beltsim_study::{Plan, RunSpec};

use crate::atomic::Batch;
use crate::figures::labels;
use crate::point_stats::PointStats;
use crate::record::{AttemptStart, RunRecord};
use crate::tabular;

/// One row of the results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Point index.
    pub point: u32,
    /// Axis values of the point, as text, in the order of `Plan::axes`: a string value without
    /// its TOML quotes (`stratified`), anything else as the study file gives it.
    pub params: Vec<String>,
    /// "vx" (m/s), "rho" (1/`<d>`^2) or "ux" (m/s).
    pub observable: String,
    /// Bin centre height above the belt (`<d>`); `None` for V_x.
    pub z_d: Option<f64>,
    /// Ensemble mean.
    #[serde(deserialize_with = "nan_if_null")]
    pub mean: f64,
    /// Standard error of the mean across seeds (NaN for one seed).
    #[serde(deserialize_with = "nan_if_null")]
    pub sem: f64,
    /// The size-adjusted mean: the ensemble mean corrected by each seed's realized mean
    /// diameter, whose expectation is known (control variate; `None` for fewer than 3 seeds).
    #[serde(default)]
    pub mean_cv: Option<f64>,
    /// Its standard error, with the fit's uncertainty, widened so that `mean_cv ± sem_cv` is a
    /// 68.27% interval also for few seeds.
    #[serde(default)]
    pub sem_cv: Option<f64>,
    /// Standard error from the runs' own time averages (V_x only).
    pub sem_within: Option<f64>,
    /// Seeds behind the figure.
    pub n: u64,
    /// Samples behind the figure (V_x only).
    pub samples: Option<u64>,
}

/// One run of the study, from its record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// Run id.
    pub run: u32,
    /// Point.
    pub point: u32,
    /// Seed.
    pub seed: u64,
    /// Attempt that produced the record, counted in the invocation that ran it (0 = first).
    pub attempt: u32,
    /// Every attempt of the run, oldest first, with where it started: `settling` at step 0
    /// from the beginning, or the stage (`shaking` with the cycle) of the checkpoint it
    /// continued. Its length is the number of attempts the run took.
    #[serde(default)]
    pub attempts: Vec<AttemptStart>,
    /// The run's own V_x (m/s) and its blocking error.
    #[serde(deserialize_with = "nan_if_null")]
    pub vx_m_s: f64,
    /// Blocking standard error of the run's V_x (m/s).
    #[serde(deserialize_with = "nan_if_null")]
    pub vx_sem_m_s: f64,
    /// Wall time of the run in its worker (s).
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_time_s: f64,
    /// Whether the bed settled before shaking.
    pub settled: bool,
}

impl RunRow {
    /// How many attempts the run took: its log's length, or one more than the attempt that
    /// produced the record (counted in its invocation), if that is more.
    pub fn attempt_count(&self) -> usize {
        self.attempts.len().max(self.attempt as usize + 1)
    }
}

/// Everything `results.json` holds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Results {
    /// Study name.
    pub study: String,
    /// Axis keys.
    pub axes: Vec<String>,
    /// Seeds per point asked for.
    pub seeds: u32,
    /// The rows.
    pub rows: Vec<Row>,
    /// Every run with a record.
    pub runs: Vec<RunRow>,
    /// Runs that failed: stopped by a guard, or lost (crashed, killed, stalled) on every attempt.
    pub failed_runs: Vec<u32>,
    /// Runs whose records are missing (study interrupted).
    pub missing_runs: Vec<u32>,
    /// Telemetry counters of the aggregator, if it ran.
    pub telemetry: Option<serde_json::Value>,
}

/// Run `run`'s record in `dir` ([`RunRecord::load`]), refused when its profile bins are not
/// those of `plan`: the heights of every row, figure and recording are the plan's bin centres,
/// and a record binned otherwise (its scene changed after the study was planned) would be
/// reported at the wrong heights.
pub fn load_record(plan: &Plan, dir: &Path, run: &RunSpec) -> Result<Option<RunRecord>> {
    let Some(rec) = RunRecord::load(dir, run)? else {
        return Ok(None);
    };
    let width_d = rec.bin_width_m / rec.mean_diameter_m;
    let bins = rec.output.blocks.first().map_or(0, |b| b.count.len());
    let path = crate::record::record_path(dir, run.id);
    anyhow::ensure!(
        (width_d - plan.bin_width_d).abs() <= 1e-9 * plan.bin_width_d.abs(),
        "{}: run {} has profile bins of {width_d} <d>, its plan ({}) bins of {} <d> \
         (output.bin_width_d); the scene changed after the study was planned: run the study \
         again in a new output folder",
        path.display(),
        run.id,
        dir.join(beltsim_study::PLAN_FILE).display(),
        plan.bin_width_d
    );
    anyhow::ensure!(
        bins <= plan.bins,
        "{}: run {} has {bins} profile bins, its plan ({}) at most {} (output.bin_count); the \
         scene changed after the study was planned: run the study again in a new output folder",
        path.display(),
        run.id,
        dir.join(beltsim_study::PLAN_FILE).display(),
        plan.bins
    );
    Ok(Some(rec))
}

/// Per-point statistics from the records in `dir`, the runs found, and the missing run ids.
pub fn collect(plan: &Plan, dir: &Path) -> Result<(Vec<PointStats>, Vec<RunRow>, Vec<u32>)> {
    collect_runs(plan, dir, |_| true)
}

/// [`collect`] over the runs that `keep` selects (a share of the study), in run order; the
/// statistics have every point of the plan.
pub fn collect_runs(
    plan: &Plan,
    dir: &Path,
    keep: impl Fn(&RunSpec) -> bool,
) -> Result<(Vec<PointStats>, Vec<RunRow>, Vec<u32>)> {
    let mut stats = vec![PointStats::default(); plan.points.len()];
    let mut runs = Vec::new();
    let mut missing = Vec::new();
    for r in plan.runs.iter().filter(|r| keep(r)) {
        match load_record(plan, dir, r)? {
            Some(rec) => {
                stats[r.point as usize].add(&rec);
                runs.push(RunRow {
                    run: r.id,
                    point: r.point,
                    seed: r.seed,
                    attempt: rec.attempt,
                    attempts: rec.attempts.clone(),
                    vx_m_s: rec.vx_mean(),
                    vx_sem_m_s: rec.vx_sem_within(),
                    wall_time_s: rec.wall_time_s,
                    settled: rec.output.settle.settled,
                });
            }
            None => missing.push(r.id),
        }
    }
    Ok((stats, runs, missing))
}

/// The tidy rows of per-point statistics; profile heights are the plan's bin centres.
pub fn rows(plan: &Plan, stats: &[PointStats]) -> Vec<Row> {
    let mut out = Vec::new();
    for (p, s) in plan.points.iter().zip(stats) {
        let params: Vec<String> = p.coords.iter().map(|(_, v)| labels::plain(v)).collect();
        if s.vx.n == 0 {
            continue;
        }
        let vx_cv = s.vx_adjusted();
        out.push(Row {
            point: p.index,
            params: params.clone(),
            observable: "vx".into(),
            z_d: None,
            mean: s.vx.mean,
            sem: s.vx_sem(),
            mean_cv: vx_cv.map(|a| a.mean),
            sem_cv: vx_cv.map(|a| a.sem),
            sem_within: Some(s.vx_sem_within()),
            n: s.vx.n,
            samples: Some(s.samples),
        });
        for (name, v) in [("rho", &s.rho), ("ux", &s.ux)] {
            for (k, r) in v.iter().enumerate() {
                if r.n == 0 {
                    continue;
                }
                let adjusted = if name == "rho" {
                    s.rho_adjusted(k)
                } else {
                    s.ux_adjusted(k)
                };
                out.push(Row {
                    point: p.index,
                    params: params.clone(),
                    observable: name.into(),
                    z_d: Some(plan.bin_centre_d(k)),
                    mean: r.mean,
                    sem: r.sem(),
                    mean_cv: adjusted.map(|a| a.mean),
                    sem_cv: adjusted.map(|a| a.sem),
                    sem_within: None,
                    n: r.n,
                    samples: None,
                });
            }
        }
    }
    out
}

/// JSON writes NaN (an undefined standard error, e.g. of one seed) as null: read it back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Read the `results.json` of `dir`.
pub fn read(dir: &Path) -> Result<Results> {
    let p = dir.join("results.json");
    let text =
        std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a results file", p.display()))
}

/// One record of `results.csv`: the row's cells in the order of the header.
#[derive(Serialize)]
struct CsvRow<'a>(
    u32,
    &'a [String],
    &'a str,
    #[serde(serialize_with = "tabular::shortest_opt")] Option<f64>,
    #[serde(serialize_with = "tabular::sci9")] f64,
    #[serde(serialize_with = "tabular::sci9")] f64,
    #[serde(serialize_with = "tabular::sci9_opt")] Option<f64>,
    #[serde(serialize_with = "tabular::sci9_opt")] Option<f64>,
    #[serde(serialize_with = "tabular::sci9_opt")] Option<f64>,
    u64,
    Option<u64>,
);

/// `results.csv` of `results`: a column per axis of `plan` after `point`; numbers as
/// [`crate::tabular`] writes them (an undefined one is an empty cell).
pub fn csv_bytes(plan: &Plan, results: &Results) -> Result<Vec<u8>> {
    let mut header = vec!["point".to_string()];
    header.extend(plan.axes.iter().cloned());
    header.extend(
        [
            "observable",
            "z_d",
            "mean",
            "sem",
            "mean_cv",
            "sem_cv",
            "sem_within",
            "n",
            "samples",
        ]
        .map(String::from),
    );
    tabular::to_csv_with_header(
        &header,
        results.rows.iter().map(|r| {
            CsvRow(
                r.point,
                &r.params,
                &r.observable,
                r.z_d,
                r.mean,
                r.sem,
                r.mean_cv,
                r.sem_cv,
                r.sem_within,
                r.n,
                r.samples,
            )
        }),
    )
}

/// Write `results.json` and `results.csv` into `dir`, atomically and together (one
/// [`Batch`]): both texts are made before either file is replaced.
pub fn write(dir: &Path, plan: &Plan, results: &Results) -> Result<()> {
    let json = serde_json::to_vec_pretty(results).context("serialise results")?;
    let csv = csv_bytes(plan, results).context("results.csv")?;
    let mut files = Batch::default();
    files.stage(&dir.join("results.json"), &json)?;
    files.stage(&dir.join("results.csv"), &csv)?;
    files.commit()
}
