//! What the aggregator counts of the messages it receives: accepted, lost, and each kind of
//! rejection. Summed over the aggregators of a study's shares with `+=`.

use std::ops::AddAssign;

use serde::{Deserialize, Serialize};

use crate::validate::Rejection;

/// Message counters, written into `results.json` and the partial aggregates.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct Counters {
    /// Messages received and accepted.
    pub accepted: u64,
    /// Messages of another study (wrong tag).
    pub foreign: u64,
    /// Messages that failed validation (version, run id, kind, sizes, non-finite values).
    pub malformed: u64,
    /// Messages of a superseded attempt (a retried run's earlier process).
    pub stale: u64,
    /// Messages missing from a run's sequence (lost to overflow or a crash).
    pub lost: u64,
    /// Runs whose live telemetry had gaps (their live state is not trusted).
    pub runs_with_gaps: u64,
    /// Dead workers' nodes cleaned up.
    pub dead_nodes_cleaned: u64,
}

impl Counters {
    /// Count one rejected message under its kind.
    pub fn reject(&mut self, why: Rejection) {
        match why {
            Rejection::Foreign => self.foreign += 1,
            Rejection::Malformed => self.malformed += 1,
            Rejection::Stale => self.stale += 1,
        }
    }

    /// Messages dropped for any reason (foreign, malformed, stale).
    pub fn dropped(&self) -> u64 {
        self.foreign + self.malformed + self.stale
    }
}

impl AddAssign<&Counters> for Counters {
    fn add_assign(&mut self, o: &Counters) {
        self.accepted += o.accepted;
        self.foreign += o.foreign;
        self.malformed += o.malformed;
        self.stale += o.stale;
        self.lost += o.lost;
        self.runs_with_gaps += o.runs_with_gaps;
        self.dead_nodes_cleaned += o.dead_nodes_cleaned;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_add_field_by_field_and_rejections_land_in_their_field() {
        let mut a = Counters {
            accepted: 1,
            foreign: 2,
            malformed: 3,
            stale: 4,
            lost: 5,
            runs_with_gaps: 6,
            dead_nodes_cleaned: 7,
        };
        let b = a.clone();
        a += &b;
        assert_eq!(
            a,
            Counters {
                accepted: 2,
                foreign: 4,
                malformed: 6,
                stale: 8,
                lost: 10,
                runs_with_gaps: 12,
                dead_nodes_cleaned: 14,
            }
        );
        let mut c = Counters::default();
        c.reject(Rejection::Foreign);
        c.reject(Rejection::Stale);
        c.reject(Rejection::Stale);
        c.reject(Rejection::Malformed);
        assert_eq!((c.foreign, c.stale, c.malformed, c.dropped()), (1, 2, 1, 4));
    }
}
