//! # beltsim-ensemble
//!
//! Studies: a coordinator expands a study file into runs (points x seeds) and spawns worker
//! processes (the same binary), at most `--jobs` at once; each worker runs one simulation,
//! persists its record and publishes its progress and blocks over iceoryx2; an aggregator process
//! validates the messages, logs the study live to a Rerun recording, and at the end computes the
//! ensemble statistics from the persisted records into `results.json`, `results.csv` and plots.

pub mod aggregate;
pub mod aggregator;
pub mod coordinator;
pub mod partial;
pub mod plot;
pub mod progress;
pub mod recorder;
pub mod results;
pub mod slurm;
pub mod stats;
pub mod study;
pub mod worker;

use std::path::Path;

use anyhow::{Context, Result};

/// File name of the expanded plan in a study's output folder.
pub const PLAN_FILE: &str = "plan.json";

/// Read the plan of the study in `dir`.
pub fn load_plan(dir: &Path) -> Result<study::Plan> {
    let p = dir.join(PLAN_FILE);
    let text = std::fs::read_to_string(&p).with_context(|| {
        format!(
            "cannot read {} (is this a study output folder?)",
            p.display()
        )
    })?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a study plan", p.display()))
}
