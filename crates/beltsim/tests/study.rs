//! Studies end to end, with real processes and real iceoryx2: the aggregates against a direct
//! in-process computation, a worker killed with SIGKILL, a coordinator killed and resumed, two
//! studies at once, and foreign or malformed messages on a study's service.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use beltsim_output::record::obstacle_of;
use beltsim_output::results;
use beltsim_output::run_metrics::SizeControl;
use beltsim_output::{PointStats, RunRecord, RECORD_VERSION};
use beltsim_physics::{RunOutput, Simulation};
use beltsim_scene::Scene;
use beltsim_study::{Plan, RunSpec};
use beltsim_telemetry::{Header, RawSender, KIND_BLOCK, KIND_PROGRESS, WIRE_VERSION};

mod common;

use common::{
    beltsim, kill9, results_json, resume, root, signal, signal_group, spawn_study,
    spawn_study_loud, study, study_over, wait_for, workers_of,
};

fn tmp(name: &str) -> common::Scratch {
    common::tmp("study", name)
}

fn run_study(study: &Path, out: &Path, jobs: usize) -> std::process::Output {
    let o = beltsim()
        .arg("run")
        .arg(study)
        .arg("--out")
        .arg(out)
        .args(["--jobs", &jobs.to_string(), "--quiet"])
        .output()
        .expect("run study");
    assert!(
        o.status.success(),
        "study failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The same run, directly in this process.
fn run_in_process(plan: &Plan, r: &RunSpec) -> RunOutput {
    let scene = Scene::load(&plan.scene_file, &plan.run_overrides(r))
        .expect("scene")
        .scene;
    let (m, p) = scene.to_kernel();
    Simulation::new(m, p)
        .expect("setup")
        .run(&mut |_| {})
        .expect("run")
}

fn record(plan: &Plan, r: &RunSpec, output: RunOutput) -> RunRecord {
    let scene = Scene::load(&plan.scene_file, &plan.run_overrides(r))
        .expect("scene")
        .scene;
    let (m, p) = scene.to_kernel();
    let size = SizeControl::of(&Simulation::new(m.clone(), p.clone()).expect("setup"));
    RunRecord {
        version: RECORD_VERSION,
        run: r.clone(),
        attempt: 0,
        attempts: vec![],
        output,
        wall_time_s: 0.0,
        bin_width_m: p.recording.bin_width_m,
        width_m: m.width_m,
        mean_diameter_m: m.mean_diameter_m,
        obstacle_m: obstacle_of(&m),
        size,
    }
}

/// Compare the numbers of two results files row by row (to rounding).
fn assert_same_rows(a: &serde_json::Value, b: &serde_json::Value) {
    let (ra, rb) = (
        a["rows"].as_array().expect("rows"),
        b["rows"].as_array().expect("rows"),
    );
    assert_eq!(ra.len(), rb.len());
    for (x, y) in ra.iter().zip(rb) {
        assert_eq!(x["point"], y["point"]);
        assert_eq!(x["observable"], y["observable"]);
        assert_eq!(x["z_d"], y["z_d"]);
        assert_eq!(x["n"], y["n"]);
        for k in ["mean", "sem"] {
            let (u, v) = (x[k].as_f64(), y[k].as_f64());
            match (u, v) {
                (Some(u), Some(v)) => assert!(
                    (u - v).abs() <= 1e-12 * u.abs().max(1e-300),
                    "{k}: {u} vs {v}"
                ),
                (u, v) => assert_eq!(u.is_some(), v.is_some(), "{k}"),
            }
        }
    }
}

#[test]
fn aggregates_equal_a_direct_computation() {
    let dir = tmp("direct");
    let s = study(&dir, "direct", &[20.0, 40.0, 60.0], 4, 4);
    let out = dir.join("out");
    run_study(&s, &out, 2);
    let plan = beltsim_study::load_plan(&out).expect("plan");
    assert_eq!(plan.runs.len(), 12);
    // Directly, in this process, from the same runs.
    let mut stats = vec![PointStats::default(); plan.points.len()];
    for r in &plan.runs {
        let rec = record(&plan, r, run_in_process(&plan, r));
        stats[r.point as usize].add(&rec);
    }
    let rows = results::rows(&plan, &stats);
    let got = results_json(&out);
    let got_rows = got["rows"].as_array().expect("rows");
    assert_eq!(got_rows.len(), rows.len());
    for (g, w) in got_rows.iter().zip(&rows) {
        assert_eq!(g["observable"], w.observable);
        let m = g["mean"].as_f64().expect("mean");
        assert!(
            (m - w.mean).abs() <= 1e-12 * w.mean.abs().max(1e-300),
            "{m} vs {}",
            w.mean
        );
        if w.sem.is_finite() {
            let e = g["sem"].as_f64().expect("sem");
            assert!(
                (e - w.sem).abs() <= 1e-12 * w.sem.max(1e-300),
                "{e} vs {}",
                w.sem
            );
        }
        assert_eq!(g["n"], w.n);
    }
    // Every figure has its seeds behind it, and the telemetry saw everything.
    let vx: Vec<&serde_json::Value> = got_rows
        .iter()
        .filter(|r| r["observable"] == "vx")
        .collect();
    assert_eq!(vx.len(), 3);
    assert!(vx.iter().all(|r| r["n"] == 4 && r["samples"] == 1600));
    let t = &got["telemetry"];
    assert_eq!(t["lost"], 0);
    assert_eq!(t["foreign"], 0);
    assert_eq!(t["malformed"], 0);
    assert!(t["accepted"].as_u64().expect("accepted") >= 12 * 4);
    for f in [
        "results.csv",
        "vx.png",
        "profile_rho.png",
        "profile_ux.png",
        "study.rrd",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // Mergeable: two halves of the runs combine into the whole.
    let half = |lo: bool| {
        let mut s = vec![PointStats::default(); plan.points.len()];
        for r in plan.runs.iter().filter(|r| (r.seed % 2 == 0) == lo) {
            let rec = RunRecord::load(&out, r).expect("load").expect("record");
            s[r.point as usize].add(&rec);
        }
        s
    };
    let (a, b) = (half(true), half(false));
    for (k, whole) in stats.iter().enumerate() {
        let m = a[k].merge(&b[k]);
        assert_eq!(m.vx.n, whole.vx.n);
        assert!((m.vx.mean - whole.vx.mean).abs() < 1e-12 * whole.vx.mean.abs().max(1e-300));
        assert!((m.vx.m2 - whole.vx.m2).abs() < 1e-9 * whole.vx.m2.max(1e-300));
    }
}

#[test]
fn killed_worker_is_retried_and_gives_the_undisturbed_result() {
    let dir = tmp("kill");
    let s = study(&dir, "kill", &[30.0, 50.0], 2, 150);
    let out = dir.join("out");
    let mut child = spawn_study(&s, &out, 2);
    // Kill the first worker of run 1 once it is running.
    let mut victim = None;
    wait_for("worker of run 1", Duration::from_secs(60), || {
        victim = workers_of(&out).into_iter().find(|&(_, r)| r == 1);
        victim.is_some()
    });
    std::thread::sleep(Duration::from_millis(300));
    let (pid, _) = victim.expect("victim");
    kill9(pid);
    let status = child.wait().expect("study");
    assert!(status.success());
    let res = results_json(&out);
    assert_eq!(res["failed_runs"].as_array().map(Vec::len), Some(0));
    assert_eq!(res["missing_runs"].as_array().map(Vec::len), Some(0));
    let plan = beltsim_study::load_plan(&out).expect("plan");
    let spec = &plan.runs[1];
    let rec = RunRecord::load(&out, spec).expect("load").expect("record");
    assert!(
        rec.attempt >= 1,
        "run 1 was not retried (attempt {})",
        rec.attempt
    );
    // The retried run equals the same seed run undisturbed, bit for bit.
    assert_eq!(rec.output, run_in_process(&plan, spec));
    let vx = res["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .filter(|r| r["observable"] == "vx")
        .count();
    assert_eq!(vx, 2);
}

#[test]
fn resumed_study_gives_the_same_aggregates() {
    let dir = tmp("resume");
    let s = study(&dir, "resume", &[25.0, 35.0, 45.0], 2, 40);
    let whole = dir.join("whole");
    run_study(&s, &whole, 2);
    // Kill the coordinator once two runs are persisted.
    let part = dir.join("part");
    let mut child = spawn_study(&s, &part, 1);
    wait_for("two records", Duration::from_secs(120), || {
        std::fs::read_dir(part.join("runs"))
            .map(|d| {
                d.flatten()
                    .filter(|e| e.path().extension().is_some_and(|x| x == "bin"))
                    .count()
                    >= 2
            })
            .unwrap_or(false)
    });
    child.kill().expect("kill coordinator");
    let _ = child.wait();
    for (pid, _) in workers_of(&part) {
        kill9(pid);
    }
    let old_prefix = serde_json::from_str::<serde_json::Value>(
        &std::fs::read_to_string(part.join("telemetry.json")).expect("telemetry.json"),
    )
    .expect("json")["prefix"]
        .as_str()
        .expect("prefix")
        .to_string();
    assert!(
        shm_files(&old_prefix) > 0,
        "the killed study left nothing to clean up?"
    );
    resume(&part);
    assert_same_rows(&results_json(&whole), &results_json(&part));
    // What the killed coordinator left in shared memory is gone.
    assert_eq!(
        shm_files(&old_prefix),
        0,
        "stale shared memory of {old_prefix} left"
    );
}

fn shm_files(prefix: &str) -> usize {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn a_signal_stops_the_study_cleanly_with_its_code_and_resume_finishes_it() {
    // Ctrl-C (SIGINT) exits with 130, SIGTERM (a scheduler's time limit) with 143; each to the
    // coordinator alone, and to every process of the study at once, as a terminal and Slurm
    // send them.
    for (name, code, group) in [
        ("INT", 130, false),
        ("TERM", 143, false),
        ("INT", 130, true),
        ("TERM", 143, true),
    ] {
        let dir = tmp(&format!("sig{name}"));
        let s = study(&dir, "signal", &[30.0, 50.0], 2, 150);
        let out = dir.join("out");
        // The first case prints what a user sees (not --quiet), its stderr into a file.
        let log = dir.join("stderr.txt");
        let mut child = if name == "INT" && !group {
            spawn_study_loud(
                &s,
                &out,
                2,
                std::fs::File::create(&log).expect("log").into(),
            )
        } else {
            spawn_study(&s, &out, 2)
        };
        wait_for("workers", Duration::from_secs(60), || {
            workers_of(&out).len() == 2
        });
        std::thread::sleep(Duration::from_millis(300));
        if group {
            signal_group(child.id(), name);
        } else {
            signal(child.id(), name);
        }
        let t = Instant::now();
        let status = child.wait().expect("coordinator");
        assert!(t.elapsed() < Duration::from_secs(20), "slow shutdown");
        assert_eq!(
            status.code(),
            Some(code),
            "a study stopped by SIG{name} exits with {code}"
        );
        wait_for("workers to end", Duration::from_secs(10), || {
            workers_of(&out).is_empty()
        });
        let partial = results_json(&out);
        // Written by the aggregator, which outlives the signal: with its telemetry counters.
        assert!(
            partial["telemetry"]["accepted"]
                .as_u64()
                .is_some_and(|a| a > 0),
            "no telemetry counters after SIG{name} (group: {group}): {}",
            partial["telemetry"]
        );
        assert!(
            !partial["missing_runs"]
                .as_array()
                .expect("missing")
                .is_empty(),
            "nothing was missing after SIG{name}"
        );
        if log.exists() {
            // The end of an interrupted study says so, with the runs done and to go and the
            // command that finishes it; not that it finished.
            let text = std::fs::read_to_string(&log).expect("stderr");
            let missing = partial["missing_runs"].as_array().map_or(0, Vec::len);
            let done = partial["runs"].as_array().map_or(0, Vec::len);
            let line = format!("runs done, {missing} to go");
            assert!(
                text.contains("study signal stopped by SIGINT after")
                    && text.contains(&format!("{done} {line}"))
                    && text.contains(&format!("beltsim run --resume {}", out.display()))
                    && !text.contains("finished in"),
                "{text}"
            );
        }
        resume(&out);
        let done = results_json(&out);
        assert_eq!(done["missing_runs"].as_array().map(Vec::len), Some(0));
        assert_eq!(done["failed_runs"].as_array().map(Vec::len), Some(0));
    }
}

#[test]
fn two_studies_at_once_do_not_cross_talk_and_foreign_messages_are_dropped() {
    let dir = tmp("two");
    let s = study(&dir, "two", &[30.0, 60.0], 2, 30);
    let (a, b) = (dir.join("a"), dir.join("b"));
    let mut ca = spawn_study(&s, &a, 1);
    let mut cb = spawn_study(&s, &b, 1);
    // Play a foreign and a malformed sender on study a's service while it runs.
    wait_for("a worker of study a", Duration::from_secs(60), || {
        !workers_of(&a).is_empty()
    });
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("telemetry.json")).expect("info"))
            .expect("json");
    let prefix = info["prefix"].as_str().expect("prefix");
    let tag = info["tag"].as_u64().expect("tag");
    let mut raw = RawSender::open(prefix, 64).expect("open study a's service");
    let base = Header {
        version: WIRE_VERSION,
        kind: KIND_PROGRESS,
        study_tag: tag,
        ..Header::default()
    };
    raw.send_raw(
        Header {
            study_tag: tag ^ 1,
            ..base
        },
        &[],
    )
    .expect("foreign");
    raw.send_raw(
        Header {
            version: 99,
            ..base
        },
        &[],
    )
    .expect("bad version");
    raw.send_raw(
        Header {
            kind: KIND_BLOCK,
            bins: 5,
            ..base
        },
        &[1.0; 3],
    )
    .expect("bad size");
    raw.send_raw(
        Header {
            run_id: 9999,
            ..base
        },
        &[],
    )
    .expect("unknown run");
    raw.send_raw(
        Header {
            kind: KIND_BLOCK,
            bins: 1,
            ..base
        },
        &[f64::NAN, 0.0],
    )
    .expect("NaN");
    // A subscriber connects to a new publisher when it next receives: keep this one alive until
    // the aggregator (polling every 50 ms) has taken its messages.
    std::thread::sleep(Duration::from_millis(500));
    drop(raw);
    assert!(ca.wait().expect("a").success());
    assert!(cb.wait().expect("b").success());
    let (ra, rb) = (results_json(&a), results_json(&b));
    eprintln!(
        "telemetry a: {}\ntelemetry b: {}",
        ra["telemetry"], rb["telemetry"]
    );
    assert_eq!(ra["telemetry"]["foreign"], 1);
    assert_eq!(ra["telemetry"]["malformed"], 4);
    // Study b saw none of it, nor anything of a.
    assert_eq!(rb["telemetry"]["foreign"], 0);
    assert_eq!(rb["telemetry"]["malformed"], 0);
    assert_eq!(ra["telemetry"]["lost"], 0);
    assert_eq!(rb["telemetry"]["lost"], 0);
    assert_eq!(ra["telemetry"]["accepted"], rb["telemetry"]["accepted"]);
    // Same study, same seeds: the same numbers; the foreign messages changed nothing.
    assert_same_rows(&ra, &rb);
}

#[test]
fn bad_study_is_refused_with_file_key_and_reason() {
    let dir = tmp("bad");
    let s = study(&dir, "bad", &[30.0], 1, 2);
    let text = std::fs::read_to_string(&s)
        .expect("read")
        .replace("belt.frequency_hz", "belt.frequency_hz_typo");
    std::fs::write(&s, text).expect("write");
    let o = beltsim()
        .arg("run")
        .arg(&s)
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("belt.frequency_hz_typo") && e.contains("unknown field"),
        "{e}"
    );
    assert!(e.contains("point 0"), "{e}");
}

/// Below the onset (12 Hz, V_x near 0) and above it (40 Hz). Not 10 Hz: the paper's step has
/// a stability margin of only 1.04 there, and an occasional seed's energy balance misses its
/// tolerance (seed 4 of these short runs, 5.10%), which would fail a run of the study.
fn adaptive_study(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let p = study(dir, name, &[12.0, 40.0], 2, 4);
    let mut text = std::fs::read_to_string(&p).expect("read");
    let at = text.find("\n[[axis]]").expect("axis");
    text.insert_str(
        at,
        &format!("\n[study.target]\nvx_sem_m_s = 1e-4\nmax_seeds = 8\n{extra}\n"),
    );
    std::fs::write(&p, text).expect("write");
    p
}

fn records_of(plan: &Plan, out: &Path, point: u32) -> Vec<RunRecord> {
    plan.runs
        .iter()
        .filter(|r| r.point == point)
        .filter_map(|r| RunRecord::load(out, r).expect("record"))
        .collect()
}

/// `[study.target]`: seeds double point by point until V_x's standard error is at most the
/// target or `max_seeds` is reached; no point gets more seeds than it needed, the results count
/// exactly the seeds run, nothing is reported missing, and a resume adds nothing.
#[test]
fn adaptive_study_adds_seeds_until_the_target_is_met() {
    let dir = tmp("adaptive");
    let s = adaptive_study(&dir, "adaptive", "");
    let out = dir.join("out");
    run_study(&s, &out, 2);
    let plan = beltsim_study::load_plan(&out).expect("plan");
    assert_eq!(plan.runs.len(), 16, "8 possible seeds x 2 points");
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("adaptive.json")).expect("adaptive.json"),
    )
    .expect("json");
    let target = 1e-4;
    let res = results_json(&out);
    assert_eq!(res["missing_runs"].as_array().expect("missing").len(), 0);
    let mut grown = 0;
    for p in report["points"].as_array().expect("points") {
        let point = p["point"].as_u64().expect("point") as u32;
        let seeds = p["seeds"].as_u64().expect("seeds") as usize;
        let reason = p["reason"].as_str().expect("reason");
        let recs = records_of(&plan, &out, point);
        assert_eq!(
            recs.len(),
            seeds,
            "point {point}: records = seeds scheduled"
        );
        let mut all = PointStats::default();
        recs.iter().for_each(|r| all.add(r));
        // The study stops on the size-adjusted error from three seeds on.
        let sem = all.vx_sem_best();
        assert!((p["vx_sem_m_s"].as_f64().expect("sem") - sem).abs() <= 1e-15);
        match reason {
            "target met" => assert!(sem <= target, "point {point}: {sem}"),
            "max_seeds" => assert!(seeds == 8 && sem > target, "point {point}: {sem}"),
            other => panic!("point {point}: unexpected reason {other}"),
        }
        if seeds > 2 {
            grown += 1;
            // It needed them: with half the seeds the target was not met.
            let mut half = PointStats::default();
            recs.iter()
                .filter(|r| r.run.seed < plan.runs[0].seed + seeds as u64 / 2)
                .for_each(|r| half.add(r));
            assert!(
                half.vx_sem_best() > target,
                "point {point} grew without need"
            );
        }
        let row = res["rows"]
            .as_array()
            .expect("rows")
            .iter()
            .find(|r| r["point"] == point && r["observable"] == "vx")
            .expect("vx row");
        assert_eq!(row["n"].as_u64(), Some(seeds as u64));
        // mean_cv and sem_cv: the least-squares intercept of V_x against the seeds' realized
        // mean diameters at their expectation, computed here directly from the records.
        let xs: Vec<f64> = recs.iter().map(|r| r.size.mean_d).collect();
        let ys: Vec<f64> = recs.iter().map(|r| r.vx_mean()).collect();
        let n = xs.len() as f64;
        let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
        let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
        let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let syy: f64 = ys.iter().map(|y| (y - my).powi(2)).sum();
        let mu = recs[0].size.expected_d;
        assert_eq!(mu, 1.0, "U[0.5, 1.5] <d> has mean <d>");
        if seeds >= 3 {
            let b = sxy / sxx;
            let mean_cv = my - b * (mx - mu);
            let s2 = (syy - b * sxy) / (n - 2.0);
            let sem_cv = (s2 * (1.0 / n + (mx - mu).powi(2) / sxx)).sqrt()
                * beltsim_stats::control::t_one_sigma(seeds as u64 - 2);
            let got = (
                row["mean_cv"].as_f64().expect("mean_cv"),
                row["sem_cv"].as_f64().expect("sem_cv"),
            );
            assert!(
                (got.0 - mean_cv).abs() <= 1e-12 * mean_cv.abs().max(1e-9),
                "point {point}: {got:?} {mean_cv}"
            );
            assert!(
                (got.1 - sem_cv).abs() <= 1e-9 * sem_cv,
                "point {point}: {got:?} {sem_cv}"
            );
        } else {
            assert!(row["mean_cv"].is_null() && row["sem_cv"].is_null(), "{row}");
        }
    }
    assert!(
        grown >= 1,
        "no point needed more seeds: the test's target is too loose"
    );
    // A resume of the finished study runs nothing more.
    let before = std::fs::read_dir(out.join("runs")).expect("runs").count();
    let o = beltsim()
        .args(["run", "--resume"])
        .arg(&out)
        .args(["--jobs", "2", "--quiet"])
        .output()
        .expect("resume");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_dir(out.join("runs")).expect("runs").count(),
        before
    );

    // With a spent budget, no seeds are added and the report says why.
    let s2 = adaptive_study(&dir, "adaptive-budget", "budget_s = 1e-6");
    let out2 = dir.join("out-budget");
    run_study(&s2, &out2, 2);
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out2.join("adaptive.json")).expect("adaptive.json"),
    )
    .expect("json");
    let points = report["points"].as_array().expect("points");
    for p in points {
        assert_eq!(p["seeds"].as_u64(), Some(2));
        if !p["met"].as_bool().expect("met") {
            assert_eq!(p["reason"].as_str(), Some("budget"));
        }
    }
    // report.html shows the decisions: a row per point, with its reason.
    let html = std::fs::read_to_string(out2.join("report.html")).expect("report.html");
    let table = &html[html
        .find("id=\"adaptive-points\"")
        .expect("decisions table")..];
    let table = &table[..table.find("</table>").expect("table end")];
    assert_eq!(table.matches("<tr><td>").count(), points.len());
    for p in points {
        let reason = p["reason"].as_str().expect("reason");
        assert!(table.contains(&format!("<td>{reason}</td>")), "{reason}");
    }
}

