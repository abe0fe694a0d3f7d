//! The schema of a scene file: one serde struct per TOML table, every key with its unit in
//! its name and the paper's value as its default; unknown keys are rejected.

use beltsim_physics as phys;
use serde::{Deserialize, Serialize};

/// `[scene]`: naming.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Meta {
    /// Short name, used in output folders and plots.
    pub name: String,
    /// Free text.
    pub description: String,
}

/// `[particles]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Particles {
    /// Number of discs N (default 200).
    pub count: usize,
    /// The mean diameter `<d>` in metres (default 1e-3), the unit of every `_d` key.
    pub mean_diameter_m: f64,
    /// Smallest diameter in `<d>` (default 0.5).
    pub diameter_min_d: f64,
    /// Largest diameter in `<d>` (default 1.5); `(min + max) / 2` must be 1.
    pub diameter_max_d: f64,
    /// Mass exponent p in `m_i = <m> (d_i/<d>)^p` (default 2: discs; 3: spheres).
    pub mass_exponent: f64,
    /// How each seed draws its diameters: `"independent"` (default) or `"stratified"` (the
    /// k-th of N diameters from the k-th of N equal strata of the size law: less spread from
    /// seed to seed, but another ensemble, biased near the onset of transport; see
    /// docs/CONVERGENCE.md).
    pub size_draw: SizeDraw,
}

/// `particles.size_draw`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SizeDraw {
    /// Each diameter on its own (default).
    Independent,
    /// One diameter from each of N equal strata, dealt in a random order.
    Stratified,
}

impl Default for Particles {
    fn default() -> Self {
        Self {
            count: 200,
            mean_diameter_m: 1e-3,
            diameter_min_d: 0.5,
            diameter_max_d: 1.5,
            mass_exponent: 2.0,
            size_draw: SizeDraw::Independent,
        }
    }
}

/// `[box]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxSpec {
    /// Periodic width L in `<d>` (default 20).
    pub width_d: f64,
    /// Gravity g in m/s^2 (default 10), above 0: the contacts' stiffness and damping are
    /// given in units of g.
    pub gravity_m_s2: f64,
}

impl Default for BoxSpec {
    fn default() -> Self {
        Self {
            width_d: 20.0,
            gravity_m_s2: 10.0,
        }
    }
}

/// Belt wall mass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WallMass {
    /// `<m>` (default).
    Mean,
    /// Infinite.
    Infinite,
}

/// `[belt]`: eq. 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BeltSpec {
    /// Frequency f in Hz (default 40).
    pub frequency_hz: f64,
    /// Vertical amplitude A_z in `<d>` (default 1).
    pub amplitude_z_d: f64,
    /// Angle alpha = atan(A_z/A_x) in rad, in (0, pi/2] (default pi/4). Give either this or
    /// `amplitude_x_d`.
    pub angle_rad: Option<f64>,
    /// Horizontal amplitude A_x in `<d>`, instead of `angle_rad`.
    pub amplitude_x_d: Option<f64>,
    /// Mass of the belt's virtual disc: "mean" (`<m>`, default) or "infinite".
    pub wall_mass: WallMass,
}

impl Default for BeltSpec {
    fn default() -> Self {
        Self {
            frequency_hz: 40.0,
            amplitude_z_d: 1.0,
            angle_rad: None,
            amplitude_x_d: None,
            wall_mass: WallMass::Mean,
        }
    }
}

/// How the damping constants "in units of g" are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DampingUnits {
    /// SI reading (default): `50 g` is `50 * 10 = 500` 1/s.
    GSi,
    /// `50 g` read as `50 sqrt(g/<d>)` 1/s (5000 1/s at the defaults).
    SqrtGOverD,
}

/// `[contact]`: eqs. 2-4.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactSpec {
    /// Spring constant Y in units of `g <m> / <d>` (default 1000).
    pub stiffness_g_m_per_d: f64,
    /// Normal dissipation gamma in units of g (default 50), see `damping_units`.
    pub damping_normal_g: f64,
    /// Shear friction gamma_s in units of g (default 50).
    pub damping_shear_g: f64,
    /// Reading of "units of g" (default "g-si").
    pub damping_units: DampingUnits,
}

impl Default for ContactSpec {
    fn default() -> Self {
        Self {
            stiffness_g_m_per_d: 1000.0,
            damping_normal_g: 50.0,
            damping_shear_g: 50.0,
            damping_units: DampingUnits::GSi,
        }
    }
}

/// Obstacle mass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObstacleMass {
    /// From its diameter with the bead density (default).
    FromDiameter,
    /// Infinite.
    Infinite,
}

/// `[obstacle]`: present only when the table is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Diameter d_o in `<d>` (the paper: 0.1 to 2.5).
    pub diameter_d: f64,
    /// Centre x in `<d>` (default L/2).
    #[serde(default)]
    pub x_d: Option<f64>,
    /// Centre z in `<d>`, lab frame (default A_z).
    #[serde(default)]
    pub z_d: Option<f64>,
    /// Mass: "from-diameter" (default) or "infinite".
    #[serde(default = "default_obstacle_mass")]
    pub mass: ObstacleMass,
}

