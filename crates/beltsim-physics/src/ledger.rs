//! Energy bookkeeping of a phase: the belt's work and the dissipation, integrated step by step,
//! and the balance they must close with the total energy.

use serde::{Deserialize, Serialize};

use crate::forces::Tally;

/// Energy bookkeeping, per `<m>` (every energy in `<m> m^2/s^2`): `E(t) - E(t0) = W_belt - D`
/// in exact arithmetic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyLedger {
    /// Total energy (kinetic + gravitational + elastic) at the start of the phase
    /// (`<m> m^2/s^2`).
    pub e0: f64,
    /// Work done by the belt since (`<m> m^2/s^2`).
    pub work: f64,
    /// Energy dissipated since (`<m> m^2/s^2`).
    pub dissipated: f64,
    /// Sum of |work| and dissipation increments: the energy that flowed through the system
    /// (`<m> m^2/s^2`).
    pub throughput: f64,
    /// Largest kinetic energy seen at a check since the start of the phase: the energy that
    /// gravity and the springs exchange with the motion, which the throughput does not count
    /// (a single disc bouncing without loss has no throughput at all) (`<m> m^2/s^2`).
    #[serde(default)]
    pub kinetic_max: f64,
    /// Largest |residual| / scale seen (dimensionless).
    pub worst_relative: f64,
    /// Belt work of the previous step (`<m> m^2/s^2`), the trapezoid's other end.
    prev_work: f64,
    /// Dissipation of the previous step (`<m> m^2/s^2`), the trapezoid's other end.
    #[serde(rename = "prev_diss")]
    prev_dissipated: f64,
}

impl EnergyLedger {
    /// A fresh ledger at total energy `e0` (`<m> m^2/s^2`) whose first step's trapezoid starts
    /// from the rates of `start`, the forces at the phase's start (the belt's work and the
    /// dissipation alike; the sums restart from zero).
    pub(crate) fn starting_at(e0: f64, start: &Tally) -> Self {
        Self {
            e0,
            prev_work: start.belt_work,
            prev_dissipated: start.dissipated,
            ..Self::default()
        }
    }

    /// Add one step's tally: trapezoidal rule between the previous step's rates and this one's.
    pub(crate) fn add(&mut self, t: &Tally) {
        let dw = 0.5 * (self.prev_work + t.belt_work);
        let dd = 0.5 * (self.prev_dissipated + t.dissipated);
        self.work += dw;
        self.dissipated += dd;
        self.throughput += dw.abs() + dd;
        self.prev_work = t.belt_work;
        self.prev_dissipated = t.dissipated;
    }

    /// Check the balance at kinetic energy `kinetic` and total energy `total`, with `floor`
    /// added to the scale (all `<m> m^2/s^2`): returns the relative residual
    /// `(E - E0 - W + D) / (throughput + kinetic_max + floor)` and keeps the largest |value|.
    pub(crate) fn relative_residual(&mut self, kinetic: f64, total: f64, floor: f64) -> f64 {
        self.kinetic_max = self.kinetic_max.max(kinetic);
        let residual = total - self.e0 - self.work + self.dissipated;
        let scale = self.throughput + self.kinetic_max + floor;
        let rel = residual / scale;
        if rel.abs() > self.worst_relative {
            self.worst_relative = rel.abs();
        }
        rel
    }
}
