//! What a study's Rerun recording shows of its finished runs: as each run ends, its energy
//! residual, its point's V_x so far and the snapshot and trajectory of each point's first seed; as
//! each point's last run ends, the point's V_x with its standard error and its profiles. The live
//! aggregator and `beltsim aggregate` (which logs a study that ran elsewhere) share it.

use std::path::Path;

use anyhow::Result;
use beltsim_study::Plan;

use crate::point_stats::PointStats;
use crate::record::RunRecord;
use crate::recorder::Recorder;

/// The per-point statistics behind a study's recording, grown run by run.
#[derive(Debug)]
pub struct StudyLog {
    plan: Plan,
    stats: Vec<PointStats>,
    /// Smallest seed of each point (its snapshot and trajectory are recorded).
    first_seed: Vec<Option<u64>>,
    /// Runs of each point in the plan, and those ended so far (done, failed or not needed).
    runs_of: Vec<usize>,
    ended: Vec<usize>,
    /// Whether a point's V_x and profiles are in the recording.
    logged: Vec<bool>,
}

impl StudyLog {
    /// Empty statistics for every point of `plan`.
    pub fn new(plan: Plan) -> Self {
        let n = plan.points.len();
        let mut first_seed = vec![None::<u64>; n];
        let mut runs_of = vec![0; n];
        for r in &plan.runs {
            let s = &mut first_seed[r.point as usize];
            *s = Some(s.map_or(r.seed, |x| x.min(r.seed)));
            runs_of[r.point as usize] += 1;
        }
        Self {
            stats: vec![PointStats::default(); n],
            first_seed,
            runs_of,
            ended: vec![0; n],
            logged: vec![false; n],
            plan,
        }
    }

    /// The plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The statistics so far.
    pub fn stats(&self) -> &[PointStats] {
        &self.stats
    }

    /// A run ended with record `r`: add it to its point, log the run (its energy residual, its
    /// point's V_x so far, the pictures of a point's first seed) and, when it was the point's
    /// last run, the point.
    pub fn run_finished(&mut self, r: &RunRecord, rec: &Recorder) -> Result<()> {
        let p = r.run.point as usize;
        self.stats[p].add(r);
        self.log_run(r, rec)?;
        self.run_ended(r.run.point, rec)
    }

    /// Run of point `point` ended without a record (failed, or not needed by an adaptive
    /// study): when it was the point's last run, log the point.
    pub fn run_ended(&mut self, point: u32, rec: &Recorder) -> Result<()> {
        let p = point as usize;
        self.ended[p] += 1;
        if self.ended[p] >= self.runs_of[p] {
            self.log_point(p, rec)?;
        }
        Ok(())
    }

    /// Log every point with runs that is not in the recording yet (the study ended).
    pub fn finish(&mut self, rec: &Recorder) -> Result<()> {
        for p in 0..self.stats.len() {
            if !self.logged[p] {
                self.log_point(p, rec)?;
            }
        }
        Ok(())
    }

    fn log_run(&self, r: &RunRecord, rec: &Recorder) -> Result<()> {
        let spec = &r.run;
        let p = spec.point as usize;
        let series = &r.output.series;
        rec.energy_residual(spec.id, &series.time_s, &series.energy_residual)?;
        rec.vx_running(spec.point, self.stats[p].vx.mean)?;
        if self.first_seed[p] == Some(spec.seed) {
            if let Some(s) = r.output.snapshots.last() {
                rec.snapshot(spec.point, s, r.mean_diameter_m, r.width_m, r.obstacle_m)?;
            }
            if let Some(t) = &r.output.trajectory {
                rec.trajectory(spec.point, t, r.mean_diameter_m, r.width_m, r.obstacle_m)?;
            }
        }
        Ok(())
    }

    /// Log point `p`'s V_x and profiles (once; nothing while it has no run).
    fn log_point(&mut self, p: usize, rec: &Recorder) -> Result<()> {
        let s = &self.stats[p];
        if s.vx.n == 0 || self.logged[p] {
            return Ok(());
        }
        self.logged[p] = true;
        rec.vx_point(p as u32, s.vx.mean, s.vx_sem())?;
        let bins = s.rho.len();
        let z: Vec<f64> = (0..bins).map(|k| self.plan.bin_centre_d(k)).collect();
        let rho: Vec<(f64, f64)> = s.rho.iter().map(|r| (r.mean, r.sem())).collect();
        let ux: Vec<(f64, f64)> =
            s.ux.iter()
                .map(|r| {
                    if r.n > 0 {
                        (r.mean, r.sem())
                    } else {
                        (f64::NAN, f64::NAN)
                    }
                })
                .collect();
        rec.profiles(p as u32, &z, &rho, &ux)
    }
}

/// Log a finished study to `rec` as the live aggregator logs it (for `beltsim aggregate`, whose
/// study ran elsewhere): each run of `runs` (records in `dir`) as it ends; then each point's
/// V_x and profiles from `stats` (the merged statistics), every run's state (`failed` the
/// failed runs) and the counters.
pub fn log_finished(
    rec: &Recorder,
    plan: &Plan,
    dir: &Path,
    runs: &[u32],
    failed: &[u32],
    stats: Vec<PointStats>,
    counters: &[(&str, f64)],
) -> Result<()> {
    let mut log = StudyLog::new(plan.clone());
    let n = plan.runs.len();
    let mut fraction = vec![0.0; n];
    let mut retries = vec![0; n];
    for &r in runs {
        if let Some(record) = RunRecord::load(dir, &plan.runs[r as usize])? {
            log.stats[record.run.point as usize].add(&record);
            log.log_run(&record, rec)?;
            fraction[r as usize] = 1.0;
            retries[r as usize] = record.attempt;
        }
    }
    log.stats = stats;
    log.finish(rec)?;
    let mut is_failed = vec![false; n];
    for &r in failed {
        if let Some(f) = is_failed.get_mut(r as usize) {
            *f = true;
        }
    }
    rec.runs(&fraction, &is_failed, &retries)?;
    rec.counters(counters)
}
