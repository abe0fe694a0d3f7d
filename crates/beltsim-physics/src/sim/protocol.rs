//! The pieces of the run protocol on a [`Simulation`]: settling with the belt at rest, a sample
//! of the averaging window, a snapshot, a trajectory frame, and what a run reports while it goes
//! and at its end. The sequence (settle, shake through the transient, average in blocks of
//! whole cycles) is the resumable [`Run`] of `sim/run.rs`.

use serde::{Deserialize, Serialize};

use super::{Simulation, Variant};
use crate::error::{Abort, Phase};
use crate::ledger::EnergyLedger;
use crate::observe::{Block, Series, Snapshot, Trajectory};

/// How settling ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SettleOutcome {
    /// Whether the mean squared velocity dropped below the threshold.
    pub settled: bool,
    /// Steps spent settling.
    pub steps: u64,
    /// Time spent settling (s).
    pub time_s: f64,
    /// Mean squared velocity per disc at the end (m^2/s^2).
    pub mean_sq_velocity_m2_s2: f64,
}

/// Progress report, sent once per belt cycle while shaking and about as often while settling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Current phase.
    pub phase: Phase,
    /// Shaking cycles done (0 while settling).
    pub cycle: u64,
    /// Shaking cycles in the run (transient and averaging window).
    pub cycles_total: u64,
    /// Simulated time in the phase (s).
    pub time_s: f64,
    /// Mean squared velocity per disc (m^2/s^2).
    pub mean_sq_velocity_m2_s2: f64,
}

/// What a run reports while it goes: progress about once per belt cycle, and each block of the
/// averaging window as soon as it is complete.
#[derive(Clone, Copy, Debug)]
pub enum Event<'a> {
    /// Progress.
    Progress(&'a Progress),
    /// Block `index` of the averaging window is complete.
    Block {
        /// Index in the averaging window.
        index: usize,
        /// The block.
        block: &'a Block,
    },
}

/// Everything a finished run produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunOutput {
    /// Kernel variant that ran.
    pub variant: Variant,
    /// Time step (s).
    pub dt_s: f64,
    /// Steps per belt cycle.
    pub steps_per_cycle: u64,
    /// Settling.
    pub settle: SettleOutcome,
    /// Blocks of the averaging window, in order.
    pub blocks: Vec<Block>,
    /// Per-sample series of the shaking phase.
    pub series: Series,
    /// One cycle of trajectories, if requested.
    pub trajectory: Option<Trajectory>,
    /// Snapshots, if requested.
    pub snapshots: Vec<Snapshot>,
    /// Energy ledger of the shaking phase.
    pub energy: EnergyLedger,
    /// Largest overlap / smaller diameter in the shaking phase (dimensionless).
    pub max_overlap: f64,
    /// Neighbour-list builds.
    pub list_builds: u64,
    /// Steps in all (settling and shaking).
    pub steps: u64,
}

/// Where settling stands between two chunks: what its end test and its progress reports need.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct SettleCursor {
    /// Settling steps since the last progress report.
    since_report: u64,
    /// Mean squared velocity per disc at the last test (at the start: the discs' own, 0 for a
    /// bed placed at rest) (m^2/s^2).
    last_mean_sq_velocity_m2_s2: f64,
}

