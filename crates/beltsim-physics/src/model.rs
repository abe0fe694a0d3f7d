//! The immutable description of a simulation: the physical model and the run protocol.
//!
//! Units: lengths in metres, time in seconds, masses in units of the mean disc mass `<m>`
//! (a disc of diameter `<d>` has mass 1). Every force of the model is proportional to a mass, so
//! only mass ratios matter and `<m>` never needs a value. Stiffness is therefore given per unit
//! mass, `Y / <m>` in 1/s^2.

use serde::{Deserialize, Serialize};

use crate::math::{Real, TAU};

/// Pitch of the placement lattice, in units of the largest diameter `d_max` (dimensionless,
/// 1.05): the discs start at least `0.05 d_max` apart. The stability check's impact estimate
/// uses it too, for the height the bed loses when it packs.
pub(crate) const LATTICE_PITCH: f64 = 1.05;

/// Mass of the belt's virtual disc in `m_eff` (MODEL.md "Walls and obstacle").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WallMass {
    /// A disc of diameter `<d>`: mass `<m>` (the paper's "another particle of diameter `<d>`").
    Mean,
    /// Infinitely heavy: `m_eff = m_i` (as LAMMPS `fix wall/gran`).
    Infinite,
}

/// How a packing's diameters are drawn from the size law, uniform in `[d_min, d_max)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SizeDraw {
    /// Each disc's diameter drawn on its own (default; the paper's).
    Independent,
    /// Stratified: the k-th of N diameters is drawn uniformly from the k-th of N equal strata
    /// of `[d_min, d_max)`, and the N diameters are dealt to the lattice sites in a random
    /// order. The packing's size moments then scatter about `1/N` as much as with independent
    /// draws: the quenched size draw's share of the seed-to-seed variance goes away. It is
    /// another ensemble: where an observable is not linear in the draw (near the onset of
    /// transport) its mean differs from the independent draws'.
    Stratified,
}

/// Mass of the fixed obstacle in `m_eff`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObstacleMass {
    /// `<m> (d_o/<d>)^p`, the bead density and mass exponent applied to its diameter.
    FromDiameter,
    /// Infinitely heavy: `m_eff = m_i`.
    Infinite,
}

/// Integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    /// Gear predictor-corrector, 6 values (fifth order), one corrector pass, coefficients for
    /// velocity-dependent forces: 3/16, 251/360, 1, 11/18, 1/6, 1/60.
    Gear6,
    /// Gear predictor-corrector, 5 values, coefficients 19/90, 3/4, 1, 1/2, 1/12.
    Gear5,
    /// Velocity Verlet; the velocity-dependent forces see the half-step velocity.
    Verlet,
}

impl Scheme {
    /// Name used in scene files and reports.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Gear6 => "gear6",
            Scheme::Gear5 => "gear5",
            Scheme::Verlet => "verlet",
        }
    }

    /// All schemes, in the order reports list them.
    pub const ALL: [Scheme; 3] = [Scheme::Gear6, Scheme::Gear5, Scheme::Verlet];
}

/// The belt's motion, eq. 1: `x_b = A_x sin(2 pi f t)`, `z_b = A_z sin(2 pi f t)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Belt {
    /// Frequency f (Hz).
    pub frequency_hz: Real,
    /// Horizontal amplitude A_x (m); `A_z cot(alpha)`.
    pub amplitude_x_m: Real,
    /// Vertical amplitude A_z (m).
    pub amplitude_z_m: Real,
}

impl Belt {
    /// Angular frequency `2 pi f` (1/s).
    pub fn omega(&self) -> Real {
        TAU * self.frequency_hz
    }
    /// Period `1/f` (s).
    pub fn period_s(&self) -> Real {
        1.0 / self.frequency_hz
    }
    /// Dimensionless acceleration `Gamma = (2 pi f)^2 A_z / g`.
    pub fn gamma_accel(&self, gravity_m_s2: Real) -> Real {
        self.omega().powi(2) * self.amplitude_z_m / gravity_m_s2
    }
    /// Angle `alpha = atan2(A_z, A_x)` (rad).
    pub fn angle_rad(&self) -> Real {
        self.amplitude_z_m.atan2(self.amplitude_x_m)
    }
    /// Peak horizontal belt speed `2 pi f A_x` (m/s).
    pub fn peak_speed_x_m_s(&self) -> Real {
        self.omega() * self.amplitude_x_m
    }
}

