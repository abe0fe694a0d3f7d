//! Study files: a scene, sweep axes (a grid of parameter points) and an ensemble of seeds per
//! point, expanded into run specifications.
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

use std::path::{Path, PathBuf};

use beltsim_scene::{Scene, SceneError};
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
    /// Standard error of the point's V_x across seeds to reach (m/s).
    #[serde(default)]
    pub vx_sem_m_s: Option<f64>,
    /// Largest standard error of rho(z) over the bins to reach (1/`<d>`^2).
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
    /// Grid points.
    pub points: Vec<Point>,
    /// Runs, point-major.
    pub runs: Vec<RunSpec>,
    /// Profile bins of the scene (the same for every point unless an axis changes them).
    pub bins: usize,
    /// Adaptive targets; with them `runs` holds `max_seeds` runs per point, of which the first
    /// `seeds` start and the rest are added while a target is not met.
    #[serde(default)]
    pub target: Option<Target>,
}

impl Plan {
    /// Runs per point in `runs`: `seeds`, or `max_seeds` of an adaptive study.
    pub fn runs_per_point(&self) -> u32 {
        self.target
            .as_ref()
            .and_then(|t| t.max_seeds)
            .unwrap_or(self.seeds)
            .max(self.seeds)
    }
}

/// A study error, with the file and the key (like [`SceneError`]).
pub type StudyError = SceneError;

fn err(file: &Path, key: &str, reason: String) -> StudyError {
    SceneError {
        file: file.display().to_string(),
        key: key.to_string(),
        reason,
    }
}

fn check_panels(file: &Path, key: &str, a: &Axis, n: usize) -> Result<(), StudyError> {
    for (what, list) in [("panels", &a.panels), ("labels", &a.labels)] {
        if !list.is_empty() && list.len() != n {
            return Err(err(
                file,
                &format!("{key}.{what}"),
                format!(
                    "gives {} names for {n} values; give one per value",
                    list.len()
                ),
            ));
        }
    }
    Ok(())
}

fn axis_values(file: &Path, k: usize, a: &Axis) -> Result<Vec<toml::Value>, StudyError> {
    let key = format!("axis[{k}]");
    if a.key.is_empty() == a.keys.is_empty() {
        return Err(err(file, &key, "give either `key` or `keys`".into()));
    }
    if !a.keys.is_empty() {
        let v = a.values.clone().unwrap_or_default();
        if v.is_empty() {
            return Err(err(
                file,
                &format!("{key}.values"),
                "`keys` needs `values`, a list of lists".into(),
            ));
        }
        for (i, item) in v.iter().enumerate() {
            if item.as_array().map(Vec::len) != Some(a.keys.len()) {
                return Err(err(
                    file,
                    &format!("{key}.values[{i}]"),
                    format!(
                        "must be a list of {} values, one per key of {:?}",
                        a.keys.len(),
                        a.keys
                    ),
                ));
            }
        }
        check_panels(file, &key, a, v.len())?;
        return Ok(v);
    }
    let given = [
        a.values.is_some(),
        a.start.is_some() || a.stop.is_some() || a.step.is_some(),
        a.linspace.is_some(),
    ];
    if given.iter().filter(|&&g| g).count() != 1 {
        return Err(err(
            file,
            &key,
            format!(
                "axis `{}` needs exactly one of values, start/stop/step, linspace",
                a.key
            ),
        ));
    }
    if let Some(v) = &a.values {
        if v.is_empty() {
            return Err(err(
                file,
                &format!("{key}.values"),
                "must not be empty".into(),
            ));
        }
        check_panels(file, &key, a, v.len())?;
        return Ok(v.clone());
    }
    if !a.panels.is_empty() || !a.labels.is_empty() {
        return Err(err(
            file,
            &format!("{key}.panels"),
            "`panels` and `labels` need `values` (one name per value)".into(),
        ));
    }
    if let Some((first, last, n)) = a.linspace {
        if n == 0 || !first.is_finite() || !last.is_finite() {
            return Err(err(
                file,
                &format!("{key}.linspace"),
                "needs finite ends and a count >= 1".into(),
            ));
        }
        let step = if n > 1 {
            (last - first) / (n - 1) as f64
        } else {
            0.0
        };
        return Ok((0..n)
            .map(|i| toml::Value::Float(first + step * i as f64))
            .collect());
    }
    match (a.start, a.stop, a.step) {
        (Some(start), Some(stop), Some(step))
            if step > 0.0 && stop >= start && start.is_finite() && stop.is_finite() =>
        {
            let n = ((stop - start) / step + 1e-9).floor() as u64 + 1;
            if n > 100_000 {
                return Err(err(
                    file,
                    &format!("{key}.step"),
                    format!("{n} values is too many"),
                ));
            }
            Ok((0..n)
                .map(|i| toml::Value::Float(start + step * i as f64))
                .collect())
        }
        _ => Err(err(
            file,
            &format!("{key}.step"),
            "start, stop and step must all be given, finite, with step > 0 and stop >= start"
                .into(),
        )),
    }
}

fn as_number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("{s:?}"),
        other => other.to_string(),
    }
}

