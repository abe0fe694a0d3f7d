//! Checkpoints inside a run: a worker killed with SIGKILL at any point of its run (settling,
//! the transient, the averaging window, between two checkpoints) is retried from its last
//! checkpoint and gives the record of the undisturbed run, bit for bit; SIGTERM makes every
//! worker save a checkpoint and stop (exit 143) and `--resume` continues them; a corrupt
//! checkpoint is refused with a message and its run starts over, and nothing else is lost.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use beltsim_output::checkpoint::{
    checkpoint_path, read_starts, starts_path, AttemptStart, Checkpoint, CHECKPOINT_VERSION,
};
use beltsim_output::{envelope, RunRecord};
use beltsim_physics::Stage;
use beltsim_study::{load_plan, RunSpec};
use common::*;

/// Transient cycles of the test scene.
const TRANSIENT: u64 = 10;

/// Two seeds of 1000 discs (L = 100 `<d>`): settling for its whole 0.5 s (the threshold is out of
/// reach; 20000 steps of 2 dt), 10 transient and 30 averaged cycles in blocks of 3, trajectories
/// and two snapshots; a checkpoint every 20 ms. About 2.5 s per run.
fn study_file(dir: &Path) -> PathBuf {
    let scene = root().join("configs/paper/scenes/default.toml");
    let text = format!(
        "[study]\nname = \"ckpt\"\nscene = \"{}\"\nseeds = 2\nretries = 10\n\
         checkpoint_every_s = 0.02\n\
         set = [\"particles.count=1000\", \"box.width_d=100\", \
         \"protocol.settle_threshold_g_d=1e-12\", \"protocol.settle_max_s=0.5\", \
         \"protocol.transient_cycles={TRANSIENT}\", \"protocol.average_cycles=30\", \
         \"protocol.block_cycles=3\", \"output.trajectory=true\", \"output.snapshots=2\", \
         \"output.bin_count=15\"]\n\n\
         [[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [40.0]\n",
        scene.display()
    );
    let p = dir.join("ckpt.toml");
    std::fs::write(&p, text).expect("write study");
    p
}

/// The undisturbed study, run once for the tests of this file. It outlives them (a static is
/// never dropped), so it goes under the build's folder for test files, one copy replaced by each
/// run of this file, and not into the temporary directory.
fn reference() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("beltsim-ckpt-reference");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("reference dir");
        let out = dir.join("out");
        let study = study_file(&dir);
        ok(beltsim_with(
            &["run", "--quiet", "--jobs", "2", "--out"],
            &[&out, &study],
        ));
        out
    })
}

fn spec(out: &Path, run: u32) -> RunSpec {
    load_plan(out).expect("plan").runs[run as usize].clone()
}

fn record(out: &Path, run: u32) -> RunRecord {
    RunRecord::load(out, &spec(out, run))
        .expect("readable record")
        .expect("a record")
}

/// The stage and step of run `run`'s checkpoint now, if it has one.
fn checkpoint(out: &Path, run: u32) -> Option<(Stage, u64)> {
    let path = checkpoint_path(out, run);
    let bytes = std::fs::read(&path).ok()?;
    let c: Checkpoint = envelope::open(&bytes, CHECKPOINT_VERSION, &path, "checkpoint").ok()?;
    Some((c.stage(), c.state.total_steps()))
}