/// The contact law, eqs. 2-4, per unit mean mass.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ContactLaw {
    /// Spring constant over the mean mass, `Y / <m>` (1/s^2).
    pub stiffness_per_s2: Real,
    /// Normal dissipation `gamma` (1/s): `F = -gamma m_eff (v_ij . n) n`.
    pub damping_normal_per_s: Real,
    /// Shear friction `gamma_s` (1/s): `F = -gamma_s m_eff (v_ij . t) t`.
    pub damping_shear_per_s: Real,
}

/// The fixed obstacle (second series of runs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Obstacle {
    /// Diameter d_o (m).
    pub diameter_m: Real,
    /// Centre x (m), lab frame; the paper's L/2.
    pub x_m: Real,
    /// Centre z (m), lab frame; the paper's A_z.
    pub z_m: Real,
    /// Mass setting for `m_eff`.
    pub mass: ObstacleMass,
}

/// The physical system.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Model {
    /// Number of discs N.
    pub count: usize,
    /// Periodic width L (m).
    pub width_m: Real,
    /// Gravitational acceleration g (m/s^2), along -z.
    pub gravity_m_s2: Real,
    /// Mean diameter `<d>` (m); lengths of the scene file are in this unit.
    pub mean_diameter_m: Real,
    /// Smallest diameter (m) of the uniform distribution.
    pub diameter_min_m: Real,
    /// Largest diameter (m) of the uniform distribution.
    pub diameter_max_m: Real,
    /// Mass exponent p: `m_i = <m> (d_i/<d>)^p` (2 for discs, 3 for spheres).
    pub mass_exponent: Real,
    /// Belt motion.
    pub belt: Belt,
    /// Contact law.
    pub contact: ContactLaw,
    /// Mass of the belt's virtual disc.
    pub wall_mass: WallMass,
    /// Optional fixed obstacle.
    pub obstacle: Option<Obstacle>,
}

impl Model {
    /// Mass (in `<m>`) of a disc of diameter `d` (m).
    pub fn mass_of(&self, diameter_m: Real) -> Real {
        (diameter_m / self.mean_diameter_m).powf(self.mass_exponent)
    }
    /// Mass of the belt's virtual disc, `None` when infinite.
    pub fn wall_disc_mass(&self) -> Option<Real> {
        match self.wall_mass {
            WallMass::Mean => Some(1.0),
            WallMass::Infinite => None,
        }
    }
    /// Mass of the obstacle, `None` when infinite or absent.
    pub fn obstacle_mass(&self) -> Option<Real> {
        self.obstacle.and_then(|o| match o.mass {
            ObstacleMass::FromDiameter => Some(self.mass_of(o.diameter_m)),
            ObstacleMass::Infinite => None,
        })
    }
}

/// `m_eff = m_i m_j / (m_i + m_j)`; `None` stands for an infinite mass.
pub fn effective_mass(m_i: Real, m_j: Option<Real>) -> Real {
    match m_j {
        Some(m_j) => m_i * m_j / (m_i + m_j),
        None => m_i,
    }
}

/// Time step choice.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeStep {
    /// The paper's `dt = 1/(2000 f)`.
    Paper,
    /// Chosen at setup: resolve the shortest contact with `steps_per_contact` steps and stay
    /// within `auto_stability_fraction` of the stability bound.
    Auto,
    /// A requested step (s); rounded down so that a belt cycle holds a whole number of steps.
    Seconds(Real),
}

/// Time step of settling, a whole multiple of the run's: the belt rests while the bed settles,
/// so nothing ties that step to the belt's cycle, and the settled bed is a starting point that
/// the transient cycles forget (the shaking phase always runs at the run's step).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SettleStep {
    /// The largest multiple within `auto_stability_fraction` of the stability bound of
    /// settling's scheme, and at least 1 (the default; at the paper's scene 3 at 20 Hz, 6 at
    /// 40 Hz, 12 at 80 Hz by velocity Verlet, 1, 2 and 4 by Gear 6).
    Auto,
    /// This multiple (at least 1; 1 settles at the run's step).
    Multiple(u64),
}

/// Integration scheme of settling: the bed falls onto the belt at rest, and only the bed it
/// settles into matters (the transient cycles forget it), so the scheme need not be the run's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SettleScheme {
    /// Velocity Verlet (the default): stable to about three times Gear 6's step on the paper's
    /// scene, and cheaper per step, so that the bed settles in about a third of the steps.
    Verlet,
    /// The run's own scheme ([`Protocol::scheme`]).
    Run,
}

impl SettleScheme {
    /// The scheme settling integrates with, for a run integrated with `run`.
    pub fn scheme(self, run: Scheme) -> Scheme {
        match self {
            SettleScheme::Verlet => Scheme::Verlet,
            SettleScheme::Run => run,
        }
    }
}