impl Plan {
    /// Read a study file and expand it; every point's scene is loaded and checked (values and
    /// stability), so that a study never starts with a point that cannot run.
    pub fn load(path: &Path, profile: Option<&str>) -> Result<Plan, StudyError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| err(path, "", format!("cannot read the study file: {e}")))?;
        let sf: StudyFile =
            toml::from_str(&text).map_err(|e| err(path, "", e.message().trim().to_string()))?;
        let study_file = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
        let dir = study_file
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let scene_file = dir.join(&sf.study.scene);
        if !scene_file.is_file() {
            return Err(err(
                path,
                "study.scene",
                format!("no scene file at {}", scene_file.display()),
            ));
        }
        let mut base = sf.study.set.clone();
        let mut seeds = sf.study.seeds;
        if let Some(name) = profile {
            let p = sf.profile.get(name).ok_or_else(|| {
                err(
                    path,
                    "profile",
                    format!(
                        "no profile `{name}`; the study has: {}",
                        sf.profile.keys().cloned().collect::<Vec<_>>().join(", ")
                    ),
                )
            })?;
            base.extend(p.set.iter().cloned());
            seeds = p.seeds.unwrap_or(seeds);
        }
        if seeds == 0 {
            return Err(err(path, "study.seeds", "must be at least 1".into()));
        }
        let target = match &sf.study.target {
            None => None,
            Some(t) => {
                for (key, v) in [
                    ("vx_sem_m_s", t.vx_sem_m_s),
                    ("rho_sem_per_d2", t.rho_sem_per_d2),
                    ("budget_s", t.budget_s),
                ] {
                    if let Some(v) = v {
                        if !(v.is_finite() && v > 0.0) {
                            return Err(err(
                                path,
                                &format!("study.target.{key}"),
                                format!("must be a positive number, not {v}"),
                            ));
                        }
                    }
                }
                if t.vx_sem_m_s.is_none() && t.rho_sem_per_d2.is_none() {
                    return Err(err(
                        path,
                        "study.target",
                        "give vx_sem_m_s or rho_sem_per_d2 (or drop the table for a fixed ensemble)".into(),
                    ));
                }
                let max = t.max_seeds.unwrap_or(8 * seeds);
                if max < seeds.max(2) {
                    return Err(err(
                        path,
                        "study.target.max_seeds",
                        format!("must be at least the starting seeds ({seeds}) and 2"),
                    ));
                }
                Some(Target {
                    max_seeds: Some(max),
                    ..t.clone()
                })
            }
        };
        let per_point = target.as_ref().and_then(|t| t.max_seeds).unwrap_or(seeds);
        if sf.study.publish_every_cycles == 0 {
            return Err(err(
                path,
                "study.publish_every_cycles",
                "must be at least 1".into(),
            ));
        }
        let values: Vec<Vec<toml::Value>> = sf
            .axis
            .iter()
            .enumerate()
            .map(|(k, a)| axis_values(path, k, a))
            .collect::<Result<_, _>>()?;
        let total: usize = values.iter().map(Vec::len).product();
        if total > 100_000 {
            return Err(err(path, "axis", format!("{total} points is too many")));
        }
        let mut points = Vec::with_capacity(total);
        for index in 0..total {
            let mut rem = index;
            let mut coords = Vec::new();
            let mut numeric = Vec::new();
            // The first axis varies slowest.
            let mut idx = vec![0; values.len()];
            for k in (0..values.len()).rev() {
                idx[k] = rem % values[k].len();
                rem /= values[k].len();
            }
            let mut overrides = base.clone();
            let mut panel: Vec<&str> = Vec::new();
            let mut labels = Vec::new();
            for (k, a) in sf.axis.iter().enumerate() {
                let v = &values[k][idx[k]];
                labels.push(a.labels.get(idx[k]).cloned());
                if let Some(p) = a.panels.get(idx[k]) {
                    panel.push(p);
                }
                if a.keys.is_empty() {
                    coords.push((a.key.clone(), value_text(v)));
                    overrides.push(format!("{}={}", a.key, value_text(v)));
                    numeric.push(as_number(v));
                } else {
                    // Zipped keys: one coordinate named "k1+k2" valued "[v1, v2]".
                    let items = v.as_array().cloned().unwrap_or_default();
                    for (key, item) in a.keys.iter().zip(&items) {
                        overrides.push(format!("{key}={}", value_text(item)));
                    }
                    coords.push((a.keys.join("+"), value_text(v)));
                    numeric.push(items.first().and_then(as_number));
                }
            }
            points.push(Point {
                index: index as u32,
                coords,
                numeric,
                overrides,
                panel: (!panel.is_empty()).then(|| panel.join("-")),
                labels,
            });
        }
        let mut bins = 0;
        for p in &points {
            let scene = Scene::load(&scene_file, &p.overrides).map_err(|e| SceneError {
                reason: format!("point {} ({}): {}", p.index, describe(p), e.reason),
                ..e
            })?;
            scene
                .scene
                .check_stability(&scene_file.display().to_string())
                .map_err(|e| SceneError {
                    reason: format!("point {} ({}): {}", p.index, describe(p), e.reason),
                    ..e
                })?;
            bins = bins.max(scene.scene.output.bin_count);
        }
        let runs = points
            .iter()
            .flat_map(|p| {
                (0..per_point).map(move |k| RunSpec {
                    id: p.index * per_point + k,
                    point: p.index,
                    seed: sf.study.seed_base + k as u64,
                })
            })
            .collect();
        Ok(Plan {
            name: sf.study.name.clone(),
            study_file,
            scene_file,
            profile: profile.map(str::to_string),
            axes: sf
                .axis
                .iter()
                .map(|a| {
                    if a.keys.is_empty() {
                        a.key.clone()
                    } else {
                        a.keys.join("+")
                    }
                })
                .collect(),
            seeds,
            retries: sf.study.retries,
            publish_every_cycles: sf.study.publish_every_cycles,
            points,
            runs,
            bins,
            target,
        })
    }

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
