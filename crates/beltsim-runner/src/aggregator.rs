//! The aggregator process: validates every telemetry message, keeps the study's live state
//! ([`Live`]), logs it to the Rerun recording and the terminal, and at the end writes the
//! results (or a share's partial aggregate).
//!
//! Commands arrive on stdin, one per line, from the coordinator ([`Command`]). End of input
//! (the coordinator died) also ends the study: the aggregator writes what the persisted records
//! support and exits.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use beltsim_output::figures::study_figures;
use beltsim_output::partial::{self, Partial};
use beltsim_output::progress::Board;
use beltsim_output::record::RunRecord;
use beltsim_output::recorder::Recorder;
use beltsim_output::results::{self, Results};
use beltsim_study::{in_share, load_plan, Plan, Share};
use beltsim_telemetry::{stop_requested, Receiver};

use crate::command::{Command, Report, HEARTBEAT_PERIOD_S};
use crate::live::Live;

/// Arguments of the hidden `aggregator` subcommand, which the coordinator builds.
#[derive(Clone, Debug, clap::Args)]
pub struct AggregatorArgs {
    /// Study output folder.
    #[arg(long)]
    pub dir: PathBuf,
    /// Telemetry prefix.
    #[arg(long)]
    pub prefix: String,
    /// Study tag.
    #[arg(long)]
    pub tag: u64,
    /// Rerun viewer to stream to.
    #[arg(long)]
    pub connect: Option<String>,
    /// No terminal progress.
    #[arg(long)]
    pub quiet: bool,
    /// The share of the runs this aggregator covers (a Slurm array task): it records to the
    /// share's `partials/task-NNNN.rrd` and writes the share's partial aggregate instead of the
    /// results. `None`: the whole study.
    #[arg(long, value_parser = Share::parse)]
    pub share: Option<Share>,
}

/// Longest sleep between two drains of the subscriber (the end of a run wakes it at once).
/// At the default rate a worker sends ~300 messages per second; the buffer holds 2048.
const POLL: Duration = Duration::from_millis(50);

/// What the stdin reader thread passes on: a command, or the end of the coordinator's input.
enum Input {
    Command(Command),
    End,
}

/// Read the coordinator's commands from stdin in a thread; lines that are no command are
/// reported and skipped.
fn read_commands() -> mpsc::Receiver<Input> {
    let (tx, rx) = mpsc::channel::<Input>();
    std::thread::spawn(move || {
        let stdin = std::io::stdin();
        for line in stdin.lock().lines() {
            let Ok(l) = line else { break };
            match l.parse::<Command>() {
                Ok(c) => {
                    if tx.send(Input::Command(c)).is_err() {
                        return;
                    }
                }
                Err(e) => eprintln!("aggregator: {e}"),
            }
        }
        let _ = tx.send(Input::End);
    });
    rx
}

/// Tell the coordinator (on stdout) which runs were heard from: its watchdog restarts a run
/// that falls silent. A closed stdout (the coordinator is gone) is not an error here.
fn report_heartbeats(live: &mut Live) {
    let mut out = std::io::stdout().lock();
    for h in live.take_heartbeats() {
        if writeln!(out, "{}", Report::Alive(h)).is_err() {
            return;
        }
    }
    let _ = out.flush();
}

