//! Words for a figure from a study's axis keys: axis descriptions with symbols and units
//! (`belt.frequency_hz` -> `f [Hz]`) and legend entries (`f = 20 Hz`, `α = π/4`), the axis'
//! `labels` of the study file taking precedence.

use beltsim_study::Point;

/// Symbol and unit of a parameter key (the unit empty when it has none).
pub fn symbol(key: &str) -> (String, String) {
    let known = match key {
        "belt.frequency_hz" => Some(("f", "Hz")),
        "belt.angle_rad" => Some(("α", "rad")),
        "belt.amplitude_z_d" => Some(("A_z", "⟨d⟩")),
        "belt.amplitude_x_d" => Some(("A_x", "⟨d⟩")),
        "belt.gamma" => Some(("Γ", "")),
        "contact.damping_normal_g" => Some(("γ", "g")),
        "contact.damping_shear_g" => Some(("γ_s", "g")),
        "contact.stiffness_g_m_per_d" => Some(("Y", "g m/⟨d⟩")),
        "obstacle.diameter_d" => Some(("d_o", "⟨d⟩")),
        "protocol.initial_vx_m_s" => Some(("v_0", "m/s")),
        "protocol.average_cycles" => Some(("averaging cycles", "")),
        "protocol.transient_cycles" => Some(("transient cycles", "")),
        "particles.count" => Some(("N", "")),
        "integrator.dt_s" => Some(("Δt", "s")),
        _ => None,
    };
    if let Some((s, u)) = known {
        return (s.into(), u.into());
    }
    let last = key.rsplit('.').next().unwrap_or(key);
    for (suffix, unit) in [
        ("_hz", "Hz"),
        ("_rad", "rad"),
        ("_m_s", "m/s"),
        ("_d", "⟨d⟩"),
        ("_g", "g"),
        ("_s", "s"),
        ("_m", "m"),
    ] {
        if let Some(stem) = last.strip_suffix(suffix) {
            return (stem.replace('_', " "), unit.into());
        }
    }
    (last.replace('_', " "), String::new())
}

/// Axis description of a key, or of keys joined by `+` (an axis of several keys):
/// `f [Hz]`, `γ, γ_s [g]`.
pub fn axis(key: &str) -> String {
    let parts: Vec<(String, String)> = key.split('+').map(symbol).collect();
    let names: Vec<&str> = parts.iter().map(|(s, _)| s.as_str()).collect();
    let mut units: Vec<&str> = parts.iter().map(|(_, u)| u.as_str()).collect();
    units.dedup();
    match units.as_slice() {
        [""] => names.join(", "),
        [u] => format!("{} [{u}]", names.join(", ")),
        _ => parts
            .iter()
            .map(|(s, u)| {
                if u.is_empty() {
                    s.clone()
                } else {
                    format!("{s} [{u}]")
                }
            })
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// A number as a legend shows it: up to four significant digits, an angle in radians as a
/// fraction of π where it is one (`π/4`).
pub fn number(v: f64, unit: &str) -> String {
    if unit == "rad" {
        for q in [1u32, 2, 3, 4, 5, 6, 8, 12] {
            let p = v * f64::from(q) / std::f64::consts::PI;
            let n = p.round();
            if n >= 1.0 && (p - n).abs() < 1e-6 {
                let num = if n == 1.0 {
                    "π".to_string()
                } else {
                    format!("{n}π")
                };
                return if q == 1 { num } else { format!("{num}/{q}") };
            }
        }
    }
    let r = if v == 0.0 {
        0.0
    } else {
        let mag = 10f64.powi(3 - v.abs().log10().floor() as i32);
        (v * mag).round() / mag
    };
    format!("{r}").replace('-', "\u{2212}")
}

/// A value's TOML text as a person reads it: a plain string literal (`"stratified"`) without
/// its quotes, anything else as written.
pub fn plain(text: &str) -> String {
    match text.strip_prefix('"').and_then(|s| s.strip_suffix('"')) {
        Some(inner) if !inner.contains(['"', '\\']) => inner.to_string(),
        _ => text.to_string(),
    }
}

/// `f = 20 Hz`, `α = π/4`, `d_o = 0.5 ⟨d⟩` for a key and its value as TOML text.
pub fn value(key: &str, text: &str) -> String {
    let (sym, unit) = symbol(key);
    let Ok(v) = text.parse::<f64>() else {
        return format!("{sym} = {}", plain(text));
    };
    let n = number(v, &unit);
    if unit.is_empty() || (unit == "rad" && n.contains('π')) {
        format!("{sym} = {n}")
    } else {
        format!("{sym} = {n} {unit}")
    }
}

/// The legend entry of a point from axis `skip` on: the axis' label where the study gives one,
/// else `symbol = value unit` per key (an axis of several keys lists each), joined by `, `.
pub fn legend(p: &Point, skip: usize) -> String {
    p.coords
        .iter()
        .enumerate()
        .skip(skip)
        .map(|(i, (k, v))| {
            if let Some(Some(label)) = p.labels.get(i) {
                return label.clone();
            }
            let keys: Vec<&str> = k.split('+').collect();
            let vals: Vec<String> = if keys.len() > 1 {
                v.trim_matches(|c| c == '[' || c == ']')
                    .split(',')
                    .map(|s| s.trim().to_string())
                    .collect()
            } else {
                vec![v.clone()]
            };
            keys.iter()
                .zip(vals.iter().chain(std::iter::repeat(&String::new())))
                .map(|(k, v)| value(k, v))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_become_symbols_with_units() {
        assert_eq!(axis("belt.frequency_hz"), "f [Hz]");
        assert_eq!(axis("contact.damping_shear_g"), "γ_s [g]");
        assert_eq!(
            axis("contact.damping_normal_g+contact.damping_shear_g"),
            "γ, γ_s [g]"
        );
        assert_eq!(axis("obstacle.diameter_d"), "d_o [⟨d⟩]");
        assert_eq!(axis("foo.bar_speed_m_s"), "bar speed [m/s]");
        assert_eq!(axis("particles.mass_exponent"), "mass exponent");
    }

    #[test]
    fn values_read_in_words() {
        assert_eq!(value("belt.frequency_hz", "20.0"), "f = 20 Hz");
        assert_eq!(value("belt.angle_rad", "0.7853981633974483"), "α = π/4");
        assert_eq!(value("belt.angle_rad", "1.5707963267948966"), "α = π/2");
        assert_eq!(value("belt.angle_rad", "0.5"), "α = 0.5 rad");
        assert_eq!(value("belt.amplitude_z_d", "1.5"), "A_z = 1.5 ⟨d⟩");
        assert_eq!(
            value("protocol.initial_vx_m_s", "-0.123456"),
            "v_0 = \u{2212}0.1235 m/s"
        );
        assert_eq!(
            value("contact.damping_units", "\"g-si\""),
            "damping units = g-si"
        );
    }
}
