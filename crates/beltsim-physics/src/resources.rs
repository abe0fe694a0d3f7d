//! What a run will cost before it starts: an upper estimate of its memory and its number of
//! steps, in floating point so that no scene, however absurd, overflows the estimate. The scene
//! layer compares them with the machine and with documented bounds.

use crate::model::{Model, Protocol, LATTICE_PITCH};
use crate::sim::belt_table_bytes;
use crate::stability::StabilityReport;

/// Bytes of state per disc, with room to spare: positions and velocities with all scaled
/// derivatives on both axes, radius, masses, cell and neighbour-list entries, scratch.
pub const BYTES_PER_DISC: f64 = 1024.0;

/// The estimate of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Resources {
    /// Memory (bytes): discs, cell grid, neighbour list, the belt's table of a cycle, profile
    /// blocks, sample series, snapshots and trajectory frames, the last four twice over for the
    /// record's encoding.
    pub memory_bytes: f64,
    /// Integration steps at most: settling up to `settle_max_s`, the transient and the
    /// averaging window.
    pub steps: f64,
    /// Steps times discs: what the run's time scales with.
    pub particle_steps: f64,
    /// Columns of the placement lattice.
    pub lattice_columns: f64,
}

/// Estimate the cost of a run of `model` and `protocol` at the time steps that its stability
/// analysis `report` resolved (settling's step and the run's steps per belt cycle).
pub fn estimate(model: &Model, protocol: &Protocol, report: &StabilityReport) -> Resources {
    let n = model.count as f64;
    let cycles = protocol.transient_cycles as f64 + protocol.average_cycles as f64;
    let steps_per_cycle = report.steps_per_cycle as f64;
    let settle_steps = (protocol.settle_max_s / report.settle_dt_s).ceil();
    let steps = settle_steps + cycles * steps_per_cycle;
    let pitch = LATTICE_PITCH * model.diameter_max_m;
    let lattice_columns = (model.width_m / pitch).floor();
    // The cell grid: cells about the size of the largest disc plus the skin, over the width
    // and at least the fill height (rows are clamped for runaway discs).
    let cell = model.diameter_max_m + protocol.skin_m;
    let columns = (model.width_m / cell).ceil();
    let rows = (protocol.fill_height_max_m / cell).ceil().max(64.0);
    let grid = columns * rows * 8.0;
    let bins = protocol.recording.bin_count as f64;
    let blocks = protocol.average_cycles as f64 / protocol.block_cycles.max(1) as f64;
    let profile = blocks * bins * 3.0 * 8.0;
    let series = cycles * protocol.samples_per_cycle as f64 * 6.0 * 8.0;
    let snapshots = protocol.recording.snapshots as f64 * n * 6.0 * 8.0;
    let trajectory = protocol
        .recording
        .trajectory_every_steps
        .map_or(0.0, |every| {
            (steps_per_cycle / every.max(1) as f64).ceil() * n * 2.0 * 8.0
        });
    // The belt's sine and cosine at each step of a cycle (no table for the longest cycles).
    let belt_table = belt_table_bytes(report.steps_per_cycle) as f64;
    let memory_bytes =
        n * BYTES_PER_DISC + grid + belt_table + 2.0 * (profile + series + snapshots + trajectory);
    Resources {
        memory_bytes,
        steps,
        particle_steps: steps * n,
        lattice_columns,
    }
}
