//! # beltsim-scene
//!
//! Scene files: TOML with the units in the key names (`frequency_hz`, `width_d`, where `_d` means
//! "in units of the mean diameter `<d>`" and `_g` "in units of g"). Every key has the paper's
//! value as its default (see `configs/paper/scenes/default.toml`), unknown keys are rejected, and every
//! physically invalid value is refused with the file, the key and the reason.
//!
//! `--set key=value` overrides are applied to the parsed TOML tree before it is checked, so
//! they are validated exactly like the file.

use std::path::{Path, PathBuf};

use beltsim_physics as phys;
use serde::{Deserialize, Serialize};

/// A scene error: where (file, key) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {key}: {reason}")]
pub struct SceneError {
    /// The scene file (or `--set` for an override).
    pub file: String,
    /// Dotted key, e.g. `belt.frequency_hz`; empty when the file as a whole is at fault.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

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
}

impl Default for Particles {
    fn default() -> Self {
        Self {
            count: 200,
            mean_diameter_m: 1e-3,
            diameter_min_d: 0.5,
            diameter_max_d: 1.5,
            mass_exponent: 2.0,
        }
    }
}

/// `[box]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxSpec {
    /// Periodic width L in `<d>` (default 20).
    pub width_d: f64,
    /// Gravity g in m/s^2 (default 10).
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

/// `dt_s`: a number of seconds, "paper" or "auto".
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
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
    /// Fraction of the stability bound "auto" may use (default 0.5).
    pub auto_stability_fraction: f64,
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
    /// Verlet-list skin in `<d>` (default 0.4).
    pub skin_d: f64,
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
            skin_d: 0.4,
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
}

/// A scene with where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedScene {
    /// The scene, overrides applied.
    pub scene: Scene,
    /// Its file.
    pub path: PathBuf,
    /// The overrides applied, as given.
    pub overrides: Vec<String>,
}

/// Line and column (1-based) of byte `offset` in `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map_or(0, |p| p + 1) + 1;
    (line, col)
}

