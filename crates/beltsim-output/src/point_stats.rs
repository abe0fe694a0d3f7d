//! Ensemble statistics of one point of a study, mergeable: what each run contributes
//! ([`Contribution`]) and their running sums ([`PointStats`]): the plain means across seeds,
//! and beside them the co-moments with each run's size draw, from which the control-variate
//! (size-adjusted) means and their errors come ([`beltsim_stats::control`]).

use beltsim_stats::control::t_one_sigma;
use beltsim_stats::{Adjusted, CoRunning, Running};
use serde::{Deserialize, Serialize};

use crate::record::RunRecord;
use crate::run_metrics::SizeControl;

/// The standard error of the mean of `r`'s values widened by the Student-t factor of `n - 1`
/// degrees of freedom ([`t_one_sigma`]), so that `mean ± it` is a 68.27% interval however few
/// the values (from two values the plain standard error is below a third of the true one a
/// quarter of the time: it is `|Z|` times it, Z normal). NaN for fewer than two values.
pub fn one_sigma(r: &Running) -> f64 {
    if r.n < 2 {
        return f64::NAN;
    }
    r.sem() * t_one_sigma(r.n - 1)
}

/// Ensemble statistics of one point, mergeable.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PointStats {
    /// V_x of each run (m/s), across seeds.
    pub vx: Running,
    /// Sum over runs of the squared within-run standard error of V_x.
    pub vx_within_var_sum: f64,
    /// Samples behind all runs.
    pub samples: u64,
    /// rho per bin across seeds.
    pub rho: Vec<Running>,
    /// u_x per bin across the seeds that saw the bin.
    pub ux: Vec<Running>,
    /// Runs included.
    pub run_ids: Vec<u32>,
    /// Expectation of the runs' realized mean diameter under the size law (`<d>`; the same for
    /// every run of a point).
    pub size_expected_d: f64,
    /// (realized mean diameter, V_x) of each run.
    pub vx_cv: CoRunning,
    /// (realized mean diameter, rho) per bin.
    pub rho_cv: Vec<CoRunning>,
    /// (realized mean diameter, u_x) per bin, over the seeds that saw the bin.
    pub ux_cv: Vec<CoRunning>,
}

/// What one run adds to its point's statistics: the figures [`PointStats::add`] takes from its
/// record, kept so that statistics can be rebuilt in run order without the records (the partial
/// aggregates of a study run in shares carry them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Contribution {
    /// Run id.
    pub run: u32,
    /// Point index.
    pub point: u32,
    /// The run's mean V_x (m/s).
    pub vx: f64,
    /// Its blocking standard error (m/s; NaN when the series is too short).
    pub vx_sem_within: f64,
    /// Samples of its averaging window.
    pub samples: u64,
    /// rho per bin (1/`<d>`^2).
    pub rho: Vec<f64>,
    /// u_x per bin (m/s); `None` where no disc was seen.
    pub ux: Vec<Option<f64>>,
    /// Its size draw: realized mean diameter and its expectation (`<d>`).
    pub size: SizeControl,
}

impl Contribution {
    /// The contribution of a record.
    pub fn of(r: &RunRecord) -> Contribution {
        Contribution {
            run: r.run.id,
            point: r.run.point,
            vx: r.vx_mean(),
            vx_sem_within: r.vx_sem_within(),
            samples: r.samples(),
            rho: r.rho(),
            ux: r.ux(),
            size: r.size,
        }
    }
}

impl PointStats {
    /// Add one run.
    pub fn add(&mut self, r: &RunRecord) {
        self.add_contribution(&Contribution::of(r));
    }

    /// Add one run's contribution (the same arithmetic as [`PointStats::add`] of its record).
    pub fn add_contribution(&mut self, c: &Contribution) {
        self.vx.push(c.vx);
        let x = c.size.mean_d;
        self.size_expected_d = c.size.expected_d;
        self.vx_cv.push(x, c.vx);
        let w = c.vx_sem_within;
        if w.is_finite() {
            self.vx_within_var_sum += w * w;
        }
        self.samples += c.samples;
        let rho = &c.rho;
        let ux = &c.ux;
        if self.rho.len() < rho.len() {
            self.rho.resize(rho.len(), Running::default());
            self.ux.resize(rho.len(), Running::default());
            self.rho_cv.resize(rho.len(), CoRunning::default());
            self.ux_cv.resize(rho.len(), CoRunning::default());
        }
        for (k, v) in rho.iter().enumerate() {
            self.rho[k].push(*v);
            self.rho_cv[k].push(x, *v);
        }
        for (k, v) in ux.iter().enumerate() {
            if let Some(v) = v {
                self.ux[k].push(*v);
                self.ux_cv[k].push(x, *v);
            }
        }
        self.run_ids.push(c.run);
    }

