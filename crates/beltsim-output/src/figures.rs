//! A study's figures: V_x against the first swept axis with error bars, the profiles per
//! panel, and each point's snapshot and trajectory pictures, drawn by [`crate::plot`].

use std::path::Path;

use anyhow::Result;
use beltsim_study::{Plan, Point};

use crate::plot::{self, Curve};
use crate::point_stats::PointStats;
use crate::record::RunRecord;

/// `f=20 alpha=0.7854` for a legend: the last segment of each key from axis `skip` on, numbers
/// to four significant digits.
pub fn short_label(p: &Point, skip: usize) -> String {
    p.coords
        .iter()
        .enumerate()
        .skip(skip)
        .map(|(i, (k, v))| {
            if let Some(Some(label)) = p.labels.get(i) {
                return label.clone();
            }
            let key = k
                .split('+')
                .map(|part| part.rsplit('.').next().unwrap_or(part))
                .collect::<Vec<_>>()
                .join("+");
            let val = v
                .parse::<f64>()
                .map(|x| format!("{}", (x * 1e4).round() / 1e4))
                .unwrap_or_else(|_| v.clone());
            format!("{key}={val}")
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Write `vx.png`, `profile_rho.png` and `profile_ux.png` of `stats` into `dir`.
pub fn study_figures(dir: &Path, plan: &Plan, stats: &[PointStats]) -> Result<()> {
    // V_x against the first axis, one curve per value of the second axis.
    let xlabel = plan.axes.first().cloned().unwrap_or_else(|| "point".into());
    let mut groups: Vec<(String, Curve)> = Vec::new();
    for (p, s) in plan.points.iter().zip(stats) {
        if s.vx.n == 0 {
            continue;
        }
        let mut label = short_label(p, 1);
        if label.is_empty() {
            label = p.panel.clone().unwrap_or_default();
        }
        let x = p
            .numeric
            .first()
            .copied()
            .flatten()
            .unwrap_or(p.index as f64);
        let pos = match groups.iter().position(|(l, _)| *l == label) {
            Some(i) => i,
            None => {
                groups.push((
                    label.clone(),
                    Curve {
                        label: if label.is_empty() {
                            "V_x".into()
                        } else {
                            label.clone()
                        },
                        x: vec![],
                        y: vec![],
                        err: vec![],
                    },
                ));
                groups.len() - 1
            }
        };
        let c = &mut groups[pos].1;
        c.x.push(x);
        c.y.push(s.vx.mean);
        c.err.push(s.vx_sem());
    }
    let curves: Vec<Curve> = groups.into_iter().map(|(_, c)| c).collect();
    if !curves.is_empty() {
        plot::write_png(
            &dir.join("vx.png"),
            &format!(
                "{}: V_x +- standard error over {} seeds",
                plan.name, plan.seeds
            ),
            &xlabel,
            "V_x [m/s]",
            &curves,
        )?;
    }
    // Profiles: one picture per panel of the figure (all points when the study names none).
    let mut panels: Vec<Option<String>> = Vec::new();
    for p in &plan.points {
        if !panels.contains(&p.panel) {
            panels.push(p.panel.clone());
        }
    }
    for panel in &panels {
        let suffix = panel.as_ref().map(|p| format!("_{p}")).unwrap_or_default();
        for (name, unit, get) in [
            ("rho", "rho [1/<d>^2]", 0usize),
            ("ux", "u_x [m/s]", 1usize),
        ] {
            let curves: Vec<Curve> = plan
                .points
                .iter()
                .zip(stats)
                .filter(|(p, s)| s.vx.n > 0 && p.panel == *panel)
                .take(12)
                .map(|(p, s)| {
                    let v = if get == 0 { &s.rho } else { &s.ux };
                    Curve {
                        label: short_label(p, 0),
                        x: (0..v.len()).map(|k| plan.bin_centre_d(k)).collect(),
                        y: v.iter()
                            .map(|r| if r.n > 0 { r.mean } else { f64::NAN })
                            .collect(),
                        err: v.iter().map(|r| r.sem()).collect(),
                    }
                })
                .collect();
            if !curves.is_empty() {
                plot::write_png(
                    &dir.join(format!("profile_{name}{suffix}.png")),
                    &format!(
                        "{}{}: {name}(z) +- standard error",
                        plan.name,
                        panel
                            .as_ref()
                            .map(|p| format!(" ({p})"))
                            .unwrap_or_default()
                    ),
                    "z above the belt [<d>]",
                    unit,
                    &curves,
                )?;
            }
        }
    }
    frames(dir, plan)
}

/// Snapshot and trajectory pictures of each point whose scene records them, from the point's
/// first run with a record: `snapshot_point_NNN.png`, `trajectory_point_NNN.png`.
fn frames(dir: &Path, plan: &Plan) -> Result<()> {
    for p in &plan.points {
        let Some(rec) = plan
            .runs
            .iter()
            .filter(|r| r.point == p.index)
            .find_map(|r| RunRecord::load(dir, r).ok().flatten())
        else {
            continue;
        };
        let d = rec.mean_diameter_m;
        let l = rec.width_m / d;
        let label = short_label(p, 0);
        if let Some(s) = rec.output.snapshots.last() {
            let speed = |k: usize| s.vx_m_s[k].hypot(s.vz_m_s[k]);
            let vmax = (0..s.x_m.len()).map(speed).fold(1e-12, f64::max);
            let n = s.x_m.len();
            let frame = plot::Frame {
                width_d: l,
                discs: (0..n)
                    .map(|k| {
                        [
                            s.x_m[k] / d,
                            s.z_m[k] / d,
                            0.5 * s.diameter_m[k] / d,
                            speed(k) / vmax,
                        ]
                    })
                    .collect(),
                arrows: (0..n)
                    .map(|k| {
                        [
                            s.x_m[k] / d,
                            s.z_m[k] / d,
                            s.vx_m_s[k] / vmax,
                            s.vz_m_s[k] / vmax,
                        ]
                    })
                    .collect(),
                paths: vec![],
                belt_z_d: Some(s.belt_z_m / d),
            };
            plot::write_frame_png(
                &dir.join(format!("snapshot_point_{:03}.png", p.index)),
                &format!(
                    "{} {label}: seed {}, cycle {}, arrows v/{vmax:.3} m/s [<d>]",
                    plan.name, rec.run.seed, s.cycle
                ),
                &frame,
            )?;
        }
        if let Some(t) = &rec.output.trajectory {
            let discs = t.x_m.first().map_or(0, Vec::len);
            let frame = plot::Frame {
                width_d: l,
                discs: vec![],
                arrows: vec![],
                paths: (0..discs)
                    .map(|k| {
                        t.x_m
                            .iter()
                            .zip(&t.z_m)
                            .map(|(x, z)| (x[k] / d, z[k] / d))
                            .collect()
                    })
                    .collect(),
                belt_z_d: t.belt_z_m.first().map(|b| b / d),
            };
            plot::write_frame_png(
                &dir.join(format!("trajectory_point_{:03}.png", p.index)),
                &format!(
                    "{} {label}: one cycle, every {} steps, seed {}",
                    plan.name, t.every_steps, rec.run.seed
                ),
                &frame,
            )?;
        }
    }
    Ok(())
}
