//! # beltsim-physics
//!
//! The soft-sphere molecular-dynamics model of Gallas, Herrmann and Sokolowski, "Two-dimensional
//! powder transport on a vibrating belt" (J. Phys. II France 3, 1993): polydisperse discs on a
//! belt that oscillates vertically and horizontally, periodic in x, with elastic, dissipative and
//! shear contact forces (eqs. 2-4), an optional fixed obstacle, and Gear predictor-corrector or
//! velocity Verlet integration.
//!
//! The crate does no I/O: a [`Model`] and a [`Protocol`] describe a run, a [`Simulation`] holds
//! one state and produces a [`RunOutput`] (block averages of rho(z), u_x(z) and V_x, series,
//! trajectories, snapshots, diagnostics). Units are SI, masses in units of the mean disc mass.

// `!(x <= limit)` is how the guards say "past the limit or NaN": keep it.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The only unsafe code: the FTZ/DAZ switch of `fpu`, the call of the step loop's AVX2 and
// AVX-512 builds in `sim/step.rs` once the CPU's features are checked, and the explicit vector
// loops (the force loop's in `forces/avx2.rs` and `forces/avx512.rs`, the list search's in
// `neighbors/avx2.rs` and `neighbors/avx512.rs`: vector loads, gathers and stores, each behind a bounds check); allowed
// there alone (`forbid` could not be lifted for them).
#![deny(unsafe_code)]

pub mod column;
pub mod error;
pub mod forces;
mod fpu;
pub mod integrator;
mod ledger;
pub mod math;
pub mod model;
pub mod neighbors;
pub mod observe;
pub mod resources;
pub mod rng;
mod setup;
pub mod sim;
#[cfg(target_arch = "x86_64")]
mod simd;
pub mod stability;
mod vectors;

pub use error::{Abort, AbortKind, Phase, SetupError};
pub use model::{
    Belt, ContactLaw, Guards, Model, Obstacle, ObstacleMass, Protocol, Recording, Scheme,
    SettleScheme, SettleStep, SizeDraw, TimeStep, WallMass,
};
pub use observe::{Block, Series, Snapshot, Trajectory};
pub use resources::Resources;
pub use sim::{
    DiscInit, Event, Progress, Run, RunCheckpoint, RunOutput, RunState, SettleOutcome, SimState,
    Simulation, Stage, Variant, Vectors,
};
pub use stability::{ContactCase, StabilityReport};
