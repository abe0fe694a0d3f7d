//! # beltsim-stats
//!
//! Statistics for correlated time series and ensembles:
//! - [`Running`]: mean and variance in one pass (Welford), mergeable exactly (Chan et al.), so
//!   partial aggregates combine into the whole;
//! - [`blocking`]: the Flyvbjerg-Petersen blocking analysis, which finds the standard error of
//!   the mean of a correlated series and its correlation time;
//! - [`median`] of the finite values of a sample;
//! - [`control`]: control variates, the mean of runs adjusted by a quantity of known
//!   expectation, with an honest standard error for few runs.

#![forbid(unsafe_code)]

pub mod control;

pub use control::{Adjusted, CoRunning};

use serde::{Deserialize, Serialize};

/// Count, mean and sum of squared deviations of a stream of values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Running {
    /// Number of values.
    pub n: u64,
    /// Mean.
    pub mean: f64,
    /// Sum of squared deviations from the mean.
    pub m2: f64,
}

impl Running {
    /// Add one value.
    pub fn push(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }

    /// Combine two partial aggregates into the aggregate of all their values.
    pub fn merge(&self, other: &Running) -> Running {
        if self.n == 0 {
            return *other;
        }
        if other.n == 0 {
            return *self;
        }
        let n = self.n + other.n;
        let d = other.mean - self.mean;
        let (na, nb) = (self.n as f64, other.n as f64);
        Running {
            n,
            mean: self.mean + d * nb / n as f64,
            m2: self.m2 + other.m2 + d * d * na * nb / n as f64,
        }
    }

    /// Unbiased sample variance (0 for fewer than two values).
    pub fn variance(&self) -> f64 {
        if self.n < 2 {
            0.0
        } else {
            self.m2 / (self.n - 1) as f64
        }
    }

    /// Standard error of the mean, `sqrt(var / n)`, for independent values.
    pub fn sem(&self) -> f64 {
        if self.n < 2 {
            f64::NAN
        } else {
            (self.variance() / self.n as f64).sqrt()
        }
    }

    /// Aggregate of a slice.
    pub fn of(values: &[f64]) -> Running {
        let mut r = Running::default();
        values.iter().for_each(|&v| r.push(v));
        r
    }
}

/// One level of the blocking analysis: the series averaged in blocks of `block_len` samples.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Level {
    /// Samples per block.
    pub block_len: usize,
    /// Blocks at this level.
    pub blocks: usize,
    /// Standard error of the mean estimated from these blocks.
    pub sem: f64,
    /// Standard error of that estimate, `sem / sqrt(2 (blocks - 1))`.
    pub sem_error: f64,
}

/// Result of a blocking analysis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Blocking {
    /// Mean of the series.
    pub mean: f64,
    /// Samples.
    pub samples: usize,
    /// All levels, block length 1, 2, 4, ...
    pub levels: Vec<Level>,
    /// Index of the level taken as the plateau.
    pub plateau: usize,
    /// Whether the standard error reached a plateau (false: the series is too short for its
    /// correlation time and `sem` is a lower bound).
    pub converged: bool,
    /// Standard error of the mean at the plateau.
    pub sem: f64,
    /// Statistical inefficiency `s = (sem / sem_naive)^2`: samples per independent sample.
    pub inefficiency: f64,
    /// Integrated correlation time in samples, `s / 2`.
    pub correlation_samples: f64,
}

/// Least number of blocks a level needs to count (its sem is then good to ~25%).
pub const MIN_BLOCKS: usize = 8;

