//! The simulation: state, the step loop, and the settle / shake / average protocol.

use serde::{Deserialize, Serialize};

use crate::error::{Abort, AbortKind, Phase, SetupError};
use crate::forces::{self, BeltState, DiscView, ForceParams, Kinematics, ObstacleGeom, Tally};
use crate::integrator::{correct_both, predict_both, Axis, SchemeKind, Vv, G5, G6};
use crate::math::Real;
use crate::model::{effective_mass, Model, Protocol, Scheme};
use crate::neighbors::{ListGeometry, VerletList};
use crate::observe::{Block, Series, Snapshot, Trajectory};
use crate::rng::Rng;
use crate::stability::{self, StabilityReport};

/// Initial condition of one disc, for hand-built configurations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscInit {
    /// Diameter (m).
    pub diameter_m: Real,
    /// Centre (m).
    pub x_m: Real,
    /// Centre (m).
    pub z_m: Real,
    /// Velocity (m/s).
    pub vx_m_s: Real,
    /// Velocity (m/s).
    pub vz_m_s: Real,
}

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

/// How settling ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SettleOutcome {
    /// Whether the mean squared velocity dropped below the threshold.
    pub settled: bool,
    /// Steps spent settling.
    pub steps: u64,
    /// Time spent settling (s).
    pub time_s: f64,
    /// Mean squared velocity per disc at the end (m^2/s^2).
    pub mean_sq_velocity_m2_s2: f64,
}

/// Progress report, sent once per belt cycle while shaking and about as often while settling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Current phase.
    pub phase: Phase,
    /// Shaking cycles done.
    pub cycle: u64,
    /// Shaking cycles in the run.
    pub cycles_total: u64,
    /// Simulated time in the phase (s).
    pub time_s: f64,
    /// Mean squared velocity per disc (m^2/s^2).
    pub mean_sq_velocity_m2_s2: f64,
}

/// What a run reports while it goes: progress about once per belt cycle, and each block of the
/// averaging window as soon as it is complete.
#[derive(Clone, Copy, Debug)]
pub enum Event<'a> {
    /// Progress.
    Progress(&'a Progress),
    /// Block `index` of the averaging window is complete.
    Block {
        /// Index in the averaging window.
        index: usize,
        /// The block.
        block: &'a Block,
    },
}

/// Energy bookkeeping, per `<m>`: `E(t) - E(t0) = W_belt - D` in exact arithmetic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyLedger {
    /// Total energy (kinetic + gravitational + elastic) at the start of the phase.
    pub e0: f64,
    /// Work done by the belt since.
    pub work: f64,
    /// Energy dissipated since.
    pub dissipated: f64,
    /// Sum of |work| and dissipation increments: the energy that flowed through the system.
    pub throughput: f64,
    /// Largest kinetic energy seen at a check since the start of the phase: the energy that
    /// gravity and the springs exchange with the motion, which the throughput does not count
    /// (a single disc bouncing without loss has no throughput at all).
    #[serde(default)]
    pub kinetic_max: f64,
    /// Largest |residual| / scale seen.
    pub worst_relative: f64,
    prev_work: f64,
    prev_diss: f64,
}

impl EnergyLedger {
    fn add(&mut self, t: &Tally) {
        let dw = 0.5 * (self.prev_work + t.belt_work);
        let dd = 0.5 * (self.prev_diss + t.dissipated);
        self.work += dw;
        self.dissipated += dd;
        self.throughput += dw.abs() + dd;
        self.prev_work = t.belt_work;
        self.prev_diss = t.dissipated;
    }
}

/// Everything a finished run produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunOutput {
    /// Kernel variant that ran.
    pub variant: Variant,
    /// Time step (s).
    pub dt_s: f64,
    /// Steps per belt cycle.
    pub steps_per_cycle: u64,
    /// Settling.
    pub settle: SettleOutcome,
    /// Blocks of the averaging window, in order.
    pub blocks: Vec<Block>,
    /// Per-sample series of the shaking phase.
    pub series: Series,
    /// One cycle of trajectories, if requested.
    pub trajectory: Option<Trajectory>,
    /// Snapshots, if requested.
    pub snapshots: Vec<Snapshot>,
    /// Energy ledger of the shaking phase.
    pub energy: EnergyLedger,
    /// Largest overlap / smaller diameter in the shaking phase.
    pub max_overlap: f64,
    /// Neighbour-list builds.
    pub list_builds: u64,
    /// Steps in all.
    pub steps: u64,
}

