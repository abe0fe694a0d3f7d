//! The coordinator: expands a study, creates its telemetry services, starts the aggregator and
//! the workers (at most `jobs` at once), supervises them (retries crashed runs with the same
//! seed), and ends the study. `--resume DIR` runs only what has no record yet.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use beltsim_telemetry::{any_alive, remove_leftovers, remove_stale, Capacity, Owner};
use serde::{Deserialize, Serialize};

use crate::aggregator;
use crate::partial::{self, Partial, Share};
use crate::results::{write_atomic, Results};
use crate::stats::{record_path, RunRecord};
use crate::study::Plan;
use crate::worker::{failure_path, EXIT_ABORTED};

/// A study that cannot start: a bad study or scene file, or a refused point (its message names
/// the file, the key and the reason).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct StudyInputError(pub String);

/// Options of `beltsim run`.
#[derive(Clone, Debug, Default)]
pub struct RunArgs {
    /// Study file (absent with `resume`).
    pub study: Option<PathBuf>,
    /// Resume the study in this folder.
    pub resume: Option<PathBuf>,
    /// Concurrent workers.
    pub jobs: usize,
    /// Output folder (default: the study's `output_dir`, else `out/<name>`).
    pub out: Option<PathBuf>,
    /// Rerun viewer URL to stream to.
    pub connect: Option<String>,
    /// Study profile (e.g. "quick").
    pub profile: Option<String>,
    /// No progress output.
    pub quiet: bool,
    /// Run only this share of the runs (a Slurm array task) and write its partial aggregate
    /// (`partials/task-NNNN.bin`) instead of `results.*`; `None`: the whole study.
    pub share: Option<Share>,
}

/// Telemetry identity of one invocation, kept in the output folder so that a resumed study can
/// clean up what a killed one left in shared memory.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct TelemetryInfo {
    prefix: String,
    tag: u64,
    pid: u32,
}

/// Outcome of a study.
#[derive(Debug)]
pub struct Outcome {
    /// Output folder.
    pub dir: PathBuf,
    /// The results.
    pub results: Results,
    /// Whether the study was interrupted (Ctrl-C).
    pub interrupted: bool,
}

fn unique_tag() -> u64 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    // SplitMix64 of time and pid: distinct across invocations.
    let mut z = t ^ (u64::from(std::process::id()) << 32) ^ 0x9E37_79B9_7F4A_7C15;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

struct Running {
    pid: u32,
    run: u32,
    attempt: u32,
}

/// A worker's exit, from its waiter thread.
struct Exit {
    pid: u32,
    status: std::io::Result<std::process::ExitStatus>,
}

/// Wait for `child` in a thread, so that the coordinator sleeps until something happens instead
/// of polling its children.
fn watch(mut child: Child, tx: std::sync::mpsc::Sender<Exit>) -> u32 {
    let pid = child.id();
    std::thread::spawn(move || {
        let status = child.wait();
        let _ = tx.send(Exit { pid, status });
    });
    pid
}

fn kill(pid: u32) {
    let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
}

struct Aggregator {
    child: Child,
    stdin: Option<ChildStdin>,
}

impl Aggregator {
    fn tell(&mut self, line: &str) {
        if let Some(s) = self.stdin.as_mut() {
            if writeln!(s, "{line}").and_then(|_| s.flush()).is_err() {
                self.stdin = None;
            }
        }
    }
}

/// Prepare the output folder and the plan (new study, or resume): `plan.json` is written once,
/// and a folder that holds another study's plan is refused.
pub fn prepare(args: &RunArgs) -> Result<(PathBuf, Plan)> {
    if let Some(dir) = &args.resume {
        let plan = crate::load_plan(dir)?;
        return Ok((dir.clone(), plan));
    }
    let study = args
        .study
        .as_ref()
        .ok_or_else(|| StudyInputError("give a study file, or --resume DIR".into()))?;
    let plan =
        Plan::load(study, args.profile.as_deref()).map_err(|e| StudyInputError(e.to_string()))?;
    let dir = args
        .out
        .clone()
        .or_else(|| Plan::default_output(study))
        .unwrap_or_else(|| PathBuf::from("out").join(&plan.name));
    std::fs::create_dir_all(dir.join("runs"))
        .with_context(|| format!("cannot create {}", dir.display()))?;
    let plan_path = dir.join(crate::PLAN_FILE);
    if plan_path.exists() {
        let old = crate::load_plan(&dir)?;
        if old.runs != plan.runs || old.points != plan.points || old.scene_file != plan.scene_file {
            return Err(StudyInputError(format!(
                "{} holds another study's results; use another --out, or --resume {} to finish it",
                dir.display(),
                dir.display()
            ))
            .into());
        }
    } else {
        write_atomic(&plan_path, &serde_json::to_vec_pretty(&plan)?)?;
    }
    Ok((dir, plan))
}

