//! The simulation's state and its stepping: construction from a model, a protocol and discs,
//! accessors and energies, the force evaluation, the neighbour-list rebuild and the step loop
//! with its guards. The protocol's pieces are in `sim/protocol.rs`, the resumable settle /
//! shake / average sequence in `sim/run.rs`, the state as a value (checkpoints) in
//! `sim/state.rs`: child modules, so that they work on the same private state without
//! widening its visibility.

use serde::{Deserialize, Serialize};

use crate::column::Column;
use crate::error::{Abort, AbortKind, Phase, SetupError};
use crate::forces::{
    self, BeltState, DiscView, ForceParams, Kinematics, ObstacleGeom, Tally, Widths,
};
use crate::integrator::Axis;
use crate::model::{effective_mass, Model, Protocol, Scheme};
use crate::neighbors::{ListGeometry, VerletList};
use crate::setup::check_model;
use crate::stability::{self, StabilityReport};

mod belt;
mod protocol;
mod run;
mod state;
mod step;

pub use crate::ledger::EnergyLedger;
pub use crate::setup::{place, DiscInit};
pub(crate) use belt::table_bytes as belt_table_bytes;
pub use protocol::{Event, Progress, RunOutput, SettleOutcome};
pub use run::{Run, RunCheckpoint, RunState, Stage};
pub use state::SimState;
pub use step::Vectors;

/// Which step-loop variant runs: features a scene does not use are compiled out of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Variant {
    /// Integration scheme.
    pub scheme: Scheme,
    /// Tangential (shear) terms: off when `gamma_s = 0`.
    pub shear: bool,
    /// Obstacle loop: off without an obstacle.
    pub obstacle: bool,
}

/// A simulation: an immutable model and protocol, and one mutable state.
///
/// Per-disc vectors are in storage order, which is permuted for locality in large systems;
/// `id` maps a storage slot back to the disc's original index. Velocities are kept scaled,
/// as `v dt` (m), the integrator's `r_1`.
#[derive(Clone, Debug)]
pub struct Simulation {
    /// The physical system.
    model: Model,
    /// The run protocol.
    protocol: Protocol,
    /// The setup's stability analysis (it also resolved `dt`).
    stability: StabilityReport,
    /// Step-loop variant in use.
    variant: Variant,
    /// Scheme integrating now: the run's (`variant.scheme`), or settling's while the bed
    /// settles (`stability.settle_scheme`).
    scheme: Scheme,
    /// Time step now (s): the run's, or settling's while the bed settles.
    dt: f64,
    /// Steps per belt cycle (the cycle is a whole number of steps).
    steps_per_cycle: u64,
    /// The belt's phase at each step of a cycle (`sim/belt.rs`).
    belt_phases: belt::BeltPhases,
    /// Original index of the disc in each storage slot.
    id: Vec<u32>,
    /// Periodic image of each disc: how many widths L its x was wrapped back by (unwrapped
    /// `x = x_stored + image L`).
    image: Vec<i64>,
    /// Diameters `d_i` (m).
    diameter: Column,
    /// Radii `d_i / 2` (m).
    radius: Column,
    /// `1 / d_i` (1/m).
    inv_diameter: Column,
    /// Masses `m_i` (in `<m>`).
    mass: Column,
    /// `dt^2 / (2 m_i)` (s^2, with `m_i` in `<m>`): turns a force per `<m>` into the `r_2`
    /// target of the corrector.
    half_dt2_over_mass: Column,
    /// `m_eff / <m>` of each disc against the belt (dimensionless).
    meff_belt: Column,
    /// `m_eff / <m>` of each disc against the obstacle (dimensionless).
    meff_obstacle: Column,
    /// Scaled derivatives of x (`r_0` in m, wrapped into `[0, L)` at each list build).
    xs: Axis,
    /// Scaled derivatives of z (`r_0` in m, lab frame).
    zs: Axis,
    /// Horizontal forces of the last evaluation, per `<m>` (m/s^2 times `<m>`).
    fx: Column,
    /// Vertical forces of the last evaluation, per `<m>` (m/s^2 times `<m>`).
    fz: Column,
    /// Scratch buffer of the locality permutation (f64 vectors).
    scratch_f64: Column,
    /// Scratch buffer of the locality permutation (integer vectors).
    scratch_i64: Vec<i64>,
    /// Verlet neighbour list.
    list: VerletList,
    /// Geometry the neighbour list is built with.
    list_geometry: ListGeometry,
    /// Constants of the force evaluation.
    force_params: ForceParams,
    /// The obstacle as the force loop sees it, if any.
    obstacle: Option<ObstacleGeom>,
    /// Current phase.
    phase: Phase,
    /// Steps since the start of the phase.
    step: u64,
    /// Whether the belt moves (shaking) or rests at z = 0 (settling).
    belt_on: bool,
    /// Steps in all phases.
    total_steps: u64,
    /// Energy ledger of the phase.
    ledger: EnergyLedger,
    /// Tally of the last force evaluation.
    last_tally: Tally,
    /// Largest overlap / smaller diameter in the phase.
    max_overlap: f64,
    /// Largest overlap / smaller diameter in the current block of the averaging window.
    window_overlap: f64,
    /// Vector width of the step loop (the widest the CPU has; see `sim/step.rs`).
    vectors: Vectors,
    /// Width of the force loop's explicit pair loop (`vectors`' [`Vectors::pair_width`]).
    pair_vectors: Vectors,
}

