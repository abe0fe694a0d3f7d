//! The aggregator's live state: which attempt of each run is current, the sequence numbers
//! seen (so that losses are counted), each run's progress, the runs running, done, failed and
//! skipped, and the counters; every accepted message is logged to the recording at a bounded
//! rate, and every run's state (fraction done, failed, retries) when the aggregator asks.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Result;
use beltsim_output::progress::Row;
use beltsim_output::record::RunRecord;
use beltsim_output::recorder::Recorder;
use beltsim_output::study_log::StudyLog;
use beltsim_study::Plan;
use beltsim_telemetry::{
    validate, Counters, Header, Rejection, KIND_BLOCK, KIND_FINAL, KIND_PROGRESS,
};

use crate::command::{Command, Heartbeat};

/// A run's progress and diagnostics go to the recording at most this often (every message is
/// still validated and counted): the recording is for people, and a log call costs tens of
/// microseconds, which would cap the aggregator far below the message rate it must sustain.
const LOG_PERIOD: Duration = Duration::from_millis(100);

/// Every run's state (one bar chart of all runs) goes to the recording at most this often.
const RUNS_PERIOD: Duration = Duration::from_secs(2);

/// The aggregator's live state (public for the throughput benchmark).
#[derive(Debug)]
pub struct Live {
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
    pub(crate) counters: Counters,
    /// Last recording time of each run's block diagnostics.
    last_logged: Vec<Option<Instant>>,
    /// The recording's statistics of the finished runs.
    log: StudyLog,
    /// When every run's state last went to the recording.
    runs_logged: Option<Instant>,
    /// Runs heard from since [`Live::take_heartbeats`] was last called, with their latest
    /// message.
    heard: BTreeMap<u32, Heartbeat>,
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
            counters: Counters::default(),
            last_logged: vec![None; n],
            log: StudyLog::new(plan),
            runs_logged: None,
            heard: BTreeMap::new(),
        }
    }

    /// The counters so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    fn due(&mut self, run: u32) -> bool {
        let slot = &mut self.last_logged[run as usize];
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
        if let Err(why) = validate(h, payload, self.tag, self.attempt.len()) {
            self.counters.reject(why);
            return Ok(());
        }
        let run = h.run_id;
        if h.attempt != self.attempt[run as usize] {
            self.counters.reject(Rejection::Stale);
            return Ok(());
        }
        let next = self.next_seq.entry((run, h.attempt)).or_insert(0);
        if h.seq < *next {
            self.counters.reject(Rejection::Malformed);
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
        // What the coordinator's watchdog hears of the run: its latest accepted message.
        self.heard.insert(
            run,
            Heartbeat {
                run,
                attempt: h.attempt,
                cycle: h.cycle,
                sim_time_s: h.sim_time_s,
            },
        );
        match h.kind {
            KIND_PROGRESS => {
                let f = h.cycle as f64 / h.cycles_total.max(1) as f64;
                self.fraction[run as usize] = f;
            }
            KIND_BLOCK => {
                let f = h.cycle as f64 / h.cycles_total.max(1) as f64;
                self.fraction[run as usize] = f.max(self.fraction[run as usize]);
                // The first block of a run is always recorded; later ones at most every
                // LOG_PERIOD.
                if self.due(run) || h.block_index == 0 {
                    rec.block(run, h.sim_time_s, h.kinetic, h.max_overlap)?;
                }
            }
            KIND_FINAL => self.finish_run(run, rec, dir)?,
            _ => {}
        }
        Ok(())
    }

    /// A run ended: its record is the authority.
    pub(crate) fn finish_run(&mut self, run: u32, rec: &Recorder, dir: &Path) -> Result<()> {
        if self.done.contains(&run) {
            return Ok(());
        }
        let spec = self.log.plan().runs[run as usize].clone();
        let Some(r) = RunRecord::load(dir, &spec)? else {
            return Ok(());
        };
        self.done.insert(run);
        self.running.remove(&run);
        self.fraction[run as usize] = 1.0;
        self.log.run_finished(&r, rec)
    }

    /// Take a command of the coordinator.
    pub(crate) fn command(&mut self, cmd: Command, rec: &Recorder, dir: &Path) -> Result<()> {
        let n = self.attempt.len();
        match cmd {
            Command::Start { run, attempt } => {
                let r = run as usize;
                if r < n {
                    self.attempt[r] = attempt;
                    self.fraction[r] = 0.0;
                    self.started[r] = Some(Instant::now());
                    self.running.insert(run);
                }
            }
            Command::Failed { run } => {
                self.running.remove(&run);
                if (run as usize) < n && !self.done.contains(&run) && self.failed.insert(run) {
                    let point = self.log.plan().runs[run as usize].point;
                    self.log.run_ended(point, rec)?;
                }
            }
            // The coordinator saw the worker exit cleanly: take its record even if the final
            // message was lost.
            Command::Finished { run } => {
                if (run as usize) < n {
                    self.finish_run(run, rec, dir)?;
                }
            }
            Command::Skip { run } => {
                if (run as usize) < n && !self.done.contains(&run) && self.skipped.insert(run) {
                    let point = self.log.plan().runs[run as usize].point;
                    self.log.run_ended(point, rec)?;
                }
            }
            Command::Done => {}
        }
        Ok(())
    }

    /// The runs heard from since the last call, in run order, each with its latest message.
    pub(crate) fn take_heartbeats(&mut self) -> Vec<Heartbeat> {
        std::mem::take(&mut self.heard).into_values().collect()
    }

    /// Run `run` belongs to another share: the recording's points complete without it.
    pub(crate) fn outside_share(&mut self, run: u32, rec: &Recorder) -> Result<()> {
        match self.log.plan().runs.get(run as usize) {
            Some(spec) => {
                let point = spec.point;
                self.log.run_ended(point, rec)
            }
            None => Ok(()),
        }
    }

    /// Every run's state to the recording (fraction done, failed, retries), at most every
    /// [`RUNS_PERIOD`].
    pub(crate) fn log_runs(&mut self, rec: &Recorder) -> Result<()> {
        if self.runs_logged.is_some_and(|t| t.elapsed() < RUNS_PERIOD) {
            return Ok(());
        }
        self.runs_logged = Some(Instant::now());
        self.write_runs(rec)
    }

    fn write_runs(&self, rec: &Recorder) -> Result<()> {
        let failed: Vec<bool> = (0..self.attempt.len() as u32)
            .map(|r| self.failed.contains(&r))
            .collect();
        rec.runs(&self.fraction, &failed, &self.attempt)
    }

    /// The study ended: the points not yet in the recording (some of their runs never ended)
    /// and every run's final state.
    pub(crate) fn finish_log(&mut self, rec: &Recorder) -> Result<()> {
        self.log.finish(rec)?;
        self.write_runs(rec)
    }

    /// Runs done and failed so far.
    pub(crate) fn ended(&self) -> (usize, usize) {
        (self.done.len(), self.failed.len())
    }

    /// The failed runs, sorted.
    pub(crate) fn failed(&self) -> Vec<u32> {
        let mut v: Vec<u32> = self.failed.iter().copied().collect();
        v.sort_unstable();
        v
    }

    /// The runs an adaptive study did not need, sorted.
    pub(crate) fn skipped(&self) -> Vec<u32> {
        let mut v: Vec<u32> = self.skipped.iter().copied().collect();
        v.sort_unstable();
        v
    }

    /// The plan.
    pub(crate) fn plan(&self) -> &Plan {
        self.log.plan()
    }

    /// One progress row per running run, in run order.
    pub(crate) fn rows(&self) -> Vec<Row> {
        let mut running: Vec<u32> = self.running.iter().copied().collect();
        running.sort_unstable();
        running
            .iter()
            .map(|&r| {
                let spec = &self.log.plan().runs[r as usize];
                Row {
                    label: format!("run {r} (point {}, seed {})", spec.point, spec.seed),
                    fraction: self.fraction[r as usize],
                    elapsed_s: self.started[r as usize].map_or(0.0, |t| t.elapsed().as_secs_f64()),
                }
            })
            .collect()
    }

    pub(crate) fn status(&self) -> (f64, String) {
        let total = (self.log.plan().runs.len() - self.skipped.len()).max(1) as f64;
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
                self.log.plan().runs.len() - self.skipped.len(),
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

#[cfg(test)]
mod tests {
    use super::*;
    use beltsim_telemetry::WIRE_VERSION;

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
