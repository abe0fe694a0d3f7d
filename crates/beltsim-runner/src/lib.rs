//! # beltsim-runner
//!
//! Everything that runs simulations: one run in this process ([`run_one`]); a study, whose
//! coordinator ([`coordinator`], with its [`options`]) prepares the output folder ([`folder`]),
//! creates the study's telemetry services, and starts and supervises ([`supervise`]) worker
//! processes ([`worker`], the same binary) and an aggregator process ([`aggregator`], with its live
//! state in [`live`]) that it steers with typed [`command`]s; adaptive ensembles ([`adaptive`]);
//! the Slurm launcher ([`slurm`]); the commands' front doors ([`launch`]) and the ensemble
//! benchmarks ([`mod@bench`]). Failures are typed ([`error`]).
//!
//! Workers persist their run records before they announce their end: the results come from
//! the records ([`beltsim_output`]), telemetry is for watching.

#![forbid(unsafe_code)]

pub mod adaptive;
pub mod aggregator;
pub mod bench;
pub mod command;
pub mod coordinator;
pub mod error;
pub mod folder;
pub mod launch;
pub mod live;
pub mod options;
pub mod run_one;
pub mod slurm;
pub mod supervise;
pub mod worker;

pub use error::{RunError, RunResult};
