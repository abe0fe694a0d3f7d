//! The protocol as a resumable machine: settle, shake through the transient, average over the
//! window in blocks of whole cycles, with samples, snapshots and one cycle of trajectories on
//! the way.
//!
//! A [`Run`] advances from one boundary to the next ([`Run::proceed`]): a progress report while
//! settling (about once per belt cycle), the start of every shaking cycle. At a boundary its
//! whole state, the simulation's and the protocol's (series, blocks, snapshots, trajectory, the
//! block under way), is a value ([`Run::checkpoint`]); a run set up again from the same scene
//! and given that value ([`Run::resume`]) takes exactly the steps the first one would have
//! taken, so its output is the same to the bit.

use serde::{Deserialize, Serialize};

use super::protocol::{Event, Progress, RunOutput, SettleCursor, SettleOutcome};
use super::state::SimState;
use super::Simulation;
use crate::error::{Abort, Phase};
use crate::observe::{Block, Series, Snapshot, Trajectory};

/// Where a run stands, at a boundary.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Settling; `step` steps done.
    Settling {
        /// Steps of settling done.
        step: u64,
    },
    /// Shaking; cycle `cycle` is next (cycles `0..transient` are the transient).
    Shaking {
        /// Next shaking cycle.
        cycle: u64,
    },
    /// Every cycle done; [`Run::finish`] gives the output.
    Done,
}

/// The protocol's own state: what the run has gathered, and where it is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Where the run is.
    stage: Stage,
    /// Where settling stands.
    settling: SettleCursor,
    /// How settling ended (once it has).
    settle: Option<SettleOutcome>,
    /// Samples of the shaking phase.
    series: Series,
    /// Completed blocks.
    blocks: Vec<Block>,
    /// Snapshots taken.
    snapshots: Vec<Snapshot>,
    /// The recorded cycle of trajectories.
    trajectory: Option<Trajectory>,
    /// The block under way.
    block: Option<Block>,
    /// Belt work and dissipation of the ledger at the start of the block under way.
    block_energy: (f64, f64),
}

/// A run's state at a boundary: the simulation's and the protocol's. Serialisable; what it
/// belongs to (the scene, the seed) is for the caller to record and check.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunCheckpoint {
    /// The simulation's mutable state.
    pub sim: SimState,
    /// The protocol's state.
    pub run: RunState,
}

impl RunCheckpoint {
    /// Where the run stood.
    pub fn stage(&self) -> Stage {
        self.run.stage
    }
    /// Steps simulated up to it, settling and shaking.
    pub fn total_steps(&self) -> u64 {
        self.sim.total_steps()
    }
    /// The blocks completed up to it.
    pub fn blocks(&self) -> &[Block] {
        &self.run.blocks
    }
}

/// A run in progress.
#[derive(Clone, Debug)]
pub struct Run {
    sim: Simulation,
    state: RunState,
}

impl Run {
    /// A run about to settle, from a freshly set-up simulation.
    pub fn new(mut sim: Simulation) -> Self {
        let settling = sim.begin_settling();
        Self {
            sim,
            state: RunState {
                stage: Stage::Settling { step: 0 },
                settling,
                settle: None,
                series: Series::default(),
                blocks: Vec::new(),
                snapshots: Vec::new(),
                trajectory: None,
                block: None,
                block_energy: (0.0, 0.0),
            },
        }
    }

    /// Continue from `checkpoint` on `sim`, a simulation set up again from the scene of the
    /// checkpointed run (the caller checks that it is that scene). Says why a checkpoint does
    /// not fit the simulation.
    pub fn resume(mut sim: Simulation, checkpoint: RunCheckpoint) -> Result<Self, String> {
        sim.restore(checkpoint.sim)?;
        let total = sim.protocol.transient_cycles + sim.protocol.average_cycles;
        match checkpoint.run.stage {
            Stage::Shaking { cycle } if cycle > total => {
                return Err(format!("cycle {cycle} is past the run's {total} cycles"));
            }
            Stage::Shaking { .. } if !sim.belt_on => {
                return Err("a shaking stage with the belt at rest".into());
            }
            Stage::Settling { .. } if sim.belt_on => {
                return Err("a settling stage with the belt moving".into());
            }
            // The state was saved at settling's time step, with settling's scheme.
            Stage::Settling { .. } => {
                sim.scheme = sim.stability.settle_scheme;
                sim.set_time_step_constants(sim.stability.settle_dt_s);
            }
            _ => {}
        }
        Ok(Self {
            sim,
            state: checkpoint.run,
        })
    }