/// Re-sort discs into cell order every this many list builds (large systems only).
const SORT_EVERY_BUILDS: u64 = 64;
/// Systems at least this large are kept in cell order.
const SORT_MIN_DISCS: usize = 2048;

impl Simulation {
    /// Set up a run: resolve and check the time step, place the discs at random
    /// (non-overlapping, jittered lattice, see [`place`]) with the protocol's seed.
    pub fn new(model: Model, protocol: Protocol) -> Result<Self, SetupError> {
        let discs = place(&model, &protocol)?;
        Self::from_discs(model, protocol, &discs)
    }

    /// Set up a run from given discs (tests, restarts). The belt starts at rest.
    pub fn from_discs(
        model: Model,
        protocol: Protocol,
        discs: &[DiscInit],
    ) -> Result<Self, SetupError> {
        check_model(&model, &protocol)?;
        let stability = stability::analyze(&model, &protocol).map_err(SetupError::Unstable)?;
        let dt = stability.dt_s;
        let steps_per_cycle = stability.steps_per_cycle;
        let n = discs.len();
        let variant = Variant {
            scheme: protocol.scheme,
            shear: model.contact.damping_shear_per_s != 0.0,
            obstacle: model.obstacle.is_some(),
        };
        let diameter: Column = discs.iter().map(|d| d.diameter_m).collect();
        let mass: Column = diameter.iter().map(|&d| model.mass_of(d)).collect();
        let wall_mass = model.wall_disc_mass();
        let obstacle_mass = model.obstacle_mass();
        let vectors = Vectors::detect();
        let mut xs = Axis::zeros(n);
        let mut zs = Axis::zeros(n);
        for (i, d) in discs.iter().enumerate() {
            xs.r[0][i] = d.x_m.rem_euclid(model.width_m);
            zs.r[0][i] = d.z_m;
            xs.r[1][i] = d.vx_m_s * dt;
            zs.r[1][i] = d.vz_m_s * dt;
        }
        let d_max = diameter.iter().copied().fold(0.0, f64::max);
        let inv_diameter: Column = diameter.iter().map(|d| 1.0 / d).collect();
        let max_inv_diameter = inv_diameter.iter().copied().fold(0.0, f64::max);
        let obstacle = model.obstacle.map(|o| ObstacleGeom {
            x: o.x_m,
            z: o.z_m,
            radius: 0.5 * o.diameter_m,
            inv_diameter: 1.0 / o.diameter_m,
        });
        let mut sim = Self {
            id: (0..n as u32).collect(),
            image: vec![0; n],
            radius: diameter.iter().map(|d| 0.5 * d).collect(),
            inv_diameter,
            // Filled for dt below, with the dashpots' `gamma / dt` (`set_time_step_constants`).
            half_dt2_over_mass: Column::zeros(n),
            meff_belt: mass.iter().map(|&m| effective_mass(m, wall_mass)).collect(),
            meff_obstacle: mass
                .iter()
                .map(|&m| effective_mass(m, obstacle_mass))
                .collect(),
            diameter,
            mass,
            xs,
            zs,
            fx: Column::zeros(n),
            fz: Column::zeros(n),
            scratch_f64: Column::zeros(n),
            scratch_i64: Vec::with_capacity(n),
            list: VerletList::with_capacity(n),
            list_geometry: ListGeometry {
                width: model.width_m,
                skin: protocol.skin_m,
                d_max,
                obstacle: obstacle.map(|o| (o.x, o.z, o.radius)),
            },
            force_params: ForceParams {
                stiffness: model.contact.stiffness_per_s2,
                damping_normal_over_dt: 0.0,
                damping_shear_over_dt: 0.0,
                width: model.width_m,
                half_width: 0.5 * model.width_m,
                inv_d_mean: 1.0 / model.mean_diameter_m,
                max_inv_diameter,
            },
            obstacle,
            phase: Phase::Settle,
            step: 0,
            belt_on: false,
            total_steps: 0,
            ledger: EnergyLedger::default(),
            last_tally: Tally::default(),
            max_overlap: 0.0,
            window_overlap: 0.0,
            vectors,
            pair_vectors: vectors.pair_width(),
            stability,
            variant,
            scheme: variant.scheme,
            dt,
            steps_per_cycle,
            belt_phases: belt::BeltPhases::new(steps_per_cycle),
            model,
            protocol,
        };
        sim.set_time_step_constants(dt);
        sim.rebuild_list().map_err(|a| SetupError::Invalid {
            what: "initial positions".into(),
            reason: a.to_string(),
        })?;
        sim.init_accelerations();
        sim.reset_ledger();
        Ok(sim)
    }

