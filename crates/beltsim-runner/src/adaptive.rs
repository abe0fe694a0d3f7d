//! Adaptive studies (`[study.target]`): the plan holds `max_seeds` runs per point, of which
//! the first `seeds` are scheduled; when every scheduled run of a point has ended, the point's
//! statistics are computed from the records and, while a target is not met and the budget
//! lasts, its seeds are doubled. The decisions depend only on the records, so `--resume` makes
//! the same ones. `adaptive.json` reports them.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use beltsim_output::atomic::write_atomic;
use beltsim_output::point_stats::{self, PointStats};
use beltsim_output::record::RunRecord;
use beltsim_study::{describe, Plan, RunSpec, Target};
use serde::{Deserialize, Serialize};

/// What an adaptive study decided for each point, in `adaptive.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AdaptivePoint {
    /// Point.
    pub point: u32,
    /// Seeds scheduled in the end.
    pub seeds: u32,
    /// Runs with a record.
    pub runs_done: u32,
    /// V_x mean across seeds (m/s).
    pub vx_m_s: f64,
    /// The error of V_x the target is checked against (m/s), a 68.27% half-width
    /// ([`PointStats::vx_sem_best`]): the size-adjusted standard error from three seeds on,
    /// the plain one widened by Student's t at two.
    pub vx_sem_m_s: f64,
    /// Largest error of rho over the bins (1/`<d>`^2), each the plain standard error widened
    /// by Student's t for its seeds, as the target is checked.
    pub rho_sem_max_per_d2: f64,
    /// Whether every target is met.
    pub met: bool,
    /// Why the point stopped: "target met", "max_seeds", "budget", "interrupted".
    pub reason: String,
}

/// `adaptive.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AdaptiveReport {
    /// The targets.
    pub target: Target,
    /// Per point.
    pub points: Vec<AdaptivePoint>,
    /// Runs scheduled and done, and the runs left out (not needed).
    pub runs_done: u32,
    /// Runs of the plan not run (their points met the target or stopped).
    pub skipped_runs: Vec<u32>,
    /// Core-seconds the runs took (sum of their wall times) and the study's wall time (s).
    pub core_s: f64,
    /// Wall time of this invocation (s).
    pub wall_s: f64,
}

/// Path of the adaptive report.
pub fn adaptive_path(dir: &Path) -> PathBuf {
    dir.join("adaptive.json")
}

/// Per-point state of an adaptive study (inert for a fixed one: every run is scheduled).
pub(crate) struct Adaptive {
    per_point: u32,
    goal: Vec<u32>,
    pub(crate) outstanding: Vec<u32>,
    reason: Vec<Option<String>>,
    /// The statistics and core-seconds of each point's last decision, reused by the report.
    decided: Vec<Option<(PointStats, f64)>>,
}

impl Adaptive {
    pub(crate) fn new(plan: &Plan) -> Self {
        let per_point = plan.runs_per_point();
        let start = if plan.target.is_some() {
            plan.seeds
        } else {
            per_point
        };
        Self {
            per_point,
            goal: vec![start; plan.points.len()],
            outstanding: vec![0; plan.points.len()],
            reason: vec![None; plan.points.len()],
            decided: vec![None; plan.points.len()],
        }
    }

