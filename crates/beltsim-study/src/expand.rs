//! Expansion of a study file into a [`Plan`]: the sweep axes' values (lists, ranges,
//! `linspace`, zipped keys), their grid, and every point's scene loaded and checked.

use std::path::Path;

use beltsim_scene::ranges::number;
use beltsim_scene::{FileKind, Scene, SceneError};

use crate::plan::{
    describe, Plan, Point, RunSpec, DEFAULT_CHECKPOINT_EVERY_S, MIN_DEFAULT_STALL_TIMEOUT_S,
    STALL_INTERVALS, STALL_PARTICLE_STEPS_PER_S,
};
use crate::schema::{Axis, StudyFile, Target};

/// Most points a study may have (the product of its axes' lengths, and each axis's length).
pub const MAX_POINTS: usize = 100_000;

/// Most runs a study may have (points times seeds, or `max_seeds` of an adaptive study).
pub const MAX_RUNS: u32 = 1_000_000;

/// Most retries of a failed run.
pub const MAX_RETRIES: u32 = 100;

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
        if n == 0 || n as usize > MAX_POINTS || !first.is_finite() || !last.is_finite() {
            return Err(err(
                file,
                &format!("{key}.linspace"),
                format!("needs finite ends and a count in 1..={MAX_POINTS}"),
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
            let count = ((stop - start) / step + 1e-9).floor() + 1.0;
            if count.is_nan() || count > MAX_POINTS as f64 {
                return Err(err(
                    file,
                    &format!("{key}.step"),
                    format!("{count:e} values is too many (at most {MAX_POINTS})"),
                ));
            }
            let n = count as u64;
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

/// Every scene key is swept by one axis at most, and named once within a zipped axis: a point
/// takes one value of each key, and where two axes set one key the later would override the
/// earlier, with both in the results' columns.
fn check_keys_once(file: &Path, axes: &[Axis]) -> Result<(), StudyError> {
    let mut seen: Vec<(&str, usize)> = Vec::new();
    for (k, a) in axes.iter().enumerate() {
        let (field, keys) = if a.keys.is_empty() {
            ("key", std::slice::from_ref(&a.key))
        } else {
            ("keys", &a.keys[..])
        };
        for key in keys {
            if let Some(&(_, j)) = seen.iter().find(|(s, _)| *s == key.as_str()) {
                let what = if j == k {
                    format!("`{key}` is named twice in this axis")
                } else {
                    format!("`{key}` is also swept by axis[{j}]")
                };
                return Err(err(
                    file,
                    &format!("axis[{k}].{field}"),
                    format!("{what}; a key may be swept by one axis, once"),
                ));
            }
            seen.push((key, k));
        }
    }
    Ok(())
}

/// Every override of the list `key` is `key=value` (the scene then checks the key and the
/// value, point by point).
fn check_sets(file: &Path, key: &str, set: &[String]) -> Result<(), StudyError> {
    match set.iter().position(|item| !item.contains('=')) {
        Some(i) => Err(err(
            file,
            &format!("{key}[{i}]"),
            format!("`{}`: expected key=value", set[i]),
        )),
        None => Ok(()),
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
        let sf: StudyFile = toml::from_str(&text).map_err(|e| {
            if FileKind::of_text(&text) == FileKind::Scene {
                // A scene given where a study belongs: say so, rather than "unknown field".
                return err(
                    path,
                    "study",
                    format!(
                        "this is a scene file, not a study (it has scene tables and no [study]): \
                         run it once with `beltsim run-one {}`, or name it in a study file's \
                         `study.scene`",
                        path.display()
                    ),
                );
            }
            let (key, at) = beltsim_scene::error_location(&text, &e);
            err(path, &key, format!("{}{at}", e.message().trim()))
        })?;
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
        beltsim_scene::check_name(
            &path.display().to_string(),
            "study.name",
            &sf.study.name,
            false,
        )?;
        check_sets(path, "study.set", &sf.study.set)?;
        let mut base = sf.study.set.clone();
        let mut seeds = sf.study.seeds;
        if let Some(name) = profile {
            let p = sf.profile.get(name).ok_or_else(|| {
                err(
                    path,
                    "profile",
                    if sf.profile.is_empty() {
                        format!("no profile `{name}`; the study has none")
                    } else {
                        format!(
                            "no profile `{name}`; the study has: {}",
                            sf.profile.keys().cloned().collect::<Vec<_>>().join(", ")
                        )
                    },
                )
            })?;
            check_sets(path, &format!("profile.{name}.set"), &p.set)?;
            base.extend(p.set.iter().cloned());
            seeds = p.seeds.unwrap_or(seeds);
        }
        if !(1..=MAX_RUNS).contains(&seeds) {
            return Err(err(
                path,
                "study.seeds",
                format!("must lie in 1..={MAX_RUNS}, got {seeds}"),
            ));
        }
        if sf.study.retries > MAX_RETRIES {
            return Err(err(
                path,
                "study.retries",
                format!("must lie in 0..={MAX_RETRIES}, got {}", sf.study.retries),
            ));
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
                                format!("must be a positive number, not {}", number(v)),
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
                let max = t.max_seeds.unwrap_or(seeds.saturating_mul(8).min(MAX_RUNS));
                if max > MAX_RUNS {
                    return Err(err(
                        path,
                        "study.target.max_seeds",
                        format!("must be at most {MAX_RUNS}, got {max}"),
                    ));
                }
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
        // A run's seed reaches its scene as a TOML integer (`protocol.seed`), at most 2^63 - 1.
        let last_seed = sf.study.seed_base.saturating_add(u64::from(per_point) - 1);
        if last_seed > i64::MAX as u64 {
            return Err(err(
                path,
                "study.seed_base",
                format!(
                    "the seeds {} to {last_seed} pass 2^63 - 1 = {}, the largest seed a scene holds",
                    sf.study.seed_base,
                    i64::MAX
                ),
            ));
        }
        if let Some(t) = sf.study.stall_timeout_s {
            if !(t.is_finite() && (1.0..=1e6).contains(&t)) {
                return Err(err(
                    path,
                    "study.stall_timeout_s",
                    format!("must lie in 1..=1e6 s, got {}", number(t)),
                ));
            }
        }
        if let Some(t) = sf.study.checkpoint_every_s {
            if !(t == 0.0 || (t.is_finite() && (0.01..=1e6).contains(&t))) {
                return Err(err(
                    path,
                    "study.checkpoint_every_s",
                    format!(
                        "must be 0 (no timer) or lie in 0.01..=1e6 s, got {}",
                        number(t)
                    ),
                ));
            }
        }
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
        check_keys_once(path, &sf.axis)?;
        let total: usize = values
            .iter()
            .map(Vec::len)
            .fold(1usize, usize::saturating_mul);
        if total > MAX_POINTS {
            return Err(err(
                path,
                "axis",
                format!("{total} points is too many (at most {MAX_POINTS})"),
            ));
        }
        let runs_total = total.saturating_mul(per_point as usize);
        if runs_total > MAX_RUNS as usize {
            return Err(err(
                path,
                "study.seeds",
                format!(
                    "{total} points x {per_point} seeds = {runs_total} runs is too many (at most {MAX_RUNS})"
                ),
            ));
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
        let mut bin_width_d: Option<f64> = None;
        let mut slowest_interval_s = 0.0f64;
        for p in &points {
            let scene = Scene::load(&scene_file, &p.overrides).map_err(|e| SceneError {
                reason: format!("point {} ({}): {}", p.index, describe(p), e.reason),
                ..e
            })?;
            let report = scene
                .scene
                .check_stability(&scene_file.display().to_string())
                .map_err(|e| SceneError {
                    reason: format!("point {} ({}): {}", p.index, describe(p), e.reason),
                    ..e
                })?;
            // The slowest point sets the watchdog's default: a message every
            // publish_every_cycles cycles (every cycle's worth of steps while settling).
            let interval_s = (report.steps_per_cycle as f64)
                * scene.scene.particles.count as f64
                * sf.study.publish_every_cycles as f64
                / STALL_PARTICLE_STEPS_PER_S;
            slowest_interval_s = slowest_interval_s.max(interval_s);
            bins = bins.max(scene.scene.output.bin_count);
            let w = scene.scene.output.bin_width_d;
            match bin_width_d {
                Some(first) if first != w => {
                    return Err(err(
                        path,
                        "output.bin_width_d",
                        format!(
                            "point {} ({}) has bins of {w} <d>, point 0 of {first} <d>: the \
                             profiles of one study share one bin width",
                            p.index,
                            describe(p)
                        ),
                    ));
                }
                _ => bin_width_d = Some(w),
            }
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
            stall_timeout_s: sf
                .study
                .stall_timeout_s
                .unwrap_or((STALL_INTERVALS * slowest_interval_s).max(MIN_DEFAULT_STALL_TIMEOUT_S)),
            checkpoint_every_s: sf
                .study
                .checkpoint_every_s
                .unwrap_or(DEFAULT_CHECKPOINT_EVERY_S),
            points,
            runs,
            bins,
            bin_width_d: bin_width_d.unwrap_or(1.0),
            target,
        })
    }
}
