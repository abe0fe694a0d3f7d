//! Validation of one received message against the study it claims to belong to.

use crate::{Header, KIND_BLOCK, KIND_FAILED, KIND_FINAL, KIND_PROGRESS, WIRE_VERSION};

/// Why a message is dropped; each reason has its counter in [`crate::Counters`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejection {
    /// Another study's message (wrong tag).
    Foreign,
    /// Wrong version, run id, kind, sizes, a non-finite value, or a replayed sequence number.
    Malformed,
    /// A superseded attempt's message (a retried run's earlier process).
    Stale,
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Rejection::Foreign => "foreign",
            Rejection::Malformed => "malformed",
            Rejection::Stale => "stale",
        })
    }
}

/// Check a message of a study tagged `tag` with `runs` runs: the header's version, run id and
/// kind, its floats finite, and the payload's size and values for its kind.
pub fn validate(h: &Header, payload: &[f64], tag: u64, runs: usize) -> Result<(), Rejection> {
    if h.study_tag != tag {
        return Err(Rejection::Foreign);
    }
    if h.version != WIRE_VERSION || h.run_id as usize >= runs {
        return Err(Rejection::Malformed);
    }
    let floats = [
        h.sim_time_s,
        h.wall_time_s,
        h.vx_m_s,
        h.kinetic,
        h.max_overlap,
    ];
    if floats.iter().any(|v| !v.is_finite()) {
        return Err(Rejection::Malformed);
    }
    match h.kind {
        KIND_PROGRESS | KIND_FINAL | KIND_FAILED => {
            if !payload.is_empty() || h.cycle > h.cycles_total.max(h.cycle) {
                return Err(Rejection::Malformed);
            }
        }
        KIND_BLOCK => {
            if h.bins == 0
                || payload.len() != 2 * h.bins as usize
                || payload.iter().any(|v| !v.is_finite())
                || payload[..h.bins as usize].iter().any(|&c| c < 0.0)
            {
                return Err(Rejection::Malformed);
            }
        }
        _ => return Err(Rejection::Malformed),
    }
    Ok(())
}