/// A figure study's pictures: Fig. 7's quick profile (an obstacle, trajectories) writes the
/// V_x and profile plots and a snapshot and a trajectory picture per point; an axis with
/// `panels` gets one profile picture per panel.
#[test]
fn figure_studies_write_their_pictures() {
    let dir = tmp("pictures");
    let out = dir.join("fig7");
    let o = beltsim()
        .arg("run")
        .arg(root().join("configs/paper/fig7.toml"))
        .args(["--profile", "quick", "--jobs", "2", "--quiet", "--out"])
        .arg(&out)
        .output()
        .expect("fig7");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "vx.png",
        "profile_rho.png",
        "profile_ux.png",
        "snapshot_point_000.png",
        "snapshot_point_001.png",
        "trajectory_point_000.png",
        "trajectory_point_001.png",
    ] {
        let bytes = std::fs::read(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(&bytes[1..4], b"PNG", "{f} is not a PNG");
        let svg = f.replace(".png", ".svg");
        let text = std::fs::read_to_string(out.join(&svg)).unwrap_or_else(|e| panic!("{svg}: {e}"));
        assert!(text.starts_with("<svg"), "{svg} is not an SVG");
    }
    assert!(out.join("report.html").is_file(), "no report.html");
    let s = study(&dir, "panels", &[20.0, 40.0], 1, 2);
    let mut text = std::fs::read_to_string(&s).expect("read");
    text = text.replace(
        "values = [20.0, 40.0]",
        "values = [20.0, 40.0]\npanels = [\"slow\", \"fast\"]",
    );
    std::fs::write(&s, text).expect("write");
    let out = dir.join("panels-out");
    run_study(&s, &out, 2);
    for f in [
        "profile_rho_slow.png",
        "profile_rho_fast.png",
        "profile_ux_fast.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert!(!out.join("profile_rho.png").exists());
}

/// A sweep over `particles.size_draw`: the results name the draws as plain text, and the
/// stratified point's size-adjusted mean is its plain mean (its control variate is the law's
/// mean itself), with the standard error widened on n - 1 degrees of freedom, while the
/// independent point's is fitted; the V_x figure names the draws on its abscissa.
#[test]
fn a_sweep_over_the_size_draw_names_it_and_adjusts_only_independent_draws() {
    let dir = tmp("draws");
    let values = "\"independent\", \"stratified\"";
    let study = study_over(&dir, "draws", "particles.size_draw", values, 4, 4);
    let out = dir.join("out");
    run_study(&study, &out, 2);
    let csv = std::fs::read_to_string(out.join("results.csv")).expect("results.csv");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    assert_eq!(header[1], "particles.size_draw", "{header:?}");
    let vx: Vec<Vec<&str>> = csv
        .lines()
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| c.get(2) == Some(&"vx"))
        .collect();
    assert_eq!(vx.len(), 2);
    assert_eq!((vx[0][1], vx[1][1]), ("independent", "stratified"), "{csv}");
    let rows = results_json(&out)["rows"].as_array().expect("rows").clone();
    let row = |draw: &str| {
        rows.iter()
            .find(|r| r["observable"] == "vx" && r["params"][0] == draw)
            .unwrap_or_else(|| panic!("no vx row for {draw}: {rows:?}"))
            .clone()
    };
    let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap_or(f64::NAN);
    let s = row("stratified");
    assert_eq!(f(&s, "mean_cv"), f(&s, "mean"), "{s}");
    let widened = f(&s, "sem") * beltsim_stats::control::t_one_sigma(3);
    assert!((f(&s, "sem_cv") - widened).abs() <= 1e-12 * widened, "{s}");
    let i = row("independent");
    assert!(
        f(&i, "mean_cv").is_finite() && f(&i, "sem_cv").is_finite(),
        "{i}"
    );
    assert_ne!(f(&i, "mean_cv"), f(&i, "mean"), "a fitted adjustment: {i}");
    // The V_x figure names the two draws on its abscissa, one tick each (the SVG beside the
    // PNG: every tick label is a text element).
    let svg = std::fs::read_to_string(out.join("vx.svg")).expect("vx.svg");
    let ticks: Vec<&str> = svg
        .split("</text>")
        .filter_map(|t| t.rsplit('>').next())
        .map(str::trim)
        .filter(|t| *t == "independent" || *t == "stratified")
        .collect();
    assert_eq!(
        ticks,
        ["independent", "stratified"],
        "tick labels of vx.svg"
    );
}
