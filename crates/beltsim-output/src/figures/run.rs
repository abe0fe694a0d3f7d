//! The figures of one run (`beltsim run-one --figures`): V_x cycle by cycle, through the
//! transient and the averaging window, with the window's mean and error; the profiles rho(z)
//! and u_x(z) with their errors; the last snapshot and the trajectories where recorded.

use std::path::{Path, PathBuf};

use anyhow::Result;
use beltsim_physics::{Model, Protocol, RunOutput, Series};

use super::{labels, pictures, Pictured};
use crate::plot::{self, Curve};
use crate::summary::Summary;

/// V_x averaged over each belt cycle of a run's series `s`, which holds `samples_per_cycle`
/// samples of every cycle from the start of shaking ([`Protocol::samples_taken_per_cycle`]):
/// `(cycle, mean, averaged)` per cycle, `averaged` whether the cycle's first sample lies in
/// the averaging window.
pub fn cycle_means(s: &Series, samples_per_cycle: u64) -> Vec<(u64, f64, bool)> {
    let per = usize::try_from(samples_per_cycle)
        .unwrap_or(usize::MAX)
        .max(1);
    s.vx_m_s
        .chunks(per)
        .enumerate()
        .map(|(c, v)| {
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            (c as u64, mean, c * per >= s.first_averaged)
        })
        .collect()
}

/// `mean ± error` with the error to two significant digits and the mean to as many decimals
/// (`0.1670 ± 0.0011`); the mean to four significant digits where the error has no value.
pub fn mean_and_error(mean: f64, error: f64) -> String {
    if !(error.is_finite() && error > 0.0) {
        return labels::number(mean, "");
    }
    let decimals = (1 - error.log10().floor() as i32).max(0) as usize;
    format!("{mean:.decimals$} ± {error:.decimals$}").replace('-', "\u{2212}")
}

/// Write the figures of one run into `dir`, each as `.png` and `.svg`: `vx_cycles` (V_x per
/// cycle, the window's mean ± its standard error), `profile_rho` and `profile_ux` (± their
/// standard errors), and `snapshot` and `trajectory` where the run recorded them. `name` heads
/// the titles. Returns the PNG files written.
pub fn run_figures(
    dir: &Path,
    name: &str,
    seed: u64,
    model: &Model,
    protocol: &Protocol,
    out: &RunOutput,
    summary: &Summary,
) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let f = model.belt.frequency_hz;
    let means = cycle_means(
        &out.series,
        protocol.samples_taken_per_cycle(out.steps_per_cycle),
    );
    let part = |averaged: bool| -> (Vec<f64>, Vec<f64>) {
        means
            .iter()
            .filter(|m| m.2 == averaged)
            .map(|&(c, v, _)| (c as f64 + 0.5, v))
            .unzip()
    };
    let (xt, yt) = part(false);
    let (xa, ya) = part(true);
    let vx = &summary.vx;
    let mut curves = vec![
        Curve {
            label: "transient".into(),
            err: vec![],
            x: xt,
            y: yt,
        },
        Curve {
            label: "averaged".into(),
            err: vec![],
            x: xa.clone(),
            y: ya,
        },
    ];
    // A protocol without a transient has no transient curve (nor a legend entry for one).
    curves.retain(|c| !c.x.is_empty());
    if let (Some(a), Some(b)) = (xa.first(), xa.last()) {
        // The window's mean as a level line across it, its standard error at both ends.
        curves.push(Curve {
            label: format!("mean {} m/s", mean_and_error(vx.mean_m_s, vx.sem_m_s)),
            x: vec![a - 0.5, b + 0.5],
            y: vec![vx.mean_m_s; 2],
            err: vec![vx.sem_m_s; 2],
        });
    }
    let png = dir.join("vx_cycles.png");
    plot::write_png(
        &png,
        &format!(
            "{name}, seed {seed}: V_x per belt cycle, f = {} Hz",
            labels::number(f, "")
        ),
        "cycles since the shaking started",
        "V_x [m/s]",
        &curves,
    )?;
    written.push(png);
    let p = &summary.profiles;
    for (file, what, unit, y, err) in [
        (
            "profile_rho.png",
            "number density ρ(z)",
            "ρ [⟨d⟩⁻²]",
            p.rho_per_d2.clone(),
            p.rho_sem_per_d2.clone(),
        ),
        (
            "profile_ux.png",
            "horizontal velocity u_x(z)",
            "u_x [m/s]",
            p.ux_m_s.iter().map(|v| v.unwrap_or(f64::NAN)).collect(),
            p.ux_sem_m_s.iter().map(|v| v.unwrap_or(f64::NAN)).collect(),
        ),
    ] {
        let png = dir.join(file);
        plot::write_png(
            &png,
            &format!("{name}, seed {seed}: {what} ± standard error"),
            "z above the belt [⟨d⟩]",
            unit,
            &[Curve {
                label: String::new(),
                x: p.z_d.clone(),
                y,
                err,
            }],
        )?;
        written.push(png);
    }
    let (snapshot, trajectory) = (dir.join("snapshot.png"), dir.join("trajectory.png"));
    pictures(
        &Pictured {
            head: name.to_string(),
            seed,
            mean_diameter_m: model.mean_diameter_m,
            width_m: model.width_m,
            obstacle_m: crate::record::obstacle_of(model),
            output: out,
        },
        &snapshot,
        &trajectory,
    )?;
    if !out.snapshots.is_empty() {
        written.push(snapshot);
    }
    if out.trajectory.is_some() {
        written.push(trajectory);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_cycle_holds_its_own_samples_and_their_mean() {
        // Three samples a cycle, as a run takes them. V_x = cycle + the sample's place / 10.
        let n = 24;
        let s = Series {
            vx_m_s: (0..n)
                .map(|k| (k / 3) as f64 + (k % 3) as f64 / 10.0)
                .collect(),
            first_averaged: 12,
            ..Series::default()
        };
        let m = cycle_means(&s, 3);
        assert_eq!(m.len(), 8, "{m:?}");
        for (c, &(cycle, mean, averaged)) in m.iter().enumerate() {
            assert_eq!(cycle, c as u64);
            // (0 + 0.1 + 0.2) / 3 = 0.1 above the cycle's number.
            assert!((mean - (c as f64 + 0.1)).abs() < 1e-12, "{m:?}");
            assert_eq!(averaged, c >= 4, "{m:?}");
        }
    }

    #[test]
    fn a_mean_is_given_to_the_decimals_of_its_error() {
        assert_eq!(mean_and_error(0.167003, 0.001062), "0.1670 ± 0.0011");
        assert_eq!(mean_and_error(-0.5, 0.031), "\u{2212}0.500 ± 0.031");
        assert_eq!(mean_and_error(12.345, 2.5), "12.3 ± 2.5");
        assert_eq!(mean_and_error(1234.5, 25.0), "1234 ± 25");
        assert_eq!(mean_and_error(0.1234567, f64::NAN), "0.1235");
    }
}
