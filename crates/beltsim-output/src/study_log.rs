//! What a study's Rerun recording shows of its finished runs: as each run ends, its progress
//! at 1, its point's statistics (the V_x curve over all points and the point's profiles), and
//! the snapshot and trajectory of each point's first seed. The live aggregator and
//! `beltsim aggregate` (which logs a study that ran elsewhere) share it.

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
}

impl StudyLog {
    /// Empty statistics for every point of `plan`.
    pub fn new(plan: Plan) -> Self {
        let mut first_seed = vec![None::<u64>; plan.points.len()];
        for r in &plan.runs {
            let s = &mut first_seed[r.point as usize];
            *s = Some(s.map_or(r.seed, |x| x.min(r.seed)));
        }
        Self {
            stats: vec![PointStats::default(); plan.points.len()],
            first_seed,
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

    /// A run ended with record `r`: add it to its point and log the run's end and the point.
    pub fn run_finished(&mut self, r: &RunRecord, rec: &Recorder) -> Result<()> {
        let spec = &r.run;
        rec.progress(
            spec.id,
            1.0,
            r.output.series.time_s.last().copied().unwrap_or(0.0),
        )?;
        let p = spec.point as usize;
        self.stats[p].add(r);
        self.log_point(p, rec)?;
        if self.first_seed[p] == Some(spec.seed) {
            if let Some(s) = r.output.snapshots.last() {
                rec.snapshot(spec.point, s, r.mean_diameter_m)?;
            }
            if let Some(t) = &r.output.trajectory {
                rec.trajectory(spec.point, t, r.mean_diameter_m)?;
            }
        }
        Ok(())
    }

    /// Log the V_x curve over every point with runs, and point `p`'s profiles.
    pub fn log_point(&self, p: usize, rec: &Recorder) -> Result<()> {
        let curve: Vec<(u32, f64, f64, f64)> = self
            .plan
            .points
            .iter()
            .zip(&self.stats)
            .filter(|(_, s)| s.vx.n > 0)
            .map(|(pt, s)| {
                let x = pt
                    .numeric
                    .first()
                    .copied()
                    .flatten()
                    .unwrap_or(pt.index as f64);
                (pt.index, x, s.vx.mean, s.vx_sem())
            })
            .collect();
        rec.vx_curve(&curve)?;
        let s = &self.stats[p];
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
/// study ran elsewhere): each run of `runs` (records in `dir`) as it ends; then the V_x curve
/// and every point's profiles from `stats` (the merged statistics), and the counters.
pub fn log_finished(
    rec: &Recorder,
    plan: &Plan,
    dir: &Path,
    runs: &[u32],
    stats: Vec<PointStats>,
    counters: &[(&str, f64)],
) -> Result<()> {
    let mut log = StudyLog::new(plan.clone());
    for &r in runs {
        if let Some(record) = RunRecord::load(dir, &plan.runs[r as usize])? {
            log.run_finished(&record, rec)?;
        }
    }
    log.stats = stats;
    for p in 0..log.plan.points.len() {
        if log.stats[p].vx.n > 0 {
            log.log_point(p, rec)?;
        }
    }
    rec.counters(counters)
}
