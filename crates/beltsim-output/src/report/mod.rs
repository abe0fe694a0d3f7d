//! A study's report: `DIR/report.html`, one self-contained page (figures as inline SVG, the
//! font as a data URI, no script, a content security policy that forbids any fetch) with the
//! study's provenance (command lines, beltsim version and commit), its scene and overrides, the
//! sweep, V_x ± standard error per point, the figures, snapshots and trajectories, failed,
//! retried and missing runs with reasons, telemetry counters, wall and core time, and an
//! adaptive study's decisions. Written from what the folder holds, at the end of every study
//! and by `beltsim report DIR`.

pub mod html;
pub mod invocation;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use base64::Engine as _;
use beltsim_study::{load_plan, Plan, PlanFileError};

use self::html::{esc, figure, num, pairs, table};
use self::invocation::Invocation;
use crate::atomic::write_atomic;
use crate::figures::short_label;
use crate::record::{failure_path, record_path};
use crate::results::{self, Results};

/// File name of the report in a study's folder.
pub const REPORT_FILE: &str = "report.html";

/// A folder that holds no study: the reason, for an input error.
#[derive(Debug)]
pub struct NotAStudy(pub String);

impl std::fmt::Display for NotAStudy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NotAStudy {}

/// Write `dir/report.html` from the folder's plan, results, invocations, figures and notes.
/// A folder without `plan.json` or `results.json` is a [`NotAStudy`] error (a run-one folder
/// named as one, [`PlanFileError::RunOneFolder`]).
pub fn write(dir: &Path) -> Result<PathBuf> {
    let plan = load_plan(dir).map_err(|e| match e {
        // Its message names the folder already.
        PlanFileError::RunOneFolder { .. } => NotAStudy(e.to_string()),
        e => NotAStudy(format!("{}: {e}", dir.display())),
    })?;
    if !dir.join("results.json").is_file() {
        return Err(NotAStudy(format!(
            "{}: no results.json yet (run the study, or beltsim aggregate {} for one run in shares)",
            dir.display(),
            dir.display()
        ))
        .into());
    }
    let res = results::read(dir)?;
    let inv = invocation::read(dir)?;
    let page = page(dir, &plan, &res, &inv)?;
    let path = dir.join(REPORT_FILE);
    write_atomic(&path, page.as_bytes())?;
    Ok(path)
}

const STYLE: &str = "body{font-family:'DejaVu Sans',sans-serif;max-width:1180px;margin:1em auto;\
padding:0 1em;color:#222;line-height:1.4}h1{font-size:1.6em}h2{font-size:1.25em;margin-top:1.6em;\
border-bottom:1px solid #ccc}table{border-collapse:collapse;margin:.5em 0;font-size:.9em}\
th,td{border:1px solid #ccc;padding:2px 8px;vertical-align:top}td{text-align:right}\
table.pairs td,td code,td .text{text-align:left}td code,td .text{display:block}th{background:#f3f3f3}pre{background:#f7f7f7;\
padding:.6em;overflow-x:auto;font-size:.85em}figure{margin:1em 0}figure svg,figure img\
{display:block;max-width:100%;height:auto}figcaption{font-size:.85em;color:#555}\
.ok{color:#060}.bad{color:#a00}";

/// The whole page.
fn page(dir: &Path, plan: &Plan, res: &Results, inv: &[Invocation]) -> Result<String> {
    let font = base64::engine::general_purpose::STANDARD.encode(crate::plot::style::FONT_TTF);
    let mut s = String::with_capacity(1 << 21);
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; \
         style-src 'unsafe-inline'; img-src data:; font-src data:\">\
         <title>beltsim study {name}</title><style>@font-face{{font-family:'DejaVu Sans';\
         src:url(data:font/ttf;base64,{font}) format('truetype')}}{STYLE}</style></head><body>\n\
         <h1>beltsim study <q id=\"study-name\">{name}</q></h1>\n",
        name = esc(&plan.name)
    );
    s += &provenance(plan, inv);
    s += &scene(plan);
    s += &sweep(plan);
    s += &point_table(plan, res);
    s += &figures(dir, plan)?;
    s += &runs(dir, res);
    s += &telemetry_and_time(res, inv);
    s += &adaptive(dir)?;
    s += "</body></html>\n";
    Ok(s)
}

