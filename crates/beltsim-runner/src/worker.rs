//! The worker: one run of a study's plan, in its own process.
//!
//! It runs the kernel, publishes progress and each completed block over iceoryx2 (when given a
//! prefix), persists its record, and only then announces the end. Telemetry failures never fail
//! the run: results depend on the record, not on messages.
//!
//! It saves a checkpoint of the run every `checkpoint_every_s` of wall time and when SIGTERM or
//! SIGINT asks it to stop (then it exits with 143 or 130), and it continues from the run's
//! checkpoint if there is a valid one: a retried, resumed or requeued run loses at most the time
//! since its last checkpoint, and gives the record of an uninterrupted run.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use beltsim_physics::{Event, Phase, Run, Simulation, Stage};
use beltsim_scene::Scene;
use beltsim_telemetry::{
    stop_requested, Header, Sender, KIND_BLOCK, KIND_FAILED, KIND_FINAL, KIND_PROGRESS,
};

use beltsim_output::atomic::write_atomic;
use beltsim_output::checkpoint::{
    self, checkpoint_path, log_start, read_starts, scene_identity, AttemptStart, Checkpoint,
};
use beltsim_output::record::{failure_path, obstacle_of, RunRecord, RECORD_VERSION};
use beltsim_output::run_metrics::SizeControl;
use beltsim_study::{load_plan, RunSpec};

/// Exit code of a run stopped by a guard (deterministic: retrying gives the same result).
pub const EXIT_ABORTED: i32 = 3;

/// Arguments of the hidden `worker` subcommand, which the coordinator builds.
#[derive(Clone, Debug, clap::Args)]
pub struct WorkerArgs {
    /// Study output folder.
    #[arg(long)]
    pub dir: PathBuf,
    /// Run id.
    #[arg(long)]
    pub run: u32,
    /// Attempt.
    #[arg(long, default_value_t = 0)]
    pub attempt: u32,
    /// Telemetry prefix (none: run silently).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Study tag.
    #[arg(long, default_value_t = 0)]
    pub tag: u64,
}