/// Poll (every 2 ms, at most 60 s) until run `run`'s checkpoint satisfies `want`; returns it.
fn wait_checkpoint(out: &Path, run: u32, want: impl Fn(Stage, u64) -> bool) -> (Stage, u64) {
    let t = Instant::now();
    loop {
        if let Some((s, step)) = checkpoint(out, run) {
            if want(s, step) {
                return (s, step);
            }
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "no such checkpoint of run {run}"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Wait (at most 60 s) until attempt `k` of run `run` has started; returns where it started.
fn attempt_started(out: &Path, run: u32, k: usize) -> AttemptStart {
    let t = Instant::now();
    loop {
        if let Some(a) = read_starts(out, run).expect("log of attempts").get(k) {
            return *a;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "attempt {k} of run {run} never started"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// SIGKILL the worker of run `run`.
fn kill_worker(out: &Path, run: u32) {
    let pid = workers_of(out)
        .into_iter()
        .find(|&(_, r)| r == run)
        .map(|(pid, _)| pid)
        .expect("the run's worker");
    kill9(pid);
}

fn shaking(s: Stage) -> Option<u64> {
    match s {
        Stage::Shaking { cycle } => Some(cycle),
        _ => None,
    }
}

#[test]
fn a_worker_killed_anywhere_in_its_run_continues_to_the_same_record() {
    let dir = tmp("ckpt", "kill9");
    let out = dir.join("out");
    let study = study_file(&dir);
    let mut child = spawn_study(&study, &out, 1);
    // Each kill waits for a checkpoint of the attempt under way (one past its start), so that
    // every retry has a newer checkpoint to continue from.
    let mut kills = Vec::new();
    let mut kill_when = |k: usize, want: &dyn Fn(Stage) -> bool, pause_ms: u64| {
        let from = attempt_started(&out, 0, k).from_step;
        let (_, step) = wait_checkpoint(&out, 0, |s, at| at > from && want(s));
        std::thread::sleep(Duration::from_millis(pause_ms));
        kill_worker(&out, 0);
        kills.push(step);
        step
    };
    // During settling.
    kill_when(0, &|s| matches!(s, Stage::Settling { .. }), 0);
    // In the transient (cycles 0-9).
    kill_when(1, &|s| shaking(s).is_some_and(|c| c < TRANSIENT), 0);
    // In the averaging window.
    kill_when(2, &|s| shaking(s).is_some_and(|c| c >= TRANSIENT), 0);
    // Between two checkpoints: 8 ms after one was written (they come every 20 ms).
    kill_when(3, &|s| shaking(s).is_some(), 8);
    let status = child.wait().expect("wait");
    assert!(status.success(), "the study ends well: {status}");

    let (rec, undisturbed) = (record(&out, 0), record(reference(), 0));
    assert!(
        rec.same_run_as(&undisturbed).expect("encode"),
        "the retried run's record differs from the undisturbed run's"
    );
    assert_eq!(undisturbed.attempts.len(), 1);
    // Five attempts: the first from the beginning, each retry from a checkpoint at or after
    // the one seen before its predecessor was killed (it may have written a newer one since).
    let a = &rec.attempts;
    assert_eq!(a.len(), 5, "{a:?}");
    assert_eq!(a[0].from_step, 0);
    assert!(matches!(a[1].from, Stage::Settling { .. }), "{a:?}");
    assert!(shaking(a[2].from).is_some_and(|c| c < TRANSIENT), "{a:?}");
    assert!(shaking(a[3].from).is_some_and(|c| c >= TRANSIENT), "{a:?}");
    for k in 1..5 {
        assert!(
            a[k].from_step >= kills[k - 1],
            "attempt {k}: {a:?} against {kills:?}"
        );
        assert!(a[k].from_step > a[k - 1].from_step, "{a:?}");
    }
    // The last attempt simulated the steps after its checkpoint, inside the averaging window,
    // not the whole run: settling's and the transient's steps were not taken again.
    let total = rec.output.steps;
    let window_start = rec.output.settle.steps + TRANSIENT * rec.output.steps_per_cycle;
    let simulated = total - a[4].from_step;
    assert!(
        a[4].from_step > window_start && simulated < total - window_start,
        "the last attempt took {simulated} of {total} steps (the window starts at {window_start})"
    );
    // results.json says it too; the checkpoint and the log are gone with the record.
    let res = results_json(&out);
    let row = &res["runs"][0]["attempts"];
    assert_eq!(row.as_array().map(Vec::len), Some(5), "{row}");
    assert!(
        row[4]["from"]["shaking"]["cycle"].as_u64().is_some(),
        "{row}"
    );
    assert!(!checkpoint_path(&out, 0).exists() && !starts_path(&out, 0).exists());
    assert!(record(&out, 1)
        .same_run_as(&record(reference(), 1))
        .expect("encode"));
}

#[test]
fn sigterm_saves_checkpoints_and_resume_continues_them_refusing_a_corrupt_one() {
    let dir = tmp("ckpt", "term");
    let out = dir.join("out");
    let study = study_file(&dir);
    let mut child = spawn_study(&study, &out, 2);
    for run in [0, 1] {
        wait_checkpoint(&out, run, |s, _| shaking(s).is_some_and(|c| c >= 2));
    }
    signal(child.id(), "TERM");
    let status = child.wait().expect("wait");
    assert_eq!(status.code(), Some(143), "SIGTERM ends the study with 143");
    for run in [0, 1] {
        assert!(
            RunRecord::load(&out, &spec(&out, run))
                .expect("readable")
                .is_none(),
            "run {run} had not ended"
        );
        let notes = std::fs::read_to_string(
            beltsim_output::record::record_path(&out, run).with_extension("attempts.txt"),
        )
        .expect("the attempt's note");
        assert!(notes.contains("stopped by SIGTERM"), "{notes}");
    }
    let (_, step_1) = checkpoint(&out, 1).expect("run 1's checkpoint");
    // Run 0's checkpoint gets a flipped byte.
    let path = checkpoint_path(&out, 0);
    let mut bytes = std::fs::read(&path).expect("run 0's checkpoint");
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&path, bytes).expect("corrupt it");

    let o = beltsim_with(&["run", "--quiet", "--resume"], &[&out]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "resume: {stderr}");
    assert!(
        stderr.contains("run-00000.ckpt: a corrupt checkpoint") && stderr.contains("starts over"),
        "the refusal is named: {stderr}"
    );
    for run in [0, 1] {
        let same = record(&out, run).same_run_as(&record(reference(), run));
        assert!(
            same.expect("encode"),
            "run {run} differs from the undisturbed run"
        );
    }
    let a0 = record(&out, 0).attempts;
    assert!(
        a0.len() == 2 && a0.iter().all(|a| a.from_step == 0),
        "{a0:?}"
    );
    let a1 = record(&out, 1).attempts;
    assert!(
        a1.len() == 2 && a1[1].from_step == step_1,
        "{a1:?} (checkpoint at {step_1})"
    );
}
