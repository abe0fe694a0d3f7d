//! The figures of one run that every consumer reads the same way: run-one's summary, a study's
//! records and statistics, and the convergence analysis. One home for how profile counts become
//! densities in `1/<d>^2` and where the bins' centres lie.

use beltsim_physics::{Block, Model, Protocol, RunOutput, Simulation, SizeDraw};
use beltsim_stats::blocking;
use serde::{Deserialize, Serialize};

/// How a run's profile counts become densities: the periodic width, the bin width and the mean
/// diameter, all in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProfileScale {
    /// Periodic width `L` (m).
    pub width_m: f64,
    /// Profile bin width (m).
    pub bin_width_m: f64,
    /// Mean diameter `<d>` (m).
    pub mean_diameter_m: f64,
}

impl ProfileScale {
    /// The scale of a scene's runs.
    pub fn of(model: &Model, protocol: &Protocol) -> Self {
        Self {
            width_m: model.width_m,
            bin_width_m: protocol.recording.bin_width_m,
            mean_diameter_m: model.mean_diameter_m,
        }
    }

    /// Area of one bin in `<d>^2`: `(L / <d>) (bin width / <d>)`.
    pub fn bin_area_d2(&self) -> f64 {
        (self.width_m / self.mean_diameter_m) * (self.bin_width_m / self.mean_diameter_m)
    }

    /// Height of bin `k`'s centre above the belt (`<d>`).
    pub fn bin_centre_d(&self, k: usize) -> f64 {
        (k as f64 + 0.5) * self.bin_width_m / self.mean_diameter_m
    }

    /// Bin width in `<d>`.
    pub fn bin_width_d(&self) -> f64 {
        self.bin_width_m / self.mean_diameter_m
    }

    /// rho per bin (1/`<d>`^2) of a window's totals: discs counted per sample and bin area.
    pub fn rho(&self, w: &Block) -> Vec<f64> {
        let area = self.bin_area_d2();
        let s = w.samples.max(1) as f64;
        w.count.iter().map(|c| c / (s * area)).collect()
    }
}

/// V_x samples of the averaging window (m/s).
pub fn averaged_vx(out: &RunOutput) -> &[f64] {
    let s = &out.series.vx_m_s;
    &s[out.series.first_averaged.min(s.len())..]
}

/// Standard error of the run's V_x from the blocking analysis of its averaged samples (m/s;
/// NaN when the series is too short).
pub fn vx_sem_within(out: &RunOutput) -> f64 {
    blocking(averaged_vx(out)).map_or(f64::NAN, |b| b.sem)
}

/// A run's size control, known before it starts: the realized mean diameter of its packing and
/// that mean's exact expectation under the size law (uniform in `[d_min, d_max]`), both in `<d>`.
/// The control variate of a study's adjusted means ([`beltsim_stats::control`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SizeControl {
    /// Mean diameter of the run's discs (`<d>`); for stratified draws
    /// ([`SizeDraw::Stratified`]) its expectation itself, from which the
    /// realized mean is at most `(d_max - d_min) / 2N` away by construction: nothing is left
    /// to adjust, and the adjusted mean is the plain one.
    pub mean_d: f64,
    /// Its expectation, `(d_min + d_max) / 2` (`<d>`).
    pub expected_d: f64,
}

impl SizeControl {
    /// The draw of a simulation as set up (before it runs).
    pub fn of(sim: &Simulation) -> Self {
        let m = sim.model();
        let d = m.mean_diameter_m;
        let discs = sim.discs();
        let expected_d = 0.5 * (m.diameter_min_m + m.diameter_max_m) / d;
        let mean_d = match sim.protocol().size_draw {
            SizeDraw::Independent => {
                let sum: f64 = discs.iter().map(|x| x.diameter_m / d).sum();
                sum / discs.len().max(1) as f64
            }
            SizeDraw::Stratified => expected_d,
        };
        Self { mean_d, expected_d }
    }
}
