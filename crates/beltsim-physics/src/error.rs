//! Setup refusals and runtime aborts, with the numbers a user needs.

use crate::stability::Refusal;

/// Phase of the protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    /// Falling onto the belt at rest.
    Settle,
    /// Shaking (transient and averaging window).
    Shake,
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Phase::Settle => "settling",
            Phase::Shake => "shaking",
        })
    }
}

/// Why a simulation cannot be set up.
#[derive(Clone, Debug, PartialEq)]
pub enum SetupError {
    /// The time step is past the stability bound of the scene's stiffest or most damped
    /// contact, or the contacts are too soft for the scene's fastest impact
    /// ([`Refusal::kind`]).
    Unstable(Refusal),
    /// The discs do not fit the placement region.
    DoesNotFit {
        /// Discs asked for.
        count: usize,
        /// Discs the placement lattice holds.
        capacity: usize,
        /// Height of the placement region (m).
        height_m: f64,
    },
    /// A value the kernel cannot work with.
    Invalid {
        /// What is wrong.
        what: String,
        /// Why.
        reason: String,
    },
}

impl std::fmt::Display for SetupError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SetupError::Unstable(r) => r.fmt(f),
            SetupError::DoesNotFit {
                count,
                capacity,
                height_m,
            } => write!(
                f,
                "{count} discs do not fit: the placement lattice (pitch 1.05 d_max, up to \
                 {height_m:.4e} m above the belt) holds {capacity}"
            ),
            SetupError::Invalid { what, reason } => write!(f, "{what}: {reason}"),
        }
    }
}

impl std::error::Error for SetupError {}

/// What went wrong during a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AbortKind {
    /// A position or velocity is NaN or infinite.
    NonFinite {
        /// "position" or "velocity".
        quantity: &'static str,
    },
    /// An overlap beyond the allowed fraction of the smaller diameter.
    Overlap {
        /// The allowed fraction.
        limit: f64,
    },
    /// The energy balance `E - E0 - W_belt + D` does not close.
    EnergyBalance {
        /// The allowed relative residual.
        tolerance: f64,
    },
}

/// A run stopped by a guard: where, when, who, and the offending value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Abort {
    /// What tripped.
    pub kind: AbortKind,
    /// Phase.
    pub phase: Phase,
    /// Step within the phase.
    pub step: u64,
    /// Time within the phase (s).
    pub time_s: f64,
    /// Disc (original index), where one is to blame.
    pub particle: Option<usize>,
    /// The offending value (overlap fraction, relative residual, or the non-finite value).
    pub value: f64,
    /// The setup's stability margin, largest stable dt / dt (below 1 only with the check off).
    pub stability_margin: f64,
}

impl std::fmt::Display for Abort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "run aborted while {} at step {} (t = {:.6e} s): ",
            self.phase, self.step, self.time_s
        )?;
        match self.kind {
            AbortKind::NonFinite { quantity } => write!(f, "non-finite {quantity} {}", self.value)?,
            AbortKind::Overlap { limit } => write!(
                f,
                "overlap of {:.3} of the smaller diameter, past the limit {limit}",
                self.value
            )?,
            AbortKind::EnergyBalance { tolerance } => write!(
                f,
                "energy balance does not close: residual {:.3e} of the energy throughput, past \
                 the tolerance {tolerance}",
                self.value
            )?,
        }
        if let Some(p) = self.particle {
            write!(f, " (disc {p})")?;
        }
        let m = self.stability_margin;
        if !(m >= 1.0) {
            write!(
                f,
                "; the time step is past its stability bound (margin {m:.2}, see `beltsim check`)"
            )
        } else if m < 2.0 || !matches!(self.kind, AbortKind::Overlap { .. }) {
            write!(
                f,
                "; the time step is probably too large for the contacts (stability margin \
                 {m:.2}, see `beltsim check`)"
            )
        } else {
            // Well within the bound, a deep overlap is the contact law's, not the integrator's:
            // the springs are too soft for the speeds of the impact.
            write!(
                f,
                "; the time step is well within its stability bound (margin {m:.2}): the contacts \
                 are too soft for the impact speeds of this scene (a stiffer Y, a gentler drive, or \
                 a denser start)"
            )
        }
    }
}

impl std::error::Error for Abort {}
