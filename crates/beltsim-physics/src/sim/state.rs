//! The mutable state of a [`Simulation`], as a value: what a checkpoint keeps so that a run
//! continued from it gives the same bits as the run that was not interrupted.
//!
//! The immutable part (model, protocol, stability analysis, time steps, force constants) is not
//! kept: a restart builds it again from the scene, and the caller checks that the checkpoint
//! belongs to that scene. Which of the two time steps the state is at follows from the run's
//! stage (settling's while it settles, the run's after), which [`crate::Run::resume`] applies.
//! Nor are the per-disc constants that follow from the diameters (radii, masses and the like):
//! the restart has them, and only their storage order (`id`) is kept.
//! Nothing random is drawn after setup (the generator only places the discs), so no generator
//! state is needed.

use serde::{Deserialize, Serialize};

use super::Simulation;
use crate::column::Column;
use crate::error::Phase;
use crate::forces::Tally;
use crate::integrator::Axis;
use crate::ledger::EnergyLedger;
use crate::neighbors::VerletList;

/// Everything of a [`Simulation`] that changes while it runs, in storage order.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SimState {
    id: Vec<u32>,
    image: Vec<i64>,
    /// The diameters in storage order: the packing, checked against the restart's.
    diameter: Column,
    xs: Axis,
    zs: Axis,
    fx: Column,
    fz: Column,
    list: VerletList,
    phase: Phase,
    step: u64,
    belt_on: bool,
    total_steps: u64,
    ledger: EnergyLedger,
    last_tally: Tally,
    max_overlap: f64,
    window_overlap: f64,
}

impl SimState {
    /// Steps simulated in all phases up to this state.
    pub fn total_steps(&self) -> u64 {
        self.total_steps
    }
}

impl Simulation {
    /// The state now (a copy).
    pub fn state(&self) -> SimState {
        SimState {
            id: self.id.clone(),
            image: self.image.clone(),
            diameter: self.diameter.clone(),
            xs: self.xs.clone(),
            zs: self.zs.clone(),
            fx: self.fx.clone(),
            fz: self.fz.clone(),
            list: self.list.clone(),
            phase: self.phase,
            step: self.step,
            belt_on: self.belt_on,
            total_steps: self.total_steps,
            ledger: self.ledger,
            last_tally: self.last_tally,
            max_overlap: self.max_overlap,
            window_overlap: self.window_overlap,
        }
    }

    /// Put `state` in place of this simulation's state. The simulation must have been set up
    /// from the same model and protocol (the caller checks); here the shapes are checked: as
    /// many discs, every vector of that length, `id` a permutation, the list's indices in
    /// range, each disc's diameter that of this packing; the per-disc constants are this
    /// simulation's, put in the state's storage order. Returns why a state does not fit.
    pub fn restore(&mut self, state: SimState) -> Result<(), String> {
        let n = self.n();
        let per_disc = [
            ("diameter", state.diameter.len()),
            ("fx", state.fx.len()),
            ("fz", state.fz.len()),
            ("image", state.image.len()),
            ("id", state.id.len()),
        ];
        let axes = state
            .xs
            .r
            .iter()
            .chain(&state.zs.r)
            .map(|r| ("r_k", r.len()));
        if let Some((what, len)) = per_disc.into_iter().chain(axes).find(|&(_, l)| l != n) {
            return Err(format!("{what} has {len} entries for {n} discs"));
        }
        let mut seen = vec![false; n];
        for &i in &state.id {
            match seen.get_mut(i as usize) {
                Some(s) if !*s => *s = true,
                _ => return Err(format!("disc ids are not a permutation of 0..{n}")),
            }
        }
        // This simulation's per-disc constants in the state's storage order: `order[s]` is the
        // slot here of the disc in slot s there. The same disc must have the same diameter
        // (another seed's does not).
        let mut slot_of = vec![0u32; n];
        for (s, &i) in self.id.iter().enumerate() {
            slot_of[i as usize] = s as u32;
        }
        let order: Vec<u32> = state.id.iter().map(|&i| slot_of[i as usize]).collect();
        let same = order
            .iter()
            .zip(&state.diameter)
            .all(|(&o, d)| self.diameter[o as usize].to_bits() == d.to_bits());
        if !same {
            return Err("the discs' diameters are those of another packing".into());
        }
        let list = state.list.restored(n).ok_or_else(|| {
            format!("the neighbour list does not fit {n} discs (a reference and a skin for each)")
        })?;
        self.permute_constants(&order);
        self.id = state.id;
        self.image = state.image;
        self.xs = state.xs;
        self.zs = state.zs;
        self.fx = state.fx;
        self.fz = state.fz;
        self.list = list;
        self.phase = state.phase;
        self.step = state.step;
        self.belt_on = state.belt_on;
        self.total_steps = state.total_steps;
        self.ledger = state.ledger;
        self.last_tally = state.last_tally;
        self.max_overlap = state.max_overlap;
        self.window_overlap = state.window_overlap;
        Ok(())
    }
}