/// A simulation: an immutable model and protocol, and one mutable state.
#[derive(Clone, Debug)]
pub struct Simulation {
    model: Model,
    protocol: Protocol,
    stability: StabilityReport,
    variant: Variant,
    dt: f64,
    spc: u64,
    // Per disc, in storage order (permuted for locality); `id` maps back.
    id: Vec<u32>,
    image: Vec<i64>,
    diameter: Vec<f64>,
    rad: Vec<f64>,
    inv_d: Vec<f64>,
    mass: Vec<f64>,
    c2m: Vec<f64>,
    meff_belt: Vec<f64>,
    meff_obst: Vec<f64>,
    xs: Axis,
    zs: Axis,
    fx: Vec<f64>,
    fz: Vec<f64>,
    scratch: Vec<f64>,
    scratch_i: Vec<i64>,
    list: VerletList,
    geom: ListGeometry,
    fp: ForceParams,
    obstacle: Option<ObstacleGeom>,
    // Time.
    phase: Phase,
    step: u64,
    belt_on: bool,
    total_steps: u64,
    ledger: EnergyLedger,
    last: Tally,
    max_overlap: f64,
    window_overlap: f64,
}

/// Placement lattice pitch, in units of the largest diameter.
pub(crate) const LATTICE_PITCH: f64 = 1.05;
/// Re-sort discs into cell order every this many list builds (large systems only).
const SORT_EVERY_BUILDS: u64 = 64;
/// Systems at least this large are kept in cell order.
const SORT_MIN_DISCS: usize = 2048;

