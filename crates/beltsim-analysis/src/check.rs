//! `beltsim check`: validate a scene and print what it implies.

use std::path::Path;

use beltsim_scene::Scene;

use crate::error::{AnalysisError, AnalysisResult};

/// Load and validate a scene; scene errors become [`AnalysisError::Input`].
pub fn load(path: &Path, set: &[String]) -> AnalysisResult<Scene> {
    Ok(Scene::load(path, set)?.scene)
}

/// The speed (particle-steps per second, one thread) that `check`'s estimate of a run's wall
/// time assumes: the kernel's on the slowest machine of its benchmark log (a 2-core AMD EPYC of
/// the Zen 3 family: 8.1e7 at N = 200, 7.4e7 at N = 20000; the Zen 5 machine runs 1.2e8).
pub const PARTICLE_STEPS_PER_S: f64 = 8e7;

/// Print the scene's derived numbers; a scene that fails validation or its stability check
/// is [`AnalysisError::Input`].
pub fn run(path: &Path, set: &[String]) -> AnalysisResult<()> {
    let scene = load(path, set)?;
    let file = path.display().to_string();
    let (model, protocol) = scene.to_kernel();
    let report = scene.check_stability(&file);
    let d = model.mean_diameter_m;
    let g = model.gravity_m_s2;
    println!("scene            {}", path.display());
    if !scene.scene.name.is_empty() {
        println!("name             {}", scene.scene.name);
    }
    println!(
        "discs            N = {}, d in [{}, {}] <d>, <d> = {} m, p = {}",
        model.count,
        model.diameter_min_m / d,
        model.diameter_max_m / d,
        d,
        model.mass_exponent
    );
    println!(
        "box              L = {} <d>, g = {} m/s^2",
        model.width_m / d,
        g
    );
    println!(
        "belt             f = {} Hz, A_z = {} <d>, A_x = {:.6} <d>, alpha = {:.6} rad, Gamma = {:.4}, peak belt speed 2 pi f A_x = {:.5} m/s",
        model.belt.frequency_hz,
        model.belt.amplitude_z_m / d,
        model.belt.amplitude_x_m / d,
        model.belt.angle_rad(),
        model.belt.gamma_accel(g),
        model.belt.peak_speed_x_m_s()
    );
    println!(
        "contact          Y/<m> = {:.6e} 1/s^2, gamma = {:.6e} 1/s, gamma_s = {:.6e} 1/s, wall mass {}",
        model.contact.stiffness_per_s2,
        model.contact.damping_normal_per_s,
        model.contact.damping_shear_per_s,
        match model.wall_mass {
            beltsim_physics::WallMass::Mean => "mean (<m>)",
            beltsim_physics::WallMass::Infinite => "infinite",
        }
    );
    if let Some(o) = model.obstacle {
        println!(
            "obstacle         d_o = {} <d> at ({}, {}) <d>, mass {}",
            o.diameter_m / d,
            o.x_m / d,
            o.z_m / d,
            match o.mass {
                beltsim_physics::ObstacleMass::FromDiameter => "from-diameter",
                beltsim_physics::ObstacleMass::Infinite => "infinite",
            }
        );
    }
    let r = match &report {
        Ok(r) => r.clone(),
        Err(_) => {
            let mut p = protocol.clone();
            p.guards.check_stability = false;
            beltsim_physics::stability::analyze(&model, &p)
                .map_err(|e| AnalysisError::Input(e.to_string()))?
        }
    };
    println!(
        "contacts         (coordination {} for the combined bound, {} dashpots for the pure-damping bound)",
        r.coordination, r.damping_coordination
    );
    println!(
        "  {:<22} {:>12} {:>12} {:>12} {:>10} {:>8} {:>12} {:>8} {:>12}",
        "case",
        "w0 [1/s]",
        "gamma [1/s]",
        "gamma_s[1/s]",
        "t_c [ms]",
        "e_n",
        "max dt [s]",
        "margin",
        "bound"
    );
    for c in &r.cases {
        println!(
            "  {:<22} {:>12.5e} {:>12.5e} {:>12.5e} {:>10} {:>8.4} {:>12.4e} {:>8.3} {:>12}",
            c.name,
            c.omega0_per_s,
            c.damping_per_s,
            c.shear_per_s,
            c.contact_time_s
                .map_or("overdamped".to_string(), |t| format!("{:.4}", t * 1e3)),
            c.restitution,
            c.max_stable_dt_s,
            c.max_stable_dt_s / r.dt_s,
            c.bound
        );
    }
    // In floating point: no scene, however long, overflows the count.
    let cycles = protocol.transient_cycles as f64 + protocol.average_cycles as f64;
    let steps = cycles * r.steps_per_cycle as f64;
    let need = beltsim_physics::resources::estimate(&model, &protocol, &r);
    println!(
        "integrator       {} dt = {:.6e} s ({} steps per cycle, {:.1} steps per shortest contact)",
        r.scheme.name(),
        r.dt_s,
        r.steps_per_cycle,
        r.shortest_contact_s / r.dt_s
    );
    println!(
        "stability        largest stable dt {:.6e} s (limited by '{}'), margin {:.3}; scheme limits w dt <= {:.3}, gamma dt <= {:.3}",
        r.max_stable_dt_s, r.limiting_case, r.margin, r.scheme_max_w_dt(), r.scheme_max_g_dt()
    );
    let i = &r.impact;
    println!(
        "impact           belt {:.3} m/s, start drop {:.3} m/s: d_max squeezing d_min at {:.3} m/s overlaps ~{:.3} of d_min (guard {}; bears up to {:.3} m/s)",
        i.belt_speed_m_s, i.drop_speed_m_s,
        i.belt_speed_m_s.max(i.drop_speed_m_s), i.overlap, i.limit, i.max_speed_m_s
    );
    println!(
        "protocol         settle < {:.3e} m^2/s^2 (at most {} s, {} steps of {} dt = {:.6e} s, within its bound {:.4e} s), {} + {} cycles = {:.0} steps shaking",
        protocol.settle_threshold_m2_s2,
        protocol.settle_max_s,
        r.settle_scheme.name(),
        r.settle_dt_multiple,
        r.settle_dt_s,
        r.settle_max_stable_dt_s,
        protocol.transient_cycles,
        protocol.average_cycles,
        steps
    );
    let (d, skin) = (model.mean_diameter_m, protocol.skin_m);
    let skins = if protocol.skin_min_m < skin {
        format!(
            "pair skins {} to {} <d> (each disc's own, wider the faster it moves relative to the \
             bed, for a list life of {} steps)",
            protocol.skin_min_m / d,
            skin / d,
            protocol.skin_lifetime_steps
        )
    } else {
        format!("pair skin {} <d> for every pair", skin / d)
    };
    println!(
        "neighbour list   {skins}, cells of d_max + {} <d>",
        skin / d
    );
    let est = steps * model.count as f64 / PARTICLE_STEPS_PER_S;
    let est_max = need.particle_steps / PARTICLE_STEPS_PER_S;
    println!(
        "estimated time   {:.1} s shaking (+ up to {:.1} s settling), one thread at ~{:.0e} particle-steps/s",
        est,
        est_max - est,
        PARTICLE_STEPS_PER_S
    );
    println!(
        "resources        about {:.1} MiB of memory, at most {:.3e} steps = {:.3e} particle-steps (limits: {}, {:e} particle-steps)",
        need.memory_bytes / (1024.0 * 1024.0),
        need.steps,
        need.particle_steps,
        scene
            .limits
            .max_memory_gib
            .map_or("the machine's memory".to_string(), |g| format!("{g} GiB")),
        scene.limits.max_particle_steps
    );
    match report {
        Ok(_) => {
            println!("ok");
            Ok(())
        }
        Err(e) => Err(AnalysisError::Input(e.to_string())),
    }
}
