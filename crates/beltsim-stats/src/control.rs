//! Control variates: the mean of `y` across independent runs, adjusted by a quantity `x` of
//! each run whose expectation `mu` is known exactly before the runs (e.g. a packing's realized
//! mean diameter, whose expectation under the size law is known).
//!
//! The estimator is the regression-adjusted mean `y_bar - b (x_bar - mu)`, `b` the least-squares
//! slope of `y` on `x` across runs: the intercept at `x = mu` of the fitted line, unbiased for a
//! linear dependence. Its standard error includes the uncertainty of the fitted slope,
//! `s sqrt(1/n + (x_bar - mu)^2 / Sxx)` with `s^2` the residual variance on `n - 2` degrees of
//! freedom, and is widened by the Student-t quantile so that `estimate ± sem` is a 68.27%
//! interval also for a handful of runs (with 4 runs, 2 degrees of freedom, the factor is 1.32).

use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

/// Running co-moments of pairs `(x, y)`, mergeable exactly like [`crate::Running`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CoRunning {
    /// Number of pairs.
    pub n: u64,
    /// Mean of `x`.
    pub mean_x: f64,
    /// Mean of `y`.
    pub mean_y: f64,
    /// Sum of squared deviations of `x`.
    pub m2_x: f64,
    /// Sum of squared deviations of `y`.
    pub m2_y: f64,
    /// Sum of the products of the deviations.
    pub c_xy: f64,
}

impl CoRunning {
    /// Add one pair.
    pub fn push(&mut self, x: f64, y: f64) {
        self.n += 1;
        let n = self.n as f64;
        let dx = x - self.mean_x;
        let dy = y - self.mean_y;
        self.mean_x += dx / n;
        self.mean_y += dy / n;
        self.m2_x += dx * (x - self.mean_x);
        self.m2_y += dy * (y - self.mean_y);
        self.c_xy += dx * (y - self.mean_y);
    }

    /// Combine two partial aggregates into the aggregate of all their pairs.
    pub fn merge(&self, o: &CoRunning) -> CoRunning {
        if self.n == 0 {
            return *o;
        }
        if o.n == 0 {
            return *self;
        }
        let n = (self.n + o.n) as f64;
        let (na, nb) = (self.n as f64, o.n as f64);
        let dx = o.mean_x - self.mean_x;
        let dy = o.mean_y - self.mean_y;
        CoRunning {
            n: self.n + o.n,
            mean_x: self.mean_x + dx * nb / n,
            mean_y: self.mean_y + dy * nb / n,
            m2_x: self.m2_x + o.m2_x + dx * dx * na * nb / n,
            m2_y: self.m2_y + o.m2_y + dy * dy * na * nb / n,
            c_xy: self.c_xy + o.c_xy + dx * dy * na * nb / n,
        }
    }

    /// Pearson's correlation of `x` and `y` (NaN for fewer than two pairs or no spread).
    pub fn correlation(&self) -> f64 {
        self.c_xy / (self.m2_x * self.m2_y).sqrt()
    }

    /// The control-variate estimate of the mean of `y`, given `E[x] = mu`; `None` for fewer
    /// than three pairs or no spread in `x` (the slope is then undetermined). Where every `x`
    /// is `mu` itself there is nothing to adjust: the estimate is the plain mean of `y`, with
    /// its standard error on `n - 1` degrees of freedom widened the same way.
    pub fn adjusted(&self, mu: f64) -> Option<Adjusted> {
        if self.n >= 3 && self.m2_x == 0.0 && self.mean_x == mu {
            let dof = self.n - 1;
            return Some(Adjusted {
                mean: self.mean_y,
                sem: (self.m2_y / dof as f64 / self.n as f64).sqrt() * t_one_sigma(dof),
                slope: 0.0,
                dof,
            });
        }
        if self.n < 3 || self.m2_x.is_nan() || self.m2_x <= 0.0 {
            return None;
        }
        let n = self.n as f64;
        let slope = self.c_xy / self.m2_x;
        let shift = self.mean_x - mu;
        let mean = self.mean_y - slope * shift;
        let rss = (self.m2_y - slope * self.c_xy).max(0.0);
        let dof = self.n - 2;
        let s2 = rss / dof as f64;
        let se = (s2 * (1.0 / n + shift * shift / self.m2_x)).sqrt();
        Some(Adjusted {
            mean,
            sem: se * t_one_sigma(dof),
            slope,
            dof,
        })
    }
}