/// What to record besides the profiles.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Recording {
    /// Bin width of rho(z) and u_x(z) (m); the paper's `<d>`.
    pub bin_width_m: Real,
    /// Number of bins, from the belt surface up.
    pub bin_count: usize,
    /// Record all trajectories during the last averaging cycle every this many steps (the
    /// paper: 50); `None` records none.
    pub trajectory_every_steps: Option<u64>,
    /// Number of snapshots (positions, diameters, velocities), taken at the start of cycles
    /// spread evenly over the averaging window, the last one at the start of its last cycle.
    pub snapshots: u32,
}

/// Limits that abort a run instead of letting it write garbage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Guards {
    /// Largest overlap allowed, as a fraction of the smaller diameter of the contact (of the
    /// disc's own diameter against the obstacle); default 0.9. The paper's soft contacts reach
    /// about 0.33 against the belt at 80 Hz and up to 0.6 in the most violent disc-disc collisions
    /// (A_z = 1.5 `<d>` or gamma = gamma_s = 10 g at 80 Hz); past 0.9 discs pass through each
    /// other, which only an unstable step produces.
    pub max_overlap_fraction: Real,
    /// Largest energy-balance residual allowed, relative to the energy that has flowed
    /// through the system: |work of the belt| + dissipation, plus the largest kinetic energy seen
    /// in the phase, plus a floor of `1e-3 N g <d>`; default 0.05.
    pub energy_tolerance: Real,
    /// Coordination factor of the stability check: how many contacts may load one disc along
    /// one line (stiffness and damping add up); default 2, calibrated: with it, every paper-scene
    /// run past the bound tripped the energy guard and every run within it closed its balance.
    pub coordination: Real,
    /// Damping coordination of the stability check: how many damped contacts may add up on one
    /// disc in the pure-damping bound `gamma dt <= G_max / (damping_coordination gamma)`
    /// (default 4.5). The dashpots act on the whole relative velocity (normal and shear), so the
    /// fastest damped mode of a packing relaxes at the largest eigenvalue of its contact graph's
    /// Laplacian times `gamma m_eff / m`: 9/2 gamma for a triangular packing of equal discs, `z
    /// gamma` for a small disc caged by `z` heavy ones. Calibrated on overdamped contacts
    /// (gamma = 1000 g, Gear 6): the bound is 3.63e-6 s, runs are stable at 3.8e-6 s and lose
    /// their energy balance at 4.4e-6 s (docs/STABILITY.md).
    /// It matters only for damping-dominated contacts; the combined bound with `coordination`
    /// sets dt for the paper's contacts.
    pub damping_coordination: Real,
    /// Refuse a time step past the stability bound (default true). Off only to demonstrate the
    /// runtime guards.
    pub check_stability: bool,
}

impl Default for Guards {
    fn default() -> Self {
        Self {
            max_overlap_fraction: 0.9,
            energy_tolerance: 0.05,
            coordination: 2.0,
            damping_coordination: 4.5,
            check_stability: true,
        }
    }
}

/// The run protocol: settle, shake, discard a transient, average.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Protocol {
    /// Integration scheme.
    pub scheme: Scheme,
    /// Time step.
    pub time_step: TimeStep,
    /// Steps per shortest contact for [`TimeStep::Auto`] (default 50).
    pub steps_per_contact: Real,
    /// Fraction of the stability bound that [`TimeStep::Auto`] and [`SettleStep::Auto`] may
    /// use (default 0.5).
    pub auto_stability_fraction: Real,
    /// Time step of settling (default [`SettleStep::Auto`]).
    pub settle_step: SettleStep,
    /// Integration scheme of settling (default [`SettleScheme::Verlet`]).
    pub settle_scheme: SettleScheme,
    /// Random seed: placement and diameters.
    pub seed: u64,
    /// How the diameters are drawn (default [`SizeDraw::Independent`]).
    pub size_draw: SizeDraw,
    /// Settling ends when the mean squared velocity per disc drops below this (m^2/s^2).
    pub settle_threshold_m2_s2: Real,
    /// Longest settling time (s); the run goes on unsettled past it and says so.
    pub settle_max_s: Real,
    /// Shaking cycles discarded as transient.
    pub transient_cycles: u64,
    /// Shaking cycles averaged over.
    pub average_cycles: u64,
    /// Cycles per block of the block averages (divides `average_cycles`).
    pub block_cycles: u64,
    /// Samples per belt cycle (evenly spread over the phase; default 100), at most one a step
    /// ([`Protocol::samples_taken_per_cycle`]).
    pub samples_per_cycle: u64,
    /// Horizontal velocity (m/s) given to every disc when the shaking starts (0: at rest).
    pub initial_vx_m_s: Real,
    /// Largest skin of a pair in the Verlet list (m); default 0.8 `<d>`. Every disc gets a skin
    /// of its own at each build ([`Protocol::skin_lifetime_steps`]), and a pair is listed
    /// within the sum of its discs' radii and skins: the pair skin lies between
    /// [`Protocol::skin_min_m`] and this, which also sizes the list's cells (`d_max + skin`).
    pub skin_m: Real,
    /// Smallest skin of a pair (m), that of two discs moving with the bed's mean velocity;
    /// default 0.2 `<d>`. Equal to `skin_m`, every pair has the skin `skin_m`.
    pub skin_min_m: Real,
    /// The list's lifetime aimed at (steps; default 48): at a build a disc moving at `dv`
    /// relative to the bed's mean velocity gets the skin `skin_min_m / 2 + dv lifetime dt`,
    /// at most `skin_m / 2`, so that the fast discs do not spend the list early.
    pub skin_lifetime_steps: Real,
    /// Placement lattice may reach this height above the belt (m).
    pub fill_height_max_m: Real,
    /// What to record.
    pub recording: Recording,
    /// Runtime guards and stability check.
    pub guards: Guards,
}

