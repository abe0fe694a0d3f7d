//! From a kernel [`RunOutput`] to the numbers a user reads: V_x with its errors, profiles with
//! error bars, diagnostics; and the CSV files of `run-one` (written as [`crate::tabular`] writes
//! every CSV). Densities and bin heights come from
//! [`crate::run_metrics`], as a study's records compute them.

use anyhow::Result;
use beltsim_physics::{Model, Protocol, RunOutput};
use beltsim_stats::{blocking, Blocking, Running};
use serde::Serialize;

use crate::run_metrics::{self, ProfileScale};
use crate::tabular;

/// V_x and its uncertainty.
#[derive(Clone, Debug, Serialize)]
pub struct VxSummary {
    /// Mean over the averaging window (m/s).
    pub mean_m_s: f64,
    /// Standard error from the blocking analysis of the per-sample series (m/s).
    pub sem_m_s: f64,
    /// Standard error from the block means (blocks of `block_cycles` cycles) (m/s).
    pub sem_blocks_m_s: f64,
    /// Samples behind the mean.
    pub samples: usize,
    /// Blocks behind `sem_blocks_m_s`.
    pub blocks: usize,
    /// Samples per independent sample.
    pub inefficiency: f64,
    /// Integrated correlation time (s).
    pub correlation_time_s: f64,
    /// Whether the blocking analysis reached a plateau.
    pub converged: bool,
    /// V_x in units of the peak belt speed `2 pi f A_x` (NaN for vertical shaking).
    pub relative_to_belt: f64,
}

/// Profiles with error bars, per bin of height above the belt.
#[derive(Clone, Debug, Serialize)]
pub struct Profiles {
    /// Bin centres (in `<d>`).
    pub z_d: Vec<f64>,
    /// Number density (1/`<d>`^2).
    pub rho_per_d2: Vec<f64>,
    /// Its standard error.
    pub rho_sem_per_d2: Vec<f64>,
    /// Mean horizontal velocity (m/s); null where no disc was seen.
    pub ux_m_s: Vec<Option<f64>>,
    /// Its standard error.
    pub ux_sem_m_s: Vec<Option<f64>>,
}

/// Diagnostics of the shaking phase.
#[derive(Clone, Debug, Serialize)]
pub struct Diagnostics {
    /// Largest overlap / smaller diameter.
    pub max_overlap_fraction: f64,
    /// Largest |energy residual| / energy throughput.
    pub energy_residual_worst: f64,
    /// Mean power injected by the belt over the averaging window (`<m> m^2/s^3`, i.e. W per
    /// unit mean mass).
    pub belt_power: f64,
    /// Mean power dissipated over the averaging window (same unit).
    pub dissipated_power: f64,
    /// Mean kinetic energy per disc (`<m> m^2/s^2`).
    pub kinetic_per_disc: f64,
    /// Fraction of samples with no disc touching the belt.
    pub airborne_fraction: f64,
    /// Fraction of disc samples with the centre below the belt surface.
    pub below_belt_fraction: f64,
    /// Fraction of disc samples above the last profile bin.
    pub above_profile_fraction: f64,
    /// Neighbour-list builds.
    pub list_builds: u64,
    /// Steps, settling included.
    pub steps: u64,
}

/// Everything derived from one run.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Transport velocity.
    pub vx: VxSummary,
    /// Profiles.
    pub profiles: Profiles,
    /// Diagnostics.
    pub diagnostics: Diagnostics,
    /// Blocking analysis of V_x.
    pub vx_blocking: Option<Blocking>,
}

fn sem_of(values: &[f64]) -> f64 {
    match blocking(values) {
        Some(b) => b.sem,
        None => f64::NAN,
    }
}