/// Run the aggregator until the coordinator says `done` or goes away.
pub fn run(args: &AggregatorArgs) -> Result<()> {
    // SIGINT and SIGTERM are recorded and not acted on: the aggregator ends when its
    // coordinator says `done` or goes away (its stdin closes, however the coordinator ends), so
    // that a signal to the whole job (Ctrl-C in a terminal, a Slurm time limit) still lets it
    // finish the recording and write the aggregate with its telemetry counters.
    let _ = stop_requested();
    let plan = load_plan(&args.dir)?;
    let receiver = Receiver::open(&args.prefix).context("aggregator telemetry")?;
    let rrd = partial::rrd_path(&args.dir, args.share);
    if let Some(parent) = rrd.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let rec = Recorder::open_study(&rrd, &plan, args.connect.as_deref())?;
    let name = plan.name.clone();
    let runs = plan.runs.clone();
    let mut live = Live::new(plan, args.tag);
    // Records already on disk (a resumed study) are part of the study from the start.
    for r in runs {
        if !in_share(args.share, r.id) {
            // Another task's run: the recording's points complete without it.
            live.outside_share(r.id, &rec)?;
            continue;
        }
        if RunRecord::load(&args.dir, &r).ok().flatten().is_some() {
            live.finish_run(r.id, &rec, &args.dir)?;
        }
    }
    let commands = read_commands();
    println!("{}", Report::Ready);
    std::io::stdout().flush().ok();
    let mut last_heartbeat = Instant::now();

    let mut bar = Board::new(&name, !args.quiet);
    let mut last_log = Instant::now();
    let start = Instant::now();
    let mut finished = false;
    while !finished {
        let dead = receiver.wait(POLL).unwrap_or(0);
        if dead > 0 {
            live.counters.dead_nodes_cleaned += receiver.cleanup_dead();
        }
        receiver.drain(|h, p| {
            if let Err(e) = live.accept(h, p, &rec, &args.dir) {
                eprintln!("aggregator: {e:#}");
            }
        })?;
        while let Ok(input) = commands.try_recv() {
            match input {
                Input::Command(Command::Done) | Input::End => finished = true,
                Input::Command(c) => live.command(c, &rec, &args.dir)?,
            }
        }
        if last_heartbeat.elapsed().as_secs_f64() >= HEARTBEAT_PERIOD_S {
            last_heartbeat = Instant::now();
            report_heartbeats(&mut live);
        }
        if last_log.elapsed() > Duration::from_millis(500) || finished {
            last_log = Instant::now();
            let (done, failed) = live.ended();
            rec.counters(&Recorder::study_counters(done, failed, live.counters()))?;
            live.log_runs(&rec)?;
            let (f, s) = live.status();
            bar.update(f.min(0.999), &s, &live.rows());
        }
    }
    // Anything still buffered.
    receiver.drain(|h, p| {
        let _ = live.accept(h, p, &rec, &args.dir);
    })?;
    live.finish_log(&rec)?;
    let (f, s) = live.status();
    bar.update(f, &s, &[]);
    bar.finish();
    let failed = live.failed();
    match args.share {
        Some(share) => {
            Partial::write(
                &args.dir,
                live.plan(),
                share,
                failed,
                Some(live.counters().clone()),
            )?;
        }
        None => {
            write_results(
                &args.dir,
                live.plan(),
                failed,
                &live.skipped(),
                Some(serde_json::to_value(live.counters())?),
            )?;
        }
    }
    rec.finish()?;
    if !args.quiet {
        let c = live.counters();
        eprintln!(
            "{name}: {} messages accepted, {} lost, {} foreign, {} malformed, {} stale; {:.1} s",
            c.accepted,
            c.lost,
            c.foreign,
            c.malformed,
            c.stale,
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Compute the results from the records in `dir` and write `results.{json,csv}` and the
/// figures. Runs in `skipped` (an adaptive study's runs that were not needed) are not reported
/// missing.
pub fn write_results(
    dir: &Path,
    plan: &Plan,
    failed: Vec<u32>,
    skipped: &[u32],
    telemetry: Option<serde_json::Value>,
) -> Result<Results> {
    let (stats, runs, missing) = results::collect(plan, dir)?;
    let rows = results::rows(plan, &stats);
    let missing: Vec<u32> = missing
        .into_iter()
        .filter(|m| !failed.contains(m) && !skipped.contains(m))
        .collect();
    let out = Results {
        study: plan.name.clone(),
        axes: plan.axes.clone(),
        seeds: plan.seeds,
        rows,
        runs,
        failed_runs: failed,
        missing_runs: missing,
        telemetry,
    };
    results::write(dir, plan, &out)?;
    study_figures(dir, plan, &stats)?;
    Ok(out)
}
