//! Set-ups shared by the command-line tests.
#![allow(dead_code)]

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The beltsim binary under test.
pub fn beltsim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_beltsim"))
}

/// A test's folder, removed with everything in it when the guard is dropped, unless the test
/// is failing (its thread panicking): then it is kept for a look, and its path printed.
pub struct Scratch(PathBuf);

impl Scratch {
    /// `beltsim-<suite>-<pid>-<name>` in the temporary directory, removed if it is there
    /// (from an earlier process of the same id) and not created.
    pub fn absent(suite: &str, name: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("beltsim-{suite}-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        Scratch(d)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept the failing test's folder {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

/// A fresh, empty folder `beltsim-<suite>-<pid>-<name>` in the temporary directory, removed
/// when the test has passed ([`Scratch`]).
pub fn tmp(suite: &str, name: &str) -> Scratch {
    let d = Scratch::absent(suite, name);
    std::fs::create_dir_all(&*d).expect("tmp dir");
    d
}

/// A study file in `dir`: the paper's scene at `freqs` x `seeds`, short runs of `cycles`
/// averaged cycles.
pub fn study(dir: &Path, name: &str, freqs: &[f64], seeds: u32, cycles: u64) -> PathBuf {
    let values: Vec<String> = freqs.iter().map(|f| format!("{f:.1}")).collect();
    study_over(
        dir,
        name,
        "belt.frequency_hz",
        &values.join(", "),
        seeds,
        cycles,
    )
}

/// A study file in `dir`: the paper's scene swept over `key` at `values` (TOML, without the
/// brackets) x `seeds`, short runs of `cycles` averaged cycles.
pub fn study_over(
    dir: &Path,
    name: &str,
    key: &str,
    values: &str,
    seeds: u32,
    cycles: u64,
) -> PathBuf {
    let scene = root().join("configs/paper/scenes/default.toml");
    let text = format!(
        "[study]\nname = \"{name}\"\nscene = \"{}\"\nseeds = {seeds}\nretries = 2\n\
         set = [\"protocol.transient_cycles=2\", \"protocol.average_cycles={cycles}\", \
         \"protocol.settle_max_s=0.3\", \"output.bin_count=15\"]\n\n\
         [[axis]]\nkey = \"{key}\"\nvalues = [{values}]\n",
        scene.display(),
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).expect("write study");
    p
}

/// A study's `results.json`.
pub fn results_json(out: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("results.json")).expect("results.json");
    serde_json::from_str(&text).expect("json")
}

/// Worker processes of the study in `dir` as (pid, run id).
pub fn workers_of(dir: &Path) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    let want = dir.display().to_string();
    for e in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmd
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).to_string())
            .collect();
        if args.iter().any(|a| a == "worker") && args.contains(&want) {
            if let Some(i) = args.iter().position(|a| a == "--run") {
                if let Some(r) = args.get(i + 1).and_then(|v| v.parse().ok()) {
                    out.push((pid, r));
                }
            }
        }
    }
    out
}

pub fn kill9(pid: u32) {
    signal(pid, "KILL");
}

/// Send signal `name` (e.g. "STOP", "TERM") to `pid`.
pub fn signal(pid: u32, name: &str) {
    let s = Command::new("kill")
        .args([&format!("-{name}"), &pid.to_string()])
        .status()
        .expect("kill");
    assert!(s.success(), "kill -{name} {pid}");
}

/// Send signal `name` to every process of the group led by `pid` (a study spawned by
/// [`spawn_study`]: its coordinator, workers and aggregator), as a terminal's Ctrl-C or a
/// scheduler does.
pub fn signal_group(pid: u32, name: &str) {
    let s = Command::new("kill")
        .args([&format!("-{name}"), "--", &format!("-{pid}")])
        .status()
        .expect("kill");
    assert!(s.success(), "kill -{name} -- -{pid}");
}

/// Wait until `f` holds, at most `limit`.
pub fn wait_for(what: &str, limit: Duration, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Start `beltsim run STUDY --out OUT --jobs JOBS --quiet`.
pub fn spawn_study(study: &Path, out: &Path, jobs: usize) -> Child {
    beltsim()
        .arg("run")
        .arg(study)
        .arg("--out")
        .arg(out)
        .args(["--jobs", &jobs.to_string(), "--quiet"])
        // A group of its own, so that `signal_group` reaches the study and not the tests.
        .process_group(0)
        .spawn()
        .expect("spawn study")
}

/// [`spawn_study`] as a user runs it: not quiet, its stdout dropped and its stderr (progress,
/// warnings, the closing lines) into `stderr`.
pub fn spawn_study_loud(study: &Path, out: &Path, jobs: usize, stderr: Stdio) -> Child {
    beltsim()
        .arg("run")
        .arg(study)
        .arg("--out")
        .arg(out)
        .args(["--jobs", &jobs.to_string()])
        .stdout(Stdio::null())
        .stderr(stderr)
        .process_group(0)
        .spawn()
        .expect("spawn study")
}

/// `beltsim ARGS PATHS...`, run to its end.
pub fn beltsim_with(args: &[&str], paths: &[&Path]) -> std::process::Output {
    let mut c = beltsim();
    c.args(args);
    for p in paths {
        c.arg(p);
    }
    c.output().expect("run beltsim")
}

/// `o`, after asserting that it succeeded (its stderr otherwise).
pub fn ok(o: std::process::Output) -> std::process::Output {
    assert!(
        o.status.success(),
        "beltsim failed ({}): {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// `beltsim run --quiet --resume OUT`, which must succeed.
pub fn resume(out: &Path) -> std::process::Output {
    ok(beltsim_with(&["run", "--quiet", "--resume"], &[out]))
}
