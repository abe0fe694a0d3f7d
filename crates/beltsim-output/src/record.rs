//! Per-run records, persisted by the workers.
//!
//! A worker writes its whole [`RunOutput`] to `runs/run-NNNNN.bin` (bincode, written to a
//! temporary name and renamed) before it announces its end: the study's final numbers are
//! computed from these files, never from messages, so a lost message cannot bias them.

use std::path::{Path, PathBuf};

use anyhow::Result;
use beltsim_physics::{Block, RunOutput, Stage};

use serde::{Deserialize, Serialize};

use beltsim_study::RunSpec;

use crate::envelope;
use crate::run_metrics::{self, ProfileScale, SizeControl};

/// Format version of the run records: 6 since a record carries the obstacle's geometry (the
/// pictures draw it); 5 listed its attempts and where each started (checkpoints); 4 added its
/// size draw (the control variate); 3 sealed it with a checksum of its payload
/// ([`crate::envelope`]); 2 added the energy ledger's largest kinetic energy.
pub const RECORD_VERSION: u32 = 6;

/// [`RunRecord::obstacle_m`] of a run of `model`.
pub fn obstacle_of(model: &beltsim_physics::Model) -> Option<[f64; 3]> {
    model.obstacle.map(|o| [o.x_m, o.z_m, o.diameter_m])
}

/// Where one attempt of a run started.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AttemptStart {
    /// The stage it started from: `settling` at step 0 for an attempt from the beginning,
    /// otherwise the stage of the checkpoint it continued.
    pub from: Stage,
    /// Steps of the run (settling and shaking) done before it started.
    pub from_step: u64,
}

impl AttemptStart {
    /// An attempt from the beginning.
    pub const FRESH: AttemptStart = AttemptStart {
        from: Stage::Settling { step: 0 },
        from_step: 0,
    };
}

impl std::fmt::Display for AttemptStart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.from {
            _ if self.from_step == 0 => write!(f, "from the beginning"),
            Stage::Settling { step } => write!(f, "from settling step {step}"),
            Stage::Shaking { cycle } => {
                write!(f, "from shaking cycle {cycle} (step {})", self.from_step)
            }
            Stage::Done => write!(f, "from the end (step {})", self.from_step),
        }
    }
}

/// What a worker persists.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// [`RECORD_VERSION`].
    pub version: u32,
    /// The run.
    pub run: RunSpec,
    /// Attempt that produced it, counted in the invocation that ran it (0 = first).
    pub attempt: u32,
    /// Every attempt of the run, in every invocation, oldest first, with where it started (the
    /// beginning or a checkpoint); the last one produced the record.
    pub attempts: Vec<AttemptStart>,
    /// The kernel's output.
    pub output: RunOutput,
    /// Wall time of the computation behind the record (s): summed over the attempts that
    /// built on each other through checkpoints (what an attempt computed after its last
    /// checkpoint and then lost is not in it).
    pub wall_time_s: f64,
    /// Profile bin width (m) and the periodic width (m), to normalise rho.
    pub bin_width_m: f64,
    /// Periodic width (m).
    pub width_m: f64,
    /// Mean diameter (m).
    pub mean_diameter_m: f64,
    /// The fixed obstacle's centre x and z and its diameter (m, lab frame), which the
    /// snapshots and trajectories draw; `None` without an obstacle.
    pub obstacle_m: Option<[f64; 3]>,
    /// The packing's size draw, known before the run (the control variate of the study's
    /// adjusted means).
    pub size: SizeControl,
}

/// Path of run `id`'s record in `dir`.
pub fn record_path(dir: &Path, id: u32) -> PathBuf {
    dir.join("runs").join(format!("run-{id:05}.bin"))
}

/// Path of the note that a run stopped by a guard, or failed on every attempt, leaves.
pub fn failure_path(dir: &Path, run: u32) -> PathBuf {
    record_path(dir, run).with_extension("failed.txt")
}

impl RunRecord {
    /// Write atomically ([`crate::atomic::write_atomic`]): a killed worker leaves either the
    /// whole record or none; a record torn some other way fails its checksum and is redone on
    /// resume.
    pub fn save(&self, dir: &Path) -> Result<PathBuf> {
        let path = record_path(dir, self.run.id);
        envelope::save(&path, self, RECORD_VERSION, "run record")?;
        Ok(path)
    }

    /// Read and check a record; `None` if absent, an error if it is unreadable or foreign.
    pub fn load(dir: &Path, run: &RunSpec) -> Result<Option<RunRecord>> {
        let path = record_path(dir, run.id);
        // The version leads the record and a checksum guards its payload: another format
        // version is named as such, a corrupt file as corrupt.
        let Some(r) = envelope::load::<RunRecord>(&path, RECORD_VERSION, "run record")? else {
            return Ok(None);
        };
        anyhow::ensure!(
            r.version == RECORD_VERSION && r.run == *run,
            "{}: record of another run or version ({:?}, version {})",
            path.display(),
            r.run,
            r.version
        );
        Ok(Some(r))
    }

    /// Whether `other` is this record's run with the same result to the bit: everything but
    /// the bookkeeping of how it was computed (attempts and wall time) encodes to the same bytes.
    pub fn same_run_as(&self, other: &RunRecord) -> Result<bool> {
        let result = |r: &RunRecord| {
            let mut r = r.clone();
            r.attempt = 0;
            r.attempts.clear();
            r.wall_time_s = 0.0;
            bincode::serde::encode_to_vec(&r, bincode::config::standard())
        };
        Ok(result(self)? == result(other)?)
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
        run_metrics::vx_sem_within(&self.output)
    }

    /// Samples of the averaging window.
    pub fn samples(&self) -> u64 {
        self.window().samples
    }

    /// How the record's profile counts become densities.
    pub fn scale(&self) -> ProfileScale {
        ProfileScale {
            width_m: self.width_m,
            bin_width_m: self.bin_width_m,
            mean_diameter_m: self.mean_diameter_m,
        }
    }

    /// rho per bin (1/`<d>`^2) over the whole window.
    pub fn rho(&self) -> Vec<f64> {
        self.scale().rho(&self.window())
    }

    /// u_x per bin (m/s); `None` where no disc was seen.
    pub fn ux(&self) -> Vec<Option<f64>> {
        self.window().ux_m_s()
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
        let mut bytes =
            bincode::serde::encode_to_vec(1u32, bincode::config::standard()).expect("encode");
        bytes.extend([0u8; 16]);
        std::fs::write(&path, bytes).expect("write");
        let e = RunRecord::load(&dir, &run).expect_err("old record");
        let want = format!("format version 1; this beltsim reads version {RECORD_VERSION}");
        assert!(format!("{e:#}").contains(&want), "{e:#}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
