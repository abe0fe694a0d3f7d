//! From a scene in scene units (`<d>`, g) to the kernel's SI [`phys::Model`] and
//! [`phys::Protocol`].

use beltsim_physics as phys;

use crate::schema::{
    DampingUnits, DtName, DtSpec, ObstacleMass, Scene, SchemeSpec, SettleDtSpec, SettleSchemeSpec,
    SizeDraw, WallMass,
};

impl Scene {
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
        let integrator = &self.integrator;
        let protocol_spec = &self.protocol;
        let out = &self.output;
        let protocol = phys::Protocol {
            scheme: match integrator.scheme {
                SchemeSpec::Gear6 => phys::Scheme::Gear6,
                SchemeSpec::Gear5 => phys::Scheme::Gear5,
                SchemeSpec::Verlet => phys::Scheme::Verlet,
            },
            time_step: match integrator.dt_s {
                DtSpec::Seconds(s) => phys::TimeStep::Seconds(s),
                DtSpec::Named(DtName::Paper) => phys::TimeStep::Paper,
                DtSpec::Named(DtName::Auto) => phys::TimeStep::Auto,
            },
            steps_per_contact: integrator.steps_per_contact,
            auto_stability_fraction: integrator.auto_stability_fraction,
            settle_step: match integrator.settle_dt_multiple {
                SettleDtSpec::Multiple(k) => phys::SettleStep::Multiple(k),
                SettleDtSpec::Named(_) => phys::SettleStep::Auto,
            },
            settle_scheme: match integrator.settle_scheme {
                SettleSchemeSpec::Verlet => phys::SettleScheme::Verlet,
                SettleSchemeSpec::Run => phys::SettleScheme::Run,
            },
            seed: protocol_spec.seed,
            size_draw: match p.size_draw {
                SizeDraw::Independent => phys::SizeDraw::Independent,
                SizeDraw::Stratified => phys::SizeDraw::Stratified,
            },
            settle_threshold_m2_s2: protocol_spec.settle_threshold_g_d * g * d,
            settle_max_s: protocol_spec.settle_max_s,
            transient_cycles: protocol_spec.transient_cycles,
            average_cycles: protocol_spec.average_cycles,
            block_cycles: protocol_spec.block_cycles,
            samples_per_cycle: protocol_spec.samples_per_cycle,
            initial_vx_m_s: protocol_spec.initial_vx_m_s,
            skin_m: protocol_spec.skin_d * d,
            skin_min_m: protocol_spec.skin_min_d * d,
            skin_lifetime_steps: protocol_spec.skin_lifetime_steps,
            fill_height_max_m: protocol_spec.fill_height_max_d * d,
            recording: phys::Recording {
                bin_width_m: out.bin_width_d * d,
                bin_count: out.bin_count,
                trajectory_every_steps: out.trajectory.then_some(out.trajectory_every_steps),
                snapshots: out.snapshots,
            },
            guards: phys::Guards {
                max_overlap_fraction: self.guards.max_overlap_fraction,
                energy_tolerance: self.guards.energy_tolerance,
                coordination: integrator.coordination,
                damping_coordination: integrator.damping_coordination,
                check_stability: integrator.check_stability,
            },
        };
        (model, protocol)
    }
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
    fn vertical_shaking_has_no_horizontal_amplitude() {
        let s = Scene::from_str_with("[belt]\nangle_rad = 1.5707963267948966\n", "x", &[])
            .expect("valid");
        assert_eq!(s.to_kernel().0.belt.amplitude_x_m, 0.0);
    }
}
