//! Fuzzing the command line with mutated scene and study files: extreme numbers, NaN and
//! infinities, wrong types, missing, duplicated and unknown keys and tables, truncated files,
//! random bytes, huge arrays and sweeps. Every case runs `check`, `run-one` (a short protocol)
//! or `run` (a tiny study) as its own process under a memory cap (`ulimit -v`) and a time
//! cap, and must end with exit 0, 2 or 3; a refusal (2) names the file, and the key where one
//! is at fault. A failing case prints the seed and its number, and leaves its file behind.
//!
//! `BELTSIM_FUZZ_SEED` replays a seed (default: a fixed one); `BELTSIM_FUZZ_CASES` sets the
//! number of `check` cases (default 2000; the `run-one` and `run` cases are a tenth and a
//! fiftieth of it).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use beltsim_physics::rng::Rng;
use beltsim_scene::ranges::RANGES;

mod common;

use common::root;

/// Values a number of a scene is set to.
const EXTREMES: &[&str] = &[
    "0",
    "-1",
    "-0.0",
    "1",
    "0.5",
    "3",
    "1e6",
    "1e308",
    "-1e308",
    "1e-308",
    "5e-324",
    "nan",
    "inf",
    "-inf",
    "2147483648",
    "4294967296",
    "9223372036854775807",
    "-9223372036854775808",
    "99999999999999999999999",
    "\"text\"",
    "true",
    "[1, 2]",
    "{ a = 1 }",
    "1979-05-27",
    "\"\"",
];

/// Virtual memory cap of every case (KiB): the binary maps about 0.6 GB of its own.
const MEMORY_KIB: u64 = 6_000_000;

/// Wall-clock cap of every case.
const WALL: Duration = Duration::from_secs(60);