fn default_obstacle_mass() -> ObstacleMass {
    ObstacleMass::FromDiameter
}

/// Integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SchemeSpec {
    /// Gear 6-value (default).
    Gear6,
    /// Gear 5-value.
    Gear5,
    /// Velocity Verlet.
    Verlet,
}

/// A time step as the scene file writes it: a number or a name (read into [`DtSpec`] and
/// [`SettleDtSpec`], which say what else they accept).
#[derive(Deserialize)]
#[serde(untagged)]
enum StepValue {
    Whole(i64),
    Number(f64),
    Name(String),
}

/// `dt_s`: a number of seconds, "paper" or "auto".
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, try_from = "StepValue")]
pub enum DtSpec {
    /// Seconds.
    Seconds(f64),
    /// "paper" or "auto".
    Named(DtName),
}

/// Named time steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DtName {
    /// 1/(2000 f).
    Paper,
    /// Chosen at setup from the contact time and the stability bound.
    Auto,
}

impl TryFrom<StepValue> for DtSpec {
    type Error = String;
    fn try_from(v: StepValue) -> Result<Self, String> {
        match v {
            StepValue::Whole(w) => Ok(Self::Seconds(w as f64)),
            StepValue::Number(x) => Ok(Self::Seconds(x)),
            StepValue::Name(n) if n == "paper" => Ok(Self::Named(DtName::Paper)),
            StepValue::Name(n) if n == "auto" => Ok(Self::Named(DtName::Auto)),
            StepValue::Name(n) => Err(format!(
                "expected a number of seconds, \"paper\" or \"auto\", got \"{n}\""
            )),
        }
    }
}

/// `settle_dt_multiple`: a whole number of the run's time steps, or "auto".
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged, try_from = "StepValue")]
pub enum SettleDtSpec {
    /// This multiple (at least 1).
    Multiple(u64),
    /// "auto".
    Named(SettleDtName),
}

/// Named settling steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SettleDtName {
    /// The largest multiple within `auto_stability_fraction` of the stability bound (at least 1).
    Auto,
}

impl TryFrom<StepValue> for SettleDtSpec {
    type Error = String;
    fn try_from(v: StepValue) -> Result<Self, String> {
        let expected = "expected a whole number of steps (at least 1) or \"auto\"";
        match v {
            StepValue::Whole(w) if w >= 1 => Ok(Self::Multiple(w as u64)),
            StepValue::Name(n) if n == "auto" => Ok(Self::Named(SettleDtName::Auto)),
            StepValue::Whole(w) => Err(format!("{expected}, got {w}")),
            StepValue::Number(x) => Err(format!("{expected}, got {x}")),
            StepValue::Name(n) => Err(format!("{expected}, got \"{n}\"")),
        }
    }
}

/// `settle_scheme`: the scheme settling integrates with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SettleSchemeSpec {
    /// Velocity Verlet (default).
    Verlet,
    /// The run's `scheme`.
    Run,
}

/// `[integrator]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegratorSpec {
    /// "gear6" (default), "gear5" or "verlet".
    pub scheme: SchemeSpec,
    /// Time step: seconds, "paper" (1/(2000 f), default) or "auto". A number is rounded
    /// down to a whole number of steps per belt cycle.
    pub dt_s: DtSpec,
    /// Steps per shortest contact that "auto" aims for (default 50).
    pub steps_per_contact: f64,
    /// Fraction of the stability bound "auto" (of `dt_s` and of `settle_dt_multiple`) may use
    /// (default 0.5).
    pub auto_stability_fraction: f64,
    /// Settling's time step as a whole multiple of `dt_s` (the belt rests then, and the
    /// transient forgets the settled bed): a number (1: the run's step), or "auto" (default:
    /// the largest multiple within `auto_stability_fraction` of the stability bound of
    /// `settle_scheme`, at least 1).
    pub settle_dt_multiple: SettleDtSpec,
    /// Settling's scheme: "verlet" (default: the bed settles in about a third of the steps of
    /// Gear 6 at the paper's scene, and the transient forgets how it settled) or "run" (the
    /// run's `scheme`).
    pub settle_scheme: SettleSchemeSpec,
    /// Contacts adding up along one line in the stability check (default 2).
    pub coordination: f64,
    /// Dashpots adding up on one disc in the pure-damping bound of the stability check
    /// (default 4.5: a triangular packing of equal discs).
    pub damping_coordination: f64,
    /// Refuse a dt past the stability bound (default true).
    pub check_stability: bool,
}

