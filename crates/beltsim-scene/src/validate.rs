//! Validation of a scene: every value checked with its key and the reason, the placement tried,
//! and the time step checked against the stability bounds.

use beltsim_physics as phys;

use crate::error::SceneError;
use crate::schema::{DtSpec, Scene};

/// Longest name a scene or a study may have (bytes): it becomes a folder's name with a suffix
/// (`-seed<seed>`, up to 25 bytes), within the 255 bytes of a file name.
pub const MAX_NAME_BYTES: usize = 200;

/// Check the name `name` at `key` of `file`: it names an output folder (`out/<name>`, or
/// `out/<name>-seed<seed>`), so it must be one folder name: no `/`, `\` or NUL, not `.` or
/// `..`, at most [`MAX_NAME_BYTES`] bytes; empty only where `may_be_empty` (a scene then takes
/// its file's name).
pub fn check_name(file: &str, key: &str, name: &str, may_be_empty: bool) -> Result<(), SceneError> {
    let reason = if name.is_empty() && !may_be_empty {
        Some("must not be empty".to_string())
    } else if name == "." || name == ".." {
        Some(format!("`{name}` cannot name a folder"))
    } else if let Some(c) = name.chars().find(|c| matches!(c, '/' | '\\' | '\0')) {
        Some(format!(
            "`{}` names the output folder and must be one folder name, without {c:?}",
            name.escape_debug()
        ))
    } else if name.len() > MAX_NAME_BYTES {
        Some(format!(
            "is {} bytes long; at most {MAX_NAME_BYTES} (it names the output folder)",
            name.len()
        ))
    } else {
        None
    };
    match reason {
        Some(reason) => Err(SceneError {
            file: file.to_string(),
            key: key.to_string(),
            reason,
        }),
        None => Ok(()),
    }
}

impl Scene {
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
        check_name(file, "scene.name", &self.scene.name, true)?;
        // Every number in its range first: what follows computes with them.
        crate::ranges::check(self, file)?;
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
        let integrator = &self.integrator;
        if let DtSpec::Seconds(s) = integrator.dt_s {
            positive("integrator.dt_s", s)?;
        }
        positive("integrator.steps_per_contact", integrator.steps_per_contact)?;
        let f = integrator.auto_stability_fraction;
        if !(f > 0.0 && f <= 1.0) {
            return Err(err(
                "integrator.auto_stability_fraction",
                format!("must lie in (0, 1], got {f}"),
            ));
        }
        if !(integrator.coordination.is_finite() && integrator.coordination >= 1.0) {
            return Err(err(
                "integrator.coordination",
                format!("must be at least 1, got {}", integrator.coordination),
            ));
        }
        if !(integrator.damping_coordination.is_finite() && integrator.damping_coordination >= 1.0)
        {
            return Err(err(
                "integrator.damping_coordination",
                format!(
                    "must be at least 1, got {}",
                    integrator.damping_coordination
                ),
            ));
        }
        let protocol_spec = &self.protocol;
        positive(
            "protocol.settle_threshold_g_d",
            protocol_spec.settle_threshold_g_d,
        )?;
        positive("protocol.settle_max_s", protocol_spec.settle_max_s)?;
        if protocol_spec.average_cycles == 0 {
            return Err(err("protocol.average_cycles", "must be at least 1".into()));
        }
        if protocol_spec.block_cycles == 0
            || !protocol_spec
                .average_cycles
                .is_multiple_of(protocol_spec.block_cycles)
        {
            return Err(err(
                "protocol.block_cycles",
                format!(
                    "must be at least 1 and divide average_cycles = {}, got {}",
                    protocol_spec.average_cycles, protocol_spec.block_cycles
                ),
            ));
        }
        if protocol_spec.samples_per_cycle == 0 {
            return Err(err(
                "protocol.samples_per_cycle",
                "must be at least 1".into(),
            ));
        }
        if !protocol_spec.initial_vx_m_s.is_finite() {
            return Err(err("protocol.initial_vx_m_s", "must be finite".into()));
        }
        positive("protocol.skin_d", protocol_spec.skin_d)?;
        positive("protocol.skin_min_d", protocol_spec.skin_min_d)?;
        if protocol_spec.skin_min_d > protocol_spec.skin_d {
            return Err(err(
                "protocol.skin_min_d",
                format!(
                    "must not exceed protocol.skin_d = {}; got {}",
                    protocol_spec.skin_d, protocol_spec.skin_min_d
                ),
            ));
        }
        positive(
            "protocol.fill_height_max_d",
            protocol_spec.fill_height_max_d,
        )?;
        let reach = p.diameter_max_d + protocol_spec.skin_d;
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
    ///
    /// Then the run's resources ([`phys::resources::estimate`]): a run that would need more memory
    /// than `limits.max_memory_gib` (default: this machine's) or more particle-steps than
    /// `limits.max_particle_steps` is refused, with the estimate and the key that sets it.
    pub fn check_stability(&self, file: &str) -> Result<phys::StabilityReport, SceneError> {
        let (model, protocol) = self.to_kernel();
        let report = phys::stability::analyze(&model, &protocol).map_err(|r| SceneError {
            file: file.to_string(),
            key: match r.kind {
                phys::stability::RefusalKind::TimeStep => "integrator.dt_s",
                phys::stability::RefusalKind::SettleTimeStep => "integrator.settle_dt_multiple",
                phys::stability::RefusalKind::Impact => "contact.stiffness_g_m_per_d",
            }
            .into(),
            reason: r.to_string(),
        })?;
        let need = phys::resources::estimate(&model, &protocol, &report);
        let err = |key: &str, reason: String| SceneError {
            file: file.to_string(),
            key: key.to_string(),
            reason,
        };
        let gib = 1024.0 * 1024.0 * 1024.0;
        let (limit, whose) = match self.limits.max_memory_gib {
            Some(g) => (g * gib, "limits.max_memory_gib"),
            None => (
                crate::ranges::machine_memory_bytes().unwrap_or(f64::INFINITY),
                "this machine's memory",
            ),
        };
        if need.memory_bytes > limit {
            return Err(err(
                "particles.count",
                format!(
                    "the run would need about {:.3} GiB of memory ({} discs, {:.3e} lattice columns, \
                     {:.3e} samples), more than {} ({:.3} GiB; raise limits.max_memory_gib to \
                     allow it)",
                    need.memory_bytes / gib,
                    self.particles.count,
                    need.lattice_columns,
                    (self.protocol.transient_cycles as f64 + self.protocol.average_cycles as f64)
                        * self.protocol.samples_per_cycle as f64,
                    whose,
                    limit / gib
                ),
            ));
        }
        if need.particle_steps > self.limits.max_particle_steps {
            return Err(err(
                "protocol.average_cycles",
                format!(
                    "the run would take about {:.3e} particle-steps ({:.3e} steps of {:e} s, \
                     {} discs; about {:.1e} core-hours at 4e7 particle-steps/s), more than \
                     limits.max_particle_steps = {:e} (raise it to allow the run)",
                    need.particle_steps,
                    need.steps,
                    report.dt_s,
                    self.particles.count,
                    need.particle_steps / 4e7 / 3600.0,
                    self.limits.max_particle_steps
                ),
            ));
        }
        Ok(report)
    }
}