fn seed() -> u64 {
    std::env::var("BELTSIM_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_261_215)
}

fn cases() -> usize {
    std::env::var("BELTSIM_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000)
}

fn pick<'a>(rng: &mut Rng, from: &'a [&'a str]) -> &'a str {
    from[rng.below(from.len() as u64) as usize]
}

/// Set `key` (dotted, `table.name`) to `value` in `text`: the line is replaced where the
/// table has it, added under the table's header otherwise, and the table added where missing.
fn set_key(text: &str, key: &str, value: &str) -> String {
    let (table, name) = key.split_once('.').unwrap_or(("", key));
    let header = format!("[{table}]");
    let mut out = Vec::new();
    let mut in_table = false;
    let mut done = false;
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with('[') {
            if in_table && !done {
                out.push(format!("{name} = {value}"));
                done = true;
            }
            in_table = t.starts_with(&header);
        }
        if in_table && !done && t.split('=').next().is_some_and(|k| k.trim() == name) {
            out.push(format!("{name} = {value}"));
            done = true;
            continue;
        }
        out.push(line.to_string());
    }
    if !done {
        if !in_table {
            out.push(header);
        }
        out.push(format!("{name} = {value}"));
    }
    out.join("\n") + "\n"
}

/// One mutation of a scene file's text.
fn mutate_scene(rng: &mut Rng, text: &str) -> Vec<u8> {
    let keys: Vec<&str> = RANGES.iter().map(|r| r.key).collect();
    let lines: Vec<&str> = text.lines().collect();
    match rng.below(12) {
        0..=4 => set_key(text, pick(rng, &keys), pick(rng, EXTREMES)).into_bytes(),
        5 => {
            // A key line removed.
            let k = rng.below(lines.len() as u64) as usize;
            let mut l = lines.clone();
            l.remove(k);
            (l.join("\n") + "\n").into_bytes()
        }
        6 => {
            // A line duplicated (a key twice, or a table twice).
            let k = rng.below(lines.len() as u64) as usize;
            let mut l = lines.clone();
            l.insert(k, lines[k]);
            (l.join("\n") + "\n").into_bytes()
        }
        7 => {
            // An unknown key, or an unknown table.
            let table = pick(
                rng,
                &[
                    "scene",
                    "particles",
                    "belt",
                    "protocol",
                    "output",
                    "nonsense",
                ],
            );
            set_key(text, &format!("{table}.no_such_key"), "1").into_bytes()
        }
        8 => {
            // Truncated anywhere.
            let cut = rng.below(text.len() as u64 + 1) as usize;
            text.as_bytes()[..cut].to_vec()
        }
        9 => {
            // Random bytes, possibly not UTF-8.
            let n = rng.below(300) as usize;
            (0..n).map(|_| rng.below(256) as u8).collect()
        }
        10 => {
            // A random byte of the file replaced.
            let mut b = text.as_bytes().to_vec();
            let k = rng.below(b.len() as u64) as usize;
            b[k] = rng.below(256) as u8;
            b
        }
        _ => {
            // A huge array, and an obstacle with extreme values.
            let n = 1 + rng.below(200_000) as usize;
            let huge = format!("[{}]", vec!["0"; n].join(","));
            let t = set_key(text, pick(rng, &keys), &huge);
            set_key(&t, "obstacle.diameter_d", pick(rng, EXTREMES)).into_bytes()
        }
    }
}

/// A scene file with 1 to 3 mutations.
fn scene_case(rng: &mut Rng, base: &str) -> Vec<u8> {
    let mut b = mutate_scene(rng, base);
    for _ in 0..rng.below(3) {
        match String::from_utf8(b.clone()) {
            // An empty file (truncated at 0, or no random bytes) is a case as it is: there is
            // no line or byte left to remove, repeat or replace.
            Ok(t) if !t.is_empty() => b = mutate_scene(rng, &t),
            _ => break,
        }
    }
    b
}

/// A tiny study of `scene` (short runs), mutated.
fn study_case(rng: &mut Rng, scene: &Path) -> Vec<u8> {
    let base = format!(
        "[study]\nname = \"fuzz\"\nscene = \"{}\"\nseeds = 1\nretries = 0\n\
         set = [\"protocol.settle_max_s=0.01\", \"protocol.transient_cycles=0\", \
         \"protocol.average_cycles=1\", \"protocol.block_cycles=1\", \
         \"limits.max_particle_steps=2e7\", \"limits.max_memory_gib=1\"]\n\n\
         [[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [30.0]\n",
        scene.display()
    );
    let keys = [
        "study.seeds",
        "study.seed_base",
        "study.retries",
        "study.publish_every_cycles",
        "study.stall_timeout_s",
        "study.name",
        "study.scene",
        "study.unknown",
        "study.target",
        "profile.quick",
    ];
    match rng.below(8) {
        0..=2 => set_key(&base, pick(rng, &keys), pick(rng, EXTREMES)).into_bytes(),
        3 => {
            // Sweeps too large to be meant: they must be refused, not expanded.
            let axis = pick(
                rng,
                &[
                    "linspace = [1.0, 2.0, 4000000000]",
                    "start = 1.0\nstop = 1e300\nstep = 1e-300",
                    "start = 10.0\nstop = 20.0\nstep = 0.0",
                    "keys = [\"belt.frequency_hz\"]\nvalues = [[1.0, 2.0]]",
                    "values = []",
                    "panels = [\"a\", \"b\"]",
                ],
            );
            base.replace("values = [30.0]", axis).into_bytes()
        }
        4 => {
            // A second axis with many values: too many points or runs.
            let n = [2usize, 400, 100_001][rng.below(3) as usize];
            let values: Vec<String> = (0..n).map(|k| format!("{}.0", 20 + k % 20)).collect();
            format!(
                "{base}\n[[axis]]\nkey = \"belt.amplitude_z_d\"\nvalues = [{}]\n",
                values.join(",")
            )
            .replace(
                "seeds = 1",
                &format!("seeds = {}", [1, 3, 100_000][rng.below(3) as usize]),
            )
            .into_bytes()
        }
        5 => {
            let cut = rng.below(base.len() as u64 + 1) as usize;
            base.as_bytes()[..cut].to_vec()
        }
        6 => base
            .replace(
                "values = [30.0]",
                &format!("values = [{}]", pick(rng, EXTREMES)),
            )
            .into_bytes(),
        _ => set_key(
            &base,
            "study.target",
            pick(
                rng,
                &[
                    "{ vx_sem_m_s = 1e-9, max_seeds = 4294967295 }",
                    "{ vx_sem_m_s = nan }",
                    "{ max_seeds = 3 }",
                    "{ rho_sem_per_d2 = -1 }",
                ],
            ),
        )
        .into_bytes(),
    }
}

/// How a case ended.
struct Ended {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    wall: Duration,
}

/// Run `beltsim ARGS` under the memory cap and the wall-clock cap.
fn run_capped(args: &[&str]) -> Ended {
    let bin = env!("CARGO_BIN_EXE_beltsim");
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {MEMORY_KIB}; exec \"$0\" \"$@\""))
        .arg(bin)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut out = child.stdout.take().expect("stdout");
    let mut err = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = out.read_to_string(&mut s);
        s
    });
    let ereader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let t = Instant::now();
    let code = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break st.code();
        }
        if t.elapsed() > WALL {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    Ended {
        code,
        stdout: reader.join().unwrap_or_default(),
        stderr: ereader.join().unwrap_or_default(),
        wall: t.elapsed(),
    }
}

/// What a case must end with; `None` when it did. A refusal must name one of `files` (a
/// study's refusal may name its scene, where the key at fault is).
fn verdict(e: &Ended, files: &[&Path]) -> Option<String> {
    match e.code {
        Some(0) | Some(3) => None,
        Some(2) => {
            // "FILE: KEY: REASON", or "FILE with --set: KEY: REASON".
            if files
                .iter()
                .any(|f| e.stderr.contains(&f.display().to_string()))
            {
                None
            } else {
                Some(format!(
                    "exit 2 without naming {:?}: {}",
                    files,
                    e.stderr.trim()
                ))
            }
        }
        None => Some(format!(
            "no exit within {:?} (killed): {}",
            e.wall,
            e.stderr.trim()
        )),
        Some(c) => Some(format!("exit {c}: {}", e.stderr.trim())),
    }
}