/// Command lines, version and commit, files.
fn provenance(plan: &Plan, inv: &[Invocation]) -> String {
    let mut rows = vec![
        ("study file", esc(&plan.study_file.display().to_string())),
        ("scene file", esc(&plan.scene_file.display().to_string())),
        ("profile", esc(plan.profile.as_deref().unwrap_or("(none)"))),
        (
            "report by",
            esc(&format!(
                "beltsim {} (commit {})",
                invocation::VERSION,
                invocation::COMMIT
            )),
        ),
    ];
    if inv.is_empty() {
        rows.push((
            "command line",
            "not recorded (the folder predates invocations.json)".into(),
        ));
    }
    let mut s = String::from("<h2 id=\"provenance\">Provenance</h2>\n");
    s += &pairs("provenance-table", &rows);
    if !inv.is_empty() {
        let rows: Vec<Vec<String>> = inv
            .iter()
            .map(|i| {
                vec![
                    format!("<code>{}</code>", esc(&shell_words(&i.command))),
                    format!("<span class=\"text\">{}</span>", esc(&i.cwd)),
                    esc(&format!("beltsim {} ({})", i.version, i.commit)),
                    num(i.wall_s()),
                ]
            })
            .collect();
        s += &table(
            "invocations",
            &[
                "command line",
                "working directory",
                "build",
                "wall time [s]",
            ],
            &rows,
        );
    }
    s
}

