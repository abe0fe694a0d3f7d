//! `beltsim bench --telemetry`, `--scaling` and `--checkpoint`: the cost of the telemetry to a
//! worker, the aggregator's message rate, the throughput of two workers against one, and what a
//! worker's checkpoints cost.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use beltsim_output::atomic::write_atomic;
use beltsim_output::recorder::Recorder;
use beltsim_study::Plan;

use crate::live::Live;
use beltsim_output::checkpoint::{scene_identity, Checkpoint};
use beltsim_physics::{Model, Protocol, Run, Simulation, Stage};
use beltsim_stats::median;
use beltsim_study::plan::DEFAULT_CHECKPOINT_EVERY_S;
use beltsim_study::RunSpec;
use beltsim_telemetry::{Capacity, Header, Owner, Receiver, Sender, KIND_BLOCK};
use serde::Serialize;

/// Figures of the telemetry benchmark.
#[derive(Debug, Serialize)]
pub struct TelemetryFigures {
    /// Messages sent.
    pub messages: u64,
    /// Mean cost of one send (block of 2 x 30 values) on the worker's side (ns).
    pub send_ns: f64,
    /// Messages per second through receive + validation + the aggregator's state and recording.
    pub aggregator_messages_per_s: f64,
    /// Wall time of one belt cycle of the paper scene, measured here (ns).
    pub cycle_ns: f64,
    /// Messages a worker sends per cycle at the default rate (a progress and a block message).
    pub messages_per_cycle: f64,
    /// Telemetry time / step time of a worker at the default rate.
    pub worker_overhead: f64,
}

