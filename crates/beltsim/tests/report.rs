//! The study report in a real browser: a tiny study writes `report.html` at its end, `beltsim
//! report` writes it again on demand, with the failed runs and their reasons; headless Chromium
//! (driven over the DevTools protocol by `tests/browser_check.py`) shows it without a console
//! error, with every figure and picture at a non-zero size, and with the V_x table's numbers equal
//! to `results.csv`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{beltsim, root};

/// Chromium on the PATH (`chromium`, else `chromium-browser`), if any.
fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|d| ["chromium", "chromium-browser"].map(|n| d.join(n)))
        .find(|p| p.is_file())
}

/// `(point, mean, sem, sem_within)` of the V_x rows of `results.csv` (NaN for an empty or
/// non-numeric cell).
fn csv_vx(out: &Path) -> Vec<(String, f64, f64, f64, f64, f64)> {
    let text = std::fs::read_to_string(out.join("results.csv")).expect("results.csv");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("results.csv has no column {name}: {head:?}"))
    };
    let (p, o, m, s, w) = (
        col("point"),
        col("observable"),
        col("mean"),
        col("sem"),
        col("sem_within"),
    );
    let (mc, sc) = (col("mean_cv"), col("sem_cv"));
    let num = |c: &str| c.trim().parse::<f64>().unwrap_or(f64::NAN);
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| c[o] == "vx")
        .map(|c| {
            (
                c[p].to_string(),
                num(c[m]),
                num(c[s]),
                num(c[w]),
                num(c[mc]),
                num(c[sc]),
            )
        })
        .collect()
}

/// A number as the report shows it ("n/a" for none) equals the CSV's to the five significant
/// digits shown: relative difference at most 1e-4.
fn same(shown: &str, csv: f64) -> bool {
    match shown.parse::<f64>() {
        Ok(v) => (v - csv).abs() <= 1e-4 * csv.abs() + 1e-15,
        Err(_) => shown == "n/a" && !csv.is_finite(),
    }
}