    /// The runs of point `p` (run ids are point-major: `p * per_point + k`).
    fn runs_of<'a>(&self, plan: &'a Plan, p: usize) -> &'a [RunSpec] {
        let per = self.per_point as usize;
        &plan.runs[p * per..(p + 1) * per]
    }

    pub(crate) fn scheduled(&self, plan: &Plan, run: u32) -> bool {
        let r = &plan.runs[run as usize];
        run % self.per_point < self.goal[r.point as usize]
    }

    fn stats(&self, dir: &Path, plan: &Plan, p: usize) -> (PointStats, f64) {
        let mut s = PointStats::default();
        let mut core = 0.0;
        for r in self.runs_of(plan, p) {
            if let Ok(Some(rec)) = RunRecord::load(dir, r) {
                core += rec.wall_time_s;
                s.add(&rec);
            }
        }
        (s, core)
    }

    /// The largest error of rho(z) over the bins seen by two seeds or more, each a 68.27%
    /// half-width ([`point_stats::one_sigma`]).
    fn rho_sem_max(s: &PointStats) -> f64 {
        s.rho
            .iter()
            .filter(|r| r.n >= 2)
            .map(point_stats::one_sigma)
            .fold(f64::NAN, f64::max)
    }

    fn met(plan: &Plan, s: &PointStats) -> bool {
        let Some(t) = &plan.target else {
            return true;
        };
        // Each error a 68.27% half-width: the size-adjusted one where it exists (3 seeds and
        // more), the plain one widened by Student's t before.
        let vx_ok = t
            .vx_sem_m_s
            .is_none_or(|v| s.vx.n >= 2 && s.vx_sem_best() <= v);
        let rho_ok = t
            .rho_sem_per_d2
            .is_none_or(|v| s.vx.n >= 2 && Self::rho_sem_max(s) <= v);
        vx_ok && rho_ok
    }

    /// All scheduled runs of point `p` have ended: decide whether it needs more seeds, and
    /// return the runs to start (those without a record).
    pub(crate) fn settle_point(
        &mut self,
        dir: &Path,
        plan: &Plan,
        p: usize,
        started: Instant,
    ) -> Vec<u32> {
        let Some(t) = &plan.target else {
            return Vec::new();
        };
        loop {
            let (s, core) = self.stats(dir, plan, p);
            let met = Self::met(plan, &s);
            self.decided[p] = Some((s, core));
            if met {
                self.reason[p] = Some("target met".into());
                return Vec::new();
            }
            if self.goal[p] >= self.per_point {
                self.reason[p] = Some("max_seeds".into());
                return Vec::new();
            }
            if t.budget_s
                .is_some_and(|b| started.elapsed().as_secs_f64() >= b)
            {
                self.reason[p] = Some("budget".into());
                return Vec::new();
            }
            let from = self.goal[p] as usize;
            self.goal[p] = (2 * self.goal[p]).min(self.per_point);
            let new: Vec<u32> = self.runs_of(plan, p)[from..self.goal[p] as usize]
                .iter()
                .filter(|r| !matches!(RunRecord::load(dir, r), Ok(Some(_))))
                .map(|r| r.id)
                .collect();
            if !new.is_empty() {
                self.outstanding[p] += new.len() as u32;
                self.reason[p] = None;
                return new;
            }
        }
    }

    /// Write `adaptive.json` and print a summary; returns the runs left out.
    pub(crate) fn write(
        &self,
        dir: &Path,
        plan: &Plan,
        started: Instant,
        interrupted: bool,
        quiet: bool,
    ) -> Result<Vec<u32>> {
        let Some(target) = &plan.target else {
            return Ok(Vec::new());
        };
        let mut points = Vec::new();
        let mut core_s = 0.0;
        let mut runs_done = 0;
        for p in 0..plan.points.len() {
            // A decided point's records have not changed since its decision.
            let (s, core) = match (&self.reason[p], &self.decided[p]) {
                (Some(_), Some(d)) => d.clone(),
                _ => self.stats(dir, plan, p),
            };
            core_s += core;
            runs_done += s.vx.n as u32;
            points.push(AdaptivePoint {
                point: p as u32,
                seeds: self.goal[p],
                runs_done: s.vx.n as u32,
                vx_m_s: s.vx.mean,
                vx_sem_m_s: s.vx_sem_best(),
                rho_sem_max_per_d2: Self::rho_sem_max(&s),
                met: Self::met(plan, &s),
                reason: self.reason[p].clone().unwrap_or_else(|| {
                    if interrupted {
                        "interrupted".into()
                    } else {
                        "unfinished".into()
                    }
                }),
            });
        }
        let skipped: Vec<u32> = plan
            .runs
            .iter()
            .filter(|r| !self.scheduled(plan, r.id))
            .map(|r| r.id)
            .collect();
        let report = AdaptiveReport {
            target: target.clone(),
            points,
            runs_done,
            skipped_runs: skipped.clone(),
            core_s,
            wall_s: started.elapsed().as_secs_f64(),
        };
        write_atomic(&adaptive_path(dir), &serde_json::to_vec_pretty(&report)?)?;
        if !quiet {
            let met = report.points.iter().filter(|p| p.met).count();
            eprintln!(
                "adaptive: {met}/{} points met the target; {} runs ({:.0} core-s), {} runs not needed",
                report.points.len(),
                report.runs_done,
                report.core_s,
                skipped.len()
            );
            for p in report.points.iter().filter(|p| !p.met) {
                eprintln!(
                    "  point {} ({}): sem V_x {:.2e} m/s with {} seeds: {}",
                    p.point,
                    describe(&plan.points[p.point as usize]),
                    p.vx_sem_m_s,
                    p.runs_done,
                    p.reason
                );
            }
        }
        Ok(skipped)
    }
}