    /// The state now, at a boundary.
    pub fn checkpoint(&self) -> RunCheckpoint {
        RunCheckpoint {
            sim: self.sim.state(),
            run: self.state.clone(),
        }
    }

    /// Where the run stands.
    pub fn stage(&self) -> Stage {
        self.state.stage
    }

    /// Steps simulated so far, settling and shaking.
    pub fn total_steps(&self) -> u64 {
        self.sim.total_steps
    }

    /// The blocks completed so far.
    pub fn blocks(&self) -> &[Block] {
        &self.state.blocks
    }

    /// The simulation.
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// Advance to the next boundary; `observer` hears of progress and completed blocks on the
    /// way. Returns the stage reached.
    pub fn proceed(&mut self, observer: &mut dyn FnMut(Event<'_>)) -> Result<Stage, Abort> {
        match self.state.stage {
            Stage::Settling { .. } => {
                let sim = &mut self.sim;
                match sim.settle_until_report(&mut self.state.settling, observer)? {
                    None => self.state.stage = Stage::Settling { step: sim.step },
                    Some(outcome) => {
                        self.state.settle = Some(outcome);
                        self.start_shaking();
                    }
                }
            }
            Stage::Shaking { cycle } => {
                self.cycle(cycle, observer)?;
                self.state.stage = Stage::Shaking { cycle: cycle + 1 };
                self.end_if_done()?;
            }
            Stage::Done => {}
        }
        Ok(self.state.stage)
    }

    /// Run to the end and give the output.
    pub fn finish(mut self, observer: &mut dyn FnMut(Event<'_>)) -> Result<RunOutput, Abort> {
        while self.proceed(observer)? != Stage::Done {}
        let sim = self.sim;
        let s = self.state;
        Ok(RunOutput {
            variant: sim.variant,
            dt_s: sim.dt,
            steps_per_cycle: sim.steps_per_cycle,
            settle: s.settle.unwrap_or(SettleOutcome {
                settled: false,
                steps: 0,
                time_s: 0.0,
                mean_sq_velocity_m2_s2: 0.0,
            }),
            blocks: s.blocks,
            series: s.series,
            trajectory: s.trajectory,
            snapshots: s.snapshots,
            energy: sim.ledger,
            max_overlap: sim.max_overlap,
            list_builds: sim.list.builds,
            steps: sim.total_steps,
        })
    }

    /// Settling has ended: start the belt (and the protocol's initial push, if any).
    fn start_shaking(&mut self) {
        let sim = &mut self.sim;
        sim.start_shaking();
        self.state.trajectory = sim
            .protocol
            .recording
            .trajectory_every_steps
            .map(|e| Trajectory {
                every_steps: e.clamp(1, sim.steps_per_cycle),
                ..Trajectory::default()
            });
        self.state.stage = Stage::Shaking { cycle: 0 };
    }

    /// After the last cycle: the final check of the guards, and the end.
    fn end_if_done(&mut self) -> Result<(), Abort> {
        let p = &self.sim.protocol;
        let total = p.transient_cycles + p.average_cycles;
        if matches!(self.state.stage, Stage::Shaking { cycle } if cycle >= total) {
            self.sim.check()?;
            self.state.stage = Stage::Done;
        }
        Ok(())
    }

    /// Shaking cycle `cycle`: a new block if the averaging window needs one, the cycle's
    /// progress report, snapshot, samples and trajectory frames, and the block's end.
    fn cycle(&mut self, cycle: u64, observer: &mut dyn FnMut(Event<'_>)) -> Result<(), Abort> {
        let sim = &mut self.sim;
        let st = &mut self.state;
        let p = &sim.protocol;
        let (transient, average) = (p.transient_cycles, p.average_cycles);
        let block_cycles = p.block_cycles;
        let bins = p.recording.bin_count;
        let snapshots = u64::from(p.recording.snapshots);
        let total_cycles = transient + average;
        let steps_per_cycle = sim.steps_per_cycle;
        let samples = p.samples_taken_per_cycle(steps_per_cycle);
        let sample_offset = |s: u64| s * steps_per_cycle / samples;
        let trajectory_every = st.trajectory.as_ref().map(|t| t.every_steps);
        let averaging = cycle >= transient;
        if averaging && st.block.is_none() {
            st.block = Some(Block::new(cycle, bins));
            sim.window_overlap = 0.0;
            st.block_energy = (sim.ledger.work, sim.ledger.dissipated);
            if cycle == transient {
                st.series.first_averaged = st.series.time_s.len();
            }
        }
        observer(Event::Progress(&Progress {
            phase: Phase::Shake,
            cycle,
            cycles_total: total_cycles,
            time_s: sim.time_s(),
            settle_steps: st.settle.map_or(0, |s| s.steps),
            mean_sq_velocity_m2_s2: sim.mean_sq_velocity(),
        }));
        if is_snapshot_cycle(cycle, snapshots, average, total_cycles) {
            st.snapshots.push(sim.snapshot(cycle));
        }
        // Events within the cycle: samples, and trajectory frames in the recorded cycle.
        let base = cycle * steps_per_cycle;
        let mut next_sample = 0;
        let mut next_frame = (cycle + 1 == total_cycles && trajectory_every.is_some()).then_some(0);
        loop {
            let offset = sim.step - base;
            if next_sample < samples && sample_offset(next_sample) == offset {
                let b = if averaging { st.block.as_mut() } else { None };
                sim.sample(b, &mut st.series)?;
                next_sample += 1;
            }
            if let (Some(frame), Some(traj), Some(e)) =
                (next_frame, st.trajectory.as_mut(), trajectory_every)
            {
                if frame == offset {
                    sim.trajectory_frame(traj);
                    next_frame = Some(frame + e).filter(|&v| v <= steps_per_cycle);
                }
            }
            if offset >= steps_per_cycle {
                break;
            }
            let mut next = steps_per_cycle;
            if next_sample < samples {
                next = next.min(sample_offset(next_sample));
            }
            if let Some(frame) = next_frame {
                next = next.min(frame);
            }
            sim.advance(next - offset)?;
        }
        if let Some(b) = st.block.as_mut() {
            b.cycles += 1;
            if b.cycles == block_cycles || cycle + 1 == total_cycles {
                let mut done = st.block.take().unwrap_or_else(|| Block::new(cycle, bins));
                done.max_overlap = sim.window_overlap;
                done.belt_work = sim.ledger.work - st.block_energy.0;
                done.dissipated = sim.ledger.dissipated - st.block_energy.1;
                st.blocks.push(done);
                if let Some(b) = st.blocks.last() {
                    observer(Event::Block {
                        index: st.blocks.len() - 1,
                        block: b,
                    });
                }
            }
        }
        Ok(())
    }
}

impl Simulation {
    /// The whole protocol: settle, shake through the transient, average; `observer` hears of
    /// progress about once per belt cycle and of each block when it is complete.
    pub fn run(self, observer: &mut dyn FnMut(Event<'_>)) -> Result<RunOutput, Abort> {
        Run::new(self).finish(observer)
    }
}

/// Whether a snapshot is taken at the start of `cycle`: `snapshots` of them, evenly spaced over
/// the last `average` cycles of `total`, the last at the start of the last cycle.
fn is_snapshot_cycle(cycle: u64, snapshots: u64, average: u64, total: u64) -> bool {
    if snapshots == 0 || average == 0 {
        return false;
    }
    let s = snapshots.min(average);
    let spacing = average / s;
    let last = total - 1;
    cycle <= last && (last - cycle).is_multiple_of(spacing) && (last - cycle) / spacing < s
}
