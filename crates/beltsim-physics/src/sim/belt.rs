//! The belt's motion at the steps of a cycle.
//!
//! The belt moves as `x = A_x sin(w t)`, `z = A_z sin(w t)`, and a cycle is a whole number of
//! steps (`dt = period / steps_per_cycle`, see [`crate::stability::analyze`]). At step `k` of
//! the shaking phase the phase is taken as `2 pi (k mod steps_per_cycle) / steps_per_cycle`:
//! the angle `w k dt`, without the rounding that grows with `k` (after 100 s at 40 Hz, `w t`
//! is 2.5e4 rad and its last bit 4e-12 rad), so that the belt is at exactly `z = 0` at the
//! start of every cycle and every cycle sees the same belt. The sines and cosines of one cycle's
//! steps are a table made at setup, 16 bytes a step up to [`TABLE_MAX_STEPS`] steps a cycle
//! (beyond, each step computes its own, with the same expression): one `sin_cos` a step was
//! 1.2% of a step of the paper's scene at N = 200.

use std::f64::consts::TAU;

use super::Simulation;
use crate::forces::BeltState;

/// The longest cycle (steps) whose sines and cosines are kept in a table (1 MB).
pub(crate) const TABLE_MAX_STEPS: u64 = 1 << 16;

/// Bytes of the table of a cycle of `steps_per_cycle` steps: a `(sin, cos)` pair a step up to
/// [`TABLE_MAX_STEPS`] steps, none beyond (each step then computes its own).
pub(crate) fn table_bytes(steps_per_cycle: u64) -> usize {
    if steps_per_cycle <= TABLE_MAX_STEPS {
        steps_per_cycle as usize * std::mem::size_of::<(f64, f64)>()
    } else {
        0
    }
}

/// The sine and cosine of the belt's phase at each step of a cycle.
#[derive(Clone, Debug)]
pub(super) struct BeltPhases {
    /// Steps per belt cycle (at least 1).
    steps_per_cycle: u64,
    /// `(sin, cos)` of the phase at each step of a cycle; empty for a cycle longer than
    /// [`TABLE_MAX_STEPS`].
    table: Vec<(f64, f64)>,
}

impl BeltPhases {
    /// The phases of a cycle of `steps_per_cycle` steps (taken as at least 1).
    pub(super) fn new(steps_per_cycle: u64) -> Self {
        let steps_per_cycle = steps_per_cycle.max(1);
        let table = if table_bytes(steps_per_cycle) > 0 {
            (0..steps_per_cycle)
                .map(|j| angle(j, steps_per_cycle).sin_cos())
                .collect()
        } else {
            Vec::new()
        };
        Self {
            steps_per_cycle,
            table,
        }
    }

    /// `(sin, cos)` of the phase at step `step` of the shaking phase.
    #[inline]
    pub(super) fn at(&self, step: u64) -> (f64, f64) {
        let j = step % self.steps_per_cycle;
        match self.table.get(j as usize) {
            Some(&sc) => sc,
            None => angle(j, self.steps_per_cycle).sin_cos(),
        }
    }
}

/// The phase (rad) at step `j` of a cycle of `steps_per_cycle` steps.
fn angle(j: u64, steps_per_cycle: u64) -> f64 {
    TAU * j as f64 / steps_per_cycle as f64
}

impl Simulation {
    /// Belt state at step `step` of the shaking phase; at rest at z = 0 while the belt is off.
    #[inline]
    pub(super) fn belt_at(&self, step: u64) -> BeltState {
        if !self.belt_on {
            return BeltState::default();
        }
        let b = &self.model.belt;
        let w = b.omega();
        let (s, c) = self.belt_phases.at(step);
        BeltState {
            z: b.amplitude_z_m * s,
            vx_dt: b.amplitude_x_m * w * c * self.dt,
            vz_dt: b.amplitude_z_m * w * c * self.dt,
        }
    }

    /// The belt that the forces of the step being taken see: at the step's end, step
    /// `step + 1`, where the predictor has moved the discs.
    #[inline]
    pub(super) fn belt_for_step(&self) -> BeltState {
        self.belt_at(self.step + 1)
    }

