//! The aggregator process: validates every telemetry message, keeps the study's live state,
//! logs it to the Rerun recording and the terminal, and at the end writes the results.
//!
//! Commands arrive on stdin, one per line, from the coordinator: `start RUN ATTEMPT`,
//! `failed RUN`, `done`. End of input (the coordinator died) also ends the study: the aggregator
//! writes what the persisted records support and exits.

use std::collections::{HashMap, HashSet};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use beltsim_telemetry::{
    Header, Receiver, KIND_BLOCK, KIND_FAILED, KIND_FINAL, KIND_PROGRESS, WIRE_VERSION,
};
use serde::{Deserialize, Serialize};

use crate::partial::{self, Partial, Share};
use crate::plot::{self, Curve};
use crate::progress::{Board, Row};
use crate::recorder::Recorder;
use crate::results::{self, Results};
use crate::stats::{PointStats, RunRecord};
use crate::study::Plan;

/// Arguments.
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

/// Message counters, written into `results.json`.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct Counters {
    /// Messages received and accepted.
    pub accepted: u64,
    /// Messages of another study (wrong tag).
    pub foreign: u64,
    /// Messages that failed validation (version, run id, kind, sizes, non-finite values).
    pub malformed: u64,
    /// Messages of a superseded attempt (a retried run's earlier process).
    pub stale: u64,
    /// Messages missing from a run's sequence (lost to overflow or a crash).
    pub lost: u64,
    /// Runs whose live telemetry had gaps (their live state is not trusted).
    pub runs_with_gaps: u64,
    /// Dead workers' nodes cleaned up.
    pub dead_nodes_cleaned: u64,
}

/// A run's progress and diagnostics go to the recording at most this often (every message is
/// still validated and counted): the recording is for people, and a log call costs tens of
/// microseconds, which would cap the aggregator far below the message rate it must sustain.
const LOG_PERIOD: Duration = Duration::from_millis(100);

/// Longest sleep between two drains of the subscriber (the end of a run wakes it at once).
/// At the default rate a worker sends ~300 messages per second; the buffer holds 2048.
const POLL: Duration = Duration::from_millis(50);

/// The aggregator's live state (public for the throughput benchmark).
#[derive(Debug)]
pub struct Live {
    plan: Plan,
    tag: u64,
    attempt: Vec<u32>,
    next_seq: HashMap<(u32, u32), u64>,
    gaps: HashSet<u32>,
    fraction: Vec<f64>,
    started: Vec<Option<Instant>>,
    running: HashSet<u32>,
    done: HashSet<u32>,
    failed: HashSet<u32>,
    /// Runs an adaptive study left out (not needed).
    skipped: HashSet<u32>,
    stats: Vec<PointStats>,
    counters: Counters,
    /// Last recording time per run, of progress (0) and of block diagnostics (1).
    last_logged: Vec<[Option<Instant>; 2]>,
}

/// Check a message; `Err(kind)` names the counter it goes to.
pub fn validate(h: &Header, payload: &[f64], tag: u64, runs: usize) -> Result<(), &'static str> {
    if h.study_tag != tag {
        return Err("foreign");
    }
    if h.version != WIRE_VERSION || h.run_id as usize >= runs {
        return Err("malformed");
    }
    let floats = [
        h.sim_time_s,
        h.wall_time_s,
        h.vx_m_s,
        h.kinetic,
        h.max_overlap,
    ];
    if floats.iter().any(|v| !v.is_finite()) {
        return Err("malformed");
    }
    match h.kind {
        KIND_PROGRESS | KIND_FINAL | KIND_FAILED => {
            if !payload.is_empty() || h.cycle > h.cycles_total.max(h.cycle) {
                return Err("malformed");
            }
        }
        KIND_BLOCK => {
            if h.bins == 0
                || payload.len() != 2 * h.bins as usize
                || payload.iter().any(|v| !v.is_finite())
                || payload[..h.bins as usize].iter().any(|&c| c < 0.0)
            {
                return Err("malformed");
            }
        }
        _ => return Err("malformed"),
    }
    Ok(())
}

