//! A study survives what goes wrong around it: a hung worker (the watchdog), a second
//! invocation on the same folder (the lock), and a corrupt run record (recognised by its
//! checksum and redone). Signals are in `study.rs`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use beltsim_output::record::record_path;

mod common;

use common::{
    beltsim, kill9, results_json, resume, signal, spawn_study, spawn_study_loud, study, wait_for,
    workers_of,
};

fn tmp(name: &str) -> common::Scratch {
    common::tmp("robust", name)
}

/// The study of [`study`] with `extra` lines added to its `[study]` table.
fn study_with(
    dir: &Path,
    name: &str,
    freqs: &[f64],
    seeds: u32,
    cycles: u64,
    extra: &str,
) -> PathBuf {
    let p = study(dir, name, freqs, seeds, cycles);
    let text = std::fs::read_to_string(&p).expect("read study");
    let text = text.replacen("retries = 2\n", &format!("retries = 2\n{extra}\n"), 1);
    std::fs::write(&p, text).expect("write study");
    p
}

fn run_quiet(study: &Path, out: &Path) -> std::process::Output {
    beltsim()
        .arg("run")
        .arg(study)
        .arg("--out")
        .arg(out)
        .args(["--jobs", "2", "--quiet"])
        .output()
        .expect("run")
}

fn bytes(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn a_stopped_worker_is_killed_by_the_watchdog_and_its_run_retried() {
    let dir = tmp("watchdog");
    let s = study_with(&dir, "watchdog", &[30.0], 2, 150, "stall_timeout_s = 3");
    let undisturbed = dir.join("ref");
    let o = run_quiet(&s, &undisturbed);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let out = dir.join("out");
    let child = spawn_study_loud(&s, &out, 2, std::process::Stdio::piped());
    let mut victim = None;
    wait_for("worker of run 1", Duration::from_secs(60), || {
        victim = workers_of(&out).into_iter().find(|&(_, r)| r == 1);
        victim.is_some()
    });
    std::thread::sleep(Duration::from_millis(400));
    let (pid, _) = victim.expect("victim");
    signal(pid, "STOP");
    // Without a watchdog the study would wait for ever: let the worker go on after 60 s, so
    // that the test then fails on its time instead of hanging.
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs(60));
        let _ = std::process::Command::new("kill")
            .args(["-CONT", &pid.to_string()])
            .status();
    });
    let t = std::time::Instant::now();
    let o = child.wait_with_output().expect("study");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    // Killed after its 3 s of silence, not left to hang: the whole study took well under the
    // default timeout of 60 s.
    assert!(t.elapsed() < Duration::from_secs(45), "{:?}", t.elapsed());
    assert!(
        stderr.contains("run 1") && stderr.contains("stalled: no progress for"),
        "{stderr}"
    );
    let notes = std::fs::read_to_string(record_path(&out, 1).with_extension("attempts.txt"))
        .expect("attempt notes");
    assert!(notes.starts_with("attempt 0: stalled"), "{notes}");
    // The stopped process is gone (the coordinator killed it through its handle).
    assert!(
        !std::path::Path::new(&format!("/proc/{pid}")).exists()
            || std::fs::read_to_string(format!("/proc/{pid}/stat"))
                .is_ok_and(|s| s.contains(") Z ")),
        "the stalled worker {pid} still runs"
    );
    // The aggregates equal the undisturbed study's, bit for bit.
    assert_eq!(
        bytes(out.join("results.csv")),
        bytes(undisturbed.join("results.csv"))
    );
    let res = results_json(&out);
    let run1 = res["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .find(|r| r["run"] == 1)
        .expect("run 1");
    assert_eq!(run1["attempt"], 1, "{run1}");
}

#[test]
fn a_folder_in_use_is_refused_with_the_holders_pid_and_a_dead_holder_is_taken_over() {
    let dir = tmp("lock");
    let s = study(&dir, "lock", &[30.0, 40.0], 2, 150);
    let out = dir.join("out");
    let mut first = spawn_study(&s, &out, 1);
    wait_for("a worker", Duration::from_secs(60), || {
        !workers_of(&out).is_empty()
    });
    let pid = first.id();
    for args in [
        vec!["run", s.to_str().expect("utf-8"), "--out"],
        vec!["run", "--resume"],
    ] {
        let o = beltsim()
            .args(&args)
            .arg(&out)
            .arg("--quiet")
            .output()
            .expect("second run");
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(
            e.contains("in use") && e.contains(&format!("pid {pid}")),
            "{e}"
        );
    }
    // The holder dies without a word: its lock goes with it, and resume takes the folder.
    first.kill().expect("kill coordinator");
    let _ = first.wait();
    for (w, _) in workers_of(&out) {
        kill9(w);
    }
    resume(&out);
    assert_eq!(
        results_json(&out)["missing_runs"].as_array().map(Vec::len),
        Some(0)
    );
}

#[test]
fn a_corrupt_record_is_named_as_such_and_its_run_redone() {
    let dir = tmp("corrupt");
    let s = study(&dir, "corrupt", &[30.0], 2, 20);
    let out = dir.join("out");
    let o = run_quiet(&s, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = bytes(out.join("results.csv"));
    // One flipped bit in the middle of run 0's record.
    let rec = record_path(&out, 0);
    let mut b = bytes(rec.clone());
    let mid = b.len() / 2;
    b[mid] ^= 0x10;
    std::fs::write(&rec, &b).expect("write");
    let o = beltsim()
        .args(["run", "--resume"])
        .arg(&out)
        .arg("--quiet")
        .output()
        .expect("resume");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{e}");
    assert!(
        e.contains("corrupt run record") && e.contains("the run is redone"),
        "{e}"
    );
    assert_eq!(bytes(out.join("results.csv")), before);
}