    /// Forces of the initial state into `r_2` (so the first prediction is consistent).
    fn init_accelerations(&mut self) {
        let t = self.evaluate_forces();
        self.last_tally = t;
        let gravity_r2 = -0.5 * self.model.gravity_m_s2 * self.dt * self.dt;
        for i in 0..self.n() {
            self.xs.r[2][i] = self.fx[i] * self.half_dt2_over_mass[i];
            self.zs.r[2][i] = self.fz[i] * self.half_dt2_over_mass[i] + gravity_r2;
        }
    }

    /// Number of discs.
    pub fn n(&self) -> usize {
        self.id.len()
    }
    /// Time step now (s): the run's (`stability().dt_s`), or settling's
    /// (`stability().settle_dt_s`) while [`Simulation::settle`] or a [`crate::Run`] settles.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Steps per belt cycle.
    pub fn steps_per_cycle(&self) -> u64 {
        self.steps_per_cycle
    }

    /// Steps of a sampling interval: a cycle's steps over the samples it takes
    /// ([`Protocol::samples_taken_per_cycle`]), settling's chunk between its tests.
    pub fn steps_per_sample(&self) -> u64 {
        self.steps_per_cycle / self.protocol.samples_taken_per_cycle(self.steps_per_cycle)
    }
    /// The setup's stability analysis.
    pub fn stability(&self) -> &StabilityReport {
        &self.stability
    }
    /// The step-loop variant in use.
    pub fn variant(&self) -> Variant {
        self.variant
    }
    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// The protocol.
    pub fn protocol(&self) -> &Protocol {
        &self.protocol
    }
    /// Time since the start of the current phase (s).
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.dt
    }
    /// Neighbour-list builds so far.
    pub fn list_builds(&self) -> u64 {
        self.list.builds
    }
    /// Energy ledger of the current phase.
    pub fn ledger(&self) -> &EnergyLedger {
        &self.ledger
    }
    /// Force the step-loop variant (benchmarks: run a plain scene through the full loop).
    /// Results stay correct: the extra terms evaluate to zero for a scene without them.
    pub fn force_variant(&mut self, shear: bool, obstacle: bool) {
        self.variant.shear = shear;
        self.variant.obstacle = obstacle;
    }

    /// Storage slot of original disc `disc` (linear scan: used by tests and outputs only).
    fn slot(&self, disc: usize) -> usize {
        self.id
            .iter()
            .position(|&v| v as usize == disc)
            .unwrap_or(disc)
    }

    /// Position of original disc `disc`: (x unwrapped, z) (m).
    pub fn position(&self, disc: usize) -> (f64, f64) {
        let s = self.slot(disc);
        (
            self.xs.r[0][s] + self.image[s] as f64 * self.model.width_m,
            self.zs.r[0][s],
        )
    }

    /// Velocity of original disc `disc` (m/s).
    pub fn velocity(&self, disc: usize) -> (f64, f64) {
        let s = self.slot(disc);
        (self.xs.r[1][s] / self.dt, self.zs.r[1][s] / self.dt)
    }

    /// Diameter of original disc `disc` (m).
    pub fn diameter(&self, disc: usize) -> f64 {
        self.diameter[self.slot(disc)]
    }

    /// The discs' current state in their original order: a restart point for
    /// [`Simulation::from_discs`] (lab frame, x wrapped into `[0, L)`).
    pub fn discs(&self) -> Vec<DiscInit> {
        (0..self.n())
            .map(|k| {
                let (x, z) = self.position(k);
                let (vx, vz) = self.velocity(k);
                DiscInit {
                    diameter_m: self.diameter(k),
                    x_m: x.rem_euclid(self.model.width_m),
                    z_m: z,
                    vx_m_s: vx,
                    vz_m_s: vz,
                }
            })
            .collect()
    }

    /// Mass of original disc `disc` (in `<m>`).
    pub fn mass(&self, disc: usize) -> f64 {
        self.mass[self.slot(disc)]
    }

    /// Total horizontal momentum (`<m> m/s`).
    pub fn momentum_x(&self) -> f64 {
        let inv_dt = 1.0 / self.dt;
        self.mass
            .iter()
            .zip(&self.xs.r[1])
            .map(|(m, v)| m * v * inv_dt)
            .sum()
    }

    /// Total vertical momentum (`<m> m/s`).
    pub fn momentum_z(&self) -> f64 {
        let inv_dt = 1.0 / self.dt;
        self.mass
            .iter()
            .zip(&self.zs.r[1])
            .map(|(m, v)| m * v * inv_dt)
            .sum()
    }

    /// Kinetic energy (`<m> m^2/s^2`).
    pub fn kinetic_energy(&self) -> f64 {
        self.disc_sums().kinetic
    }

    /// Total energy: kinetic + gravitational (from z = 0) + elastic of the last force
    /// evaluation (`<m> m^2/s^2`).
    pub fn total_energy(&self) -> f64 {
        let sums = self.disc_sums();
        sums.kinetic + sums.gravitational + self.last_tally.elastic
    }

    /// Mean squared velocity per disc (m^2/s^2).
    fn mean_sq_velocity(&self) -> f64 {
        let inv_dt2 = 1.0 / (self.dt * self.dt);
        let s: f64 = (0..self.n())
            .map(|i| self.xs.r[1][i].powi(2) + self.zs.r[1][i].powi(2))
            .sum();
        s * inv_dt2 / self.n().max(1) as f64
    }

    /// Change the time step to `dt` (s), if it is another: the scaled derivatives
    /// `r_k = dt^k / k! d^k r / dt^k` of every disc are multiplied by `(dt / dt_before)^k`,
    /// the same motion at the new step. Returns whether it changed.
    fn rescale_time_step(&mut self, dt: f64) -> bool {
        if dt == self.dt {
            return false;
        }
        let ratio = dt / self.dt;
        let values = crate::integrator::values(self.scheme);
        for axis in [&mut self.xs, &mut self.zs] {
            let mut factor = 1.0;
            for r in &mut axis.r[1..values] {
                factor *= ratio;
                r.iter_mut().for_each(|v| *v *= factor);
            }
        }
        self.set_time_step_constants(dt);
        true
    }

    /// The constants that follow from the time step, for `dt` (s); the state is left as it is.
    pub(super) fn set_time_step_constants(&mut self, dt: f64) {
        self.dt = dt;
        let h = self.mass.iter().map(|m| 0.5 * dt * dt / m);
        self.half_dt2_over_mass.fill_from(h);
        let c = &self.model.contact;
        self.force_params.damping_normal_over_dt = c.damping_normal_per_s / dt;
        self.force_params.damping_shear_over_dt = c.damping_shear_per_s / dt;
    }

    /// Integrate with `scheme` from now on. Where it keeps fewer scaled derivatives than the
    /// scheme before, those it does not keep are zeroed, so that the scheme after it, when it
    /// keeps more, starts them from rest (as a run starts from the placement) rather than from
    /// values left behind before the one between.
    pub(super) fn switch_scheme(&mut self, scheme: Scheme) {
        if scheme == self.scheme {
            return;
        }
        let kept = crate::integrator::values(scheme);
        for axis in [&mut self.xs, &mut self.zs] {
            axis.r[kept..].iter_mut().for_each(|r| r.fill(0.0));
        }
        self.scheme = scheme;
    }

    /// The scheme integrating now: settling's ([`StabilityReport::settle_scheme`]) from the
    /// start of settling to the start of shaking, the run's otherwise.
    pub fn scheme(&self) -> Scheme {
        self.scheme
    }

    /// Start the belt: the shaking phase begins at t = 0 (phase 0 of eq. 1), at the run's time
    /// step and with the run's scheme, every disc given the protocol's initial horizontal
    /// velocity ([`Protocol::initial_vx_m_s`], default 0), and the energy ledger started.
    pub fn start_shaking(&mut self) {
        self.rescale_time_step(self.stability.dt_s);
        self.switch_scheme(self.variant.scheme);
        self.phase = Phase::Shake;
        self.belt_on = true;
        self.step = 0;
        self.max_overlap = 0.0;
        if self.protocol.initial_vx_m_s != 0.0 {
            let v = self.protocol.initial_vx_m_s * self.dt;
            self.xs.r[1].iter_mut().for_each(|x| *x += v);
        }
        // The belt starts at its phase 0 with its full speed, so the rates of the belt's work
        // and of the dissipation jump at t = 0: the first step's trapezoid takes its other end
        // from the forces at t = 0 with the belt moving, not from the last step at rest (which
        // left half the first step's work out of the balance: a residual of 25% of the
        // throughput at step 1, 0.4% still at step 20). Nothing reads these forces before the
        // next step's evaluation replaces them.
        let start = self.evaluate_forces_with(self.belt_at(0));
        self.ledger = EnergyLedger::starting_at(self.total_energy(), &start);
    }

    /// Start a fresh energy ledger at the current total energy, from the rates of the last
    /// force evaluation (the belt at rest: at setup and at settling's start).
    fn reset_ledger(&mut self) {
        self.ledger = EnergyLedger::starting_at(self.total_energy(), &self.last_tally);
    }

    /// Forces at the current (predicted) state into `fx`, `fz`, with the belt at the end of
    /// the step being taken.
    #[inline(always)]
    fn forces<const SHEAR: bool, const OBSTACLE: bool>(&mut self) -> Tally {
        self.forces_with::<SHEAR, OBSTACLE>(self.belt_for_step())
    }

    /// Forces at the current state into `fx`, `fz`, with the belt `belt`.
    #[inline(always)]
    fn forces_with<const SHEAR: bool, const OBSTACLE: bool>(&mut self, belt: BeltState) -> Tally {
        let widths = Widths {
            belt: self.vectors,
            pairs: self.pair_vectors,
        };
        let wide = Some((widths, &mut self.list.touching[..]));
        forces::evaluate::<SHEAR, OBSTACLE>(
            &self.force_params,
            belt,
            self.obstacle,
            DiscView {
                radius: &self.radius,
                inv_diameter: &self.inv_diameter,
                meff_belt: &self.meff_belt,
                meff_obstacle: &self.meff_obstacle,
            },
            Kinematics {
                x: &self.xs.r[0],
                z: &self.zs.r[0],
                vx: &self.xs.r[1],
                vz: &self.zs.r[1],
            },
            &self.list.pair_i,
            &self.list.pair_j,
            &self.list.pair_sum,
            &self.list.pair_meff,
            &self.list.near_obstacle,
            wide,
            &mut self.fx,
            &mut self.fz,
        )
    }

    /// [`Self::forces`] of the variant chosen at setup (outside the step loop).
    fn evaluate_forces(&mut self) -> Tally {
        self.evaluate_forces_with(self.belt_for_step())
    }

    /// [`Self::forces_with`] the belt `belt`, of the variant chosen at setup (outside the step
    /// loop).
    fn evaluate_forces_with(&mut self, belt: BeltState) -> Tally {
        match (self.variant.shear, self.variant.obstacle) {
            (true, true) => self.forces_with::<true, true>(belt),
            (true, false) => self.forces_with::<true, false>(belt),
            (false, true) => self.forces_with::<false, true>(belt),
            (false, false) => self.forces_with::<false, false>(belt),
        }
    }

    /// Wrap x into the box, rebuild the neighbour list, and keep large systems in cell order.
    fn rebuild_list(&mut self) -> Result<(), Abort> {
        let n = self.n();
        let width = self.model.width_m;
        for i in 0..n {
            let (x, z) = (self.xs.r[0][i], self.zs.r[0][i]);
            if !x.is_finite() || !z.is_finite() {
                return Err(self.abort(
                    AbortKind::NonFinite {
                        quantity: "position",
                    },
                    Some(i),
                    if x.is_finite() { z } else { x },
                ));
            }
            if !(0.0..width).contains(&x) {
                let k = (x / width).floor();
                self.xs.r[0][i] = (x - k * width).clamp(0.0, width * (1.0 - f64::EPSILON));
                self.image[i] += k as i64;
            }
        }
        self.build_list();
        if n >= SORT_MIN_DISCS && self.list.builds % SORT_EVERY_BUILDS == 1 {
            self.permute_to_list_order();
            self.build_list();
        }
        Ok(())
    }

    /// Build the list on the discs as they are, each with its skin from its speed relative to
    /// the bed's mean velocity (the list caps it at half the largest pair skin).
    fn build_list(&mut self) {
        let n = self.n();
        let lo = 0.5 * self.protocol.skin_min_m;
        let lifetime = self.protocol.skin_lifetime_steps;
        let (vx, vz) = (&self.xs.r[1][..n], &self.zs.r[1][..n]);
        let inv_n = 1.0 / n.max(1) as f64;
        let mean_x = vx.iter().sum::<f64>() * inv_n;
        let mean_z = vz.iter().sum::<f64>() * inv_n;
        let mut skins = std::mem::take(&mut self.scratch_f64);
        skins.fill_from(vx.iter().zip(vz).map(|(&x, &z)| {
            let (dx, dz) = (x - mean_x, z - mean_z);
            lo + lifetime * (dx * dx + dz * dz).sqrt()
        }));
        self.list.build_with_skins(
            &self.xs.r[0],
            &self.zs.r[0],
            &self.radius,
            &self.mass,
            Some(&skins),
            &self.list_geometry,
            self.vectors,
        );
        self.scratch_f64 = skins;
    }

    /// Put the per-disc constants (the diameters and what follows from them) in storage order
    /// `order`: slot s gets what slot `order[s]` holds now.
    fn permute_constants(&mut self, order: &[u32]) {
        let mut buf = std::mem::take(&mut self.scratch_f64);
        for v in [
            &mut self.diameter,
            &mut self.radius,
            &mut self.inv_diameter,
            &mut self.mass,
            &mut self.half_dt2_over_mass,
            &mut self.meff_belt,
            &mut self.meff_obstacle,
        ] {
            buf.fill_from(order.iter().map(|&o| v[o as usize]));
            std::mem::swap(v, &mut buf);
        }
        self.scratch_f64 = buf;
    }

    /// Reorder every per-disc vector into the list's cell order (`id` follows, so that the
    /// original indices are kept).
    fn permute_to_list_order(&mut self) {
        let order = std::mem::take(&mut self.list.order);
        let mut float_buf = std::mem::take(&mut self.scratch_f64);
        let mut permute = |v: &mut Column| {
            float_buf.fill_from(order.iter().map(|&o| v[o as usize]));
            std::mem::swap(v, &mut float_buf);
        };
        for a in [&mut self.xs, &mut self.zs] {
            for r in a.r.iter_mut() {
                permute(r);
            }
        }
        self.scratch_f64 = float_buf;
        self.permute_constants(&order);
        let mut int_buf = std::mem::take(&mut self.scratch_i64);
        int_buf.clear();
        int_buf.extend(order.iter().map(|&o| self.image[o as usize]));
        std::mem::swap(&mut self.image, &mut int_buf);
        int_buf.clear();
        int_buf.extend(order.iter().map(|&o| self.id[o as usize] as i64));
        for (dst, &v) in self.id.iter_mut().zip(&int_buf) {
            *dst = v as u32;
        }
        self.scratch_i64 = int_buf;
        self.list.order = order;
    }

    /// The abort of a guard that tripped now, blaming the disc in storage `slot` if any.
    fn abort(&self, kind: AbortKind, slot: Option<usize>, value: f64) -> Abort {
        Abort {
            kind,
            phase: self.phase,
            step: self.step,
            time_s: self.time_s(),
            particle: slot.map(|s| self.id[s] as usize),
            value,
            stability_margin: self.stability.margin,
        }
    }
}

/// The paper's scene settled, with the belt just started: the bed the unit tests shake.
#[cfg(test)]
pub(crate) fn settled_paper_bed() -> Simulation {
    let model = Model::paper();
    let protocol = Protocol::paper(&model);
    let mut sim = Simulation::new(model, protocol).expect("the paper's scene");
    sim.settle(&mut |_| {}).expect("settles");
    sim.start_shaking();
    sim
}