fn spawn_worker(
    exe: &Path,
    dir: &Path,
    info: &TelemetryInfo,
    run: u32,
    attempt: u32,
) -> Result<Child> {
    Command::new(exe)
        .arg("worker")
        .arg("--dir")
        .arg(dir)
        .args(["--run", &run.to_string(), "--attempt", &attempt.to_string()])
        .args(["--prefix", &info.prefix, "--tag", &info.tag.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start worker for run {run}"))
}

/// Run a study to its end.
pub fn run(args: &RunArgs) -> Result<Outcome> {
    let (dir, plan) = prepare(args)?;
    if args.share.is_some() && plan.target.is_some() {
        return Err(StudyInputError(format!(
            "{}: adaptive studies ([study.target]) decide seeds from every run of a point, so \
             they run on one machine; a share of the runs (--share, --launcher slurm) is refused",
            plan.study_file.display()
        ))
        .into());
    }
    let jobs = args.jobs.max(1);
    // What a killed earlier invocation left in shared memory.
    let info_path = partial::telemetry_path(&dir, args.share);
    let earlier: Option<TelemetryInfo> = std::fs::read_to_string(&info_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    if let Some(old) = &earlier {
        let n = remove_stale(&old.prefix).unwrap_or(0);
        if n > 0 && !args.quiet {
            eprintln!("cleaned up {n} stale telemetry nodes of an earlier run");
        }
    }
    let tag = unique_tag();
    let info = TelemetryInfo {
        prefix: format!("bs{:x}_", tag & 0xffff_ffff_ffff),
        tag,
        pid: std::process::id(),
    };
    write_atomic(&info_path, &serde_json::to_vec_pretty(&info)?)?;
    let owner = Owner::create(&info.prefix, Capacity::for_ensemble(jobs, plan.bins))
        .map_err(|e| anyhow!("{e}"))?;

    let mut queue: VecDeque<(u32, u32)> = VecDeque::new();
    let mut adaptive = Adaptive::new(&plan);
    for r in plan
        .runs
        .iter()
        .filter(|r| partial::in_share(args.share, r.id))
    {
        let _ = std::fs::remove_file(failure_path(&dir, r.id));
        if !adaptive.scheduled(&plan, r.id) {
            continue;
        }
        match RunRecord::load(&dir, r) {
            Ok(Some(_)) => {}
            Ok(None) => {
                queue.push_back((r.id, 0));
                adaptive.outstanding[r.point as usize] += 1;
            }
            Err(e) => {
                eprintln!("warning: {e:#}; the run is redone");
                let _ = std::fs::remove_file(record_path(&dir, r.id));
                queue.push_back((r.id, 0));
                adaptive.outstanding[r.point as usize] += 1;
            }
        }
    }
    let started = Instant::now();
    // Points whose scheduled runs are all done already (a resumed adaptive study).
    for p in 0..plan.points.len() {
        if adaptive.outstanding[p] == 0 {
            for run in adaptive.settle_point(&dir, &plan, p, started) {
                queue.push_back((run, 0));
            }
        }
    }

    let exe = std::env::current_exe().context("cannot find the beltsim executable")?;
    let mut agg_cmd = Command::new(&exe);
    agg_cmd.arg("aggregator").arg("--dir").arg(&dir).args([
        "--prefix",
        &info.prefix,
        "--tag",
        &info.tag.to_string(),
    ]);
    if let Some(c) = &args.connect {
        agg_cmd.args(["--connect", c]);
    }
    if args.quiet {
        agg_cmd.arg("--quiet");
    }
    if let Some(s) = args.share {
        agg_cmd.args(["--share", &s.to_string()]);
    }
    let mut child = agg_cmd
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("cannot start the aggregator")?;
    // Wait until the aggregator subscribes: messages sent before would be lost.
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| anyhow!("aggregator stdout"))?;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let ok = BufReader::new(stdout).read_line(&mut line).is_ok() && line.trim() == "ready";
        let _ = ready_tx.send(ok);
    });
    let ready = ready_rx
        .recv_timeout(Duration::from_secs(60))
        .unwrap_or(false);
    let stdin = child.stdin.take();
    let mut agg = Aggregator { child, stdin };
    if !ready {
        let _ = agg.child.kill();
        bail!("the aggregator did not start");
    }

    let mut running: Vec<Running> = Vec::new();
    let mut failed: Vec<u32> = Vec::new();
    let mut interrupted = false;
    let (exit_tx, exits) = std::sync::mpsc::channel::<Exit>();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < jobs {
            let Some((run, attempt)) = queue.pop_front() else {
                break;
            };
            agg.tell(&format!("start {run} {attempt}"));
            let child = spawn_worker(&exe, &dir, &info, run, attempt)?;
            let pid = watch(child, exit_tx.clone());
            running.push(Running { pid, run, attempt });
        }
        // Sleep until a worker ends (at most 100 ms), then look for Ctrl-C / SIGTERM.
        let exit = exits.recv_timeout(Duration::from_millis(100)).ok();
        if !owner.wait(Duration::ZERO) {
            interrupted = true;
            break;
        }
        let Some(Exit { pid, status }) = exit else {
            continue;
        };
        let status = status.context("waiting for a worker")?;
        let Some(k) = running.iter().position(|r| r.pid == pid) else {
            continue;
        };
        let Running { run, attempt, .. } = running.swap_remove(k);
        let spec = &plan.runs[run as usize];
        let has_record = matches!(RunRecord::load(&dir, spec), Ok(Some(_)));
        let mut ended = true;
        if status.success() && has_record {
            agg.tell(&format!("finished {run}"));
        } else if status.code() == Some(EXIT_ABORTED) {
            failed.push(run);
            agg.tell(&format!("failed {run}"));
        } else {
            owner.cleanup_dead();
            if attempt < plan.retries {
                if !args.quiet {
                    eprintln!(
                        "run {run} (point {}, seed {}) ended with {status}; retrying ({}/{})",
                        spec.point,
                        spec.seed,
                        attempt + 1,
                        plan.retries
                    );
                }
                queue.push_front((run, attempt + 1));
                ended = false;
            } else {
                eprintln!(
                    "run {run} ended with {status} after {} retries; reported failed",
                    plan.retries
                );
                let _ = std::fs::write(
                    failure_path(&dir, run),
                    format!("run {run}: worker ended with {status} on every attempt\n"),
                );
                failed.push(run);
                agg.tell(&format!("failed {run}"));
            }
        }
        if ended {
            let p = spec.point as usize;
            adaptive.outstanding[p] = adaptive.outstanding[p].saturating_sub(1);
            if adaptive.outstanding[p] == 0 {
                for r in adaptive.settle_point(&dir, &plan, p, started) {
                    queue.push_back((r, 0));
                }
            }
        }
    }
    if interrupted {
        eprintln!(
            "interrupted: stopping the workers; `beltsim run --resume {}` finishes the study",
            dir.display()
        );
        for r in &running {
            kill(r.pid);
        }
        for _ in &running {
            let _ = exits.recv_timeout(Duration::from_secs(5));
        }
        owner.cleanup_dead();
    }
    let skipped = adaptive.write(&dir, &plan, started, interrupted, args.quiet)?;
    for r in &skipped {
        agg.tell(&format!("skip {r}"));
    }
    agg.tell("done");
    agg.stdin = None;
    let status = agg.child.wait().context("waiting for the aggregator")?;
    drop(owner);
    remove_leftovers(&info.prefix);
    // An earlier, killed invocation's files go once none of its processes is left (its
    // aggregator may still have been finishing when this one started).
    if let Some(old) = &earlier {
        let _ = remove_stale(&old.prefix);
        if !old_alive(old.pid) && !any_alive(&old.prefix) {
            remove_leftovers(&old.prefix);
        }
    }
    failed.sort_unstable();
    // The aggregator wrote the results (it was told of every failed run); only if it did not,
    // they are computed here from the same records.
    let results = if let Some(share) = args.share {
        // A share's aggregator wrote its partial aggregate, not the results.
        let p = match status.success() {
            true => Partial::load(&partial::partial_path(&dir, share.index))?,
            false => {
                eprintln!("warning: the aggregator ended with {status}; computing the partial aggregate from the run records");
                Partial::write(&dir, &plan, share, failed.clone(), None)?
            }
        };
        p.to_results(&plan, &dir)?
    } else if status.success() {
        crate::results::read(&dir)?
    } else {
        eprintln!("warning: the aggregator ended with {status}; computing the results from the run records");
        aggregator::write_results(&dir, &plan, failed.clone(), &skipped, None)?
    };
    if !args.quiet {
        eprintln!(
            "study {} finished in {:.1} s",
            plan.name,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(Outcome {
        dir,
        results,
        interrupted,
    })
}

/// Whether the coordinator of an earlier invocation still runs (its pid names a beltsim process).
fn old_alive(pid: u32) -> bool {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|c| String::from_utf8_lossy(&c).contains("beltsim"))
        .unwrap_or(false)
}