    /// Belt position (x, z) at the current time (m).
    pub fn belt_position(&self) -> (f64, f64) {
        if !self.belt_on {
            return (0.0, 0.0);
        }
        let b = &self.model.belt;
        let (s, _) = self.belt_phases.at(self.step);
        (b.amplitude_x_m * s, b.amplitude_z_m * s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Model, Protocol};

    /// The forces of step `k` see the belt of eq. 1 at `t = (k + 1) dt`, the end of the step
    /// (the paper's scene, 40 Hz, 2000 steps a cycle: one step earlier would put it 3e-6 m
    /// off), and the samples see it at `t = k dt`; at rest until shaking starts.
    #[test]
    fn the_forces_see_the_belt_at_the_end_of_the_step() {
        let m = Model::paper();
        let mut sim = Simulation::new(m.clone(), Protocol::paper(&m)).expect("paper scene");
        let at_rest = sim.belt_for_step();
        assert_eq!((at_rest.z, at_rest.vx_dt, at_rest.vz_dt), (0.0, 0.0, 0.0));
        sim.start_shaking();
        let (b, dt) = (&m.belt, sim.dt());
        let w = b.omega();
        for k in [0u64, 1, 499, 1998, 1999, 2000, 123_457] {
            sim.step = k;
            let got = sim.belt_for_step();
            let t = (k + 1) as f64 * dt;
            let (s, c) = (w * t).sin_cos();
            let tol = 1e-12 * b.amplitude_z_m;
            assert!((got.z - b.amplitude_z_m * s).abs() < tol, "z at step {k}");
            assert!(
                (got.vz_dt - b.amplitude_z_m * w * c * dt).abs() < tol,
                "v_z at step {k}"
            );
            assert!(
                (got.vx_dt - b.amplitude_x_m * w * c * dt).abs() < tol,
                "v_x at step {k}"
            );
            let (x, z) = sim.belt_position();
            let (s, _) = (w * (k as f64 * dt)).sin_cos();
            assert!((x - b.amplitude_x_m * s).abs() < tol && (z - b.amplitude_z_m * s).abs() < tol);
        }
    }

    /// The table and the phases computed step by step (a cycle past the table's longest) hold
    /// the same bits: only the memory differs.
    #[test]
    fn the_table_is_the_phases_computed_step_by_step() {
        let spc = 2000;
        let table = BeltPhases::new(spc);
        assert_eq!(table.table.len(), 2000);
        let direct = BeltPhases {
            steps_per_cycle: spc,
            table: Vec::new(),
        };
        for k in (0..3 * spc).chain([1 << 40, (1 << 40) + 777]) {
            let (a, b) = (table.at(k), direct.at(k));
            assert_eq!(a.0.to_bits(), b.0.to_bits(), "sin at step {k}");
            assert_eq!(a.1.to_bits(), b.1.to_bits(), "cos at step {k}");
        }
        assert!(BeltPhases::new(TABLE_MAX_STEPS + 1).table.is_empty());
        assert_eq!(BeltPhases::new(TABLE_MAX_STEPS).table.len(), 1 << 16);
        // The memory estimate's count is the table's size.
        assert_eq!(table_bytes(spc), 2000 * 16);
        assert_eq!(table_bytes(TABLE_MAX_STEPS), 1 << 20);
        assert_eq!(table_bytes(TABLE_MAX_STEPS + 1), 0);
    }

    /// Every cycle starts with the belt at exactly z = 0 moving up at full speed, and reaches
    /// the top (sin = 1) a quarter of a cycle later, however late the cycle: the angle `w k dt`
    /// carries an error that grows with `k` (of order 1e-7 rad at k = 2^40 steps of 1/80000 s).
    #[test]
    fn every_cycle_is_the_same_cycle() {
        let spc = 2000;
        let p = BeltPhases::new(spc);
        for cycle in [0u64, 1, 45, 90, 1 << 20, 1 << 30] {
            assert_eq!(p.at(cycle * spc), (0.0, 1.0), "cycle {cycle}");
            assert_eq!(p.at(cycle * spc + spc / 4).0, 1.0, "cycle {cycle}");
            for j in [1, 333, 1999] {
                assert_eq!(p.at(cycle * spc + j), p.at(j), "cycle {cycle}, step {j}");
            }
        }
    }

    /// Within the first cycles the phase is `w k dt` to rounding (f = 40 Hz, 2000 steps a
    /// cycle): the angles differ by a few units in the last place of ~6 rad (1e-15).
    #[test]
    fn the_phase_is_w_t() {
        let (f, spc) = (40.0, 2000u64);
        let (w, dt) = (TAU * f, 1.0 / (f * spc as f64));
        let p = BeltPhases::new(spc);
        for k in 0..2 * spc {
            let (s, c) = p.at(k);
            let (s0, c0) = (w * (k as f64 * dt)).sin_cos();
            assert!((s - s0).abs() < 1e-14 && (c - c0).abs() < 1e-14, "step {k}");
            assert!((s * s + c * c - 1.0).abs() < 4e-16, "step {k}");
        }
    }
}