impl Model {
    /// The paper's system (MODEL.md defaults): N = 200, L = 20 `<d>`, `<d>` = 1 mm,
    /// diameters uniform in [0.5, 1.5] `<d>`, p = 2, g = 10 m/s^2, A_z = `<d>`, alpha = pi/4,
    /// f = 40 Hz, Y = 1e3 g`<m>`/`<d>`, gamma = gamma_s = 50 g (SI reading: 500 1/s),
    /// wall mass `<m>`, no obstacle.
    pub fn paper() -> Self {
        let d = 1e-3;
        let g = 10.0;
        Self {
            count: 200,
            width_m: 20.0 * d,
            gravity_m_s2: g,
            mean_diameter_m: d,
            diameter_min_m: 0.5 * d,
            diameter_max_m: 1.5 * d,
            mass_exponent: 2.0,
            belt: Belt {
                frequency_hz: 40.0,
                amplitude_x_m: d / std::f64::consts::FRAC_PI_4.tan(),
                amplitude_z_m: d,
            },
            contact: ContactLaw {
                stiffness_per_s2: 1e3 * g / d,
                damping_normal_per_s: 50.0 * g,
                damping_shear_per_s: 50.0 * g,
            },
            wall_mass: WallMass::Mean,
            obstacle: None,
        }
    }
}

impl Protocol {
    /// The samples a belt cycle of `steps_per_cycle` steps takes: `samples_per_cycle`, at
    /// least one and at most one a step (spread evenly over the cycle's phase).
    pub fn samples_taken_per_cycle(&self, steps_per_cycle: u64) -> u64 {
        self.samples_per_cycle.clamp(1, steps_per_cycle.max(1))
    }

    /// The paper's protocol (MODEL.md defaults): Gear 6-value, dt = 1/(2000 f) (settling by
    /// velocity Verlet at the largest multiple of it within half its stability bound), settle below
    /// 1e-4 g`<d>` (m^2/s^2) within 5 s, 45 transient and 45 averaged cycles (9e4 steps each),
    /// blocks of one cycle, 100 samples per cycle, pair skins 0.2 to 0.8 `<d>` with a lifetime
    /// of 48 steps, bins of `<d>` up to 30 `<d>`, no trajectory, one snapshot.
    pub fn paper(model: &Model) -> Self {
        let d = model.mean_diameter_m;
        Self {
            scheme: Scheme::Gear6,
            time_step: TimeStep::Paper,
            steps_per_contact: 50.0,
            auto_stability_fraction: 0.5,
            settle_step: SettleStep::Auto,
            settle_scheme: SettleScheme::Verlet,
            seed: 1,
            size_draw: SizeDraw::Independent,
            settle_threshold_m2_s2: 1e-4 * model.gravity_m_s2 * d,
            settle_max_s: 5.0,
            transient_cycles: 45,
            average_cycles: 45,
            block_cycles: 1,
            samples_per_cycle: 100,
            initial_vx_m_s: 0.0,
            skin_m: 0.8 * d,
            skin_min_m: 0.2 * d,
            skin_lifetime_steps: 48.0,
            fill_height_max_m: 1000.0 * d,
            recording: Recording {
                bin_width_m: d,
                bin_count: 30,
                trajectory_every_steps: None,
                snapshots: 1,
            },
            guards: Guards::default(),
        }
    }
}
