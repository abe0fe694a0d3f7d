//! The study file's schema: `[study]`, `[study.target]`, `[[axis]]` and `[profile.NAME]`, as
//! serde structs with their defaults.
//!
//! ```toml
//! [study]
//! name = "quickstart"
//! scene = "paper/default.toml"      # relative to this file
//! seeds = 4                         # runs per point, seeds seed_base .. seed_base + seeds - 1
//! set = ["protocol.average_cycles=10"]
//!
//! [[axis]]
//! key = "belt.frequency_hz"
//! values = [20.0, 40.0]             # or start / stop / step, or linspace = [a, b, n]
//! ```

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// `[study]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyMeta {
    /// Name: the default output folder is `out/<name>`.
    pub name: String,
    /// Scene file, relative to the study file.
    pub scene: PathBuf,
    /// Seeds per point (the ensemble size), default 4.
    #[serde(default = "default_seeds")]
    pub seeds: u32,
    /// First seed, default 1.
    #[serde(default = "default_seed_base")]
    pub seed_base: u64,
    /// Overrides applied to the scene for every point (`key=value`).
    #[serde(default)]
    pub set: Vec<String>,
    /// Output folder, relative to the working directory (default `out/<name>`).
    #[serde(default)]
    pub output_dir: Option<PathBuf>,
    /// Times a failed run is retried with the same seed before it is reported failed (default 2).
    #[serde(default = "default_retries")]
    pub retries: u32,
    /// A worker publishes its latest block and progress every this many belt cycles (default 1).
    #[serde(default = "default_publish")]
    pub publish_every_cycles: u64,
    /// A run whose telemetry shows no progress for this long (s) is killed and retried like a
    /// crashed one (the watchdog). Valid: 1 to 1e6 s. Default: 50 times the run's expected
    /// time between two progress messages at 4e7 particle-steps/s, and at least 60 s, so that
    /// a loaded machine never trips it.
    #[serde(default)]
    pub stall_timeout_s: Option<f64>,
    /// Wall time between two checkpoints of a run (s): a worker saves its run's whole state this
    /// often, and a retried or resumed run continues from its last checkpoint. 0: none on a
    /// timer. Either way a worker asked to stop (SIGTERM, SIGINT) saves one before it exits.
    /// Valid: 0, or 0.01 to 1e6 s. Default 300: a run shorter than five minutes writes none.
    #[serde(default)]
    pub checkpoint_every_s: Option<f64>,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Adaptive ensembles (`[study.target]`): seeds are added point by point until the targets
    /// are met, `max_seeds` is reached or the time budget runs out. Absent: every point runs
    /// `seeds` seeds (the default).
    #[serde(default)]
    pub target: Option<Target>,
}

/// Targets of an adaptive study. A point's ensemble starts with `seeds` seeds and doubles
/// (up to `max_seeds`) while a target is not met.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Standard error of the point's V_x across seeds to reach (m/s), judged as a 68.27%
    /// half-width: the size-adjusted error from three seeds on, the plain one widened by
    /// Student's t (1.84x) at two.
    #[serde(default)]
    pub vx_sem_m_s: Option<f64>,
    /// Largest standard error of rho(z) over the bins to reach (1/`<d>`^2), each bin's widened
    /// by Student's t for its seeds.
    #[serde(default)]
    pub rho_sem_per_d2: Option<f64>,
    /// Most seeds per point (default 8x `seeds`).
    #[serde(default)]
    pub max_seeds: Option<u32>,
    /// Wall-clock budget of the study (s): past it no seeds are added (runs under way finish).
    #[serde(default)]
    pub budget_s: Option<f64>,
}

fn default_seeds() -> u32 {
    4
}
fn default_seed_base() -> u64 {
    1
}
fn default_retries() -> u32 {
    2
}
fn default_publish() -> u64 {
    1
}

/// One sweep axis: one key, or several keys that change together (`keys` with `values` a list
/// of lists, e.g. the friction pairs (gamma, gamma_s) of Fig. 2c).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// Dotted scene key, e.g. `belt.frequency_hz`.
    #[serde(default)]
    pub key: String,
    /// Several keys set together; each value is then a list with one entry per key.
    #[serde(default)]
    pub keys: Vec<String>,
    /// Explicit values.
    #[serde(default)]
    pub values: Option<Vec<toml::Value>>,
    /// Range start (with `stop`, `step`; `stop` included when it falls on the grid).
    #[serde(default)]
    pub start: Option<f64>,
    /// Range end.
    #[serde(default)]
    pub stop: Option<f64>,
    /// Range step.
    #[serde(default)]
    pub step: Option<f64>,
    /// `[first, last, count]`, evenly spaced.
    #[serde(default)]
    pub linspace: Option<(f64, f64, u32)>,
    /// Optional panel name of each value (one per value): the profile plots draw the points of
    /// one panel together, `profile_rho_<panel>.png`, as the paper's figures group them.
    #[serde(default)]
    pub panels: Vec<String>,
    /// Optional legend text of each value (one per value), e.g. `"f=10 Hz"`; the default is
    /// `key=value`.
    #[serde(default)]
    pub labels: Vec<String>,
}

/// A named set of extra overrides, e.g. `[profile.quick]` for a short test version.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileSpec {
    /// Overrides added after the study's own.
    #[serde(default)]
    pub set: Vec<String>,
    /// Replaces `seeds`.
    #[serde(default)]
    pub seeds: Option<u32>,
}

/// A study file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// `[study]`
    pub study: StudyMeta,
    /// `[[axis]]`: several form a grid (the first varies slowest).
    #[serde(default)]
    pub axis: Vec<Axis>,
    /// `[profile.NAME]`
    #[serde(default)]
    pub profile: std::collections::BTreeMap<String, ProfileSpec>,
}