impl Live {
    /// Fresh state for `plan`, accepting messages tagged `tag`.
    pub fn new(plan: Plan, tag: u64) -> Self {
        let n = plan.runs.len();
        Self {
            tag,
            attempt: vec![0; n],
            next_seq: HashMap::new(),
            gaps: HashSet::new(),
            fraction: vec![0.0; n],
            started: vec![None; n],
            running: HashSet::new(),
            done: HashSet::new(),
            failed: HashSet::new(),
            skipped: HashSet::new(),
            stats: vec![PointStats::default(); plan.points.len()],
            counters: Counters::default(),
            last_logged: vec![[None; 2]; n],
            plan,
        }
    }

    /// The counters so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    fn due(&mut self, run: u32, what: usize) -> bool {
        let slot = &mut self.last_logged[run as usize][what];
        let now = Instant::now();
        if slot.is_some_and(|t| now - t < LOG_PERIOD) {
            return false;
        }
        *slot = Some(now);
        true
    }

    /// Validate and take one message.
    pub fn accept(
        &mut self,
        h: &Header,
        payload: &[f64],
        rec: &Recorder,
        dir: &Path,
    ) -> Result<()> {
        match validate(h, payload, self.tag, self.plan.runs.len()) {
            Err("foreign") => {
                self.counters.foreign += 1;
                return Ok(());
            }
            Err(_) => {
                self.counters.malformed += 1;
                return Ok(());
            }
            Ok(()) => {}
        }
        let run = h.run_id;
        if h.attempt != self.attempt[run as usize] {
            self.counters.stale += 1;
            return Ok(());
        }
        let next = self.next_seq.entry((run, h.attempt)).or_insert(0);
        if h.seq < *next {
            self.counters.malformed += 1;
            return Ok(());
        }
        if h.seq > *next {
            self.counters.lost += h.seq - *next;
            if self.gaps.insert(run) {
                self.counters.runs_with_gaps += 1;
            }
        }
        *next = h.seq + 1;
        self.counters.accepted += 1;
        match h.kind {
            KIND_PROGRESS => {
                let f = h.cycle as f64 / h.cycles_total.max(1) as f64;
                self.fraction[run as usize] = f;
                if self.due(run, 0) {
                    rec.progress(run, f, h.sim_time_s)?;
                }
            }
            KIND_BLOCK => {
                let f = h.cycle as f64 / h.cycles_total.max(1) as f64;
                self.fraction[run as usize] = f.max(self.fraction[run as usize]);
                // The first block of a run is always recorded; later ones at most every
                // LOG_PERIOD.
                if self.due(run, 1) || h.block_index == 0 {
                    rec.block(run, h.sim_time_s, h.vx_m_s, h.kinetic, h.max_overlap)?;
                }
            }
            KIND_FINAL => self.finish_run(run, rec, dir)?,
            _ => {}
        }
        Ok(())
    }

    /// A run ended: its record is the authority.
    fn finish_run(&mut self, run: u32, rec: &Recorder, dir: &Path) -> Result<()> {
        if self.done.contains(&run) {
            return Ok(());
        }
        let spec = self.plan.runs[run as usize].clone();
        let Some(r) = RunRecord::load(dir, &spec)? else {
            return Ok(());
        };
        self.done.insert(run);
        self.running.remove(&run);
        self.fraction[run as usize] = 1.0;
        rec.progress(
            run,
            1.0,
            r.output.series.time_s.last().copied().unwrap_or(0.0),
        )?;
        let p = spec.point as usize;
        self.stats[p].add(&r);
        self.log_point(p, rec)?;
        if spec.seed
            == self
                .plan
                .runs
                .iter()
                .filter(|x| x.point == spec.point)
                .map(|x| x.seed)
                .min()
                .unwrap_or(spec.seed)
        {
            if let Some(s) = r.output.snapshots.last() {
                rec.snapshot(spec.point, s, r.mean_diameter_m)?;
            }
            if let Some(t) = &r.output.trajectory {
                rec.trajectory(spec.point, t, r.mean_diameter_m)?;
            }
        }
        Ok(())
    }

    fn log_point(&self, p: usize, rec: &Recorder) -> Result<()> {
        let curve: Vec<(u32, f64, f64, f64)> = self
            .plan
            .points
            .iter()
            .zip(&self.stats)
            .filter(|(_, s)| s.vx.n > 0)
            .map(|(pt, s)| {
                let x = pt
                    .numeric
                    .first()
                    .copied()
                    .flatten()
                    .unwrap_or(pt.index as f64);
                (pt.index, x, s.vx.mean, s.vx_sem())
            })
            .collect();
        rec.vx_curve(&curve)?;
        let s = &self.stats[p];
        let bins = s.rho.len();
        let z: Vec<f64> = (0..bins).map(|k| k as f64 + 0.5).collect();
        let rho: Vec<(f64, f64)> = s.rho.iter().map(|r| (r.mean, r.sem())).collect();
        let ux: Vec<(f64, f64)> =
            s.ux.iter()
                .map(|r| {
                    if r.n > 0 {
                        (r.mean, r.sem())
                    } else {
                        (f64::NAN, f64::NAN)
                    }
                })
                .collect();
        rec.profiles(p as u32, &z, &rho, &ux)
    }

    /// One progress row per running run, in run order.
    fn rows(&self) -> Vec<Row> {
        let mut running: Vec<u32> = self.running.iter().copied().collect();
        running.sort_unstable();
        running
            .iter()
            .map(|&r| {
                let spec = &self.plan.runs[r as usize];
                Row {
                    label: format!("run {r} (point {}, seed {})", spec.point, spec.seed),
                    fraction: self.fraction[r as usize],
                    elapsed_s: self.started[r as usize].map_or(0.0, |t| t.elapsed().as_secs_f64()),
                }
            })
            .collect()
    }

    fn status(&self) -> (f64, String) {
        let total = (self.plan.runs.len() - self.skipped.len()).max(1) as f64;
        let done = self.done.len() + self.failed.len();
        let partial: f64 = self
            .running
            .iter()
            .map(|&r| self.fraction[r as usize])
            .sum();
        let mut running: Vec<u32> = self.running.iter().copied().collect();
        running.sort_unstable();
        let shown: Vec<String> = running
            .iter()
            .take(4)
            .map(|&r| format!("r{r} {:.0}%", 100.0 * self.fraction[r as usize]))
            .collect();
        (
            (done as f64 + partial) / total,
            format!(
                "{done}/{} runs{}{}",
                self.plan.runs.len() - self.skipped.len(),
                if self.failed.is_empty() {
                    String::new()
                } else {
                    format!(" ({} failed)", self.failed.len())
                },
                if shown.is_empty() {
                    String::new()
                } else {
                    format!(", running {}", shown.join(" "))
                }
            ),
        )
    }
}