/// Dotted key path of the TOML table entry at byte `offset` (best effort, from the text).
fn key_at(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let table = before
        .lines()
        .rev()
        .find_map(|l| {
            let t = l.trim();
            (t.starts_with('[') && t.ends_with(']')).then(|| t.trim_matches(['[', ']']).trim())
        })
        .unwrap_or("");
    let line_start = before.rfind('\n').map_or(0, |p| p + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    if line.trim_start().starts_with('[') {
        // A table header: the key is the table itself.
        return line.trim().trim_matches(['[', ']']).trim().to_string();
    }
    let key = line.split('=').next().unwrap_or("").trim();
    match (table.is_empty(), key.is_empty() || key.starts_with('[')) {
        (_, true) => table.to_string(),
        (true, false) => key.to_string(),
        (false, false) => format!("{table}.{key}"),
    }
}

impl Scene {
    /// Read, override, deserialize and validate a scene file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedScene, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError {
            file: file.clone(),
            key: String::new(),
            reason: format!("cannot read the file: {e}"),
        })?;
        let scene = Self::from_str_with(&text, &file, overrides)?;
        Ok(LoadedScene {
            scene,
            path: path.to_path_buf(),
            overrides: overrides.to_vec(),
        })
    }

    /// Parse scene text (`file` names it in errors), apply `key=value` overrides, validate.
    pub fn from_str_with(text: &str, file: &str, overrides: &[String]) -> Result<Self, SceneError> {
        let mut tree: toml::Table = toml::from_str(text).map_err(|e| {
            let (key, at) = match e.span() {
                Some(s) => {
                    let (l, c) = line_col(text, s.start);
                    (key_at(text, s.start), format!(" (line {l}, column {c})"))
                }
                None => (String::new(), String::new()),
            };
            SceneError {
                file: file.to_string(),
                key,
                reason: format!("{}{at}", e.message().trim()),
            }
        })?;
        for o in overrides {
            apply_override(&mut tree, o)?;
        }
        // Deserialize from text, so that errors carry a span: from the file itself when there
        // are no overrides (line numbers are the file's), else from the overridden tree.
        let src = if overrides.is_empty() {
            text.to_string()
        } else {
            toml::to_string(&tree).map_err(|e| SceneError {
                file: "--set".into(),
                key: String::new(),
                reason: e.to_string(),
            })?
        };
        let scene: Scene = toml::from_str(&src).map_err(|e| {
            let msg = e.message().trim().to_string();
            let (key, at) = match e.span() {
                Some(sp) if overrides.is_empty() => {
                    let (l, c) = line_col(&src, sp.start);
                    (key_at(&src, sp.start), format!(" (line {l}, column {c})"))
                }
                Some(sp) => (key_at(&src, sp.start), String::new()),
                None => (locate_key(&tree, &msg), String::new()),
            };
            SceneError {
                file: if overrides.is_empty() {
                    file.to_string()
                } else {
                    format!("{file} with --set")
                },
                key,
                reason: format!("{msg}{at}"),
            }
        })?;
        scene.validate(file)?;
        Ok(scene)
    }

    /// The physical model and run protocol this scene describes.
    pub fn to_kernel(&self) -> (phys::Model, phys::Protocol) {
        let p = &self.particles;
        let d = p.mean_diameter_m;
        let g = self.box_.gravity_m_s2;
        let b = &self.belt;
        let az = b.amplitude_z_d * d;
        let ax = match (b.amplitude_x_d, b.angle_rad) {
            (Some(ax), _) => ax * d,
            (None, a) => {
                let a = a.unwrap_or(std::f64::consts::FRAC_PI_4);
                // cot(pi/2) is 1e-17, not 0: make "vertical" exactly vertical.
                if (a - std::f64::consts::FRAC_PI_2).abs() < 1e-12 {
                    0.0
                } else {
                    az / a.tan()
                }
            }
        };
        let c = &self.contact;
        let unit = match c.damping_units {
            DampingUnits::GSi => g,
            DampingUnits::SqrtGOverD => (g / d).sqrt(),
        };
        let model = phys::Model {
            count: p.count,
            width_m: self.box_.width_d * d,
            gravity_m_s2: g,
            mean_diameter_m: d,
            diameter_min_m: p.diameter_min_d * d,
            diameter_max_m: p.diameter_max_d * d,
            mass_exponent: p.mass_exponent,
            belt: phys::Belt {
                frequency_hz: b.frequency_hz,
                amplitude_x_m: ax,
                amplitude_z_m: az,
            },
            contact: phys::ContactLaw {
                stiffness_per_s2: c.stiffness_g_m_per_d * g / d,
                damping_normal_per_s: c.damping_normal_g * unit,
                damping_shear_per_s: c.damping_shear_g * unit,
            },
            wall_mass: match b.wall_mass {
                WallMass::Mean => phys::WallMass::Mean,
                WallMass::Infinite => phys::WallMass::Infinite,
            },
            obstacle: self.obstacle.as_ref().map(|o| phys::Obstacle {
                diameter_m: o.diameter_d * d,
                x_m: o.x_d.unwrap_or(0.5 * self.box_.width_d) * d,
                z_m: o.z_d.unwrap_or(b.amplitude_z_d) * d,
                mass: match o.mass {
                    ObstacleMass::FromDiameter => phys::ObstacleMass::FromDiameter,
                    ObstacleMass::Infinite => phys::ObstacleMass::Infinite,
                },
            }),
        };
        let i = &self.integrator;
        let pr = &self.protocol;
        let out = &self.output;
        let protocol = phys::Protocol {
            scheme: match i.scheme {
                SchemeSpec::Gear6 => phys::Scheme::Gear6,
                SchemeSpec::Gear5 => phys::Scheme::Gear5,
                SchemeSpec::Verlet => phys::Scheme::Verlet,
            },
            time_step: match i.dt_s {
                DtSpec::Seconds(s) => phys::TimeStep::Seconds(s),
                DtSpec::Named(DtName::Paper) => phys::TimeStep::Paper,
                DtSpec::Named(DtName::Auto) => phys::TimeStep::Auto,
            },
            steps_per_contact: i.steps_per_contact,
            auto_stability_fraction: i.auto_stability_fraction,
            seed: pr.seed,
            settle_threshold_m2_s2: pr.settle_threshold_g_d * g * d,
            settle_max_s: pr.settle_max_s,
            transient_cycles: pr.transient_cycles,
            average_cycles: pr.average_cycles,
            block_cycles: pr.block_cycles,
            samples_per_cycle: pr.samples_per_cycle,
            initial_vx_m_s: pr.initial_vx_m_s,
            skin_m: pr.skin_d * d,
            fill_height_max_m: pr.fill_height_max_d * d,
            recording: phys::Recording {
                bin_width_m: out.bin_width_d * d,
                bin_count: out.bin_count,
                trajectory_every_steps: out.trajectory.then_some(out.trajectory_every_steps),
                snapshots: out.snapshots,
            },
            guards: phys::Guards {
                max_overlap_fraction: self.guards.max_overlap_fraction,
                energy_tolerance: self.guards.energy_tolerance,
                coordination: i.coordination,
                damping_coordination: i.damping_coordination,
                check_stability: i.check_stability,
            },
        };
        (model, protocol)
    }

    /// Check every value; the first problem found is returned with its key.
    pub fn validate(&self, file: &str) -> Result<(), SceneError> {
        let err = |key: &str, reason: String| SceneError {
            file: file.to_string(),
            key: key.to_string(),
            reason,
        };
        let positive = |key: &str, v: f64| -> Result<(), SceneError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(err(
                    key,
                    format!("must be a positive finite number, got {v}"),
                ))
            }
        };
        let non_negative = |key: &str, v: f64| -> Result<(), SceneError> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(err(key, format!("must be zero or positive, got {v}")))
            }
        };
        let p = &self.particles;
        if p.count == 0 {
            return Err(err("particles.count", "must be at least 1".into()));
        }
        positive("particles.mean_diameter_m", p.mean_diameter_m)?;
        positive("particles.diameter_min_d", p.diameter_min_d)?;
        positive("particles.diameter_max_d", p.diameter_max_d)?;
        if p.diameter_max_d < p.diameter_min_d {
            return Err(err(
                "particles.diameter_max_d",
                format!(
                    "must not be smaller than diameter_min_d = {}, got {}",
                    p.diameter_min_d, p.diameter_max_d
                ),
            ));
        }
        let mean = 0.5 * (p.diameter_min_d + p.diameter_max_d);
        if (mean - 1.0).abs() > 1e-9 {
            return Err(err(
                "particles.diameter_max_d",
                format!(
                    "the uniform distribution must have mean <d> = 1: (min + max) / 2 is {mean}"
                ),
            ));
        }
        non_negative("particles.mass_exponent", p.mass_exponent)?;
        positive("box.width_d", self.box_.width_d)?;
        non_negative("box.gravity_m_s2", self.box_.gravity_m_s2)?;
        let b = &self.belt;
        positive("belt.frequency_hz", b.frequency_hz)?;
        positive("belt.amplitude_z_d", b.amplitude_z_d)?;
        match (b.angle_rad, b.amplitude_x_d) {
            (Some(_), Some(_)) => {
                return Err(err(
                    "belt.amplitude_x_d",
                    "give either angle_rad or amplitude_x_d, not both".into(),
                ))
            }
            (Some(a), None) => {
                if !(a > 0.0 && a <= std::f64::consts::FRAC_PI_2 + 1e-12) {
                    return Err(err(
                        "belt.angle_rad",
                        format!("must lie in (0, pi/2] = (0, 1.5707963...], got {a}"),
                    ));
                }
            }
            (None, Some(ax)) => non_negative("belt.amplitude_x_d", ax)?,
            (None, None) => {}
        }
        let c = &self.contact;
        positive("contact.stiffness_g_m_per_d", c.stiffness_g_m_per_d)?;
        non_negative("contact.damping_normal_g", c.damping_normal_g)?;
        non_negative("contact.damping_shear_g", c.damping_shear_g)?;
        let i = &self.integrator;
        if let DtSpec::Seconds(s) = i.dt_s {
            positive("integrator.dt_s", s)?;
        }
        positive("integrator.steps_per_contact", i.steps_per_contact)?;
        let f = i.auto_stability_fraction;
        if !(f > 0.0 && f <= 1.0) {
            return Err(err(
                "integrator.auto_stability_fraction",
                format!("must lie in (0, 1], got {f}"),
            ));
        }
        if !(i.coordination.is_finite() && i.coordination >= 1.0) {
            return Err(err(
                "integrator.coordination",
                format!("must be at least 1, got {}", i.coordination),
            ));
        }
        if !(i.damping_coordination.is_finite() && i.damping_coordination >= 1.0) {
            return Err(err(
                "integrator.damping_coordination",
                format!("must be at least 1, got {}", i.damping_coordination),
            ));
        }
        let pr = &self.protocol;
        positive("protocol.settle_threshold_g_d", pr.settle_threshold_g_d)?;
        positive("protocol.settle_max_s", pr.settle_max_s)?;
        if pr.average_cycles == 0 {
            return Err(err("protocol.average_cycles", "must be at least 1".into()));
        }
        if pr.block_cycles == 0 || !pr.average_cycles.is_multiple_of(pr.block_cycles) {
            return Err(err(
                "protocol.block_cycles",
                format!(
                    "must be at least 1 and divide average_cycles = {}, got {}",
                    pr.average_cycles, pr.block_cycles
                ),
            ));
        }
        if pr.samples_per_cycle == 0 {
            return Err(err(
                "protocol.samples_per_cycle",
                "must be at least 1".into(),
            ));
        }
        if !pr.initial_vx_m_s.is_finite() {
            return Err(err("protocol.initial_vx_m_s", "must be finite".into()));
        }
        positive("protocol.skin_d", pr.skin_d)?;
        positive("protocol.fill_height_max_d", pr.fill_height_max_d)?;
        let reach = p.diameter_max_d + pr.skin_d;
        if self.box_.width_d <= 2.0 * reach {
            return Err(err(
                "box.width_d",
                format!(
                    "must exceed 2 (diameter_max_d + skin_d) = {} so that the periodic images of \
                     a disc never interact with each other; got {}",
                    2.0 * reach,
                    self.box_.width_d
                ),
            ));
        }
        if let Some(o) = &self.obstacle {
            positive("obstacle.diameter_d", o.diameter_d)?;
            if let Some(x) = o.x_d {
                if !(x.is_finite() && (0.0..self.box_.width_d).contains(&x)) {
                    return Err(err(
                        "obstacle.x_d",
                        format!(
                            "must lie in [0, width_d) = [0, {}), got {x}",
                            self.box_.width_d
                        ),
                    ));
                }
            }
            if let Some(z) = o.z_d {
                if !z.is_finite() {
                    return Err(err("obstacle.z_d", "must be finite".into()));
                }
            }
            if self.box_.width_d <= 2.0 * (0.5 * o.diameter_d + reach) {
                return Err(err(
                    "obstacle.diameter_d",
                    format!(
                        "too large for the box: width_d must exceed 2 (d_o/2 + d_max + skin) = {}",
                        2.0 * (0.5 * o.diameter_d + reach)
                    ),
                ));
            }
        }
        let out = &self.output;
        positive("output.bin_width_d", out.bin_width_d)?;
        if out.bin_count == 0 || out.bin_count > 1_000_000 {
            return Err(err(
                "output.bin_count",
                format!("must lie in 1..=1000000, got {}", out.bin_count),
            ));
        }
        if out.trajectory && out.trajectory_every_steps == 0 {
            return Err(err(
                "output.trajectory_every_steps",
                "must be at least 1".into(),
            ));
        }
        let g = &self.guards;
        if !(g.max_overlap_fraction > 0.0 && g.max_overlap_fraction <= 1.0) {
            return Err(err(
                "guards.max_overlap_fraction",
                format!("must lie in (0, 1], got {}", g.max_overlap_fraction),
            ));
        }
        positive("guards.energy_tolerance", g.energy_tolerance)?;
        // The placement is cheap and decides whether the discs fit.
        let (model, protocol) = self.to_kernel();
        if let Err(e) = phys::sim::place(&model, &protocol) {
            return Err(err("particles.count", e.to_string()));
        }
        Ok(())
    }

    /// Check the time step against the stability bounds (the error names `integrator.dt_s`) and
    /// the contacts against the scene's fastest impact (`contact.stiffness_g_m_per_d`).
    pub fn check_stability(&self, file: &str) -> Result<phys::StabilityReport, SceneError> {
        let (model, protocol) = self.to_kernel();
        phys::stability::analyze(&model, &protocol).map_err(|r| SceneError {
            file: file.to_string(),
            key: match r.kind {
                phys::stability::RefusalKind::TimeStep => "integrator.dt_s",
                phys::stability::RefusalKind::Impact => "contact.stiffness_g_m_per_d",
            }
            .into(),
            reason: r.to_string(),
        })
    }
}