/// What an adaptive study decided for each point, in `adaptive.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AdaptivePoint {
    /// Point.
    pub point: u32,
    /// Seeds scheduled in the end.
    pub seeds: u32,
    /// Runs with a record.
    pub runs_done: u32,
    /// V_x mean and its standard error across seeds (m/s).
    pub vx_m_s: f64,
    /// Standard error of V_x (m/s).
    pub vx_sem_m_s: f64,
    /// Largest standard error of rho over the bins (1/`<d>`^2).
    pub rho_sem_max_per_d2: f64,
    /// Whether every target is met.
    pub met: bool,
    /// Why the point stopped: "target met", "max_seeds", "budget", "interrupted".
    pub reason: String,
}

/// `adaptive.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AdaptiveReport {
    /// The targets.
    pub target: crate::study::Target,
    /// Per point.
    pub points: Vec<AdaptivePoint>,
    /// Runs scheduled and done, and the runs left out (not needed).
    pub runs_done: u32,
    /// Runs of the plan not run (their points met the target or stopped).
    pub skipped_runs: Vec<u32>,
    /// Core-seconds the runs took (sum of their wall times) and the study's wall time (s).
    pub core_s: f64,
    /// Wall time of this invocation (s).
    pub wall_s: f64,
}

/// Path of the adaptive report.
pub fn adaptive_path(dir: &Path) -> PathBuf {
    dir.join("adaptive.json")
}