/// Run the worker; returns the process exit code: 0 with a record, [`EXIT_ABORTED`] when a
/// guard stopped the run, 130 or 143 when SIGINT or SIGTERM asked it to stop (it saved a
/// checkpoint first).
pub fn run(args: &WorkerArgs) -> Result<i32> {
    // From here on SIGINT and SIGTERM are recorded, and acted on at the run's next boundary.
    let _ = stop_requested();
    let plan = load_plan(&args.dir)?;
    let spec = plan
        .runs
        .iter()
        .find(|r| r.id == args.run)
        .cloned()
        .ok_or_else(|| anyhow!("run {} is not in the plan", args.run))?;
    let scene = Scene::load(&plan.scene_file, &plan.run_overrides(&spec))?.scene;
    let (model, protocol) = scene.to_kernel();
    let bins = protocol.recording.bin_count;
    let sim = Simulation::new(model.clone(), protocol.clone())
        .map_err(|e| anyhow!("run {}: {e}", spec.id))?;
    let size = SizeControl::of(&sim);
    let identity = scene_identity(&model, &protocol)?;
    let (mut run, wall_before, start) = resume_or_start(&args.dir, &spec, &identity, sim);
    log_start(&args.dir, spec.id, &start)?;
    let mut sender = match &args.prefix {
        Some(p) => match Sender::open(p, args.tag, spec.id, args.attempt, 2 * bins) {
            Ok(s) => Some(s),
            Err(e) => {
                eprintln!("worker {}: no telemetry ({e}); the run goes on", spec.id);
                None
            }
        },
        None => None,
    };
    let mut telemetry_errors = 0u64;
    let started = Instant::now();
    let wall = || wall_before + started.elapsed().as_secs_f64();
    let every = plan.publish_every_cycles.max(1);
    let mut payload = Vec::with_capacity(2 * bins);
    let cycles_total = protocol.transient_cycles + protocol.average_cycles;
    let mut last_cycle = (0, cycles_total);
    let period_s = model.belt.period_s();
    let mut send = |sender: &mut Option<Sender>, h: Header, p: &[f64]| {
        if let Some(s) = sender.as_mut() {
            if s.send(h, p).is_err() {
                telemetry_errors += 1;
            }
        }
    };
    let mut publish = |sender: &mut Option<Sender>, e: Event<'_>| match e {
        Event::Progress(p) => {
            if p.phase == Phase::Shake && p.cycle % every != 0 {
                return;
            }
            last_cycle = (p.cycle, p.cycles_total);
            let h = Header {
                kind: KIND_PROGRESS,
                cycle: if p.phase == Phase::Shake { p.cycle } else { 0 },
                cycles_total: p.cycles_total,
                sim_time_s: p.time_s,
                wall_time_s: wall(),
                ..Header::default()
            };
            send(sender, h, &[]);
        }
        Event::Block { index, block } => {
            payload.clear();
            payload.extend_from_slice(&block.count);
            payload.extend_from_slice(&block.vx_bin_sum_m_s);
            let h = Header {
                kind: KIND_BLOCK,
                cycle: block.first_cycle + block.cycles,
                cycles_total: last_cycle.1,
                block_index: index as u32,
                bins: block.count.len() as u32,
                samples: block.samples,
                sim_time_s: (block.first_cycle + block.cycles) as f64 * period_s,
                wall_time_s: wall(),
                vx_m_s: block.vx_mean_m_s(),
                kinetic: block.kinetic_sum / block.samples.max(1) as f64,
                max_overlap: block.max_overlap,
                ..Header::default()
            };
            send(sender, h, &payload);
        }
    };
    // A continued run's live view gets the blocks it had before its checkpoint.
    for (index, block) in run.blocks().iter().enumerate() {
        publish(&mut sender, Event::Block { index, block });
    }
    let timer = (plan.checkpoint_every_s > 0.0).then_some(plan.checkpoint_every_s);
    let mut last_save = Instant::now();
    let result = loop {
        match run.proceed(&mut |e| publish(&mut sender, e)) {
            Err(abort) => break Err(abort),
            Ok(Stage::Done) => break run.finish(&mut |e| publish(&mut sender, e)),
            Ok(_) => {}
        }
        let stop = stop_requested();
        let due = timer.is_some_and(|t| last_save.elapsed().as_secs_f64() >= t);
        if stop.is_none() && !due {
            continue;
        }
        let checkpoint = Checkpoint::new(spec.clone(), identity.clone(), wall(), run.checkpoint());
        let saved = checkpoint.save(&args.dir);
        last_save = Instant::now();
        if let Err(e) = &saved {
            eprintln!("worker {}: {e:#}; the run goes on", spec.id);
        }
        if let Some(sig) = stop {
            let at = checkpoint.start();
            match saved {
                Ok(_) => eprintln!(
                    "worker {}: {}: checkpoint saved; the run continues {at}",
                    spec.id,
                    sig.name()
                ),
                Err(_) => eprintln!(
                    "worker {}: {}: stopping without a new checkpoint",
                    spec.id,
                    sig.name()
                ),
            }
            return Ok(i32::from(sig.exit_code()));
        }
    };
    match result {
        Ok(output) => {
            let mut attempts = read_starts(&args.dir, spec.id).unwrap_or_default();
            if attempts.is_empty() {
                attempts.push(start);
            }
            let record = RunRecord {
                version: RECORD_VERSION,
                run: spec.clone(),
                attempt: args.attempt,
                attempts,
                output,
                wall_time_s: wall(),
                bin_width_m: protocol.recording.bin_width_m,
                width_m: model.width_m,
                mean_diameter_m: model.mean_diameter_m,
                obstacle_m: obstacle_of(&model),
                size,
            };
            record
                .save(&args.dir)
                .with_context(|| format!("run {}: cannot persist the record", spec.id))?;
            // The record holds all they said.
            checkpoint::remove(&args.dir, spec.id);
            let h = Header {
                kind: KIND_FINAL,
                cycle: last_cycle.1,
                cycles_total: last_cycle.1,
                wall_time_s: wall(),
                vx_m_s: record.vx_mean(),
                ..Header::default()
            };
            if let Some(s) = sender.as_mut() {
                if s.send(h, &[]).is_err() {
                    telemetry_errors += 1;
                }
            }
            if telemetry_errors > 0 {
                eprintln!(
                    "worker {}: {telemetry_errors} telemetry messages failed to send",
                    spec.id
                );
            }
            Ok(0)
        }
        Err(abort) => {
            let msg = format!("run {} (seed {}): {abort}\n", spec.id, spec.seed);
            let p = failure_path(&args.dir, spec.id);
            if let Some(d) = p.parent() {
                let _ = std::fs::create_dir_all(d);
            }
            write_atomic(&p, msg.as_bytes())?;
            // A guard's stop is deterministic: a retry starts over and stops the same way.
            checkpoint::remove(&args.dir, spec.id);
            if let Some(s) = sender.as_mut() {
                let _ = s.send(
                    Header {
                        kind: KIND_FAILED,
                        ..Header::default()
                    },
                    &[],
                );
            }
            eprint!("{msg}");
            Ok(EXIT_ABORTED)
        }
    }
}

/// The run to go on with: continued from its checkpoint if it has a valid one of this scene
/// and seed, otherwise from the beginning (a refused checkpoint is named and why); with the
/// wall time already behind it (s) and where this attempt starts.
fn resume_or_start(
    dir: &Path,
    spec: &RunSpec,
    identity: &[u8],
    sim: Simulation,
) -> (Run, f64, AttemptStart) {
    let refused = |why: String| eprintln!("run {}: {why}; the run starts over", spec.id);
    match Checkpoint::load(dir, spec, identity) {
        Ok(None) => {}
        Ok(Some(c)) => {
            let start = c.start();
            let path = checkpoint_path(dir, spec.id);
            match Run::resume(sim.clone(), c.state) {
                Ok(run) => return (run, c.wall_time_s, start),
                Err(why) => refused(format!("{}: does not fit the run ({why})", path.display())),
            }
        }
        Err(e) => refused(format!("{e:#}")),
    }
    (Run::new(sim), 0.0, AttemptStart::FRESH)
}
