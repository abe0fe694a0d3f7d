//! The worker: one run of a study's plan, in its own process.
//!
//! It runs the kernel, publishes progress and each completed block over iceoryx2 (when given a
//! prefix), persists its record, and only then announces the end. Telemetry failures never fail
//! the run: results depend on the record, not on messages.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use beltsim_physics::{Event, Phase, Simulation};
use beltsim_scene::Scene;
use beltsim_telemetry::{Header, Sender, KIND_BLOCK, KIND_FAILED, KIND_FINAL, KIND_PROGRESS};

use beltsim_output::atomic::write_atomic;
use beltsim_output::record::{failure_path, RunRecord, RECORD_VERSION};
use beltsim_output::run_metrics::SizeDraw;
use beltsim_study::load_plan;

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

/// Run the worker; returns the process exit code.
pub fn run(args: &WorkerArgs) -> Result<i32> {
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
    let size = SizeDraw::of(&sim);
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
    let start = Instant::now();
    let every = plan.publish_every_cycles.max(1);
    let mut payload = Vec::with_capacity(2 * bins);
    let mut last_cycle = (0, 0);
    let mut send = |sender: &mut Option<Sender>, h: Header, p: &[f64]| {
        if let Some(s) = sender.as_mut() {
            if s.send(h, p).is_err() {
                telemetry_errors += 1;
            }
        }
    };
    let result = sim.run(&mut |e| match e {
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
                wall_time_s: start.elapsed().as_secs_f64(),
                ..Header::default()
            };
            send(&mut sender, h, &[]);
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
                sim_time_s: (block.first_cycle + block.cycles) as f64 * model.belt.period_s(),
                wall_time_s: start.elapsed().as_secs_f64(),
                vx_m_s: block.vx_mean_m_s(),
                kinetic: block.kinetic_sum / block.samples.max(1) as f64,
                max_overlap: block.max_overlap,
                ..Header::default()
            };
            send(&mut sender, h, &payload);
        }
    });
    match result {
        Ok(output) => {
            let record = RunRecord {
                version: RECORD_VERSION,
                run: spec.clone(),
                attempt: args.attempt,
                output,
                wall_time_s: start.elapsed().as_secs_f64(),
                bin_width_m: protocol.recording.bin_width_m,
                width_m: model.width_m,
                mean_diameter_m: model.mean_diameter_m,
                size,
            };
            record
                .save(&args.dir)
                .with_context(|| format!("run {}: cannot persist the record", spec.id))?;
            let h = Header {
                kind: KIND_FINAL,
                cycle: last_cycle.1,
                cycles_total: last_cycle.1,
                wall_time_s: start.elapsed().as_secs_f64(),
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