/// Apply `key.path=value` to a TOML tree; the value is parsed as TOML, or taken as a string.
pub fn apply_override(tree: &mut toml::Table, item: &str) -> Result<(), SceneError> {
    let bad = |reason: String| SceneError {
        file: "--set".into(),
        key: item.split('=').next().unwrap_or("").trim().to_string(),
        reason,
    };
    let (key, raw) = item
        .split_once('=')
        .ok_or_else(|| bad("expected key=value".into()))?;
    let key = key.trim();
    let raw = raw.trim();
    let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad("empty key segment".into()));
    }
    let mut table = tree;
    for part in &parts[..parts.len() - 1] {
        let entry = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| bad(format!("`{part}` is not a table")))?;
    }
    if let Some(last) = parts.last() {
        table.insert(last.to_string(), value);
    }
    Ok(())
}

/// Find the dotted key a serde message is about (`unknown field `x``, `invalid type ... for
/// key `a.b``, `missing field `x``), searching the tree for the field name.
fn locate_key(tree: &toml::Table, msg: &str) -> String {
    let field = msg
        .split('`')
        .nth(1)
        .map(str::to_string)
        .unwrap_or_default();
    if field.contains('.') {
        return field;
    }
    fn walk(t: &toml::Table, prefix: &str, field: &str, out: &mut Option<String>) {
        for (k, v) in t {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            if k == field && out.is_none() {
                *out = Some(path.clone());
            }
            if let toml::Value::Table(inner) = v {
                walk(inner, &path, field, out);
            }
        }
    }
    let mut found = None;
    walk(tree, "", &field, &mut found);
    found.unwrap_or(field)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_model() {
        let s = Scene::from_str_with("", "empty.toml", &[]).expect("empty scene is the default");
        let (m, p) = s.to_kernel();
        let want = phys::Model::paper();
        assert_eq!(m.count, want.count);
        assert!((m.belt.amplitude_x_m - want.belt.amplitude_x_m).abs() < 1e-15);
        assert_eq!(m.contact, want.contact);
        assert_eq!(p, phys::Protocol::paper(&want));
    }

    #[test]
    fn override_sets_and_validates() {
        let s = Scene::from_str_with("", "x", &["belt.frequency_hz=20".into()]).expect("valid");
        assert_eq!(s.belt.frequency_hz, 20.0);
        let e = Scene::from_str_with("", "x", &["belt.frequency_hz=-1".into()]).unwrap_err();
        assert_eq!(e.key, "belt.frequency_hz");
        let e = Scene::from_str_with("", "x", &["belt.frequncy_hz=20".into()]).unwrap_err();
        assert!(e.reason.contains("unknown field"), "{e}");
        assert_eq!(e.key, "belt.frequncy_hz");
    }

    #[test]
    fn vertical_shaking_has_no_horizontal_amplitude() {
        let s = Scene::from_str_with("[belt]\nangle_rad = 1.5707963267948966\n", "x", &[])
            .expect("valid");
        assert_eq!(s.to_kernel().0.belt.amplitude_x_m, 0.0);
    }
}