/// Flyvbjerg-Petersen blocking analysis of a correlated series.
///
/// The series is halved repeatedly by averaging neighbours; the standard error computed as if
/// the blocks were independent grows with the block length until the blocks decorrelate, then
/// stays flat. The plateau is the first level whose estimate is not exceeded by the next level by
/// more than the next level's own error (and which has at least [`MIN_BLOCKS`] blocks).
/// Returns `None` for fewer than two samples.
pub fn blocking(series: &[f64]) -> Option<Blocking> {
    if series.len() < 2 {
        return None;
    }
    let mean = series.iter().sum::<f64>() / series.len() as f64;
    let mut levels = Vec::new();
    let mut cur: Vec<f64> = series.to_vec();
    let mut len = 1;
    while cur.len() >= 2 {
        let r = Running::of(&cur);
        let sem = r.sem();
        levels.push(Level {
            block_len: len,
            blocks: cur.len(),
            sem,
            sem_error: sem / (2.0 * (cur.len() - 1) as f64).sqrt(),
        });
        cur = cur.chunks_exact(2).map(|c| 0.5 * (c[0] + c[1])).collect();
        len *= 2;
    }
    let usable: Vec<usize> = (0..levels.len())
        .filter(|&k| levels[k].blocks >= MIN_BLOCKS)
        .collect();
    let last = usable.last().copied().unwrap_or(0);
    let mut plateau = last;
    let mut converged = false;
    for &k in &usable {
        if k + 1 > last {
            break;
        }
        let (a, b) = (levels[k], levels[k + 1]);
        if b.sem <= a.sem + b.sem_error {
            plateau = k;
            converged = true;
            break;
        }
    }
    let sem = levels[plateau].sem;
    let naive = levels[0].sem;
    let inefficiency = if naive > 0.0 {
        (sem / naive).powi(2)
    } else {
        1.0
    };
    Some(Blocking {
        mean,
        samples: series.len(),
        levels,
        plateau,
        converged,
        sem,
        inefficiency,
        correlation_samples: 0.5 * inefficiency,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_equals_whole() {
        let v: Vec<f64> = (0..1000).map(|i| ((i * 37) % 101) as f64 * 0.1).collect();
        let whole = Running::of(&v);
        let (a, b) = v.split_at(377);
        let merged = Running::of(a).merge(&Running::of(b));
        assert_eq!(merged.n, whole.n);
        assert!((merged.mean - whole.mean).abs() < 1e-12);
        assert!((merged.m2 - whole.m2).abs() < 1e-9 * whole.m2);
    }

    /// An AR(1) series x_{k+1} = phi x_k + noise has statistical inefficiency
    /// (1 + phi) / (1 - phi); blocking must find it and the true standard error.
    #[test]
    fn blocking_finds_ar1_inefficiency() {
        let phi: f64 = 0.9;
        let want = (1.0 + phi) / (1.0 - phi); // 19
        let n = 1 << 18;
        // Deterministic Gaussian noise: Box-Muller on a LCG.
        let mut s: u64 = 12345;
        let mut uni = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let mut x = 0.0;
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            let g = (-2.0 * uni().ln()).sqrt() * (std::f64::consts::TAU * uni()).cos();
            x = phi * x + g;
            v.push(x);
        }
        let b = blocking(&v).expect("long series");
        assert!(b.converged);
        // The plateau's own error at ~2^10 blocks is a few percent; allow 20%.
        assert!(
            (b.inefficiency - want).abs() < 0.2 * want,
            "inefficiency {} vs {want}",
            b.inefficiency
        );
        // Exact SEM: sqrt(var_x * s / n), var_x = 1/(1-phi^2).
        let exact = (1.0 / (1.0 - phi * phi) * want / n as f64).sqrt();
        assert!((b.sem - exact).abs() < 0.15 * exact, "{} vs {exact}", b.sem);
    }

    #[test]
    fn uncorrelated_series_has_unit_inefficiency() {
        let mut s: u64 = 99;
        let v: Vec<f64> = (0..1 << 14)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect();
        let b = blocking(&v).expect("series");
        assert!((b.inefficiency - 1.0).abs() < 0.3, "{}", b.inefficiency);
    }
}

/// The median of the finite values of `values` (the upper one of the two middle values for an
/// even count); NaN when there is none.
pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[cfg(test)]
mod median_tests {
    use super::median;

    #[test]
    fn median_skips_non_finite_values_and_takes_the_upper_middle() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 3.0);
        assert_eq!(median(&[f64::NAN, 5.0, f64::INFINITY, 1.0]), 5.0);
        assert!(median(&[f64::NAN]).is_nan());
        assert!(median(&[]).is_nan());
    }
}
