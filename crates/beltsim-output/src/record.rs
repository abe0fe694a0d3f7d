//! Per-run records (persisted by the workers) and the ensemble statistics built from them.
//!
//! A worker writes its whole [`RunOutput`] to `runs/run-NNNNN.bin` (bincode, written to a
//! temporary name and renamed) before it announces its end: the study's final numbers are
//! computed from these files, never from messages, so a lost message cannot bias them.
//! The per-point statistics ([`PointStats`]) are mergeable: two partial aggregates of disjoint
//! runs combine exactly into the aggregate of all of them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use beltsim_physics::{Block, RunOutput};
use beltsim_stats::{blocking, Running};
use serde::{Deserialize, Serialize};

use crate::study::RunSpec;

/// Format version of the run records: 2 since the energy ledger records the largest kinetic
/// energy of the phase (version 1 records do not decode into it).
pub const RECORD_VERSION: u32 = 2;

/// What a worker persists.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// [`RECORD_VERSION`].
    pub version: u32,
    /// The run.
    pub run: RunSpec,
    /// Attempt that produced it (0 = first).
    pub attempt: u32,
    /// The kernel's output.
    pub output: RunOutput,
    /// Wall time of the run (s).
    pub wall_time_s: f64,
    /// Profile bin width (m) and the periodic width (m), to normalise rho.
    pub bin_width_m: f64,
    /// Periodic width (m).
    pub width_m: f64,
    /// Mean diameter (m).
    pub mean_diameter_m: f64,
}

/// Path of run `id`'s record in `dir`.
pub fn record_path(dir: &Path, id: u32) -> PathBuf {
    dir.join("runs").join(format!("run-{id:05}.bin"))
}

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

impl RunRecord {
    /// Write atomically (temporary file, rename): a killed worker leaves either the whole record
    /// or none. There is no fsync: after a power loss a record may be torn, and a torn record
    /// fails to decode and is redone on resume.
    pub fn save(&self, dir: &Path) -> Result<PathBuf> {
        let path = record_path(dir, self.run.id);
        if let Some(p) = path.parent() {
            std::fs::create_dir_all(p).with_context(|| format!("cannot create {}", p.display()))?;
        }
        let bytes = bincode::serde::encode_to_vec(self, config()).context("encode run record")?;
        let tmp = path.with_extension(format!("partial-{}", std::process::id()));
        std::fs::write(&tmp, &bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, &path)
            .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))?;
        Ok(path)
    }

    /// Read and check a record; `None` if absent, an error if it is unreadable or foreign.
    pub fn load(dir: &Path, run: &RunSpec) -> Result<Option<RunRecord>> {
        let path = record_path(dir, run.id);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
        };
        // The version leads the record: a record of another format version is named as such
        // instead of failing somewhere inside its fields.
        let (version, _): (u32, usize) = bincode::serde::decode_from_slice(&bytes, config())
            .with_context(|| format!("{}: not a run record", path.display()))?;
        anyhow::ensure!(
            version == RECORD_VERSION,
            "{}: a run record of format version {version}; this beltsim reads version {RECORD_VERSION}",
            path.display()
        );
        let (r, _): (RunRecord, usize) = bincode::serde::decode_from_slice(&bytes, config())
            .with_context(|| format!("{}: not a run record", path.display()))?;
        anyhow::ensure!(
            r.version == RECORD_VERSION && r.run == *run,
            "{}: record of another run or version ({:?}, version {})",
            path.display(),
            r.run,
            r.version
        );
        Ok(Some(r))
    }

    /// The averaging window's totals (its blocks summed).
    pub fn window(&self) -> Block {
        Block::total(&self.output.blocks)
    }

    /// The run's mean V_x (m/s) over the averaging window.
    pub fn vx_mean(&self) -> f64 {
        self.window().vx_mean_m_s()
    }

    /// Standard error of the run's V_x from the blocking analysis of its samples (m/s).
    pub fn vx_sem_within(&self) -> f64 {
        let s = &self.output.series.vx_m_s[self
            .output
            .series
            .first_averaged
            .min(self.output.series.vx_m_s.len())..];
        blocking(s).map_or(f64::NAN, |b| b.sem)
    }

    /// Samples of the averaging window.
    pub fn samples(&self) -> u64 {
        self.window().samples
    }

    /// rho per bin (1/`<d>`^2) over the whole window.
    pub fn rho(&self) -> Vec<f64> {
        let area =
            (self.width_m / self.mean_diameter_m) * (self.bin_width_m / self.mean_diameter_m);
        let w = self.window();
        let s = w.samples.max(1) as f64;
        w.count.iter().map(|c| c / (s * area)).collect()
    }

    /// u_x per bin (m/s); `None` where no disc was seen.
    pub fn ux(&self) -> Vec<Option<f64>> {
        self.window().ux_m_s()
    }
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
        }
        for (k, v) in rho.iter().enumerate() {
            self.rho[k].push(*v);
        }
        for (k, v) in ux.iter().enumerate() {
            if let Some(v) = v {
                self.ux[k].push(*v);
            }
        }
        self.run_ids.push(c.run);
    }

    /// Combine with the statistics of other runs of the same point.
    pub fn merge(&self, o: &PointStats) -> PointStats {
        let bins = self.rho.len().max(o.rho.len());
        let get = |v: &Vec<Running>, k: usize| v.get(k).copied().unwrap_or_default();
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
        }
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
mod version_tests {
    use super::*;

    /// A record of an older format is refused by its version, with a message that says so.
    #[test]
    fn a_record_of_another_version_is_named_as_such() {
        let dir = std::env::temp_dir().join(format!("beltsim-version-{}", std::process::id()));
        let run = RunSpec {
            id: 0,
            point: 0,
            seed: 1,
        };
        let path = record_path(&dir, 0);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("dir");
        let mut bytes = bincode::serde::encode_to_vec(1u32, config()).expect("encode");
        bytes.extend([0u8; 16]);
        std::fs::write(&path, bytes).expect("write");
        let e = RunRecord::load(&dir, &run).expect_err("old record");
        assert!(
            format!("{e:#}").contains("format version 1; this beltsim reads version 2"),
            "{e:#}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