/// Per-point state of an adaptive study (inert for a fixed one: every run is scheduled).
struct Adaptive {
    per_point: u32,
    goal: Vec<u32>,
    outstanding: Vec<u32>,
    reason: Vec<Option<String>>,
    /// The statistics and core-seconds of each point's last decision, reused by the report.
    decided: Vec<Option<(crate::stats::PointStats, f64)>>,
}

impl Adaptive {
    fn new(plan: &Plan) -> Self {
        let per_point = plan.runs_per_point();
        let start = if plan.target.is_some() {
            plan.seeds
        } else {
            per_point
        };
        Self {
            per_point,
            goal: vec![start; plan.points.len()],
            outstanding: vec![0; plan.points.len()],
            reason: vec![None; plan.points.len()],
            decided: vec![None; plan.points.len()],
        }
    }

    /// The runs of point `p` (run ids are point-major: `p * per_point + k`).
    fn runs_of<'a>(&self, plan: &'a Plan, p: usize) -> &'a [crate::study::RunSpec] {
        let per = self.per_point as usize;
        &plan.runs[p * per..(p + 1) * per]
    }

    fn scheduled(&self, plan: &Plan, run: u32) -> bool {
        let r = &plan.runs[run as usize];
        run % self.per_point < self.goal[r.point as usize]
    }

    fn stats(&self, dir: &Path, plan: &Plan, p: usize) -> (crate::stats::PointStats, f64) {
        let mut s = crate::stats::PointStats::default();
        let mut core = 0.0;
        for r in self.runs_of(plan, p) {
            if let Ok(Some(rec)) = RunRecord::load(dir, r) {
                core += rec.wall_time_s;
                s.add(&rec);
            }
        }
        (s, core)
    }

    fn rho_sem_max(s: &crate::stats::PointStats) -> f64 {
        s.rho
            .iter()
            .filter(|r| r.n >= 2)
            .map(|r| r.sem())
            .fold(f64::NAN, f64::max)
    }

    fn met(plan: &Plan, s: &crate::stats::PointStats) -> bool {
        let Some(t) = &plan.target else {
            return true;
        };
        let vx_ok = t.vx_sem_m_s.is_none_or(|v| s.vx.n >= 2 && s.vx_sem() <= v);
        let rho_ok = t
            .rho_sem_per_d2
            .is_none_or(|v| s.vx.n >= 2 && Self::rho_sem_max(s) <= v);
        vx_ok && rho_ok
    }

    /// All scheduled runs of point `p` have ended: decide whether it needs more seeds, and
    /// return the runs to start (those without a record).
    fn settle_point(&mut self, dir: &Path, plan: &Plan, p: usize, started: Instant) -> Vec<u32> {
        let Some(t) = &plan.target else {
            return Vec::new();
        };
        loop {
            let (s, core) = self.stats(dir, plan, p);
            let met = Self::met(plan, &s);
            self.decided[p] = Some((s, core));
            if met {
                self.reason[p] = Some("target met".into());
                return Vec::new();
            }
            if self.goal[p] >= self.per_point {
                self.reason[p] = Some("max_seeds".into());
                return Vec::new();
            }
            if t.budget_s
                .is_some_and(|b| started.elapsed().as_secs_f64() >= b)
            {
                self.reason[p] = Some("budget".into());
                return Vec::new();
            }
            let from = self.goal[p] as usize;
            self.goal[p] = (2 * self.goal[p]).min(self.per_point);
            let new: Vec<u32> = self.runs_of(plan, p)[from..self.goal[p] as usize]
                .iter()
                .filter(|r| !matches!(RunRecord::load(dir, r), Ok(Some(_))))
                .map(|r| r.id)
                .collect();
            if !new.is_empty() {
                self.outstanding[p] += new.len() as u32;
                self.reason[p] = None;
                return new;
            }
        }
    }

    /// Write `adaptive.json` and print a summary; returns the runs left out.
    fn write(
        &self,
        dir: &Path,
        plan: &Plan,
        started: Instant,
        interrupted: bool,
        quiet: bool,
    ) -> Result<Vec<u32>> {
        let Some(target) = &plan.target else {
            return Ok(Vec::new());
        };
        let mut points = Vec::new();
        let mut core_s = 0.0;
        let mut runs_done = 0;
        for p in 0..plan.points.len() {
            // A decided point's records have not changed since its decision.
            let (s, core) = match (&self.reason[p], &self.decided[p]) {
                (Some(_), Some(d)) => d.clone(),
                _ => self.stats(dir, plan, p),
            };
            core_s += core;
            runs_done += s.vx.n as u32;
            points.push(AdaptivePoint {
                point: p as u32,
                seeds: self.goal[p],
                runs_done: s.vx.n as u32,
                vx_m_s: s.vx.mean,
                vx_sem_m_s: s.vx_sem(),
                rho_sem_max_per_d2: Self::rho_sem_max(&s),
                met: Self::met(plan, &s),
                reason: self.reason[p].clone().unwrap_or_else(|| {
                    if interrupted {
                        "interrupted".into()
                    } else {
                        "unfinished".into()
                    }
                }),
            });
        }
        let skipped: Vec<u32> = plan
            .runs
            .iter()
            .filter(|r| !self.scheduled(plan, r.id))
            .map(|r| r.id)
            .collect();
        let report = AdaptiveReport {
            target: target.clone(),
            points,
            runs_done,
            skipped_runs: skipped.clone(),
            core_s,
            wall_s: started.elapsed().as_secs_f64(),
        };
        write_atomic(&adaptive_path(dir), &serde_json::to_vec_pretty(&report)?)?;
        if !quiet {
            let met = report.points.iter().filter(|p| p.met).count();
            eprintln!(
                "adaptive: {met}/{} points met the target; {} runs ({:.0} core-s), {} runs not needed",
                report.points.len(),
                report.runs_done,
                report.core_s,
                skipped.len()
            );
            for p in report.points.iter().filter(|p| !p.met) {
                eprintln!(
                    "  point {} ({}): sem V_x {:.2e} m/s with {} seeds: {}",
                    p.point,
                    crate::study::describe(&plan.points[p.point as usize]),
                    p.vx_sem_m_s,
                    p.runs_done,
                    p.reason
                );
            }
        }
        Ok(skipped)
    }
}