impl Default for IntegratorSpec {
    fn default() -> Self {
        Self {
            scheme: SchemeSpec::Gear6,
            dt_s: DtSpec::Named(DtName::Paper),
            steps_per_contact: 50.0,
            auto_stability_fraction: 0.5,
            settle_dt_multiple: SettleDtSpec::Named(SettleDtName::Auto),
            settle_scheme: SettleSchemeSpec::Verlet,
            coordination: phys::Guards::default().coordination,
            damping_coordination: phys::Guards::default().damping_coordination,
            check_stability: true,
        }
    }
}

/// `[protocol]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolSpec {
    /// Random seed of the placement and the diameters (default 1).
    pub seed: u64,
    /// Settling ends when the mean squared velocity per disc drops below this, in `g <d>`
    /// (default 1e-4, i.e. 1e-6 m^2/s^2 at the defaults).
    pub settle_threshold_g_d: f64,
    /// Longest settling time in s (default 5); past it the run goes on and says so.
    pub settle_max_s: f64,
    /// Cycles discarded (default 45 = the paper's 9e4 steps).
    pub transient_cycles: u64,
    /// Cycles averaged (default 45).
    pub average_cycles: u64,
    /// Cycles per block of the block averages (default 1).
    pub block_cycles: u64,
    /// Samples per cycle, evenly spread over the phase (default 100).
    pub samples_per_cycle: u64,
    /// Horizontal velocity given to every disc when the shaking starts, m/s (default 0).
    pub initial_vx_m_s: f64,
    /// Largest pair skin of the Verlet list in `<d>` (default 0.8); it also sizes the list's
    /// cells.
    pub skin_d: f64,
    /// Smallest pair skin in `<d>` (default 0.2), that of two discs moving with the bed's mean
    /// velocity; equal to `skin_d`, every pair has the skin `skin_d`.
    pub skin_min_d: f64,
    /// The list's lifetime aimed at, in steps (default 48): each disc's skin at a build grows
    /// from `skin_min_d / 2` by its speed relative to the bed times this, up to `skin_d / 2`.
    pub skin_lifetime_steps: f64,
    /// Height the random placement may fill, in `<d>` (default 1000).
    pub fill_height_max_d: f64,
}

impl Default for ProtocolSpec {
    fn default() -> Self {
        Self {
            seed: 1,
            settle_threshold_g_d: 1e-4,
            settle_max_s: 5.0,
            transient_cycles: 45,
            average_cycles: 45,
            block_cycles: 1,
            samples_per_cycle: 100,
            initial_vx_m_s: 0.0,
            skin_d: 0.8,
            skin_min_d: 0.2,
            skin_lifetime_steps: 48.0,
            fill_height_max_d: 1000.0,
        }
    }
}

/// `[output]`: what to record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// Profile bin width in `<d>` (default 1).
    pub bin_width_d: f64,
    /// Number of bins from the belt up (default 30).
    pub bin_count: usize,
    /// Record one steady cycle of trajectories (default false).
    pub trajectory: bool,
    /// Steps between trajectory frames (default 50).
    pub trajectory_every_steps: u64,
    /// Snapshots at cycle starts over the averaging window (default 1).
    pub snapshots: u32,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            bin_width_d: 1.0,
            bin_count: 30,
            trajectory: false,
            trajectory_every_steps: 50,
            snapshots: 1,
        }
    }
}

/// `[guards]`: runtime aborts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuardSpec {
    /// Largest overlap / smaller diameter (default 0.9).
    pub max_overlap_fraction: f64,
    /// Largest energy-balance residual / energy throughput (default 0.05).
    pub energy_tolerance: f64,
}

impl Default for GuardSpec {
    fn default() -> Self {
        let g = phys::Guards::default();
        Self {
            max_overlap_fraction: g.max_overlap_fraction,
            energy_tolerance: g.energy_tolerance,
        }
    }
}

/// `[limits]`: what setup refuses before a run starts (see [`crate::ranges`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitSpec {
    /// Most particle-steps (discs x steps, settling included) a run may take (default 1e14,
    /// about a month of one core at 4e7 particle-steps/s).
    pub max_particle_steps: f64,
    /// Most memory a run may need (GiB; default: this machine's memory).
    pub max_memory_gib: Option<f64>,
}

impl Default for LimitSpec {
    fn default() -> Self {
        Self {
            max_particle_steps: 1e14,
            max_memory_gib: None,
        }
    }
}

/// A whole scene file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// `[scene]`
    pub scene: Meta,
    /// `[particles]`
    pub particles: Particles,
    /// `[box]`
    #[serde(rename = "box")]
    pub box_: BoxSpec,
    /// `[belt]`
    pub belt: BeltSpec,
    /// `[contact]`
    pub contact: ContactSpec,
    /// `[obstacle]`
    pub obstacle: Option<ObstacleSpec>,
    /// `[integrator]`
    pub integrator: IntegratorSpec,
    /// `[protocol]`
    pub protocol: ProtocolSpec,
    /// `[output]`
    pub output: OutputSpec,
    /// `[guards]`
    pub guards: GuardSpec,
    /// `[limits]`
    pub limits: LimitSpec,
}
