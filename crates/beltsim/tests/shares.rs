//! A study run in shares (what the Slurm array tasks run, here without Slurm) and merged by
//! `beltsim aggregate`: the results equal a local run's bit for bit; a missing share is reported
//! by task and `--resume` finishes it; partial aggregates of another plan are refused.
//! `tools/slurm_test.sh` runs the same through a real Slurm.

use std::path::Path;

mod common;

use common::{beltsim_with as beltsim, ok, results_json, study};

fn tmp(name: &str) -> common::Scratch {
    common::tmp("shares", name)
}

/// The runs' rows without their wall times (which differ between two runs of a seed).
fn runs_without_wall_time(v: &serde_json::Value) -> Vec<serde_json::Value> {
    v["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .map(|r| {
            let mut r = r.clone();
            r.as_object_mut().expect("run row").remove("wall_time_s");
            r
        })
        .collect()
}

fn share(study_or_dir: &Path, out: &Path, share: &str, first: bool) -> std::process::Output {
    if first {
        beltsim(
            &["run", "--quiet", "--jobs", "2", "--share", share],
            &[study_or_dir, Path::new("--out"), out],
        )
    } else {
        beltsim(
            &[
                "run", "--quiet", "--jobs", "2", "--share", share, "--resume",
            ],
            &[out],
        )
    }
}

#[test]
fn shares_merge_into_the_local_results_bit_for_bit() {
    let dir = tmp("merge");
    let s = study(&dir, "shares", &[20.0, 40.0, 60.0], 3, 4);
    let local = dir.join("local");
    ok(beltsim(
        &["run", "--quiet", "--jobs", "2"],
        &[&s, Path::new("--out"), &local],
    ));
    // The local study has no partial aggregates: `aggregate` says what it is and what to use.
    let o = beltsim(&["aggregate"], &[&local]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("this study was not run in shares")
            && e.contains(&format!("beltsim run --resume {}", local.display()))
            && e.contains(&format!("beltsim report {}", local.display())),
        "{e}"
    );
    let split = dir.join("split");
    ok(share(&s, &split, "0/3", true));
    assert!(
        !split.join("report.html").exists(),
        "a share writes no report"
    );
    // One share of three done: the aggregate reports the other two by task, and exits with 3.
    let o = beltsim(&["aggregate"], &[&split]);
    let report = || std::fs::read_to_string(split.join("report.html")).expect("report.html");
    assert!(
        report().contains("id=\"missing-runs\""),
        "the report lists no missing runs"
    );
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("task 1 of 3: no partial aggregate") && e.contains("runs: 1, 4, 7"),
        "{e}"
    );
    assert!(e.contains("task 2 of 3") && e.contains("--resume"), "{e}");
    assert_eq!(
        results_json(&split)["missing_runs"],
        serde_json::json!([1, 2, 4, 5, 7, 8])
    );
    ok(share(&s, &split, "2/3", false));
    ok(share(&s, &split, "1/3", false));
    ok(beltsim(&["aggregate", "--quiet"], &[&split]));
    assert!(
        !report().contains("id=\"missing-runs\""),
        "the merged study lists missing runs"
    );
    let inv: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(split.join("invocations.json")).expect("invocations.json"),
    )
    .expect("json");
    let commands: Vec<&str> = inv
        .as_array()
        .expect("list")
        .iter()
        .map(|i| i["command"][1].as_str().expect("word"))
        .collect();
    assert_eq!(commands, ["aggregate", "aggregate"]);
    let (a, b) = (results_json(&local), results_json(&split));
    // JSON prints every f64 exactly: equal text is equal bits.
    assert_eq!(a["rows"], b["rows"]);
    assert_eq!(a["rows"].as_array().map(Vec::len), Some(3 * (1 + 15 + 15)));
    assert_eq!(runs_without_wall_time(&a), runs_without_wall_time(&b));
    assert_eq!(b["missing_runs"], serde_json::json!([]));
    assert_eq!(b["failed_runs"], serde_json::json!([]));
    // The telemetry of the three shares adds up to what one aggregator saw.
    assert_eq!(b["telemetry"]["lost"], 0);
    assert_eq!(a["telemetry"]["accepted"], b["telemetry"]["accepted"]);
    assert_eq!(
        std::fs::read(local.join("results.csv")).expect("csv"),
        std::fs::read(split.join("results.csv")).expect("csv")
    );
    for f in [
        "vx.png",
        "profile_rho.png",
        "profile_ux.png",
        "study.rrd",
        "partials/task-0000.bin",
        "partials/task-0001.rrd",
        "telemetry-task-2.json",
    ] {
        assert!(split.join(f).is_file(), "{f}");
    }
    // A share's partial aggregate in another study's folder is refused, naming the file.
    let other = dir.join("other");
    let s2 = study(&dir, "other", &[30.0], 3, 2);
    ok(share(&s2, &other, "0/3", true));
    std::fs::copy(
        split.join("partials/task-0001.bin"),
        other.join("partials/task-0001.bin"),
    )
    .expect("copy");
    let o = beltsim(&["aggregate"], &[&other]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("task-0001.bin") && e.contains("another plan"),
        "{e}"
    );
    // The local study resumed though complete: every run kept, none run again, the same
    // results (its telemetry counters are this invocation's, so after the comparisons above).
    let before = std::fs::read(local.join("results.csv")).expect("results");
    let o = beltsim(&["run", "--resume"], &[&local]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("shares: 9 runs have their records already and are kept; 0 to run"),
        "{e}"
    );
    assert_eq!(
        std::fs::read(local.join("results.csv")).expect("again"),
        before
    );
}

#[test]
fn bad_shares_and_launcher_options_are_refused() {
    let dir = tmp("bad");
    let s = study(&dir, "bad", &[30.0], 2, 2);
    let o = beltsim(&["run", "--share", "2/2"], &[&s]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("INDEX/COUNT"));
    let o = beltsim(
        &["run", "--launcher", "slurm", "--share", "0/2"],
        &[&s, Path::new("--out"), &dir.join("o")],
    );
    // A misuse of the command line is invalid input.
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--share"));
    let o = beltsim(&["aggregate"], &[&dir]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("plan.json"));
}