    /// Combine with the statistics of other runs of the same point.
    pub fn merge(&self, o: &PointStats) -> PointStats {
        let bins = self.rho.len().max(o.rho.len());
        let get = |v: &Vec<Running>, k: usize| v.get(k).copied().unwrap_or_default();
        let co = |v: &Vec<CoRunning>, k: usize| v.get(k).copied().unwrap_or_default();
        let mut ids = self.run_ids.clone();
        ids.extend(&o.run_ids);
        ids.sort_unstable();
        PointStats {
            vx: self.vx.merge(&o.vx),
            vx_within_var_sum: self.vx_within_var_sum + o.vx_within_var_sum,
            samples: self.samples + o.samples,
            rho: (0..bins)
                .map(|k| get(&self.rho, k).merge(&get(&o.rho, k)))
                .collect(),
            ux: (0..bins)
                .map(|k| get(&self.ux, k).merge(&get(&o.ux, k)))
                .collect(),
            run_ids: ids,
            size_expected_d: if self.vx.n > 0 {
                self.size_expected_d
            } else {
                o.size_expected_d
            },
            vx_cv: self.vx_cv.merge(&o.vx_cv),
            rho_cv: (0..bins)
                .map(|k| co(&self.rho_cv, k).merge(&co(&o.rho_cv, k)))
                .collect(),
            ux_cv: (0..bins)
                .map(|k| co(&self.ux_cv, k).merge(&co(&o.ux_cv, k)))
                .collect(),
        }
    }

    /// The size-adjusted (control-variate) mean of V_x and its standard error; `None` for
    /// fewer than three seeds or seeds of one size draw.
    pub fn vx_adjusted(&self) -> Option<Adjusted> {
        self.vx_cv.adjusted(self.size_expected_d)
    }

    /// The size-adjusted mean of rho in bin `k`.
    pub fn rho_adjusted(&self, k: usize) -> Option<Adjusted> {
        self.rho_cv.get(k)?.adjusted(self.size_expected_d)
    }

    /// The size-adjusted mean of u_x in bin `k`.
    pub fn ux_adjusted(&self, k: usize) -> Option<Adjusted> {
        self.ux_cv.get(k)?.adjusted(self.size_expected_d)
    }

    /// The standard error an adaptive study stops on, a 68.27% half-width also for few seeds:
    /// the size-adjusted one where it exists (three seeds and more; widened by the Student-t
    /// factor of its fit's degrees of freedom), else the plain one widened by that of `n - 1`
    /// ([`one_sigma`]: 1.84x at two seeds, 1.20x at four); NaN for fewer than two.
    pub fn vx_sem_best(&self) -> f64 {
        self.vx_adjusted()
            .map_or_else(|| one_sigma(&self.vx), |a| a.sem)
    }

    /// Standard error of the mean V_x across seeds (NaN for one seed).
    pub fn vx_sem(&self) -> f64 {
        self.vx.sem()
    }

    /// Standard error of the mean V_x from the runs' own blocking errors,
    /// `sqrt(sum sem_i^2) / n`: the error the time averaging alone leaves.
    pub fn vx_sem_within(&self) -> f64 {
        if self.vx.n == 0 {
            f64::NAN
        } else {
            self.vx_within_var_sum.sqrt() / self.vx.n as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn few_seeds_widen_the_error_an_adaptive_study_stops_on() {
        let mut s = PointStats::default();
        s.vx.push(0.10);
        assert!(s.vx_sem_best().is_nan(), "one seed has no error");
        s.vx.push(0.12);
        // Two seeds: the plain error |a - b| / 2 = 0.01, times the t quantile of one degree of
        // freedom at Phi(1), a Cauchy one: tan(pi (Phi(1) - 1/2)) = 1.8373.
        assert!((s.vx_sem() - 0.01).abs() < 1e-15);
        let t1 = (std::f64::consts::PI * (0.841_344_746_068_542_9 - 0.5)).tan();
        let best = s.vx_sem_best();
        assert!(
            (best / 0.01 - t1).abs() < 1e-9 * t1,
            "{best} against {}",
            0.01 * t1
        );
        assert!((t1 - 1.8373).abs() < 1e-4);
    }
}