/// Summarise a run.
pub fn summarize(model: &Model, protocol: &Protocol, out: &RunOutput) -> Summary {
    let vb = blocking(run_metrics::averaged_vx(out));
    let block_means: Vec<f64> = out.blocks.iter().map(|b| b.vx_mean_m_s()).collect();
    let window = beltsim_physics::Block::total(&out.blocks);
    let samples = window.samples;
    let mean = window.vx_mean_m_s();
    let dt_sample = out
        .series
        .time_s
        .get(1)
        .zip(out.series.time_s.first())
        .map_or(0.0, |(a, b)| a - b);
    let peak = model.belt.peak_speed_x_m_s();
    let vx = VxSummary {
        mean_m_s: mean,
        sem_m_s: vb.as_ref().map_or(f64::NAN, |b| b.sem),
        sem_blocks_m_s: Running::of(&block_means).sem(),
        samples: samples as usize,
        blocks: out.blocks.len(),
        inefficiency: vb.as_ref().map_or(f64::NAN, |b| b.inefficiency),
        correlation_time_s: vb
            .as_ref()
            .map_or(f64::NAN, |b| b.correlation_samples * dt_sample),
        converged: vb.as_ref().is_some_and(|b| b.converged),
        relative_to_belt: if peak > 0.0 { mean / peak } else { f64::NAN },
    };

    let bins = out.blocks.first().map_or(0, |b| b.count.len());
    let scale = ProfileScale::of(model, protocol);
    let rho_total = scale.rho(&window);
    let rho_blocks: Vec<Vec<f64>> = out.blocks.iter().map(|b| scale.rho(b)).collect();
    let mut profiles = Profiles {
        z_d: (0..bins).map(|k| scale.bin_centre_d(k)).collect(),
        rho_per_d2: Vec::with_capacity(bins),
        rho_sem_per_d2: Vec::with_capacity(bins),
        ux_m_s: Vec::with_capacity(bins),
        ux_sem_m_s: Vec::with_capacity(bins),
    };
    for k in 0..bins {
        let per_block: Vec<f64> = rho_blocks.iter().map(|r| r[k]).collect();
        let total_count = window.count[k];
        profiles.rho_per_d2.push(rho_total[k]);
        profiles.rho_sem_per_d2.push(sem_of(&per_block));
        let ux_blocks: Vec<f64> = out
            .blocks
            .iter()
            .filter(|b| b.count[k] > 0.0)
            .map(|b| b.vx_bin_sum_m_s[k] / b.count[k])
            .collect();
        profiles
            .ux_m_s
            .push((total_count > 0.0).then(|| window.vx_bin_sum_m_s[k] / total_count));
        profiles.ux_sem_m_s.push(
            (ux_blocks.len() >= 2)
                .then(|| sem_of(&ux_blocks))
                .filter(|s| s.is_finite()),
        );
    }

    let window_s = window.cycles as f64 * model.belt.period_s();
    let n = model.count as f64;
    let disc_samples = samples as f64 * n;
    let diagnostics = Diagnostics {
        max_overlap_fraction: out.max_overlap,
        energy_residual_worst: out.energy.worst_relative,
        belt_power: window.belt_work / window_s,
        dissipated_power: window.dissipated / window_s,
        kinetic_per_disc: window.kinetic_sum / (samples.max(1) as f64 * n),
        airborne_fraction: window.airborne_samples as f64 / samples.max(1) as f64,
        below_belt_fraction: window.below as f64 / disc_samples.max(1.0),
        above_profile_fraction: window.above as f64 / disc_samples.max(1.0),
        list_builds: out.list_builds,
        steps: out.steps,
    };
    Summary {
        vx,
        profiles,
        diagnostics,
        vx_blocking: vb,
    }
}

#[derive(Default, Serialize)]
struct ProfileRow {
    #[serde(serialize_with = "tabular::shortest")]
    z_d: f64,
    #[serde(serialize_with = "tabular::sci9")]
    rho_per_d2: f64,
    #[serde(serialize_with = "tabular::sci9")]
    rho_sem_per_d2: f64,
    #[serde(serialize_with = "tabular::sci9_opt")]
    ux_m_s: Option<f64>,
    #[serde(serialize_with = "tabular::sci9_opt")]
    ux_sem_m_s: Option<f64>,
}

/// CSV of the profiles (`profiles.csv`): a row per bin, its centre `z_d` in `<d>`.
pub fn profiles_csv(p: &Profiles) -> Result<Vec<u8>> {
    let rows: Vec<ProfileRow> = (0..p.z_d.len())
        .map(|k| ProfileRow {
            z_d: p.z_d[k],
            rho_per_d2: p.rho_per_d2[k],
            rho_sem_per_d2: p.rho_sem_per_d2[k],
            ux_m_s: p.ux_m_s[k],
            ux_sem_m_s: p.ux_sem_m_s[k],
        })
        .collect();
    tabular::to_csv(&rows)
}