impl Simulation {
    /// Let the discs fall with the belt at rest, at settling's time step
    /// ([`crate::SettleStep`]), until the mean squared velocity per disc is below the threshold
    /// and no longer rising, or the time limit is reached.
    pub fn settle(&mut self, observer: &mut dyn FnMut(Event<'_>)) -> Result<SettleOutcome, Abort> {
        let mut cursor = self.begin_settling();
        loop {
            if let Some(outcome) = self.settle_until_report(&mut cursor, observer)? {
                return Ok(outcome);
            }
        }
    }

    /// Enter the settling phase: the belt at rest, settling's scheme and time step; returns the
    /// cursor of its start.
    pub(super) fn begin_settling(&mut self) -> SettleCursor {
        self.phase = Phase::Settle;
        self.belt_on = false;
        self.switch_scheme(self.stability.settle_scheme);
        if self.rescale_time_step(self.stability.settle_dt_s) {
            self.reset_ledger();
        }
        SettleCursor {
            since_report: 0,
            last_mean_sq_velocity_m2_s2: self.mean_sq_velocity(),
        }
    }

    /// Settle in chunks of a sampling interval's steps until a progress report is due (every
    /// belt cycle's steps; `None`, a point where a run can be checkpointed) or settling has
    /// ended.
    ///
    /// The bed has settled when, after a chunk, the mean squared velocity per disc is below the
    /// threshold and not above its value after the chunk before: discs released at rest from
    /// the placement lattice speed up as they fall (`<v^2> = (g t)^2`, below 1e-6 m^2/s^2 for
    /// the first 0.1 ms at g = 10 m/s^2), and a test of the threshold alone would stop them in
    /// the air where a chunk is shorter than that (above 100 Hz at the run's step).
    pub(super) fn settle_until_report(
        &mut self,
        cursor: &mut SettleCursor,
        observer: &mut dyn FnMut(Event<'_>),
    ) -> Result<Option<SettleOutcome>, Abort> {
        let chunk = self.steps_per_sample();
        let max_steps = (self.protocol.settle_max_s / self.dt).ceil() as u64;
        loop {
            self.advance(chunk)?;
            self.check()?;
            let mean_sq_velocity = self.mean_sq_velocity();
            cursor.since_report += chunk;
            let report = cursor.since_report >= self.steps_per_cycle;
            if report {
                cursor.since_report = 0;
                observer(Event::Progress(&Progress {
                    phase: Phase::Settle,
                    cycle: 0,
                    cycles_total: self.protocol.transient_cycles + self.protocol.average_cycles,
                    time_s: self.time_s(),
                    mean_sq_velocity_m2_s2: mean_sq_velocity,
                }));
            }
            let settled = mean_sq_velocity < self.protocol.settle_threshold_m2_s2
                && mean_sq_velocity <= cursor.last_mean_sq_velocity_m2_s2;
            cursor.last_mean_sq_velocity_m2_s2 = mean_sq_velocity;
            if settled || self.step >= max_steps {
                return Ok(Some(SettleOutcome {
                    settled,
                    steps: self.step,
                    time_s: self.time_s(),
                    mean_sq_velocity_m2_s2: mean_sq_velocity,
                }));
            }
            if report {
                return Ok(None);
            }
        }
    }

    /// Take a sample into `block` (in the averaging window) and `series`, after checking the
    /// guards.
    pub(super) fn sample(
        &mut self,
        block: Option<&mut Block>,
        series: &mut Series,
    ) -> Result<(), Abort> {
        let (rel, ke) = self.check_with_kinetic()?;
        let inv_dt = 1.0 / self.dt;
        let (_, belt_z) = self.belt_position();
        let n = self.n();
        let mut vx_sum = 0.0;
        let mut px = 0.0;
        for i in 0..n {
            let vx = self.xs.r[1][i] * inv_dt;
            vx_sum += vx;
            px += self.mass[i] * vx;
        }
        let vx_mean = vx_sum / n.max(1) as f64;
        series.time_s.push(self.time_s());
        series.vx_m_s.push(vx_mean);
        series.kinetic.push(ke);
        series.momentum_x.push(px);
        series.energy_residual.push(rel);
        if let Some(b) = block {
            let inv_bin_width = 1.0 / self.protocol.recording.bin_width_m;
            let bins = b.count.len();
            for i in 0..n {
                // Height above the belt in bins.
                let height = (self.zs.r[0][i] - belt_z) * inv_bin_width;
                if height < 0.0 {
                    b.below += 1;
                } else if (height as usize) < bins {
                    let k = height as usize;
                    b.count[k] += 1.0;
                    b.vx_bin_sum_m_s[k] += self.xs.r[1][i] * inv_dt;
                } else {
                    b.above += 1;
                }
            }
            b.samples += 1;
            b.vx_sum_m_s += vx_mean;
            b.kinetic_sum += ke;
            if self.last_tally.belt_contacts == 0 {
                b.airborne_samples += 1;
            }
        }
        Ok(())
    }

    /// Positions, velocities and diameters now, discs in their original order.
    pub(super) fn snapshot(&self, cycle: u64) -> Snapshot {
        let n = self.n();
        let mut s = Snapshot {
            cycle,
            time_s: self.time_s(),
            belt_x_m: self.belt_position().0,
            belt_z_m: self.belt_position().1,
            x_m: vec![0.0; n],
            z_m: vec![0.0; n],
            vx_m_s: vec![0.0; n],
            vz_m_s: vec![0.0; n],
            diameter_m: vec![0.0; n],
        };
        let inv_dt = 1.0 / self.dt;
        for i in 0..n {
            let disc = self.id[i] as usize;
            s.x_m[disc] = self.xs.r[0][i].rem_euclid(self.model.width_m);
            s.z_m[disc] = self.zs.r[0][i];
            s.vx_m_s[disc] = self.xs.r[1][i] * inv_dt;
            s.vz_m_s[disc] = self.zs.r[1][i] * inv_dt;
            s.diameter_m[disc] = self.diameter[i];
        }
        s
    }

    /// Append the current (unwrapped) positions to `t`.
    pub(super) fn trajectory_frame(&self, t: &mut Trajectory) {
        let n = self.n();
        let mut x = vec![0.0; n];
        let mut z = vec![0.0; n];
        for i in 0..n {
            let disc = self.id[i] as usize;
            x[disc] = self.xs.r[0][i] + self.image[i] as f64 * self.model.width_m;
            z[disc] = self.zs.r[0][i];
        }
        t.time_s.push(self.time_s());
        t.belt_z_m.push(self.belt_position().1);
        t.x_m.push(x);
        t.z_m.push(z);
    }
}
