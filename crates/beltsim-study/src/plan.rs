//! The expanded study: grid points, runs (a point and a seed) and the plan that holds them,
//! as `plan.json` stores it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::schema::{StudyFile, Target};

/// One parameter point of the grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Index in the grid.
    pub index: u32,
    /// `(key, value)` per axis, values as TOML text.
    pub coords: Vec<(String, String)>,
    /// The axis values as numbers where they are numbers.
    pub numeric: Vec<Option<f64>>,
    /// All overrides of this point (the study's, the profile's, then the axes').
    pub overrides: Vec<String>,
    /// Panel of the figure it belongs to (from the axes' `panels`, joined by `-`), if any.
    #[serde(default)]
    pub panel: Option<String>,
    /// Legend text of each coordinate, where its axis gives `labels`.
    #[serde(default)]
    pub labels: Vec<Option<String>>,
}

/// One run: a point and a seed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Run id, `point * runs_per_point + k`.
    pub id: u32,
    /// Point index.
    pub point: u32,
    /// Seed.
    pub seed: u64,
}

/// A study, expanded and checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Study name.
    pub name: String,
    /// The study file (absolute).
    pub study_file: PathBuf,
    /// The scene file (absolute).
    pub scene_file: PathBuf,
    /// Profile used, if any.
    pub profile: Option<String>,
    /// Axis keys.
    pub axes: Vec<String>,
    /// Seeds per point.
    pub seeds: u32,
    /// Retries per run.
    pub retries: u32,
    /// Publish period in cycles.
    pub publish_every_cycles: u64,
    /// Watchdog: a run silent for this long (s) is killed and retried (the study's
    /// `stall_timeout_s`, or its default resolved at expansion; 600 s for a plan written
    /// before the watchdog).
    #[serde(default = "default_stall_timeout")]
    pub stall_timeout_s: f64,
    /// Wall time between two checkpoints of a run (s; 0: none on a timer); the study's
    /// `checkpoint_every_s`, default [`DEFAULT_CHECKPOINT_EVERY_S`].
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every_s: f64,
    /// Grid points.
    pub points: Vec<Point>,
    /// Runs, point-major.
    pub runs: Vec<RunSpec>,
    /// Profile bins of the scene (the same for every point unless an axis changes them).
    pub bins: usize,
    /// Profile bin width in mean diameters `<d>`: the scene's `output.bin_width_d`, the same
    /// for every point (1 for a plan written before the width was recorded).
    #[serde(default = "one")]
    pub bin_width_d: f64,
    /// Adaptive targets; with them `runs` holds `max_seeds` runs per point, of which the first
    /// `seeds` start and the rest are added while a target is not met.
    #[serde(default)]
    pub target: Option<Target>,
}

fn one() -> f64 {
    1.0
}

fn default_stall_timeout() -> f64 {
    600.0
}

/// Default wall time between two checkpoints of a run (s).
pub const DEFAULT_CHECKPOINT_EVERY_S: f64 = 300.0;

fn default_checkpoint_every() -> f64 {
    DEFAULT_CHECKPOINT_EVERY_S
}

/// The smallest default of the watchdog's timeout (s).
pub const MIN_DEFAULT_STALL_TIMEOUT_S: f64 = 60.0;

/// Particle-steps per second the watchdog's default assumes (one thread, a slow machine).
pub const STALL_PARTICLE_STEPS_PER_S: f64 = 4e7;

/// How many expected message intervals of silence the default timeout allows.
pub const STALL_INTERVALS: f64 = 50.0;

impl Plan {
    /// Height of profile bin `k`'s centre above the belt, in `<d>`.
    pub fn bin_centre_d(&self, k: usize) -> f64 {
        (k as f64 + 0.5) * self.bin_width_d
    }

    /// Runs per point in `runs`: `seeds`, or `max_seeds` of an adaptive study.
    pub fn runs_per_point(&self) -> u32 {
        self.target
            .as_ref()
            .and_then(|t| t.max_seeds)
            .unwrap_or(self.seeds)
            .max(self.seeds)
    }
}

impl Plan {
    /// A plan of one point and `runs` seeds that no file backs: for benchmarks and tests of the
    /// message path.
    pub fn synthetic(name: &str, runs: u32, bins: usize) -> Plan {
        Plan {
            name: name.to_string(),
            study_file: PathBuf::new(),
            scene_file: PathBuf::new(),
            profile: None,
            axes: vec![],
            seeds: runs,
            retries: 0,
            publish_every_cycles: 1,
            stall_timeout_s: MIN_DEFAULT_STALL_TIMEOUT_S,
            checkpoint_every_s: DEFAULT_CHECKPOINT_EVERY_S,
            points: vec![Point {
                index: 0,
                coords: vec![],
                numeric: vec![],
                overrides: vec![],
                panel: None,
                labels: vec![],
            }],
            runs: (0..runs)
                .map(|id| RunSpec {
                    id,
                    point: 0,
                    seed: u64::from(id) + 1,
                })
                .collect(),
            bins,
            bin_width_d: 1.0,
            target: None,
        }
    }

    /// The overrides of run `r` (point overrides plus its seed).
    pub fn run_overrides(&self, r: &RunSpec) -> Vec<String> {
        let mut o = self.points[r.point as usize].overrides.clone();
        o.push(format!("protocol.seed={}", r.seed));
        o
    }

    /// Default output folder of the study.
    pub fn default_output(path: &Path) -> Option<PathBuf> {
        let text = std::fs::read_to_string(path).ok()?;
        let sf: StudyFile = toml::from_str(&text).ok()?;
        Some(
            sf.study
                .output_dir
                .unwrap_or_else(|| PathBuf::from("out").join(&sf.study.name)),
        )
    }
}

/// `key=value, key=value` of a point.
pub fn describe(p: &Point) -> String {
    if p.coords.is_empty() {
        return "single point".into();
    }
    p.coords
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}