/// The columns of `series.csv`.
const SERIES_COLUMNS: [&str; 6] = [
    "time_s",
    "averaged",
    "vx_m_s",
    "kinetic",
    "momentum_x",
    "energy_residual",
];

/// CSV of the per-sample series (`series.csv`): the time, whether the sample is averaged (1) or
/// of the transient (0), V_x, the kinetic energy and the x momentum in [`tabular::sci9`]'s
/// notation, the energy balance's residual in [`tabular::sci3`]'s. Written cell by cell, not in
/// serde rows and as bytes, not through the `csv` crate (no cell of it needs quoting): it is
/// the one file of tens of thousands of numbers in every run (45000 in the paper's).
pub fn series_csv(out: &RunOutput) -> Vec<u8> {
    let s = &out.series;
    let mut w = Vec::with_capacity(SERIES_ROW_MAX * s.time_s.len() + 64);
    w.extend_from_slice(SERIES_COLUMNS.join(",").as_bytes());
    w.push(b'\n');
    for k in 0..s.time_s.len() {
        tabular::push_sci_cell(&mut w, s.time_s[k], 9);
        w.extend_from_slice(if k >= s.first_averaged { b",1" } else { b",0" });
        for v in [s.vx_m_s[k], s.kinetic[k], s.momentum_x[k]] {
            w.push(b',');
            tabular::push_sci_cell(&mut w, v, 9);
        }
        w.push(b',');
        tabular::push_sci_cell(&mut w, s.energy_residual[k], 3);
        w.push(b'\n');
    }
    w
}

/// The longest row of `series.csv` (bytes): four numbers of 9 decimals and one of 3 at their
/// longest (`-1.234567890e-123`, `-1.234e-123`), the flag, the commas and the line's end.
const SERIES_ROW_MAX: usize = 4 * 17 + 11 + 1 + 5 + 1;

#[derive(Default, Serialize)]
struct BlockRow {
    block: usize,
    first_cycle: u64,
    cycles: u64,
    samples: u64,
    #[serde(serialize_with = "tabular::sci9")]
    vx_mean_m_s: f64,
    #[serde(serialize_with = "tabular::sci9")]
    kinetic_mean: f64,
    #[serde(serialize_with = "tabular::fixed6")]
    max_overlap: f64,
    #[serde(serialize_with = "tabular::sci9")]
    belt_work: f64,
    #[serde(serialize_with = "tabular::sci9")]
    dissipated: f64,
}

/// CSV of the blocks (`blocks.csv`).
pub fn blocks_csv(out: &RunOutput) -> Result<Vec<u8>> {
    let rows: Vec<BlockRow> = out
        .blocks
        .iter()
        .enumerate()
        .map(|(k, b)| BlockRow {
            block: k,
            first_cycle: b.first_cycle,
            cycles: b.cycles,
            samples: b.samples,
            vx_mean_m_s: b.vx_mean_m_s(),
            kinetic_mean: b.kinetic_sum / b.samples.max(1) as f64,
            max_overlap: b.max_overlap,
            belt_work: b.belt_work,
            dissipated: b.dissipated,
        })
        .collect();
    tabular::to_csv(&rows)
}

#[derive(Default, Serialize)]
struct TrajectoryRow {
    frame: usize,
    #[serde(serialize_with = "tabular::sci9")]
    time_s: f64,
    #[serde(serialize_with = "tabular::sci9")]
    belt_z_m: f64,
    disc: usize,
    #[serde(serialize_with = "tabular::sci9")]
    x_unwrapped_m: f64,
    #[serde(serialize_with = "tabular::sci9")]
    z_m: f64,
}