#[test]
fn report_renders_in_chromium_with_the_numbers_of_results_csv() {
    let dir = common::tmp("report", "study");
    // Two points; every run of the second fails on its energy guard, at once (a guard's
    // failure is not retried), and leaves its reason in runs/.
    let s = dir.join("rpt.toml");
    std::fs::write(
        &s,
        format!(
            "[study]\nname = \"rpt\"\nscene = \"{}\"\nseeds = 3\nretries = 1\n\
             set = [\"protocol.transient_cycles=2\", \"protocol.average_cycles=2\", \
             \"protocol.settle_max_s=0.3\", \"output.bin_count=15\", \"output.trajectory=true\"]\n\n\
             [[axis]]\nkey = \"guards.energy_tolerance\"\nvalues = [0.05, 1e-9]\n",
            root().join("configs/paper/scenes/default.toml").display()
        ),
    )
    .expect("study");
    let out = dir.join("out");
    let o = beltsim()
        .arg("run")
        .arg(&s)
        .args(["--jobs", "2", "--quiet", "--out"])
        .arg(&out)
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = out.join("report.html");
    assert!(report.is_file(), "the study wrote no report.html");
    // On demand: written again from the folder.
    std::fs::remove_file(&report).expect("remove");
    let o = beltsim().arg("report").arg(&out).output().expect("report");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        report.display().to_string()
    );
    let html = std::fs::read_to_string(&report).expect("report.html");
    // Self-contained: no reference to anything outside the page.
    let page_only = html.replace("xmlns=\"http://www.w3.org/2000/svg\"", "");
    for bad in ["http://", "https://", "<script", "src=\"file:", "<link"] {
        assert!(!page_only.contains(bad), "report.html refers to {bad}");
    }
    // The failed runs, with the reason their notes give.
    let failed = &html[html
        .find("id=\"failed-runs\"")
        .expect("a table of failed runs")..];
    let failed = &failed[..failed.find("</table>").expect("table end")];
    for run in ["<td>3</td>", "<td>4</td>", "<td>5</td>"] {
        assert!(failed.contains(run), "run {run} not listed as failed");
    }
    assert_eq!(failed.matches("energy balance does not close").count(), 3);
    // Provenance: the command line of the run, the version and the commit of the build.
    let inv: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("invocations.json")).expect("invocations.json"),
    )
    .expect("json");
    let inv = inv.as_array().expect("a list");
    assert_eq!(inv.len(), 1, "one beltsim run so far");
    assert_eq!(inv[0]["command"][1], "run");
    assert!(html.contains(&s.display().to_string()), "no command line");
    assert!(html.contains(&format!("beltsim {}", env!("CARGO_PKG_VERSION"))));
    let head = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(root())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map_or_else(
            || "unknown".to_string(),
            |o| String::from_utf8_lossy(&o.stdout).trim().to_string(),
        );
    assert!(
        html.contains(&format!("commit {head}")),
        "commit {head} not in the report"
    );

    let Some(chromium) = chromium() else {
        println!(
            "SKIPPED: the browser check of report.html needs chromium on the PATH \
             (tools/test.sh installs it: apt-get install -y chromium)"
        );
        return;
    };
    let o = Command::new("python3")
        .arg(root().join("crates/beltsim/tests/browser_check.py"))
        .arg(&chromium)
        .arg(&report)
        .output()
        .expect("python3 browser_check.py");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page: serde_json::Value = serde_json::from_slice(&o.stdout).expect("checker's JSON");
    assert_eq!(page["errors"], serde_json::json!([]), "console errors");
    assert_eq!(page["scripts"], 0, "the report needs no script");
    assert_eq!(page["title"], "beltsim study rpt");
    // Every figure the study drew is on the page, rendered at a non-zero size.
    let mut want: Vec<String> = std::fs::read_dir(&out)
        .expect("out")
        .filter_map(|e| {
            let n = e.ok()?.file_name().to_string_lossy().to_string();
            n.strip_suffix(".svg").map(str::to_string)
        })
        .collect();
    want.sort();
    // V_x, two profiles, the first point's snapshot and trajectories.
    assert_eq!(
        want,
        [
            "profile_rho",
            "profile_ux",
            "snapshot_point_000",
            "trajectory_point_000",
            "vx"
        ]
    );
    let figs = page["figures"].as_array().expect("figures");
    let mut got: Vec<String> = figs
        .iter()
        .map(|f| f["name"].as_str().expect("name").to_string())
        .collect();
    got.sort();
    assert_eq!(got, want);
    for f in figs {
        let (w, h) = (
            f["width"].as_f64().expect("w"),
            f["height"].as_f64().expect("h"),
        );
        assert!(w > 100.0 && h > 50.0, "{} rendered at {w} x {h}", f["name"]);
    }
    // The V_x table shows results.csv's numbers.
    let head: Vec<&str> = page["head"]
        .as_array()
        .expect("head")
        .iter()
        .map(|h| h.as_str().expect("text"))
        .collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name} in {head:?}"))
    };
    let (m, s, w) = (
        col("V_x [m/s]"),
        col("± sem across seeds [m/s]"),
        col("within-run sem [m/s]"),
    );
    let (mc, sc) = (col("size-adjusted V_x [m/s]"), col("± adjusted sem [m/s]"));
    let rows = page["table"].as_array().expect("table");
    let csv = csv_vx(&out);
    assert_eq!(rows.len(), csv.len());
    // The point whose runs all failed has no V_x.
    assert_eq!(rows.len(), 1);
    for (row, (point, mean, sem, within, mean_cv, sem_cv)) in rows.iter().zip(&csv) {
        let cell = |i: usize| row[i].as_str().expect("cell").to_string();
        assert_eq!(cell(0), *point);
        assert!(
            same(&cell(m), *mean),
            "point {point}: V_x {} vs {mean}",
            cell(m)
        );
        assert!(
            same(&cell(s), *sem),
            "point {point}: sem {} vs {sem}",
            cell(s)
        );
        assert!(
            same(&cell(w), *within),
            "point {point}: within {} vs {within}",
            cell(w)
        );
        // Three seeds: the size-adjusted mean and its error are there, as in results.csv.
        assert!(
            mean_cv.is_finite() && sem_cv.is_finite(),
            "point {point}: no mean_cv"
        );
        assert!(
            same(&cell(mc), *mean_cv),
            "point {point}: mean_cv {}",
            cell(mc)
        );
        assert!(
            same(&cell(sc), *sem_cv),
            "point {point}: sem_cv {}",
            cell(sc)
        );
    }
}

#[test]
fn report_of_a_folder_without_a_study_is_an_input_error() {
    let dir = common::tmp("report", "empty");
    let o = beltsim().arg("report").arg(&dir).output().expect("report");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&dir.display().to_string()), "{err}");
    assert!(err.contains("plan.json"), "{err}");
    assert!(!dir.join("report.html").exists());
    // A run-one folder is named as one, with what draws a single run's figures.
    std::fs::write(dir.join("result.json"), "{}").expect("result.json");
    let o = beltsim().arg("report").arg(&dir).output().expect("report");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("a run-one folder (result.json, no plan.json)") && err.contains("--figures"),
        "{err}"
    );
    assert!(!dir.join("report.html").exists());
}
