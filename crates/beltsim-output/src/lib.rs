//! # beltsim-output
//!
//! Everything beltsim computes from finished runs and writes for people: the per-run figures every
//! consumer reads the same way ([`run_metrics`]), run-one's summary and CSV files ([`summary`]),
//! the run records a study's workers persist ([`record`]) and their checkpoints ([`checkpoint`]),
//! the mergeable ensemble statistics of a point ([`point_stats`]), a study's results files
//! ([`results`]), the partial aggregates of a study run in shares and their merge ([`partial`],
//! [`merge`]), figures ([`plot`], [`figures`]), the study's self-contained HTML report
//! ([`report`]), the Rerun recording ([`recorder`], [`study_log`]) and its viewer layout
//! ([`blueprint`]), the terminal progress ([`progress`]) and end-of-study tables ([`table`]), CSV
//! of serde rows ([`tabular`]), and the one atomic file writer ([`atomic`]). The only crate of the
//! workspace that depends on rerun.

#![forbid(unsafe_code)]

pub mod atomic;
pub mod blueprint;
pub mod checkpoint;
pub mod envelope;
pub mod figures;
pub mod merge;
pub mod partial;
pub mod plot;
pub mod point_stats;
pub mod progress;
pub mod record;
pub mod recorder;
pub mod report;
pub mod results;
pub mod run_metrics;
pub mod sci;
pub mod study_log;
pub mod summary;
pub mod table;
pub mod tabular;

pub use atomic::write_atomic;
pub use point_stats::{Contribution, PointStats};
pub use record::{RunRecord, RECORD_VERSION};
pub use results::Results;
pub use run_metrics::ProfileScale;