/// CSV of the trajectory frames (`trajectory.csv`), if the run recorded them.
pub fn trajectory_csv(out: &RunOutput) -> Option<Result<Vec<u8>>> {
    let tr = out.trajectory.as_ref()?;
    let mut rows = Vec::new();
    for f in 0..tr.time_s.len() {
        for d in 0..tr.x_m[f].len() {
            rows.push(TrajectoryRow {
                frame: f,
                time_s: tr.time_s[f],
                belt_z_m: tr.belt_z_m[f],
                disc: d,
                x_unwrapped_m: tr.x_m[f][d],
                z_m: tr.z_m[f][d],
            });
        }
    }
    Some(tabular::to_csv(&rows))
}

#[derive(Default, Serialize)]
struct SnapshotRow {
    snapshot: usize,
    cycle: u64,
    #[serde(serialize_with = "tabular::sci9")]
    time_s: f64,
    #[serde(serialize_with = "tabular::sci9")]
    belt_z_m: f64,
    disc: usize,
    #[serde(serialize_with = "tabular::sci9")]
    x_m: f64,
    #[serde(serialize_with = "tabular::sci9")]
    z_m: f64,
    #[serde(serialize_with = "tabular::sci9")]
    vx_m_s: f64,
    #[serde(serialize_with = "tabular::sci9")]
    vz_m_s: f64,
    #[serde(serialize_with = "tabular::sci9")]
    diameter_m: f64,
}

/// CSV of the snapshots (`snapshots.csv`), if the run took any.
pub fn snapshots_csv(out: &RunOutput) -> Option<Result<Vec<u8>>> {
    if out.snapshots.is_empty() {
        return None;
    }
    let mut rows = Vec::new();
    for (k, s) in out.snapshots.iter().enumerate() {
        for d in 0..s.x_m.len() {
            rows.push(SnapshotRow {
                snapshot: k,
                cycle: s.cycle,
                time_s: s.time_s,
                belt_z_m: s.belt_z_m,
                disc: d,
                x_m: s.x_m[d],
                z_m: s.z_m[d],
                vx_m_s: s.vx_m_s[d],
                vz_m_s: s.vz_m_s[d],
                diameter_m: s.diameter_m[d],
            });
        }
    }
    Some(tabular::to_csv(&rows))
}

#[cfg(test)]
mod tests {
    use beltsim_physics::{Model, Protocol, Simulation};

    /// `series.csv` written as bytes has the text of the same cells written by the `csv` crate
    /// with the standard formatter's `{:.9e}` and `{:.3e}` (an empty cell where not finite):
    /// a short run of the paper's scene, with numbers of every kind put into its first rows.
    #[test]
    fn the_series_has_the_text_of_the_csv_crate_and_the_standard_formatter() {
        let model = Model::paper();
        let mut protocol = Protocol::paper(&model);
        (protocol.transient_cycles, protocol.average_cycles) = (1, 1);
        protocol.settle_max_s = 0.02;
        let sim = Simulation::new(model, protocol).expect("the scene");
        let mut out = sim.run(&mut |_| {}).expect("a run");
        let odd = crate::tabular::NUMBERS_OF_EVERY_KIND;
        let s = &mut out.series;
        assert!(s.time_s.len() > odd.len() && s.first_averaged > 0);
        for (k, &v) in odd.iter().enumerate() {
            let w = odd[(k + 5) % odd.len()];
            (s.vx_m_s[k], s.kinetic[k], s.energy_residual[k]) = (v, w, v);
            s.momentum_x[k + 1] = -v;
        }
        let cell = |v: f64, decimals: usize| {
            if v.is_finite() {
                format!("{v:.decimals$e}")
            } else {
                String::new()
            }
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(super::SERIES_COLUMNS).expect("header");
        for k in 0..s.time_s.len() {
            w.write_record([
                cell(s.time_s[k], 9),
                if k >= s.first_averaged { "1" } else { "0" }.to_string(),
                cell(s.vx_m_s[k], 9),
                cell(s.kinetic[k], 9),
                cell(s.momentum_x[k], 9),
                cell(s.energy_residual[k], 3),
            ])
            .expect("row");
        }
        let reference = String::from_utf8(w.into_inner().expect("csv")).expect("utf8");
        let text = String::from_utf8(super::series_csv(&out)).expect("utf8");
        assert_eq!(text, reference);
        assert!(text.lines().count() > 200, "{} lines", text.lines().count());
    }
}
