//! The valid range of every number of a scene, where physics or the machine sets one, and the
//! resources a run may take. The ranges are generous (they refuse only what no simulation can
//! mean or no machine can hold) and keep every later computation finite and bounded: the
//! placement lattice, the cell grid, the step count. The README's "Valid ranges" table is this
//! table.

use crate::error::SceneError;
use crate::schema::{DtSpec, Scene, SettleDtSpec};

/// One key's valid range `[min, max]` (`min` excluded where `min_open`).
#[derive(Clone, Copy, Debug)]
pub struct Range {
    /// Dotted key.
    pub key: &'static str,
    /// Smallest value.
    pub min: f64,
    /// Whether `min` itself is refused (a strictly positive quantity).
    pub min_open: bool,
    /// Largest value.
    pub max: f64,
    /// Unit, as the README writes it.
    pub unit: &'static str,
    /// The value in a scene (`None` where the key is absent).
    get: fn(&Scene) -> Option<f64>,
}

macro_rules! range {
    ($key:literal, $min:expr, $open:expr, $max:expr, $unit:literal, |$s:ident| $get:expr) => {
        Range {
            key: $key,
            min: $min,
            min_open: $open,
            max: $max,
            unit: $unit,
            get: |$s: &Scene| $get,
        }
    };
}

/// Every ranged key of a scene.
pub const RANGES: &[Range] = &[
    range!("particles.count", 1.0, false, 1e7, "discs", |s| Some(
        s.particles.count as f64
    )),
    range!("particles.mean_diameter_m", 1e-9, false, 10.0, "m", |s| {
        Some(s.particles.mean_diameter_m)
    }),
    range!("particles.diameter_min_d", 0.0, true, 1.0, "<d>", |s| Some(
        s.particles.diameter_min_d
    )),
    range!(
        "particles.diameter_max_d",
        1.0,
        false,
        2.0,
        "<d>",
        |s| Some(s.particles.diameter_max_d)
    ),
    range!("particles.mass_exponent", 0.0, false, 4.0, "", |s| Some(
        s.particles.mass_exponent
    )),
    range!("box.width_d", 0.0, true, 1e7, "<d>", |s| Some(
        s.box_.width_d
    )),
    range!("box.gravity_m_s2", 0.0, true, 1e4, "m/s^2", |s| Some(
        s.box_.gravity_m_s2
    )),
    range!("belt.frequency_hz", 1e-3, false, 1e5, "Hz", |s| Some(
        s.belt.frequency_hz
    )),
    range!("belt.amplitude_z_d", 0.0, true, 1e4, "<d>", |s| Some(
        s.belt.amplitude_z_d
    )),
    range!("belt.amplitude_x_d", 0.0, false, 1e4, "<d>", |s| s
        .belt
        .amplitude_x_d),
    range!(
        "contact.stiffness_g_m_per_d",
        0.0,
        true,
        1e15,
        "g <m>/<d>",
        |s| Some(s.contact.stiffness_g_m_per_d)
    ),
    range!("contact.damping_normal_g", 0.0, false, 1e12, "", |s| Some(
        s.contact.damping_normal_g
    )),
    range!("contact.damping_shear_g", 0.0, false, 1e12, "", |s| Some(
        s.contact.damping_shear_g
    )),
    range!("obstacle.diameter_d", 0.0, true, 1e7, "<d>", |s| s
        .obstacle
        .as_ref()
        .map(|o| o.diameter_d)),
    range!("obstacle.z_d", -1e7, false, 1e7, "<d>", |s| s
        .obstacle
        .as_ref()
        .and_then(|o| o.z_d)),
    range!(
        "integrator.dt_s",
        1e-15,
        false,
        1.0,
        "s",
        |s| match s.integrator.dt_s {
            DtSpec::Seconds(v) => Some(v),
            DtSpec::Named(_) => None,
        }
    ),
    range!(
        "integrator.settle_dt_multiple",
        1.0,
        false,
        1e6,
        "steps",
        |s| match s.integrator.settle_dt_multiple {
            SettleDtSpec::Multiple(k) => Some(k as f64),
            SettleDtSpec::Named(_) => None,
        }
    ),
    range!(
        "integrator.steps_per_contact",
        0.0,
        true,
        1e6,
        "",
        |s| Some(s.integrator.steps_per_contact)
    ),
    range!("integrator.coordination", 1.0, false, 100.0, "", |s| Some(
        s.integrator.coordination
    )),
    range!(
        "integrator.damping_coordination",
        1.0,
        false,
        100.0,
        "",
        |s| Some(s.integrator.damping_coordination)
    ),
    range!(
        "protocol.settle_threshold_g_d",
        0.0,
        true,
        1e6,
        "g <d>",
        |s| Some(s.protocol.settle_threshold_g_d)
    ),
    range!("protocol.settle_max_s", 0.0, true, 1e6, "s", |s| Some(
        s.protocol.settle_max_s
    )),
    range!(
        "protocol.transient_cycles",
        0.0,
        false,
        1e9,
        "cycles",
        |s| Some(s.protocol.transient_cycles as f64)
    ),
    range!("protocol.average_cycles", 1.0, false, 1e9, "cycles", |s| {
        Some(s.protocol.average_cycles as f64)
    }),
    range!("protocol.samples_per_cycle", 1.0, false, 1e6, "", |s| Some(
        s.protocol.samples_per_cycle as f64
    )),
    range!(
        "protocol.initial_vx_m_s",
        -1e6,
        false,
        1e6,
        "m/s",
        |s| Some(s.protocol.initial_vx_m_s)
    ),
    range!("protocol.skin_d", 0.0, true, 100.0, "<d>", |s| Some(
        s.protocol.skin_d
    )),
    range!("protocol.skin_min_d", 0.0, true, 100.0, "<d>", |s| Some(
        s.protocol.skin_min_d
    )),
    range!(
        "protocol.skin_lifetime_steps",
        0.0,
        false,
        1e6,
        "steps",
        |s| Some(s.protocol.skin_lifetime_steps)
    ),
    range!("protocol.fill_height_max_d", 0.0, true, 1e7, "<d>", |s| {
        Some(s.protocol.fill_height_max_d)
    }),
    range!("output.bin_width_d", 0.0, true, 1e6, "<d>", |s| Some(
        s.output.bin_width_d
    )),
    range!("output.bin_count", 1.0, false, 1e6, "bins", |s| Some(
        s.output.bin_count as f64
    )),
    range!(
        "output.trajectory_every_steps",
        1.0,
        false,
        1e12,
        "steps",
        |s| Some(s.output.trajectory_every_steps as f64)
    ),
    range!("output.snapshots", 0.0, false, 1e5, "", |s| Some(
        f64::from(s.output.snapshots)
    )),
    range!("guards.max_overlap_fraction", 0.0, true, 1.0, "", |s| Some(
        s.guards.max_overlap_fraction
    )),
    range!("guards.energy_tolerance", 0.0, true, 1e6, "", |s| Some(
        s.guards.energy_tolerance
    )),
    range!("limits.max_particle_steps", 1.0, false, 1e18, "", |s| Some(
        s.limits.max_particle_steps
    )),
    range!("limits.max_memory_gib", 0.0, true, 1e6, "GiB", |s| s
        .limits
        .max_memory_gib),
];