/// A control-variate estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adjusted {
    /// The adjusted mean.
    pub mean: f64,
    /// Its standard error, widened so that `mean ± sem` covers 68.27%.
    pub sem: f64,
    /// The fitted slope of `y` on `x`.
    pub slope: f64,
    /// Degrees of freedom of the residual variance, `n - 2` (`n - 1` where nothing was fitted).
    pub dof: u64,
}

/// The Student-t quantile of 0.841345 (one normal sigma) with `dof` degrees of freedom, in
/// units of that normal sigma: the factor by which a standard error must grow for `± sem` to
/// stay a 68.27% interval. 1 in the limit of many degrees of freedom.
pub fn t_one_sigma(dof: u64) -> f64 {
    if dof == 0 {
        return f64::INFINITY;
    }
    if dof > TABLE_DOF {
        // The Cornish-Fisher expansion at z = 1: z + (z^3 + z)/(4 nu) + (5z^5 + 16z^3 + 3z)/(96 nu^2).
        let nu = dof as f64;
        return 1.0 + 0.5 / nu + 0.25 / (nu * nu);
    }
    // Each entry is integrated when first asked for: one takes about 2.4 ms (60 bisections of
    // a 2000-panel integral), the whole table 0.6 s, which a study's aggregator spent for the
    // one or two degrees of freedom its points have.
    static TABLE: [OnceLock<f64>; TABLE_DOF as usize] =
        [const { OnceLock::new() }; TABLE_DOF as usize];
    *TABLE[dof as usize - 1].get_or_init(|| t_quantile_one_sigma(dof))
}

/// Degrees of freedom up to which [`t_one_sigma`] integrates the density (once for each, then
/// kept).
const TABLE_DOF: u64 = 256;