/// Run the aggregator until the coordinator says `done` or goes away.
pub fn run(args: &AggregatorArgs) -> Result<()> {
    let plan = crate::load_plan(&args.dir)?;
    let receiver = Receiver::open(&args.prefix).context("aggregator telemetry")?;
    let rrd = partial::rrd_path(&args.dir, args.share);
    if let Some(parent) = rrd.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let rec = Recorder::open(&rrd, &plan.name, args.connect.as_deref())?;
    let n = plan.runs.len();
    let mut live = Live::new(plan, args.tag);
    // Records already on disk (a resumed study) are part of the study from the start.
    for r in live.plan.runs.clone() {
        if !partial::in_share(args.share, r.id) {
            continue;
        }
        if RunRecord::load(&args.dir, &r).ok().flatten().is_some() {
            live.finish_run(r.id, &rec, &args.dir)?;
        }
    }
    let (tx, commands) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        let stdin = std::io::stdin();
        for line in stdin.lock().lines() {
            match line {
                Ok(l) => {
                    if tx.send(l).is_err() {
                        return;
                    }
                }
                Err(_) => break,
            }
        }
        let _ = tx.send("eof".into());
    });
    println!("ready");
    std::io::stdout().flush().ok();

    let mut bar = Board::new(&live.plan.name, !args.quiet);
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
        while let Ok(cmd) = commands.try_recv() {
            let parts: Vec<&str> = cmd.split_whitespace().collect();
            match parts.as_slice() {
                ["start", run, attempt] => {
                    if let (Ok(r), Ok(a)) = (run.parse::<usize>(), attempt.parse::<u32>()) {
                        if r < n {
                            live.attempt[r] = a;
                            live.fraction[r] = 0.0;
                            live.started[r] = Some(Instant::now());
                            live.running.insert(r as u32);
                        }
                    }
                }
                ["failed", run] => {
                    if let Ok(r) = run.parse::<u32>() {
                        live.running.remove(&r);
                        live.failed.insert(r);
                    }
                }
                ["finished", run] => {
                    // The coordinator saw the worker exit cleanly: take its record even if the
                    // final message was lost.
                    if let Ok(r) = run.parse::<u32>() {
                        if (r as usize) < n {
                            live.finish_run(r, &rec, &args.dir)?;
                        }
                    }
                }
                ["skip", run] => {
                    if let Ok(r) = run.parse::<u32>() {
                        live.skipped.insert(r);
                    }
                }
                ["done"] | ["eof"] => finished = true,
                _ => {}
            }
        }
        if last_log.elapsed() > Duration::from_millis(500) || finished {
            last_log = Instant::now();
            let c = &live.counters;
            rec.counters(&[
                ("runs_done", live.done.len() as f64),
                ("runs_failed", live.failed.len() as f64),
                ("messages_accepted", c.accepted as f64),
                ("messages_lost", c.lost as f64),
                (
                    "messages_dropped",
                    (c.foreign + c.malformed + c.stale) as f64,
                ),
            ])?;
            let (f, s) = live.status();
            bar.update(f.min(0.999), &s, &live.rows());
        }
    }
    // Anything still buffered.
    receiver.drain(|h, p| {
        let _ = live.accept(h, p, &rec, &args.dir);
    })?;
    let (f, s) = live.status();
    bar.update(f, &s, &[]);
    bar.finish();
    let failed: Vec<u32> = {
        let mut v: Vec<u32> = live.failed.iter().copied().collect();
        v.sort_unstable();
        v
    };
    match args.share {
        Some(share) => {
            Partial::write(
                &args.dir,
                &live.plan,
                share,
                failed,
                Some(live.counters.clone()),
            )?;
        }
        None => {
            let mut skipped: Vec<u32> = live.skipped.iter().copied().collect();
            skipped.sort_unstable();
            write_results(
                &args.dir,
                &live.plan,
                failed,
                &skipped,
                Some(serde_json::to_value(&live.counters)?),
            )?;
        }
    }
    rec.finish()?;
    if !args.quiet {
        eprintln!(
            "{}: {} messages accepted, {} lost, {} foreign, {} malformed, {} stale; {:.1} s",
            live.plan.name,
            live.counters.accepted,
            live.counters.lost,
            live.counters.foreign,
            live.counters.malformed,
            live.counters.stale,
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Log a finished study to `rec` as the live aggregator logs it (for `beltsim aggregate`, whose
/// study ran elsewhere): for each run of `runs` (records in `dir`), its end as a finished run is
/// logged (progress, and the snapshot and trajectory of each point's first seed); then the V_x
/// curve and every point's profiles from `stats` (the merged statistics), and the counters.
pub(crate) fn log_finished(
    rec: &Recorder,
    plan: &Plan,
    dir: &Path,
    runs: &[u32],
    stats: Vec<PointStats>,
    counters: &[(&str, f64)],
) -> Result<()> {
    let mut live = Live::new(plan.clone(), 0);
    for &r in runs {
        live.finish_run(r, rec, dir)?;
    }
    live.stats = stats;
    for p in 0..live.plan.points.len() {
        if live.stats[p].vx.n > 0 {
            live.log_point(p, rec)?;
        }
    }
    rec.counters(counters)
}

/// Compute the results from the records in `dir` and write `results.{json,csv}` and the plots.
/// Runs in `skipped` (an adaptive study's runs that were not needed) are not reported missing.
pub fn write_results(
    dir: &Path,
    plan: &Plan,
    failed: Vec<u32>,
    skipped: &[u32],
    telemetry: Option<serde_json::Value>,
) -> Result<Results> {
    let (stats, runs, missing) = results::collect(plan, dir)?;
    let bin_width_d = 1.0;
    let rows = results::rows(plan, &stats, bin_width_d);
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
    plots(dir, plan, &stats)?;
    Ok(out)
}

/// `f=20 alpha=0.7854` for a legend: the last segment of each key from axis `skip` on, numbers
/// to four significant digits.
fn short_label(p: &crate::study::Point, skip: usize) -> String {
    p.coords
        .iter()
        .enumerate()
        .skip(skip)
        .map(|(i, (k, v))| {
            if let Some(Some(label)) = p.labels.get(i) {
                return label.clone();
            }
            let key = k
                .split('+')
                .map(|part| part.rsplit('.').next().unwrap_or(part))
                .collect::<Vec<_>>()
                .join("+");
            let val = v
                .parse::<f64>()
                .map(|x| format!("{}", (x * 1e4).round() / 1e4))
                .unwrap_or_else(|_| v.clone());
            format!("{key}={val}")
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Write `vx.png`, `profile_rho.png` and `profile_ux.png` of `stats` into `dir`.
pub(crate) fn plots(dir: &Path, plan: &Plan, stats: &[PointStats]) -> Result<()> {
    // V_x against the first axis, one curve per value of the second axis.
    let xlabel = plan.axes.first().cloned().unwrap_or_else(|| "point".into());
    let mut groups: Vec<(String, Curve)> = Vec::new();
    for (p, s) in plan.points.iter().zip(stats) {
        if s.vx.n == 0 {
            continue;
        }
        let mut label = short_label(p, 1);
        if label.is_empty() {
            label = p.panel.clone().unwrap_or_default();
        }
        let x = p
            .numeric
            .first()
            .copied()
            .flatten()
            .unwrap_or(p.index as f64);
        let pos = match groups.iter().position(|(l, _)| *l == label) {
            Some(i) => i,
            None => {
                groups.push((
                    label.clone(),
                    Curve {
                        label: if label.is_empty() {
                            "V_x".into()
                        } else {
                            label.clone()
                        },
                        x: vec![],
                        y: vec![],
                        err: vec![],
                    },
                ));
                groups.len() - 1
            }
        };
        let c = &mut groups[pos].1;
        c.x.push(x);
        c.y.push(s.vx.mean);
        c.err.push(s.vx_sem());
    }
    let curves: Vec<Curve> = groups.into_iter().map(|(_, c)| c).collect();
    if !curves.is_empty() {
        plot::write_png(
            &dir.join("vx.png"),
            &format!(
                "{}: V_x +- standard error over {} seeds",
                plan.name, plan.seeds
            ),
            &xlabel,
            "V_x [m/s]",
            &curves,
        )?;
    }
    // Profiles: one picture per panel of the figure (all points when the study names none).
    let mut panels: Vec<Option<String>> = Vec::new();
    for p in &plan.points {
        if !panels.contains(&p.panel) {
            panels.push(p.panel.clone());
        }
    }
    for panel in &panels {
        let suffix = panel.as_ref().map(|p| format!("_{p}")).unwrap_or_default();
        for (name, unit, get) in [
            ("rho", "rho [1/<d>^2]", 0usize),
            ("ux", "u_x [m/s]", 1usize),
        ] {
            let curves: Vec<Curve> = plan
                .points
                .iter()
                .zip(stats)
                .filter(|(p, s)| s.vx.n > 0 && p.panel == *panel)
                .take(12)
                .map(|(p, s)| {
                    let v = if get == 0 { &s.rho } else { &s.ux };
                    Curve {
                        label: short_label(p, 0),
                        x: (0..v.len()).map(|k| k as f64 + 0.5).collect(),
                        y: v.iter()
                            .map(|r| if r.n > 0 { r.mean } else { f64::NAN })
                            .collect(),
                        err: v.iter().map(|r| r.sem()).collect(),
                    }
                })
                .collect();
            if !curves.is_empty() {
                plot::write_png(
                    &dir.join(format!("profile_{name}{suffix}.png")),
                    &format!(
                        "{}{}: {name}(z) +- standard error",
                        plan.name,
                        panel
                            .as_ref()
                            .map(|p| format!(" ({p})"))
                            .unwrap_or_default()
                    ),
                    "z above the belt [<d>]",
                    unit,
                    &curves,
                )?;
            }
        }
    }
    frames(dir, plan)
}

/// Snapshot and trajectory pictures of each point whose scene records them, from the point's
/// first run with a record: `snapshot_point_NNN.png`, `trajectory_point_NNN.png`.
fn frames(dir: &Path, plan: &Plan) -> Result<()> {
    for p in &plan.points {
        let Some(rec) = plan
            .runs
            .iter()
            .filter(|r| r.point == p.index)
            .find_map(|r| RunRecord::load(dir, r).ok().flatten())
        else {
            continue;
        };
        let d = rec.mean_diameter_m;
        let l = rec.width_m / d;
        let label = short_label(p, 0);
        if let Some(s) = rec.output.snapshots.last() {
            let speed = |k: usize| s.vx_m_s[k].hypot(s.vz_m_s[k]);
            let vmax = (0..s.x_m.len()).map(speed).fold(1e-12, f64::max);
            let n = s.x_m.len();
            let frame = plot::Frame {
                width_d: l,
                discs: (0..n)
                    .map(|k| {
                        [
                            s.x_m[k] / d,
                            s.z_m[k] / d,
                            0.5 * s.diameter_m[k] / d,
                            speed(k) / vmax,
                        ]
                    })
                    .collect(),
                arrows: (0..n)
                    .map(|k| {
                        [
                            s.x_m[k] / d,
                            s.z_m[k] / d,
                            s.vx_m_s[k] / vmax,
                            s.vz_m_s[k] / vmax,
                        ]
                    })
                    .collect(),
                paths: vec![],
                belt_z_d: Some(s.belt_z_m / d),
            };
            plot::write_frame_png(
                &dir.join(format!("snapshot_point_{:03}.png", p.index)),
                &format!(
                    "{} {label}: seed {}, cycle {}, arrows v/{vmax:.3} m/s [<d>]",
                    plan.name, rec.run.seed, s.cycle
                ),
                &frame,
            )?;
        }
        if let Some(t) = &rec.output.trajectory {
            let discs = t.x_m.first().map_or(0, Vec::len);
            let frame = plot::Frame {
                width_d: l,
                discs: vec![],
                arrows: vec![],
                paths: (0..discs)
                    .map(|k| {
                        t.x_m
                            .iter()
                            .zip(&t.z_m)
                            .map(|(x, z)| (x[k] / d, z[k] / d))
                            .collect()
                    })
                    .collect(),
                belt_z_d: t.belt_z_m.first().map(|b| b / d),
            };
            plot::write_frame_png(
                &dir.join(format!("trajectory_point_{:03}.png", p.index)),
                &format!(
                    "{} {label}: one cycle, every {} steps, seed {}",
                    plan.name, t.every_steps, rec.run.seed
                ),
                &frame,
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_stale_foreign_and_malformed_are_counted() {
        let dir = std::env::temp_dir().join(format!("beltsim-agg-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let rec = Recorder::open(&dir.join("t.rrd"), "t", None).expect("recorder");
        let tag = 77;
        let mut live = Live::new(Plan::synthetic("t", 2, 2), tag);
        let h = |run: u32, attempt: u32, seq: u64| Header {
            version: WIRE_VERSION,
            kind: KIND_PROGRESS,
            study_tag: tag,
            run_id: run,
            attempt,
            seq,
            cycle: 1,
            cycles_total: 10,
            ..Header::default()
        };
        for seq in [0, 1, 5, 6] {
            live.accept(&h(0, 0, seq), &[], &rec, &dir).expect("accept");
        }
        assert_eq!(live.counters.lost, 3);
        assert_eq!(live.counters.runs_with_gaps, 1);
        assert_eq!(live.counters.accepted, 4);
        // A replayed sequence number is not accepted twice.
        live.accept(&h(0, 0, 6), &[], &rec, &dir).expect("accept");
        assert_eq!(live.counters.malformed, 1);
        // Run 1 retried: its first attempt's messages are stale.
        live.attempt[1] = 1;
        live.accept(&h(1, 0, 0), &[], &rec, &dir).expect("accept");
        assert_eq!(live.counters.stale, 1);
        live.accept(&h(1, 1, 0), &[], &rec, &dir).expect("accept");
        assert_eq!(live.counters.accepted, 5);
        live.accept(
            &Header {
                study_tag: 78,
                ..h(1, 1, 1)
            },
            &[],
            &rec,
            &dir,
        )
        .expect("accept");
        assert_eq!(live.counters.foreign, 1);
        let block = Header {
            kind: KIND_BLOCK,
            bins: 2,
            ..h(1, 1, 1)
        };
        live.accept(&block, &[1.0, 2.0, 0.1], &rec, &dir)
            .expect("accept");
        live.accept(&block, &[-1.0, 2.0, 0.1, 0.2], &rec, &dir)
            .expect("accept");
        assert_eq!(live.counters.malformed, 3);
        live.accept(&block, &[1.0, 2.0, 0.1, 0.2], &rec, &dir)
            .expect("accept");
        assert_eq!(live.counters.accepted, 6);
        rec.finish().expect("finish");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
