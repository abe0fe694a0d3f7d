//! The two directions between the coordinator and its aggregator, one message per line: the
//! coordinator's [`Command`]s on the aggregator's stdin, and the aggregator's [`Report`]s on its
//! stdout. Both ends use these types: one writes with `Display`, the other reads with `FromStr`,
//! so the two cannot drift apart.

use std::fmt;
use std::str::FromStr;

/// One command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// `start RUN ATTEMPT`: a worker starts attempt `ATTEMPT` of run `RUN`; messages of the
    /// run's earlier attempts are stale from now on.
    Start {
        /// Run id.
        run: u32,
        /// Attempt (0 = first).
        attempt: u32,
    },
    /// `finished RUN`: the worker exited cleanly and its record is on disk (taken even if its
    /// final message was lost).
    Finished {
        /// Run id.
        run: u32,
    },
    /// `failed RUN`: the run failed after its retries, or was stopped by a guard.
    Failed {
        /// Run id.
        run: u32,
    },
    /// `skip RUN`: an adaptive study does not need the run.
    Skip {
        /// Run id.
        run: u32,
    },
    /// `done`: the study has ended; write the results and exit.
    Done,
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Command::Start { run, attempt } => write!(f, "start {run} {attempt}"),
            Command::Finished { run } => write!(f, "finished {run}"),
            Command::Failed { run } => write!(f, "failed {run}"),
            Command::Skip { run } => write!(f, "skip {run}"),
            Command::Done => f.write_str("done"),
        }
    }
}

/// A line that is no command.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("not an aggregator command: `{0}`")]
pub struct BadCommand(pub String);

impl FromStr for Command {
    type Err = BadCommand;

    fn from_str(line: &str) -> Result<Self, Self::Err> {
        let bad = || BadCommand(line.to_string());
        let parts: Vec<&str> = line.split_whitespace().collect();
        let num = |s: &str| s.parse::<u32>().map_err(|_| bad());
        Ok(match parts.as_slice() {
            ["start", run, attempt] => Command::Start {
                run: num(run)?,
                attempt: num(attempt)?,
            },
            ["finished", run] => Command::Finished { run: num(run)? },
            ["failed", run] => Command::Failed { run: num(run)? },
            ["skip", run] => Command::Skip { run: num(run)? },
            ["done"] => Command::Done,
            _ => return Err(bad()),
        })
    }
}

/// What the aggregator tells the coordinator, one per line on the aggregator's stdout: that it
/// has subscribed, then, at most every [`HEARTBEAT_PERIOD_S`] seconds, the runs it heard from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Report {
    /// `ready`: subscribed; workers may start.
    Ready,
    /// `alive RUN ATTEMPT CYCLE SIM_TIME`: the latest accepted message of a run.
    Alive(Heartbeat),
}

/// How often the aggregator reports the runs it heard from (s).
pub const HEARTBEAT_PERIOD_S: f64 = 1.0;

/// A run's latest accepted message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heartbeat {
    /// Run id.
    pub run: u32,
    /// Attempt that sent it.
    pub attempt: u32,
    /// Shaking cycles done (0 while settling).
    pub cycle: u64,
    /// Simulated time of the run's phase (s).
    pub sim_time_s: f64,
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Report::Ready => f.write_str("ready"),
            Report::Alive(h) => write!(
                f,
                "alive {} {} {} {:e}",
                h.run, h.attempt, h.cycle, h.sim_time_s
            ),
        }
    }
}

impl FromStr for Report {
    type Err = BadCommand;

    fn from_str(line: &str) -> Result<Self, Self::Err> {
        let bad = || BadCommand(line.to_string());
        let parts: Vec<&str> = line.split_whitespace().collect();
        Ok(match parts.as_slice() {
            ["ready"] => Report::Ready,
            ["alive", run, attempt, cycle, time] => Report::Alive(Heartbeat {
                run: run.parse().map_err(|_| bad())?,
                attempt: attempt.parse().map_err(|_| bad())?,
                cycle: cycle.parse().map_err(|_| bad())?,
                sim_time_s: time.parse().map_err(|_| bad())?,
            }),
            _ => return Err(bad()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_reads_back_as_itself_and_junk_is_refused() {
        let all = [
            Command::Start {
                run: 12,
                attempt: 3,
            },
            Command::Finished { run: 0 },
            Command::Failed { run: 7 },
            Command::Skip { run: 4_000_000 },
            Command::Done,
        ];
        for c in all {
            assert_eq!(c.to_string().parse::<Command>(), Ok(c), "{c}");
        }
        assert_eq!(
            "start 1 2".parse(),
            Ok(Command::Start { run: 1, attempt: 2 })
        );
        for junk in [
            "",
            "start 1",
            "start -1 0",
            "finished x",
            "done now",
            "eof",
            "stop 3",
        ] {
            assert_eq!(
                junk.parse::<Command>(),
                Err(BadCommand(junk.to_string())),
                "{junk:?}"
            );
        }
    }
}