/// The quantile of [`t_one_sigma`] by bisection on the CDF.
fn t_quantile_one_sigma(dof: u64) -> f64 {
    let p = 0.841_344_746_068_543;
    let (mut lo, mut hi) = (0.0f64, 64.0f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, dof as f64) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// CDF of Student's t with `nu` degrees of freedom at `t >= 0`: one half plus the integral of
/// the density from 0 to `t` (composite Simpson's rule, 2000 panels: exact to 1e-10 here).
fn t_cdf(t: f64, nu: f64) -> f64 {
    let c = (ln_gamma(0.5 * (nu + 1.0)) - ln_gamma(0.5 * nu)).exp()
        / (nu * std::f64::consts::PI).sqrt();
    let pdf = |x: f64| c * (1.0 + x * x / nu).powf(-0.5 * (nu + 1.0));
    let m = 2000;
    let h = t / m as f64;
    let mut sum = pdf(0.0) + pdf(t);
    for k in 1..m {
        let w = if k % 2 == 1 { 4.0 } else { 2.0 };
        sum += w * pdf(k as f64 * h);
    }
    0.5 + sum * h / 3.0
}

/// `ln Gamma(x)` for `x > 0` (Lanczos, g = 7, 9 terms: 1e-15 relative).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Running;

    /// A small generator of normal deviates (Box-Muller over xorshift).
    struct Normal(u64);
    impl Normal {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn next(&mut self) -> f64 {
            let (u, v) = (self.uniform(), self.uniform());
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        }
    }

    #[test]
    fn t_quantiles_match_the_tables() {
        // Student-t quantiles of 0.8413 (tables to 4 digits), and Gamma(5) = 24.
        for (dof, q) in [
            (1, 1.8373),
            (2, 1.3213),
            (3, 1.1969),
            (5, 1.1105),
            (10, 1.0526),
            (30, 1.0170),
        ] {
            assert!(
                (t_one_sigma(dof) - q).abs() < 2e-4,
                "dof {dof}: {}",
                t_one_sigma(dof)
            );
        }
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-12);
        // The expansion beyond the table joins the integral at its end.
        let (a, b) = (t_quantile_one_sigma(TABLE_DOF), t_one_sigma(TABLE_DOF + 1));
        assert!((a - b).abs() < 1e-5, "{a} {b}");
        assert!((t_one_sigma(5000) - 1.0001).abs() < 1e-5);
    }

    #[test]
    fn co_moments_merge_exactly_and_match_a_direct_fit() {
        let mut g = Normal(0x9E37_79B9_7F4A_7C15);
        let pts: Vec<(f64, f64)> = (0..50)
            .map(|_| {
                let x = g.next();
                (x, 3.0 - 2.0 * x + 0.1 * g.next())
            })
            .collect();
        let mut all = CoRunning::default();
        let (mut a, mut b) = (CoRunning::default(), CoRunning::default());
        for (k, &(x, y)) in pts.iter().enumerate() {
            all.push(x, y);
            if k % 2 == 0 {
                a.push(x, y)
            } else {
                b.push(x, y)
            }
        }
        let m = a.merge(&b);
        for (u, v) in [
            (m.mean_x, all.mean_x),
            (m.mean_y, all.mean_y),
            (m.m2_x, all.m2_x),
            (m.m2_y, all.m2_y),
            (m.c_xy, all.c_xy),
        ] {
            assert!((u - v).abs() < 1e-12 * v.abs().max(1.0), "{u} {v}");
        }
        // The slope and intercept of ordinary least squares, computed directly.
        let n = pts.len() as f64;
        let (sx, sy) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
        let (mx, my) = (sx / n, sy / n);
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let adj = all.adjusted(0.0).expect("fit");
        assert!((adj.slope - sxy / sxx).abs() < 1e-12);
        assert!((adj.mean - (my - sxy / sxx * mx)).abs() < 1e-12);
        let plain = Running::of(&pts.iter().map(|p| p.1).collect::<Vec<_>>());
        assert!((plain.mean - all.mean_y).abs() < 1e-12);
    }

    /// On synthetic runs `y = mu_y + beta (x - mu_x) + noise`, the adjusted mean is unbiased and
    /// its 1-sigma intervals cover the truth in 68% +- 3% of 2000 replications, with 4, 8 and
    /// 32 runs; and it needs far fewer runs than the plain mean for the same error.
    #[test]
    fn adjusted_means_cover_the_truth_at_68_percent_with_few_runs() {
        let (mu_x, mu_y, beta, sd_x, sd_noise) = (1.0, 0.17, -0.09, 0.02, 0.0005);
        let mut g = Normal(12345);
        for runs in [4usize, 8, 32] {
            let (mut covered, mut bias, mut var_adj, mut var_plain) = (0, 0.0, 0.0, 0.0);
            let reps = 2000;
            for _ in 0..reps {
                let mut c = CoRunning::default();
                for _ in 0..runs {
                    let x = mu_x + sd_x * g.next();
                    c.push(x, mu_y + beta * (x - mu_x) + sd_noise * g.next());
                }
                let a = c.adjusted(mu_x).expect("fit");
                if (a.mean - mu_y).abs() <= a.sem {
                    covered += 1;
                }
                bias += a.mean - mu_y;
                var_adj += (a.mean - mu_y).powi(2);
                var_plain += (c.mean_y - mu_y).powi(2);
            }
            let cover = covered as f64 / reps as f64;
            assert!(
                (cover - 0.6827).abs() < 0.03,
                "{runs} runs: coverage {cover}"
            );
            let rms = (var_adj / reps as f64).sqrt();
            assert!(
                (bias / reps as f64).abs() < 3.0 * rms / (reps as f64).sqrt(),
                "{runs} runs: bias"
            );
            // Here the noise is a quarter of the size term: the plain mean's error is ~3.8x.
            assert!(
                var_plain > 4.0 * var_adj,
                "{runs} runs: {var_plain} vs {var_adj}"
            );
        }
    }

    /// Runs whose `x` is its expectation itself (a stratified size draw's control): the
    /// estimate is the plain mean, and its interval still covers the truth 68% +- 3% of the
    /// time with 4 and 8 runs. A constant `x` other than `mu` leaves the slope undetermined.
    #[test]
    fn a_control_at_its_expectation_gives_the_plain_mean_with_an_honest_interval() {
        let (mu_x, mu_y, sd) = (1.0, 0.17, 0.003);
        let mut g = Normal(777);
        for runs in [4usize, 8] {
            let reps = 2000;
            let mut covered = 0;
            for _ in 0..reps {
                let mut c = CoRunning::default();
                let ys: Vec<f64> = (0..runs).map(|_| mu_y + sd * g.next()).collect();
                for &y in &ys {
                    c.push(mu_x, y);
                }
                let a = c.adjusted(mu_x).expect("nothing to fit: the plain mean");
                let plain = Running::of(&ys);
                assert!(
                    (a.mean - plain.mean).abs() <= 1e-15,
                    "{} {}",
                    a.mean,
                    plain.mean
                );
                assert_eq!(a.dof, runs as u64 - 1);
                assert!((a.sem - plain.sem() * t_one_sigma(a.dof)).abs() <= 1e-15);
                if (a.mean - mu_y).abs() <= a.sem {
                    covered += 1;
                }
                assert!(c.adjusted(mu_x + 0.01).is_none());
            }
            let cover = covered as f64 / reps as f64;
            assert!(
                (cover - 0.6827).abs() < 0.03,
                "{runs} runs: coverage {cover}"
            );
        }
    }
}
