//! Observables: block averages of the profiles and of V_x, time series, trajectories, snapshots.

use serde::{Deserialize, Serialize};

/// Sums over the samples of one block of whole belt cycles.
///
/// Profiles are kept as sums, not ratios, so that blocks (and runs) merge exactly:
/// `rho_k = count_k / (samples * L * w)`, `u_x,k = vx_sum_k / count_k`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Block {
    /// First shaking cycle of the block (0 = first cycle after settling).
    pub first_cycle: u64,
    /// Cycles in the block.
    pub cycles: u64,
    /// Samples in the block.
    pub samples: u64,
    /// Sum over samples of V_x, the mean horizontal velocity per disc (m/s).
    pub vx_sum_m_s: f64,
    /// Per bin: sum over samples of the number of disc centres in the bin.
    pub count: Vec<f64>,
    /// Per bin: sum over samples and discs in the bin of v_x (m/s).
    pub vx_bin_sum_m_s: Vec<f64>,
    /// Sum over samples of the centres below the belt surface (z - z_b < 0).
    pub below: u64,
    /// Sum over samples of the centres above the last bin.
    pub above: u64,
    /// Sum over samples of the kinetic energy (`<m> m^2/s^2`).
    pub kinetic_sum: f64,
    /// Largest overlap / smaller diameter seen at any step of the block.
    pub max_overlap: f64,
    /// Work done by the belt during the block (`<m> m^2/s^2`).
    pub belt_work: f64,
    /// Energy dissipated during the block (`<m> m^2/s^2`).
    pub dissipated: f64,
    /// Samples at which no disc touched the belt.
    pub airborne_samples: u64,
}

impl Block {
    /// An empty block of `bins` bins.
    pub fn new(first_cycle: u64, bins: usize) -> Self {
        Self {
            first_cycle,
            cycles: 0,
            samples: 0,
            vx_sum_m_s: 0.0,
            count: vec![0.0; bins],
            vx_bin_sum_m_s: vec![0.0; bins],
            below: 0,
            above: 0,
            kinetic_sum: 0.0,
            max_overlap: 0.0,
            belt_work: 0.0,
            dissipated: 0.0,
            airborne_samples: 0,
        }
    }

    /// Consecutive blocks summed into one, in order (a window's totals; `max_overlap` is the
    /// largest). Empty input gives an empty block of no bins.
    pub fn total(blocks: &[Block]) -> Block {
        let bins = blocks.first().map_or(0, |b| b.count.len());
        let mut t = Block::new(blocks.first().map_or(0, |b| b.first_cycle), bins);
        for b in blocks {
            t.cycles += b.cycles;
            t.samples += b.samples;
            t.vx_sum_m_s += b.vx_sum_m_s;
            for (acc, v) in t.count.iter_mut().zip(&b.count) {
                *acc += v;
            }
            for (acc, v) in t.vx_bin_sum_m_s.iter_mut().zip(&b.vx_bin_sum_m_s) {
                *acc += v;
            }
            t.below += b.below;
            t.above += b.above;
            t.kinetic_sum += b.kinetic_sum;
            t.max_overlap = t.max_overlap.max(b.max_overlap);
            t.belt_work += b.belt_work;
            t.dissipated += b.dissipated;
            t.airborne_samples += b.airborne_samples;
        }
        t
    }

    /// Mean V_x over the block (m/s).
    pub fn vx_mean_m_s(&self) -> f64 {
        self.vx_sum_m_s / self.samples.max(1) as f64
    }

    /// Number density per bin (1/m^2), for a belt of width `width_m` and bins `bin_m`.
    pub fn rho_per_m2(&self, width_m: f64, bin_m: f64) -> Vec<f64> {
        let norm = 1.0 / (self.samples.max(1) as f64 * width_m * bin_m);
        self.count.iter().map(|c| c * norm).collect()
    }

    /// Mean horizontal velocity per bin (m/s); `None` for a bin no disc visited.
    pub fn ux_m_s(&self) -> Vec<Option<f64>> {
        self.count
            .iter()
            .zip(&self.vx_bin_sum_m_s)
            .map(|(&c, &s)| (c > 0.0).then(|| s / c))
            .collect()
    }
}

/// One value per sample of the shaking phase (transient included).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Series {
    /// Time since the shaking started (s).
    pub time_s: Vec<f64>,
    /// V_x (m/s).
    pub vx_m_s: Vec<f64>,
    /// Kinetic energy (`<m> m^2/s^2`).
    pub kinetic: Vec<f64>,
    /// Total horizontal momentum (`<m> m/s`).
    pub momentum_x: Vec<f64>,
    /// Energy-balance residual relative to the energy throughput.
    pub energy_residual: Vec<f64>,
    /// Index of the first sample of the averaging window.
    pub first_averaged: usize,
}

/// Positions of every disc during one belt cycle.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Steps between frames.
    pub every_steps: u64,
    /// Time of each frame since the shaking started (s).
    pub time_s: Vec<f64>,
    /// Belt height at each frame (m).
    pub belt_z_m: Vec<f64>,
    /// `x[frame][disc]`, unwrapped (continuous across the periodic boundary) (m).
    pub x_m: Vec<Vec<f64>>,
    /// `z[frame][disc]`, lab frame (m).
    pub z_m: Vec<Vec<f64>>,
}

/// Positions, sizes and velocities at one instant, discs in their original order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Shaking cycle at whose start it was taken.
    pub cycle: u64,
    /// Time since the shaking started (s).
    pub time_s: f64,
    /// Belt position (m).
    pub belt_x_m: f64,
    /// Belt height (m).
    pub belt_z_m: f64,
    /// Centres, wrapped into `[0, L)` (m).
    pub x_m: Vec<f64>,
    /// Centres (m).
    pub z_m: Vec<f64>,
    /// Velocities (m/s).
    pub vx_m_s: Vec<f64>,
    /// Velocities (m/s).
    pub vz_m_s: Vec<f64>,
    /// Diameters (m).
    pub diameter_m: Vec<f64>,
}