/// Check every ranged value of `scene`; the first one out of range is returned with its key,
/// its range and its value.
pub fn check(scene: &Scene, file: &str) -> Result<(), SceneError> {
    for r in RANGES {
        let Some(v) = (r.get)(scene) else { continue };
        let low_ok = if r.min_open { v > r.min } else { v >= r.min };
        if !(v.is_finite() && low_ok && v <= r.max) {
            let unit = if r.unit.is_empty() {
                String::new()
            } else {
                format!(" {}", r.unit)
            };
            let open = if r.min_open { "(" } else { "[" };
            return Err(SceneError {
                file: file.to_string(),
                key: r.key.to_string(),
                reason: format!(
                    "must lie in {open}{}, {}]{unit}, got {}",
                    number(r.min),
                    number(r.max),
                    number(v)
                ),
            });
        }
    }
    Ok(())
}

/// A number as a person reads it: plain where short, in exponent form where huge or tiny
/// (below 1e-3 and from 1e5 in magnitude).
pub fn number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-3..1e5).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// This machine's memory (bytes), from `/proc/meminfo` (read once per process); `None` where
/// it cannot be read.
pub fn machine_memory_bytes() -> Option<f64> {
    static MEMORY: std::sync::OnceLock<Option<f64>> = std::sync::OnceLock::new();
    *MEMORY.get_or_init(read_machine_memory)
}

fn read_machine_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_range_is_in_the_readme_and_the_defaults_lie_inside() {
        let readme = include_str!("../../../README.md");
        let scene = Scene::default();
        for r in RANGES {
            assert!(
                readme.contains(&format!("`{}`", r.key)),
                "README lacks {}",
                r.key
            );
            if let Some(v) = (r.get)(&scene) {
                assert!(
                    v >= r.min && v <= r.max,
                    "default of {} = {v} out of range",
                    r.key
                );
            }
        }
        check(&scene, "default").expect("the default scene is in range");
        let mut s = Scene::default();
        s.particles.mean_diameter_m = 1e308;
        let e = check(&s, "f.toml").expect_err("huge diameter");
        assert_eq!(e.key, "particles.mean_diameter_m");
        assert!(e.reason.contains("got 1e308"), "{}", e.reason);
        s = Scene::default();
        s.belt.frequency_hz = f64::NAN;
        assert_eq!(check(&s, "f").expect_err("nan").key, "belt.frequency_hz");
    }
}