/// A command line as a shell would take it back: words with spaces or quotes single-quoted.
fn shell_words(words: &[String]) -> String {
    words
        .iter()
        .map(|w| {
            if !w.is_empty()
                && w.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@".contains(c))
            {
                w.clone()
            } else {
                format!("'{}'", w.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The overrides every point shares (the study's and the profile's `set`), in order.
fn common_overrides(plan: &Plan) -> Vec<String> {
    let Some(first) = plan.points.first() else {
        return vec![];
    };
    let mut n = first.overrides.len();
    for p in &plan.points[1..] {
        n = n.min(
            first
                .overrides
                .iter()
                .zip(&p.overrides)
                .take_while(|(a, b)| a == b)
                .count(),
        );
    }
    if plan.points.len() == 1 {
        // One point: its own axis overrides are the last ones, one per axis.
        n = n.saturating_sub(plan.axes.len());
    }
    first.overrides[..n].to_vec()
}

/// The scene file as text, and the overrides set on it.
fn scene(plan: &Plan) -> String {
    let mut s = String::from("<h2 id=\"scene\">Scene and overrides</h2>\n");
    let common = common_overrides(plan);
    if common.is_empty() {
        s += "<p>No overrides beyond the swept axes.</p>\n";
    } else {
        s += "<p>Overrides of every point (the study's and its profile's):</p>\n<pre id=\"overrides\">";
        s += &esc(&common.join("\n"));
        s += "</pre>\n";
    }
    match std::fs::read_to_string(&plan.scene_file) {
        Ok(text) => {
            let _ = writeln!(
                s,
                "<details><summary>the scene file, {}</summary><pre id=\"scene-text\">{}</pre></details>",
                esc(&plan.scene_file.display().to_string()),
                esc(&text)
            );
        }
        Err(e) => {
            let _ = writeln!(
                s,
                "<p>The scene file {} cannot be read from here ({}).</p>",
                esc(&plan.scene_file.display().to_string()),
                esc(&e.to_string())
            );
        }
    }
    s
}

/// The swept axes and their values, seeds and runs.
fn sweep(plan: &Plan) -> String {
    let mut s = String::from("<h2 id=\"sweep\">Sweep</h2>\n");
    let rows: Vec<Vec<String>> = plan
        .axes
        .iter()
        .enumerate()
        .map(|(i, key)| {
            let mut vals: Vec<&str> = vec![];
            for p in &plan.points {
                if let Some((_, v)) = p.coords.get(i) {
                    if !vals.contains(&v.as_str()) {
                        vals.push(v);
                    }
                }
            }
            vec![
                format!("<code>{}</code>", esc(key)),
                esc(&crate::figures::labels::axis(key)),
                format!("<span class=\"text\">{}</span>", esc(&vals.join(", "))),
            ]
        })
        .collect();
    if rows.is_empty() {
        s += "<p>A single point (no axes).</p>\n";
    } else {
        s += &table("axes", &["key", "quantity", "values"], &rows);
    }
    let _ = writeln!(
        s,
        "<p>{} points, {} seeds each ({} runs), {} retries per run, {} height bins of {} ⟨d⟩.</p>",
        plan.points.len(),
        plan.seeds,
        plan.runs.len(),
        plan.retries,
        plan.bins,
        plan.bin_width_d
    );
    s
}

/// V_x ± standard error across seeds and the within-run error, per point, from the results.
fn point_table(plan: &Plan, res: &Results) -> String {
    let mut head: Vec<&str> = vec!["point"];
    head.extend(plan.axes.iter().map(String::as_str));
    head.extend([
        "legend",
        "V_x [m/s]",
        "± sem across seeds [m/s]",
        "size-adjusted V_x [m/s]",
        "± adjusted sem [m/s]",
        "within-run sem [m/s]",
        "seeds",
        "samples",
    ]);
    let rows: Vec<Vec<String>> = res
        .rows
        .iter()
        .filter(|r| r.observable == "vx")
        .map(|r| {
            let mut row = vec![r.point.to_string()];
            row.extend(r.params.iter().map(|p| esc(p)));
            let legend = plan
                .points
                .get(r.point as usize)
                .map(|p| short_label(p, 0))
                .unwrap_or_default();
            row.push(format!("<span class=\"text\">{}</span>", esc(&legend)));
            row.push(format!("<span class=\"vx-mean\">{}</span>", num(r.mean)));
            row.push(format!("<span class=\"vx-sem\">{}</span>", num(r.sem)));
            row.push(format!(
                "<span class=\"vx-mean-cv\">{}</span>",
                r.mean_cv.map_or_else(|| "n/a".into(), num)
            ));
            row.push(format!(
                "<span class=\"vx-sem-cv\">{}</span>",
                r.sem_cv.map_or_else(|| "n/a".into(), num)
            ));
            row.push(format!(
                "<span class=\"vx-sem-within\">{}</span>",
                r.sem_within.map_or_else(|| "n/a".into(), num)
            ));
            row.push(r.n.to_string());
            row.push(r.samples.map_or_else(String::new, |n| n.to_string()));
            row
        })
        .collect();
    let mut s = String::from(
        "<h2 id=\"results\">V_x per point</h2>\n<p>Mean over seeds ± its standard error across \
         seeds; the size-adjusted mean corrects each seed by its packing's realized mean \
         diameter, whose expectation is known (a control variate, from 3 seeds; its error \
         includes the fit's and is a 68% interval also for few seeds; an adaptive study stops \
         on it; with stratified size draws, <code>particles.size_draw = \"stratified\"</code>, \
         there is nothing to correct and it is the plain mean); the within-run error is the \
         blocking error of the runs' time averages, sqrt(Σ sem_i²)/n. The same numbers as \
         <code>results.csv</code>.</p>\n",
    );
    s += &table("vx-table", &head, &rows);
    s
}

/// The study's figures, then each point's snapshot and trajectories.
fn figures(dir: &Path, plan: &Plan) -> Result<String> {
    let mut stems: Vec<String> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            name.strip_suffix(".svg")
                .or_else(|| name.strip_suffix(".png"))
                .map(str::to_string)
        })
        .collect();
    stems.sort();
    stems.dedup();
    let mut s = String::from(
        "<h2 id=\"figures\">Figures</h2>\n<p>Each figure's title says which estimate its error \
         bars show: the size-adjusted mean ± its standard error (<code>mean_cv ± sem_cv</code> \
         of <code>results.csv</code>) when every point has three seeds or more, the plain mean \
         ± its standard error across seeds (<code>mean ± sem</code>) otherwise. A point with a \
         single finished run has no error bar: where other points have more, it is left out of \
         the figures (the title counts it) and kept in the tables.</p>\n",
    );
    let order = |st: &str| {
        if st == "vx" {
            0
        } else if st.starts_with("profile_rho") {
            1
        } else {
            2
        }
    };
    let mut plots: Vec<&String> = stems
        .iter()
        .filter(|st| st.as_str() == "vx" || st.starts_with("profile_"))
        .collect();
    plots.sort_by_key(|st| (order(st), st.to_string()));
    let mut any = false;
    for st in plots {
        if let Some(f) = figure(dir, st, &format!("{st}.svg"))? {
            s += &f;
            any = true;
        }
    }
    if !any {
        s += "<p>No figures (no run has finished).</p>\n";
    }
    let mut pics = String::new();
    for p in &plan.points {
        for kind in ["snapshot", "trajectory"] {
            let st = format!("{kind}_point_{:03}", p.index);
            let cap = format!("{st}: point {}, {}", p.index, short_label(p, 0));
            if let Some(f) = figure(dir, &st, &cap)? {
                pics += &f;
            }
        }
    }
    if !pics.is_empty() {
        s += "<h2 id=\"pictures\">Snapshots and trajectories</h2>\n";
        s += &pics;
    }
    Ok(s)
}

/// The notes a run left in `runs/`: why it failed (`run-NNNNN.failed.txt`) and its earlier
/// attempts (`run-NNNNN.attempts.txt`, written by the coordinator), as HTML; `None` for none.
fn notes(dir: &Path, run: u32) -> Option<String> {
    let attempts = record_path(dir, run).with_extension("attempts.txt");
    let text: Vec<String> = [failure_path(dir, run), attempts]
        .iter()
        .filter_map(|p| std::fs::read_to_string(p).ok())
        .map(|t| t.trim().to_string())
        .filter(|t| !t.is_empty())
        .collect();
    (!text.is_empty()).then(|| format!("<pre class=\"text\">{}</pre>", esc(&text.join("\n"))))
}

/// Failed, retried and missing runs with their reasons, and every run's figures.
fn runs(dir: &Path, res: &Results) -> String {
    let mut s = String::from("<h2 id=\"runs\">Runs</h2>\n");
    let retried: Vec<_> = res.runs.iter().filter(|r| r.attempt_count() > 1).collect();
    let _ = writeln!(
        s,
        "<p>{} runs finished, {} failed, {} missing, {} needed a retry.</p>",
        res.runs.len(),
        res.failed_runs.len(),
        res.missing_runs.len(),
        retried.len()
    );
    if !res.failed_runs.is_empty() {
        let rows: Vec<Vec<String>> = res
            .failed_runs
            .iter()
            .map(|&id| {
                let note = notes(dir, id).unwrap_or_else(|| "(no note left in runs/)".into());
                vec![id.to_string(), note]
            })
            .collect();
        s += &table("failed-runs", &["run", "reason"], &rows);
    }
    if !retried.is_empty() {
        let rows: Vec<Vec<String>> = retried
            .iter()
            .map(|r| {
                let starts: Vec<String> = r.attempts.iter().map(|a| a.to_string()).collect();
                vec![
                    r.run.to_string(),
                    r.attempt_count().to_string(),
                    starts.join("; "),
                    notes(dir, r.run).unwrap_or_default(),
                ]
            })
            .collect();
        s += &table(
            "retried-runs",
            &["run", "attempts", "each started", "earlier attempts"],
            &rows,
        );
    }
    if !res.missing_runs.is_empty() {
        let _ = writeln!(
            s,
            "<p id=\"missing-runs\">Missing (not run, or stopped before they ended): {}. \
             Finish them with <code>beltsim run --resume {}</code>.</p>",
            esc(&crate::table::id_list(&res.missing_runs)),
            esc(&dir.display().to_string())
        );
    }
    let rows: Vec<Vec<String>> = res
        .runs
        .iter()
        .map(|r| {
            vec![
                r.run.to_string(),
                r.point.to_string(),
                r.seed.to_string(),
                r.attempt_count().to_string(),
                num(r.vx_m_s),
                num(r.vx_sem_m_s),
                num(r.wall_time_s),
                if r.settled { "yes" } else { "no" }.into(),
            ]
        })
        .collect();
    s += "<details><summary>Every finished run</summary>\n";
    s += &table(
        "run-table",
        &[
            "run",
            "point",
            "seed",
            "attempts",
            "V_x [m/s]",
            "within-run sem [m/s]",
            "wall time [s]",
            "settled",
        ],
        &rows,
    );
    s += "</details>\n";
    s
}

/// Telemetry counters of the aggregator, and the study's wall and core time.
fn telemetry_and_time(res: &Results, inv: &[Invocation]) -> String {
    let mut s = String::from("<h2 id=\"telemetry\">Telemetry</h2>\n");
    match res.telemetry.as_ref().and_then(|t| t.as_object()) {
        Some(map) => {
            let rows: Vec<(&str, String)> = map
                .iter()
                .map(|(k, v)| (k.as_str(), esc(&v.to_string())))
                .collect();
            s += &pairs("telemetry-counters", &rows);
        }
        None => s += "<p>No telemetry counters (a study merged from shares, or none kept).</p>\n",
    }
    s += "<h2 id=\"time\">Time</h2>\n";
    let core: f64 = res.runs.iter().map(|r| r.wall_time_s).sum();
    let wall: f64 = inv.iter().map(Invocation::wall_s).sum();
    let wall = if inv.is_empty() {
        "not recorded".to_string()
    } else {
        format!("{} s over {} invocations", num(wall), inv.len())
    };
    s += &pairs(
        "time-table",
        &[
            ("wall time", wall),
            (
                "core time of the finished runs",
                format!("{} s ({} runs)", num(core), res.runs.len()),
            ),
        ],
    );
    s
}

/// An adaptive study's decisions, from `adaptive.json` when the folder has one.
fn adaptive(dir: &Path) -> Result<String> {
    let path = dir.join("adaptive.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(String::new()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let mut s = String::from("<h2 id=\"adaptive\">Adaptive decisions</h2>\n");
    if let Some(t) = v.get("target").and_then(|t| t.as_object()) {
        let rows: Vec<(&str, String)> = t
            .iter()
            .map(|(k, v)| (k.as_str(), esc(&v.to_string())))
            .collect();
        s += "<p>Target:</p>\n";
        s += &pairs("adaptive-target", &rows);
    }
    let field = |p: &serde_json::Value, k: &str| {
        p.get(k).map_or_else(String::new, |x| match x {
            serde_json::Value::Number(n) => n.as_f64().map_or_else(|| n.to_string(), num),
            serde_json::Value::String(t) => esc(t),
            other => esc(&other.to_string()),
        })
    };
    let keys = [
        "point",
        "seeds",
        "runs_done",
        "vx_m_s",
        "vx_sem_m_s",
        "rho_sem_max_per_d2",
        "met",
        "reason",
    ];
    if let Some(points) = v.get("points").and_then(|p| p.as_array()) {
        let rows: Vec<Vec<String>> = points
            .iter()
            .map(|p| keys.iter().map(|k| field(p, k)).collect())
            .collect();
        s += &table("adaptive-points", &keys, &rows);
    }
    let _ = writeln!(
        s,
        "<p>{} runs done, runs not needed: {}; {} core-s, {} s wall.</p>",
        field(&v, "runs_done"),
        v.get("skipped_runs")
            .and_then(|x| x.as_array())
            .map_or(0, Vec::len),
        field(&v, "core_s"),
        field(&v, "wall_s")
    );
    Ok(s)
}