impl Simulation {
    /// Set up a run: resolve and check the time step, place the discs at random
    /// (non-overlapping, jittered lattice) with the protocol's seed.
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
        let spc = stability.steps_per_cycle;
        let n = discs.len();
        let variant = Variant {
            scheme: protocol.scheme,
            shear: model.contact.damping_shear_per_s != 0.0,
            obstacle: model.obstacle.is_some(),
        };
        let diameter: Vec<f64> = discs.iter().map(|d| d.diameter_m).collect();
        let mass: Vec<f64> = diameter.iter().map(|&d| model.mass_of(d)).collect();
        let wall = model.wall_disc_mass();
        let obst_m = model.obstacle_mass();
        let mut xs = Axis::zeros(n);
        let mut zs = Axis::zeros(n);
        for (i, d) in discs.iter().enumerate() {
            xs.r[0][i] = d.x_m.rem_euclid(model.width_m);
            zs.r[0][i] = d.z_m;
            xs.r[1][i] = d.vx_m_s * dt;
            zs.r[1][i] = d.vz_m_s * dt;
        }
        let d_max = diameter.iter().copied().fold(0.0, f64::max);
        let obstacle = model.obstacle.map(|o| ObstacleGeom {
            x: o.x_m,
            z: o.z_m,
            r: 0.5 * o.diameter_m,
            inv_d: 1.0 / o.diameter_m,
        });
        let mut sim = Self {
            id: (0..n as u32).collect(),
            image: vec![0; n],
            rad: diameter.iter().map(|d| 0.5 * d).collect(),
            inv_d: diameter.iter().map(|d| 1.0 / d).collect(),
            c2m: mass.iter().map(|m| 0.5 * dt * dt / m).collect(),
            meff_belt: mass.iter().map(|&m| effective_mass(m, wall)).collect(),
            meff_obst: mass.iter().map(|&m| effective_mass(m, obst_m)).collect(),
            diameter,
            mass,
            xs,
            zs,
            fx: vec![0.0; n],
            fz: vec![0.0; n],
            scratch: Vec::with_capacity(n),
            scratch_i: Vec::with_capacity(n),
            list: VerletList::with_capacity(n),
            geom: ListGeometry {
                width: model.width_m,
                skin: protocol.skin_m,
                d_max,
                obstacle: obstacle.map(|o| (o.x, o.z, o.r)),
            },
            fp: ForceParams {
                k: model.contact.stiffness_per_s2,
                gn_h: model.contact.damping_normal_per_s / dt,
                gs_h: model.contact.damping_shear_per_s / dt,
                width: model.width_m,
                half: 0.5 * model.width_m,
                inv_d_mean: 1.0 / model.mean_diameter_m,
            },
            obstacle,
            phase: Phase::Settle,
            step: 0,
            belt_on: false,
            total_steps: 0,
            ledger: EnergyLedger::default(),
            last: Tally::default(),
            max_overlap: 0.0,
            window_overlap: 0.0,
            stability,
            variant,
            dt,
            spc,
            model,
            protocol,
        };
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
        self.last = t;
        let g_h2 = -0.5 * self.model.gravity_m_s2 * self.dt * self.dt;
        for i in 0..self.n() {
            self.xs.r[2][i] = self.fx[i] * self.c2m[i];
            self.zs.r[2][i] = self.fz[i] * self.c2m[i] + g_h2;
        }
    }

    /// Number of discs.
    pub fn n(&self) -> usize {
        self.id.len()
    }
    /// Time step (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Steps per belt cycle.
    pub fn steps_per_cycle(&self) -> u64 {
        self.spc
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

    fn slot(&self, disc: usize) -> usize {
        // Storage slot of original disc `disc` (linear scan: used by tests and outputs only).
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
        let inv_dt2 = 1.0 / (self.dt * self.dt);
        let mut e = 0.0;
        for i in 0..self.n() {
            let (vx, vz) = (self.xs.r[1][i], self.zs.r[1][i]);
            e += 0.5 * self.mass[i] * (vx * vx + vz * vz) * inv_dt2;
        }
        e
    }

    /// Total energy: kinetic + gravitational (from z = 0) + elastic of the last force
    /// evaluation (`<m> m^2/s^2`).
    pub fn total_energy(&self) -> f64 {
        self.kinetic_energy() + self.gravitational_energy() + self.last.elastic
    }

    /// Gravitational energy from z = 0 (`<m> m^2/s^2`).
    fn gravitational_energy(&self) -> f64 {
        let g = self.model.gravity_m_s2;
        self.mass
            .iter()
            .zip(&self.zs.r[0])
            .map(|(m, z)| m * g * z)
            .sum()
    }

    fn mean_sq_velocity(&self) -> f64 {
        let inv_dt2 = 1.0 / (self.dt * self.dt);
        let s: f64 = (0..self.n())
            .map(|i| self.xs.r[1][i].powi(2) + self.zs.r[1][i].powi(2))
            .sum();
        s * inv_dt2 / self.n().max(1) as f64
    }

    /// Belt state at shaking time `t` (s); at rest at z = 0 while the belt is off.
    fn belt_at(&self, t: f64) -> BeltState {
        if !self.belt_on {
            return BeltState::default();
        }
        let b = &self.model.belt;
        let w = b.omega();
        let (s, c) = (w * t).sin_cos();
        BeltState {
            z: b.amplitude_z_m * s,
            vx_h: b.amplitude_x_m * w * c * self.dt,
            vz_h: b.amplitude_z_m * w * c * self.dt,
        }
    }

    /// Belt position (x, z) at the current time (m).
    pub fn belt_position(&self) -> (f64, f64) {
        if !self.belt_on {
            return (0.0, 0.0);
        }
        let b = &self.model.belt;
        let s = (b.omega() * self.time_s()).sin();
        (b.amplitude_x_m * s, b.amplitude_z_m * s)
    }

    /// Start the belt: the shaking phase begins at t = 0 (phase 0 of eq. 1).
    pub fn start_shaking(&mut self) {
        self.phase = Phase::Shake;
        self.belt_on = true;
        self.step = 0;
        self.max_overlap = 0.0;
        self.reset_ledger();
    }

    fn reset_ledger(&mut self) {
        self.ledger = EnergyLedger {
            e0: self.total_energy(),
            ..EnergyLedger::default()
        };
        self.ledger.prev_diss = self.last.dissipated;
    }

    /// Forces at the current (predicted) state into `fx`, `fz`, with the belt at the end of
    /// the step being taken.
    #[inline(always)]
    fn forces<const SHEAR: bool, const OBSTACLE: bool>(&mut self) -> Tally {
        let belt = self.belt_at((self.step + 1) as f64 * self.dt);
        forces::evaluate::<SHEAR, OBSTACLE>(
            &self.fp,
            belt,
            self.obstacle,
            DiscView {
                rad: &self.rad,
                inv_d: &self.inv_d,
                mass: &self.mass,
                meff_belt: &self.meff_belt,
                meff_obst: &self.meff_obst,
            },
            Kinematics {
                x: &self.xs.r[0],
                z: &self.zs.r[0],
                vx: &self.xs.r[1],
                vz: &self.zs.r[1],
            },
            &self.list.pair_i,
            &self.list.pair_j,
            &self.list.near_obstacle,
            &mut self.fx,
            &mut self.fz,
        )
    }

    fn evaluate_forces(&mut self) -> Tally {
        match (self.variant.shear, self.variant.obstacle) {
            (true, true) => self.forces::<true, true>(),
            (true, false) => self.forces::<true, false>(),
            (false, true) => self.forces::<false, true>(),
            (false, false) => self.forces::<false, false>(),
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
        self.list
            .build(&self.xs.r[0], &self.zs.r[0], &self.rad, &self.geom);
        if n >= SORT_MIN_DISCS && self.list.builds % SORT_EVERY_BUILDS == 1 {
            self.permute_to_list_order();
            self.list
                .build(&self.xs.r[0], &self.zs.r[0], &self.rad, &self.geom);
        }
        Ok(())
    }

    fn permute_to_list_order(&mut self) {
        let order = std::mem::take(&mut self.list.order);
        let mut buf = std::mem::take(&mut self.scratch);
        let mut permute = |v: &mut Vec<f64>| {
            buf.clear();
            buf.extend(order.iter().map(|&o| v[o as usize]));
            std::mem::swap(v, &mut buf);
        };
        for a in [&mut self.xs, &mut self.zs] {
            for r in a.r.iter_mut() {
                permute(r);
            }
        }
        for v in [
            &mut self.diameter,
            &mut self.rad,
            &mut self.inv_d,
            &mut self.mass,
            &mut self.c2m,
            &mut self.meff_belt,
            &mut self.meff_obst,
        ] {
            permute(v);
        }
        self.scratch = buf;
        let mut bi = std::mem::take(&mut self.scratch_i);
        bi.clear();
        bi.extend(order.iter().map(|&o| self.image[o as usize]));
        std::mem::swap(&mut self.image, &mut bi);
        bi.clear();
        bi.extend(order.iter().map(|&o| self.id[o as usize] as i64));
        for (dst, &v) in self.id.iter_mut().zip(&bi) {
            *dst = v as u32;
        }
        self.scratch_i = bi;
        self.list.order = order;
    }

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

    /// Advance by `steps` steps with the variant chosen at setup.
    pub fn advance(&mut self, steps: u64) -> Result<(), Abort> {
        let _ftz = FlushDenormals::new();
        let v = self.variant;
        macro_rules! go {
            ($s:ty) => {
                match (v.shear, v.obstacle) {
                    (true, true) => self.advance_impl::<$s, true, true>(steps),
                    (true, false) => self.advance_impl::<$s, true, false>(steps),
                    (false, true) => self.advance_impl::<$s, false, true>(steps),
                    (false, false) => self.advance_impl::<$s, false, false>(steps),
                }
            };
        }
        match v.scheme {
            Scheme::Gear6 => go!(G6),
            Scheme::Gear5 => go!(G5),
            Scheme::Verlet => go!(Vv),
        }
    }

    fn advance_impl<S: SchemeKind, const SHEAR: bool, const OBSTACLE: bool>(
        &mut self,
        steps: u64,
    ) -> Result<(), Abort> {
        let g_h2 = -0.5 * self.model.gravity_m_s2 * self.dt * self.dt;
        let limit = self.protocol.guards.max_overlap_fraction;
        let lim2 = 0.25 * self.geom.skin * self.geom.skin;
        for _ in 0..steps {
            let moved = predict_both::<S>(
                &mut self.xs,
                &mut self.zs,
                &self.list.x_ref,
                &self.list.z_ref,
                lim2,
            );
            if moved {
                self.rebuild_list()?;
            }
            let t = self.forces::<SHEAR, OBSTACLE>();
            correct_both::<S>(
                &mut self.xs,
                &mut self.zs,
                &self.fx,
                &self.fz,
                &self.c2m,
                g_h2,
            );
            self.step += 1;
            self.total_steps += 1;
            self.ledger.add(&t);
            self.last = t;
            self.max_overlap = self.max_overlap.max(t.max_overlap);
            self.window_overlap = self.window_overlap.max(t.max_overlap);
            // `!(a <= b)`: a NaN overlap aborts too.
            if !(t.max_overlap <= limit) {
                return Err(self.abort(
                    AbortKind::Overlap { limit },
                    Some(t.worst as usize),
                    t.max_overlap,
                ));
            }
        }
        Ok(())
    }

    /// Check velocities and the energy balance; returns the relative residual.
    pub fn check(&mut self) -> Result<f64, Abort> {
        for i in 0..self.n() {
            let (vx, vz) = (self.xs.r[1][i], self.zs.r[1][i]);
            if !(vx.is_finite() && vz.is_finite()) {
                return Err(self.abort(
                    AbortKind::NonFinite {
                        quantity: "velocity",
                    },
                    Some(i),
                    if vx.is_finite() { vz } else { vx } / self.dt,
                ));
            }
        }
        let ke = self.kinetic_energy();
        let e = ke + self.gravitational_energy() + self.last.elastic;
        self.ledger.kinetic_max = self.ledger.kinetic_max.max(ke);
        let l = &self.ledger;
        let residual = e - l.e0 - l.work + l.dissipated;
        let floor = 1e-3 * self.n() as f64 * self.model.gravity_m_s2 * self.model.mean_diameter_m;
        let scale = l.throughput + l.kinetic_max + floor;
        let rel = residual / scale;
        if rel.abs() > self.ledger.worst_relative {
            self.ledger.worst_relative = rel.abs();
        }
        let tol = self.protocol.guards.energy_tolerance;
        if !(rel.abs() <= tol) {
            return Err(self.abort(AbortKind::EnergyBalance { tolerance: tol }, None, rel));
        }
        Ok(rel)
    }

    /// Let the discs fall with the belt at rest until the mean squared velocity per disc is
    /// below the threshold, or the time limit is reached.
    pub fn settle(&mut self, observer: &mut dyn FnMut(Event<'_>)) -> Result<SettleOutcome, Abort> {
        self.phase = Phase::Settle;
        self.belt_on = false;
        let chunk = (self.spc / self.protocol.samples_per_cycle.max(1)).max(1);
        let max_steps = (self.protocol.settle_max_s / self.dt).ceil() as u64;
        let mut since_report = 0;
        loop {
            self.advance(chunk)?;
            self.check()?;
            let msv = self.mean_sq_velocity();
            since_report += chunk;
            if since_report >= self.spc {
                since_report = 0;
                observer(Event::Progress(&Progress {
                    phase: Phase::Settle,
                    cycle: 0,
                    cycles_total: self.protocol.transient_cycles + self.protocol.average_cycles,
                    time_s: self.time_s(),
                    mean_sq_velocity_m2_s2: msv,
                }));
            }
            let settled = msv < self.protocol.settle_threshold_m2_s2;
            if settled || self.step >= max_steps {
                return Ok(SettleOutcome {
                    settled,
                    steps: self.step,
                    time_s: self.time_s(),
                    mean_sq_velocity_m2_s2: msv,
                });
            }
        }
    }

    /// Take a sample into `block` and `series`.
    fn sample(&mut self, block: Option<&mut Block>, series: &mut Series) -> Result<(), Abort> {
        let rel = self.check()?;
        let inv_dt = 1.0 / self.dt;
        let (_, zb) = self.belt_position();
        let n = self.n();
        let mut vx_sum = 0.0;
        let mut px = 0.0;
        for i in 0..n {
            let vx = self.xs.r[1][i] * inv_dt;
            vx_sum += vx;
            px += self.mass[i] * vx;
        }
        let vx_mean = vx_sum / n.max(1) as f64;
        let ke = self.kinetic_energy();
        series.time_s.push(self.time_s());
        series.vx_m_s.push(vx_mean);
        series.kinetic.push(ke);
        series.momentum_x.push(px);
        series.energy_residual.push(rel);
        if let Some(b) = block {
            let w = self.protocol.recording.bin_width_m;
            let inv_w = 1.0 / w;
            let nb = b.count.len();
            for i in 0..n {
                let h = (self.zs.r[0][i] - zb) * inv_w;
                if h < 0.0 {
                    b.below += 1;
                } else if (h as usize) < nb {
                    let k = h as usize;
                    b.count[k] += 1.0;
                    b.vx_bin_sum_m_s[k] += self.xs.r[1][i] * inv_dt;
                } else {
                    b.above += 1;
                }
            }
            b.samples += 1;
            b.vx_sum_m_s += vx_mean;
            b.kinetic_sum += ke;
            if self.last.belt_contacts == 0 {
                b.airborne_samples += 1;
            }
        }
        Ok(())
    }

    fn snapshot(&self, cycle: u64) -> Snapshot {
        let n = self.n();
        let mut s = Snapshot {
            cycle,
            time_s: self.time_s(),
            belt_x_m: self.belt_position().0,
            belt_z_m: self.belt_position().1,
            x_m: vec![0.0; n],
            z_m: vec![0.0; n],
            vx_m_s: vec![0.0; n],
            vz_m_s: vec![0.0; n],
            diameter_m: vec![0.0; n],
        };
        let inv_dt = 1.0 / self.dt;
        for i in 0..n {
            let o = self.id[i] as usize;
            s.x_m[o] = self.xs.r[0][i].rem_euclid(self.model.width_m);
            s.z_m[o] = self.zs.r[0][i];
            s.vx_m_s[o] = self.xs.r[1][i] * inv_dt;
            s.vz_m_s[o] = self.zs.r[1][i] * inv_dt;
            s.diameter_m[o] = self.diameter[i];
        }
        s
    }

    fn trajectory_frame(&self, t: &mut Trajectory) {
        let n = self.n();
        let mut x = vec![0.0; n];
        let mut z = vec![0.0; n];
        for i in 0..n {
            let o = self.id[i] as usize;
            x[o] = self.xs.r[0][i] + self.image[i] as f64 * self.model.width_m;
            z[o] = self.zs.r[0][i];
        }
        t.time_s.push(self.time_s());
        t.belt_z_m.push(self.belt_position().1);
        t.x_m.push(x);
        t.z_m.push(z);
    }

    /// The whole protocol: settle, shake through the transient, average; `observer` hears of
    /// progress about once per belt cycle and of each block when it is complete.
    pub fn run(mut self, observer: &mut dyn FnMut(Event<'_>)) -> Result<RunOutput, Abort> {
        let settle = self.settle(observer)?;
        self.start_shaking();
        if self.protocol.initial_vx_m_s != 0.0 {
            let v = self.protocol.initial_vx_m_s * self.dt;
            self.xs.r[1].iter_mut().for_each(|x| *x += v);
            self.reset_ledger();
        }
        let p = self.protocol.clone();
        let spc = self.spc;
        let total_cycles = p.transient_cycles + p.average_cycles;
        let nsamp = p.samples_per_cycle.clamp(1, spc);
        let sample_offsets: Vec<u64> = (0..nsamp).map(|s| s * spc / nsamp).collect();
        let traj_every = p.recording.trajectory_every_steps.map(|e| e.clamp(1, spc));
        let traj_cycle = total_cycles - 1;
        let snap_cycles: Vec<u64> = if p.recording.snapshots == 0 || p.average_cycles == 0 {
            Vec::new()
        } else {
            let s = u64::from(p.recording.snapshots).min(p.average_cycles);
            let spacing = p.average_cycles / s;
            (0..s)
                .map(|k| total_cycles - 1 - (s - 1 - k) * spacing)
                .collect()
        };
        let bins = p.recording.bin_count;
        let mut series = Series::default();
        let mut blocks = Vec::new();
        let mut snapshots = Vec::new();
        let mut trajectory = traj_every.map(|e| Trajectory {
            every_steps: e,
            ..Trajectory::default()
        });
        let mut block: Option<Block> = None;
        let mut block_energy = (0.0, 0.0);

        for cycle in 0..total_cycles {
            let averaging = cycle >= p.transient_cycles;
            if averaging && block.is_none() {
                block = Some(Block::new(cycle, bins));
                self.window_overlap = 0.0;
                block_energy = (self.ledger.work, self.ledger.dissipated);
                if cycle == p.transient_cycles {
                    series.first_averaged = series.time_s.len();
                }
            }
            observer(Event::Progress(&Progress {
                phase: Phase::Shake,
                cycle,
                cycles_total: total_cycles,
                time_s: self.time_s(),
                mean_sq_velocity_m2_s2: self.mean_sq_velocity(),
            }));
            if snap_cycles.contains(&cycle) {
                snapshots.push(self.snapshot(cycle));
            }
            // Events within the cycle: samples, and trajectory frames in the recorded cycle.
            let base = cycle * spc;
            let mut si = 0;
            let mut next_traj = (cycle == traj_cycle && traj_every.is_some()).then_some(0);
            loop {
                let o = self.step - base;
                if si < sample_offsets.len() && sample_offsets[si] == o {
                    let b = if averaging { block.as_mut() } else { None };
                    self.sample(b, &mut series)?;
                    si += 1;
                }
                if let (Some(nt), Some(tr), Some(e)) = (next_traj, trajectory.as_mut(), traj_every)
                {
                    if nt == o {
                        self.trajectory_frame(tr);
                        next_traj = Some(nt + e).filter(|&v| v <= spc);
                    }
                }
                if o >= spc {
                    break;
                }
                let mut next = spc;
                if si < sample_offsets.len() {
                    next = next.min(sample_offsets[si]);
                }
                if let Some(nt) = next_traj {
                    next = next.min(nt);
                }
                self.advance(next - o)?;
            }
            if let Some(b) = block.as_mut() {
                b.cycles += 1;
                if b.cycles == p.block_cycles || cycle + 1 == total_cycles {
                    let mut done = block.take().unwrap_or_else(|| Block::new(cycle, bins));
                    done.max_overlap = self.window_overlap;
                    done.belt_work = self.ledger.work - block_energy.0;
                    done.dissipated = self.ledger.dissipated - block_energy.1;
                    blocks.push(done);
                    if let Some(b) = blocks.last() {
                        observer(Event::Block {
                            index: blocks.len() - 1,
                            block: b,
                        });
                    }
                }
            }
        }
        self.check()?;
        Ok(RunOutput {
            variant: self.variant,
            dt_s: self.dt,
            steps_per_cycle: spc,
            settle,
            blocks,
            series,
            trajectory,
            snapshots,
            energy: self.ledger,
            max_overlap: self.max_overlap,
            list_builds: self.list.builds,
            steps: self.total_steps,
        })
    }
}

/// Flushes subnormal numbers to zero while alive (x86-64: MXCSR FTZ|DAZ), restoring the
/// previous mode on drop. Gear's higher derivatives decay into subnormals during free flight,
/// where they would slow the step several-fold; their values there are below any tolerance.
struct FlushDenormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushDenormals {
    fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let mut saved: u32 = 0;
            // SAFETY: `stmxcsr`/`ldmxcsr` read and write this thread's SSE control register
            // through a valid pointer to a local; FTZ (bit 15) and DAZ (bit 6) change only
            // how subnormals are treated, and the old value is restored on drop.
            unsafe {
                std::arch::asm!("stmxcsr [{}]", in(reg) &mut saved, options(nostack));
                let new = saved | 0x8040;
                std::arch::asm!("ldmxcsr [{}]", in(reg) &new, options(nostack, readonly));
            }
            Self { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Self {}
        }
    }
}

impl Drop for FlushDenormals {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: restores the value read in `new`.
        unsafe {
            std::arch::asm!("ldmxcsr [{}]", in(reg) &self.saved, options(nostack, readonly));
        }
    }
}

/// Checks that the kernel itself relies on (the scene layer reports them with file and key).
fn check_model(model: &Model, protocol: &Protocol) -> Result<(), SetupError> {
    let bad = |what: &str, reason: String| {
        Err(SetupError::Invalid {
            what: what.into(),
            reason,
        })
    };
    let reach = model.diameter_max_m + protocol.skin_m;
    if !(model.width_m > 2.0 * reach) {
        return bad(
            "width",
            format!(
                "the periodic width {:.4e} m must exceed 2 (d_max + skin) = {:.4e} m",
                model.width_m,
                2.0 * reach
            ),
        );
    }
    if let Some(o) = model.obstacle {
        let r = 0.5 * o.diameter_m + model.diameter_max_m + protocol.skin_m;
        if !(model.width_m > 2.0 * r) {
            return bad(
                "obstacle",
                format!(
                    "the obstacle and its periodic image are closer than 2 (r_o + d_max + skin) \
                     = {:.4e} m",
                    2.0 * r
                ),
            );
        }
    }
    if protocol.average_cycles > 0
        && (protocol.block_cycles == 0
            || !protocol
                .average_cycles
                .is_multiple_of(protocol.block_cycles))
    {
        return bad(
            "block_cycles",
            format!(
                "{} must divide the averaging window of {} cycles",
                protocol.block_cycles, protocol.average_cycles
            ),
        );
    }
    Ok(())
}

/// Random non-overlapping placement: a jittered square lattice of pitch `1.05 d_max`, filled
/// from the belt up in a random order of the top row, avoiding the obstacle.
pub fn place(model: &Model, protocol: &Protocol) -> Result<Vec<DiscInit>, SetupError> {
    let mut rng = Rng::new(protocol.seed);
    let n = model.count;
    let pitch = LATTICE_PITCH * model.diameter_max_m;
    let cols = (model.width_m / pitch).floor() as usize;
    let capacity_rows = (protocol.fill_height_max_m / pitch).floor() as usize;
    let fits = |slots: usize| SetupError::DoesNotFit {
        count: n,
        capacity: slots,
        height_m: protocol.fill_height_max_m,
    };
    if cols == 0 {
        return Err(fits(0));
    }
    let cell_w = model.width_m / cols as f64;
    let half = 0.5 * model.width_m;
    let blocked = |x: f64, z: f64| -> bool {
        model.obstacle.is_some_and(|o| {
            let dx = crate::math::min_image(x - o.x_m, model.width_m, half);
            let dz = z - o.z_m;
            let r = 0.5 * o.diameter_m + 0.75 * pitch;
            dx * dx + dz * dz < r * r
        })
    };
    let mut slots = Vec::with_capacity(n);
    let mut row = 0;
    while slots.len() < n {
        if row >= capacity_rows {
            return Err(fits(
                slots.len() + (capacity_rows.saturating_sub(row)) * cols,
            ));
        }
        let z = (row as f64 + 0.5) * pitch;
        let mut this_row: Vec<(f64, f64)> = (0..cols)
            .map(|c| ((c as f64 + 0.5) * cell_w, z))
            .filter(|&(x, z)| !blocked(x, z))
            .collect();
        let need = n - slots.len();
        if this_row.len() > need {
            // Partial top row: a random subset of its sites (Fisher-Yates prefix).
            for k in 0..need {
                let j = k + rng.below((this_row.len() - k) as u64) as usize;
                this_row.swap(k, j);
            }
            this_row.truncate(need);
        }
        slots.extend(this_row);
        row += 1;
    }
    let mut out = Vec::with_capacity(n);
    for &(cx, cz) in &slots {
        let d = rng.range(model.diameter_min_m, model.diameter_max_m);
        let jx = 0.5 * (cell_w.min(pitch) - d).max(0.0);
        let jz = 0.5 * (pitch - d).max(0.0);
        out.push(DiscInit {
            diameter_m: d,
            x_m: cx + rng.range(-jx, jx),
            z_m: cz + rng.range(-jz, jz),
            vx_m_s: 0.0,
            vz_m_s: 0.0,
        });
    }
    Ok(out)
}