#[test]
fn mutated_scenes_and_studies_end_cleanly_under_caps() {
    let seed = seed();
    let n_check = cases();
    let n_run_one = (n_check / 10).max(1);
    let n_run = (n_check / 50).max(1);
    eprintln!(
        "fuzz seed {seed} (replay: BELTSIM_FUZZ_SEED={seed}): {n_check} check, {n_run_one} run-one, {n_run} run cases"
    );
    let dir = common::tmp("fuzz", "cases");
    let base = std::fs::read_to_string(root().join("configs/paper/scenes/default.toml"))
        .expect("default scene");
    // A short version of the scene for run-one and the studies.
    let short = base.clone();
    let short = set_key(&short, "protocol.settle_max_s", "0.01");
    let short = set_key(&short, "protocol.transient_cycles", "0");
    let short = set_key(&short, "protocol.average_cycles", "1");
    let tiny_scene = dir.join("tiny.toml");
    std::fs::write(&tiny_scene, &short).expect("tiny scene");

    // Every case is drawn up front from one generator: the seed alone decides them.
    let mut rng = Rng::new(seed);
    let mut jobs: Vec<(String, PathBuf, Vec<String>)> = Vec::new();
    for k in 0..n_check {
        let p = dir.join(format!("check-{k:05}.toml"));
        std::fs::write(&p, scene_case(&mut rng, &base)).expect("write");
        jobs.push((
            "check".into(),
            p.clone(),
            vec!["check".into(), p.display().to_string()],
        ));
    }
    for k in 0..n_run_one {
        let p = dir.join(format!("run-one-{k:05}.toml"));
        std::fs::write(&p, scene_case(&mut rng, &short)).expect("write");
        let out = dir.join(format!("run-one-{k:05}.out"));
        let mut args: Vec<String> =
            vec!["run-one".into(), p.display().to_string(), "--quiet".into()];
        for s in [
            "protocol.settle_max_s=0.01",
            "protocol.transient_cycles=0",
            "protocol.average_cycles=1",
            "protocol.block_cycles=1",
            "limits.max_particle_steps=2e7",
            "limits.max_memory_gib=1",
        ] {
            args.push("--set".into());
            args.push(s.into());
        }
        args.push("--out".into());
        args.push(out.display().to_string());
        jobs.push(("run-one".into(), p, args));
    }
    for k in 0..n_run {
        let p = dir.join(format!("study-{k:05}.toml"));
        std::fs::write(&p, study_case(&mut rng, &tiny_scene)).expect("write");
        let out = dir.join(format!("study-{k:05}.out"));
        let args = vec![
            "run".into(),
            p.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--jobs".into(),
            "1".into(),
            "--quiet".into(),
        ];
        jobs.push(("run".into(), p, args));
    }

    let next = AtomicUsize::new(0);
    let failures: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let tally: Mutex<[[usize; 3]; 3]> = Mutex::new([[0; 3]; 3]);
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some((kind, file, args)) = jobs.get(k) else {
                    return;
                };
                let argv: Vec<&str> = args.iter().map(String::as_str).collect();
                let e = run_capped(&argv);
                let which = match kind.as_str() {
                    "check" => 0,
                    "run-one" => 1,
                    _ => 2,
                };
                if let Some(col) = match e.code {
                    Some(0) => Some(0),
                    Some(2) => Some(1),
                    Some(3) => Some(2),
                    _ => None,
                } {
                    if let Ok(mut t) = tally.lock() {
                        t[which][col] += 1;
                    }
                }
                if e.code == Some(0) && kind == "check" && !e.stdout.contains("\nok") {
                    if let Ok(mut f) = failures.lock() {
                        f.push(format!(
                            "case {k} ({kind} {}): exit 0 without `ok`",
                            file.display()
                        ));
                    }
                }
                let named: Vec<&Path> = if kind == "run" {
                    vec![file.as_path(), tiny_scene.as_path()]
                } else {
                    vec![file.as_path()]
                };
                if let Some(why) = verdict(&e, &named) {
                    if let Ok(mut f) = failures.lock() {
                        f.push(format!("case {k} ({kind} {}): {why}", file.display()));
                    }
                } else if kind == "check" {
                    let _ = std::fs::remove_file(file);
                }
            });
        }
    });
    let t = tally.lock().map(|t| *t).unwrap_or_default();
    eprintln!(
        "exit 0 / 2 / 3: check {:?}, run-one {:?}, run {:?}",
        t[0], t[1], t[2]
    );
    let f = failures.lock().map(|f| f.clone()).unwrap_or_default();
    assert!(
        f.is_empty(),
        "seed {seed}: {} of {} cases failed (files kept in {}):\n{}",
        f.len(),
        jobs.len(),
        dir.display(),
        f.iter().take(20).cloned().collect::<Vec<_>>().join("\n")
    );
    // The cases reached every outcome: the suite is not refusing everything.
    assert!(t[0][0] > 0 && t[0][1] > 0, "check outcomes {:?}", t[0]);
    assert!(t[1][0] > 0, "no run-one case ran: {:?}", t[1]);
}