pub fn telemetry(quick: bool) -> Result<TelemetryFigures> {
    let tag = 0x5eed_u64 ^ u64::from(std::process::id());
    let prefix = format!("bsbench{}_", std::process::id());
    let bins = 30;
    let owner =
        Owner::create(&prefix, Capacity::for_ensemble(1, bins)).map_err(|e| anyhow!("{e}"))?;
    let receiver = Receiver::open(&prefix).map_err(|e| anyhow!("{e}"))?;
    let mut sender = Sender::open(&prefix, tag, 0, 0, 2 * bins).map_err(|e| anyhow!("{e}"))?;
    let dir = std::env::temp_dir().join(format!("beltsim-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let rec = Recorder::open(&dir.join("bench.rrd"), "bench", None)?;
    let mut live = Live::new(Plan::synthetic("bench", 1, bins), tag);
    let payload: Vec<f64> = (0..2 * bins).map(|k| k as f64).collect();
    let total: u64 = if quick { 20_000 } else { 400_000 };
    let batch = 1000;
    let (mut send_t, mut recv_t) = (Duration::ZERO, Duration::ZERO);
    let mut received = 0u64;
    let mut seq_cycle = 0u64;
    while seq_cycle * batch < total {
        let t = Instant::now();
        for k in 0..batch {
            let h = Header {
                kind: KIND_BLOCK,
                cycle: seq_cycle * batch + k,
                cycles_total: total,
                bins: bins as u32,
                samples: 100,
                ..Header::default()
            };
            sender.send(h, &payload).map_err(|e| anyhow!("{e}"))?;
        }
        send_t += t.elapsed();
        let t = Instant::now();
        let mut err = None;
        received += receiver
            .drain(|h, p| {
                if let Err(e) = live.accept(h, p, &rec, &dir) {
                    err = Some(e);
                }
            })
            .map_err(|e| anyhow!("{e}"))? as u64;
        recv_t += t.elapsed();
        if let Some(e) = err {
            return Err(e);
        }
        seq_cycle += 1;
    }
    rec.finish()?;
    let _ = std::fs::remove_dir_all(&dir);
    drop((sender, receiver, owner));
    beltsim_telemetry::remove_leftovers(&prefix);
    let c = live.counters();
    anyhow::ensure!(
        c.accepted == total && c.lost == 0 && received == total,
        "the benchmark lost messages: {c:?}, received {received} of {total}"
    );
    // A worker's cycle: the paper scene, shaken.
    let m = Model::paper();
    let p = Protocol::paper(&m);
    let mut sim = Simulation::new(m, p).context("bench scene")?;
    sim.settle(&mut |_| {}).context("settle")?;
    sim.start_shaking();
    sim.advance(2 * sim.steps_per_cycle())?;
    let cycles = if quick { 5 } else { 40 };
    let t = Instant::now();
    sim.advance(cycles * sim.steps_per_cycle())?;
    let cycle_ns = t.elapsed().as_nanos() as f64 / cycles as f64;
    let send_ns = send_t.as_nanos() as f64 / total as f64;
    let per_cycle = 2.0;
    Ok(TelemetryFigures {
        messages: total,
        send_ns,
        aggregator_messages_per_s: total as f64 / recv_t.as_secs_f64(),
        cycle_ns,
        messages_per_cycle: per_cycle,
        worker_overhead: per_cycle * send_ns / cycle_ns,
    })
}

/// Figures of the scaling benchmark.
#[derive(Debug, Serialize)]
pub struct ScalingFigures {
    /// Runs in the study.
    pub runs: usize,
    /// Wall time with one worker (s), best of the repetitions.
    pub one_worker_s: f64,
    /// Wall time with two workers (s), best of the repetitions.
    pub two_workers_s: f64,
    /// Throughput of two workers over one, wall clock of the whole study.
    pub speedup: f64,
    /// Fixed cost of a study (s): start-up, recording, results and plots, measured with a study
    /// of one trivial run.
    pub fixed_s: f64,
    /// Throughput of two workers over one with the fixed cost taken out: the steady rate at
    /// which runs complete.
    pub steady_speedup: f64,
}

fn study_file(dir: &Path, runs: u32) -> Result<PathBuf> {
    let scene = dir.join("scene.toml");
    write_atomic(
        &scene,
        b"[protocol]\ntransient_cycles = 30\naverage_cycles = 300\n",
    )?;
    let study = dir.join("scaling.toml");
    write_atomic(
        &study,
        format!("[study]\nname = \"scaling\"\nscene = \"scene.toml\"\nseeds = {runs}\n").as_bytes(),
    )?;
    Ok(study)
}

pub fn scaling(quick: bool) -> Result<ScalingFigures> {
    let exe = std::env::current_exe()?;
    let dir = std::env::temp_dir().join(format!("beltsim-scaling-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let runs = if quick { 2 } else { 8 };
    let study = study_file(&dir, runs)?;
    let tiny = dir.join("tiny.toml");
    write_atomic(
        &dir.join("tiny-scene.toml"),
        b"[protocol]\nsettle_max_s = 0.001\ntransient_cycles = 1\naverage_cycles = 1\n",
    )?;
    write_atomic(
        &tiny,
        b"[study]\nname = \"tiny\"\nscene = \"tiny-scene.toml\"\nseeds = 1\n",
    )?;
    let run_study = |study: &Path, out: &Path, jobs: usize| -> Result<f64> {
        let t = Instant::now();
        let s = std::process::Command::new(&exe)
            .arg("run")
            .arg(study)
            .arg("--out")
            .arg(out)
            .args(["--jobs", &jobs.to_string(), "--quiet"])
            .stdout(std::process::Stdio::null())
            .status()?;
        anyhow::ensure!(s.success(), "scaling study failed");
        Ok(t.elapsed().as_secs_f64())
    };
    let mut fixed = f64::INFINITY;
    for k in 0..3 {
        fixed = fixed.min(run_study(&tiny, &dir.join(format!("tiny-{k}")), 1)?);
    }
    let reps = 1;
    let mut best = [f64::INFINITY; 2];
    for rep in 0..reps {
        for (k, jobs) in [1usize, 2].into_iter().enumerate() {
            let out = dir.join(format!("out-{rep}-{jobs}"));
            best[k] = best[k].min(run_study(&study, &out, jobs)?);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(ScalingFigures {
        runs: runs as usize,
        one_worker_s: best[0],
        two_workers_s: best[1],
        speedup: best[0] / best[1],
        fixed_s: fixed,
        steady_speedup: (best[0] - fixed) / (best[1] - fixed),
    })
}

/// Figures of the checkpoint benchmark, for one system.
#[derive(Debug, Serialize)]
pub struct CheckpointFigures {
    /// Discs.
    pub n: usize,
    /// Shaking cycle at which the checkpoint was taken (its series hold every sample so far).
    pub cycle: u64,
    /// Size of the checkpoint file (bytes).
    pub bytes: usize,
    /// One checkpoint: the state copied, encoded, sealed, written and synced (ms, median).
    pub write_ms: f64,
    /// One belt cycle of the run (ms).
    pub cycle_ms: f64,
    /// Share of a run's time spent on checkpoints at the default interval.
    pub share_at_default: f64,
    /// The default interval (s).
    pub every_s: f64,
}

/// The cost of a worker's checkpoints: the paper's scene (N = 200) checkpointed at its last
/// boundary, where the series are longest, and N = 20000 (L = 2000 `<d>`) after a few cycles.
pub fn checkpoint(quick: bool) -> Result<Vec<CheckpointFigures>> {
    let dir = std::env::temp_dir().join(format!("beltsim-bench-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut out = Vec::new();
    let cases: [(usize, u64); 2] = if quick {
        [(200, 4), (2000, 2)]
    } else {
        [(200, 89), (20000, 3)]
    };
    for (n, at) in cases {
        let mut m = Model::paper();
        m.count = n;
        m.width_m = n as f64 / 10.0 * m.mean_diameter_m;
        let p = Protocol::paper(&m);
        let spec = RunSpec {
            id: 0,
            point: 0,
            seed: p.seed,
        };
        let scene = scene_identity(&m, &p)?;
        let mut run = Run::new(Simulation::new(m, p).context("bench scene")?);
        let mut cycle_s = Vec::new();
        loop {
            let t = Instant::now();
            let stage = run.proceed(&mut |_| {})?;
            if let Stage::Shaking { cycle } = stage {
                if cycle > 0 {
                    cycle_s.push(t.elapsed().as_secs_f64());
                }
                if cycle >= at {
                    break;
                }
            }
        }
        let mut times = Vec::new();
        let mut bytes = 0;
        for _ in 0..5 {
            let t = Instant::now();
            let c = Checkpoint::new(spec.clone(), scene.clone(), 0.0, run.checkpoint());
            bytes = c.save(&dir)?;
            times.push(t.elapsed().as_secs_f64());
        }
        let write_s = median(&times);
        let every_s = DEFAULT_CHECKPOINT_EVERY_S;
        out.push(CheckpointFigures {
            n,
            cycle: at,
            bytes,
            write_ms: 1e3 * write_s,
            cycle_ms: 1e3 * median(&cycle_s),
            share_at_default: write_s / (every_s + write_s),
            every_s,
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(out)
}

/// Which of the process benchmarks to run.
#[derive(Clone, Copy, Debug, Default)]
pub struct Which {
    /// `--telemetry`.
    pub telemetry: bool,
    /// `--scaling`.
    pub scaling: bool,
    /// `--checkpoint`.
    pub checkpoint: bool,
}

/// `bench --telemetry` / `--scaling` / `--checkpoint`.
pub fn run_ensemble(json: bool, quick: bool, which: Which) -> Result<()> {
    let Which {
        telemetry,
        scaling,
        checkpoint,
    } = which;
    let mut out = serde_json::Map::new();
    if telemetry {
        let t = crate::bench::telemetry(quick)?;
        if !json {
            println!(
                "telemetry: {} messages; send {:.0} ns each; aggregator {:.3e} messages/s; \
                 paper-scene cycle {:.2} ms, {} messages per cycle: worker overhead {:.4}%",
                t.messages,
                t.send_ns,
                t.aggregator_messages_per_s,
                t.cycle_ns * 1e-6,
                t.messages_per_cycle,
                100.0 * t.worker_overhead
            );
        }
        out.insert("telemetry".into(), serde_json::to_value(&t)?);
    }
    if scaling {
        let s = crate::bench::scaling(quick)?;
        if !json {
            println!(
                "scaling: {} runs, one worker {:.2} s, two workers {:.2} s: throughput x{:.3}; \
                 fixed cost of a study {:.2} s, steady throughput x{:.3}",
                s.runs, s.one_worker_s, s.two_workers_s, s.speedup, s.fixed_s, s.steady_speedup
            );
        }
        out.insert("scaling".into(), serde_json::to_value(&s)?);
    }
    if checkpoint {
        let figures = crate::bench::checkpoint(quick)?;
        if !json {
            for c in &figures {
                println!(
                    "checkpoint: N = {}, at cycle {}: {:.1} kB written in {:.2} ms (a cycle takes \
                     {:.2} ms); every {} s that is {:.4}% of the run's time",
                    c.n,
                    c.cycle,
                    c.bytes as f64 / 1e3,
                    c.write_ms,
                    c.cycle_ms,
                    c.every_s,
                    100.0 * c.share_at_default
                );
            }
        }
        out.insert("checkpoint".into(), serde_json::to_value(&figures)?);
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    Ok(())
}
