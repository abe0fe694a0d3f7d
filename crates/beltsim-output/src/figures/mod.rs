//! A study's figures, laid out like the paper's: V_x against the first swept axis with a curve
//! per value of the second (Figs. 1 and 6), the profiles rho(z) and u_x(z) against the height
//! above the belt per panel (Figs. 2 and 3), and each point's snapshot (Fig. 5, 7b) and
//! trajectories (Figs. 4, 7a), drawn by [`crate::plot`] as PNG and SVG.

pub mod labels;
pub mod run;

use std::path::Path;

use anyhow::Result;
use beltsim_physics::RunOutput;
use beltsim_study::{Plan, Point};
use rayon::prelude::*;

use crate::plot::{self, Curve};
use crate::point_stats::PointStats;
use crate::record::RunRecord;

/// The legend entry of a point from axis `skip` on (see [`labels::legend`]).
pub fn short_label(p: &Point, skip: usize) -> String {
    labels::legend(p, skip)
}

/// Title of a study's figure: the study name, and what the figure shows.
fn title(plan: &Plan, panel: Option<&str>, what: &str) -> String {
    match panel {
        Some(p) => format!("{} ({p}): {what}", plan.name),
        None => format!("{}: {what}", plan.name),
    }
}

/// Write the study's figures into `dir`, each as `.png` and `.svg`: `vx` (V_x against the
/// first axis, a curve per value of the later axes), `profile_rho[_PANEL]` and
/// `profile_ux[_PANEL]` (one per panel, all points when the study names none), and each
/// recorded point's `snapshot_point_NNN` and `trajectory_point_NNN`.
///
/// The figures are drawn side by side on rayon's threads (after the runs, when the cores are
/// free): the V_x and profile figures as one task, each point's snapshot and trajectory as
/// another. An error is returned once every task has ended, so that one failed picture does
/// not keep the other points' pictures from being drawn.
pub fn study_figures(dir: &Path, plan: &Plan, stats: &[PointStats]) -> Result<()> {
    let (summary, pictures) = rayon::join(
        || vx_figure(dir, plan, stats).and_then(|()| profile_figures(dir, plan, stats)),
        || {
            plan.points
                .par_iter()
                .map(|p| frames(dir, plan, p))
                .collect::<Vec<Result<()>>>()
        },
    );
    summary?;
    pictures.into_iter().collect()
}

/// Which points a study's figures draw, decided once for all its figures.
struct Drawn {
    /// The fewest finished runs of a drawn point: 2 where some point has two or more (one run
    /// has no error bar, and a bare dot among error bars would read as an exact value;
    /// results.csv still has it), 1 in a study of one seed, whose points all lack error bars.
    least: u64,
    /// The titles' note of the points left out for a single finished run ("" for none).
    note: String,
}

impl Drawn {
    fn of(stats: &[PointStats]) -> Self {
        let least = if stats.iter().any(|s| s.vx.n >= 2) {
            2
        } else {
            1
        };
        let note = match stats
            .iter()
            .filter(|s| s.vx.n > 0 && s.vx.n < least)
            .count()
        {
            0 => String::new(),
            1 => "; 1 point of one run left out".into(),
            k => format!("; {k} points of one run left out"),
        };
        Self { least, note }
    }

    /// Whether the figures draw point `s`.
    fn shows(&self, s: &PointStats) -> bool {
        s.vx.n >= self.least
    }

    /// Whether every drawn point has a size-adjusted estimate (three seeds or more, of more
    /// than one size draw): then the figures show the adjusted means and errors, and say so;
    /// otherwise every point is shown plain, so that one figure never mixes the two.
    fn adjusted_everywhere(&self, stats: &[PointStats]) -> bool {
        let mut drawn = stats.iter().filter(|s| self.shows(s)).peekable();
        drawn.peek().is_some() && drawn.all(|s| s.vx_adjusted().is_some())
    }
}

/// How a figure's title names its estimate (the adjusted one: `mean_cv ± sem_cv` of
/// results.csv, each seed corrected by its packing's realized mean diameter).
fn estimate_words(adjusted: bool) -> &'static str {
    if adjusted {
        ", size-adjusted ± standard error"
    } else {
        " ± standard error"
    }
}

/// V_x ± standard error across seeds against the first axis (the point index when the study
/// has none), one curve per value of the later axes; the size-adjusted mean and error where
/// every point has them.
fn vx_figure(dir: &Path, plan: &Plan, stats: &[PointStats]) -> Result<()> {
    let drawn = Drawn::of(stats);
    let adjusted = drawn.adjusted_everywhere(stats);
    let xlabel = plan
        .axes
        .first()
        .map_or_else(|| "point".into(), |k| labels::axis(k));
    // A first axis of words (e.g. `particles.size_draw`) is drawn as named categories, in the
    // study's order; a study without axes against the point index.
    let numeric = plan
        .points
        .iter()
        .all(|p| p.numeric.first().copied().flatten().is_some());
    let mut categories: Vec<String> = Vec::new();
    if !numeric && !plan.axes.is_empty() {
        for p in &plan.points {
            let name = p
                .coords
                .first()
                .map(|(_, v)| labels::plain(v))
                .unwrap_or_default();
            if !categories.contains(&name) {
                categories.push(name);
            }
        }
    }
    let mut curves: Vec<Curve> = Vec::new();
    for (p, s) in plan.points.iter().zip(stats) {
        if !drawn.shows(s) {
            continue;
        }
        let mut label = short_label(p, 1);
        if label.is_empty() && plan.axes.len() > 1 {
            label = p.panel.clone().unwrap_or_default();
        }
        let category = p.coords.first().map(|(_, v)| labels::plain(v));
        let x = match categories.iter().position(|c| Some(c) == category.as_ref()) {
            Some(k) => k as f64,
            None => p
                .numeric
                .first()
                .copied()
                .flatten()
                .unwrap_or(f64::from(p.index)),
        };
        let c = match curves.iter().position(|c| c.label == label) {
            Some(i) => &mut curves[i],
            None => {
                curves.push(Curve {
                    label,
                    x: vec![],
                    y: vec![],
                    err: vec![],
                });
                let last = curves.len() - 1;
                &mut curves[last]
            }
        };
        c.x.push(x);
        match s.vx_adjusted().filter(|_| adjusted) {
            Some(a) => {
                c.y.push(a.mean);
                c.err.push(a.sem);
            }
            None => {
                c.y.push(s.vx.mean);
                c.err.push(s.vx_sem());
            }
        }
    }
    for c in &mut curves {
        let mut order: Vec<usize> = (0..c.x.len()).collect();
        order.sort_by(|&a, &b| c.x[a].total_cmp(&c.x[b]));
        let pick = |v: &[f64]| order.iter().map(|&i| v[i]).collect::<Vec<_>>();
        (c.x, c.y, c.err) = (pick(&c.x), pick(&c.y), pick(&c.err));
    }
    if curves.is_empty() {
        return Ok(());
    }
    plot::write_png_over(
        &dir.join("vx.png"),
        &title(
            plan,
            None,
            &format!(
                "V_x{} over {} seeds{}",
                estimate_words(adjusted),
                plan.seeds,
                drawn.note
            ),
        ),
        &xlabel,
        &categories,
        "V_x [m/s]",
        &curves,
    )
}

/// rho(z) and u_x(z) ± standard error against the height above the belt, per panel; the
/// size-adjusted means and errors where every point has them (a bin without one, e.g. u_x
/// where too few seeds saw a disc, is shown plain).
fn profile_figures(dir: &Path, plan: &Plan, stats: &[PointStats]) -> Result<()> {
    let drawn = Drawn::of(stats);
    let adjusted = drawn.adjusted_everywhere(stats);
    let mut panels: Vec<Option<String>> = Vec::new();
    for p in &plan.points {
        if !panels.contains(&p.panel) {
            panels.push(p.panel.clone());
        }
    }
    for panel in &panels {
        let suffix = panel.as_ref().map(|p| format!("_{p}")).unwrap_or_default();
        for (name, what, unit) in [
            ("rho", "number density ρ(z)", "ρ [⟨d⟩⁻²]"),
            ("ux", "horizontal velocity u_x(z)", "u_x [m/s]"),
        ] {
            let curves: Vec<Curve> = plan
                .points
                .iter()
                .zip(stats)
                .filter(|(p, s)| drawn.shows(s) && p.panel == *panel)
                .take(12)
                .map(|(p, s)| {
                    let v = if name == "rho" { &s.rho } else { &s.ux };
                    let cv = |k: usize| {
                        let a = if name == "rho" {
                            s.rho_adjusted(k)
                        } else {
                            s.ux_adjusted(k)
                        };
                        a.filter(|_| adjusted)
                    };
                    let (y, err) = v
                        .iter()
                        .enumerate()
                        .map(|(k, r)| match cv(k) {
                            Some(a) => (a.mean, a.sem),
                            None if r.n > 0 => (r.mean, r.sem()),
                            None => (f64::NAN, f64::NAN),
                        })
                        .unzip();
                    Curve {
                        label: short_label(p, 0),
                        x: (0..v.len()).map(|k| plan.bin_centre_d(k)).collect(),
                        y,
                        err,
                    }
                })
                .collect();
            if curves.is_empty() {
                continue;
            }
            plot::write_png(
                &dir.join(format!("profile_{name}{suffix}.png")),
                &title(
                    plan,
                    panel.as_deref(),
                    &format!("{what}{}{}", estimate_words(adjusted), drawn.note),
                ),
                "z above the belt [⟨d⟩]",
                unit,
                &curves,
            )?;
        }
    }
    Ok(())
}

/// The widest cell a snapshot or trajectory picture draws whole (`<d>`): 18 px per `<d>` at
/// the picture's width of 1100 px. A wider cell is drawn in a window this wide (the whole cell
/// of N = 20000 discs on 2000 `<d>` gave discs of half a pixel, and SVGs of 7-8 MB).
const WINDOW_D: f64 = 60.0;

/// Snapshot and trajectory pictures of point `p` where its scene records them, from the
/// point's first run with a record: `snapshot_point_NNN`, `trajectory_point_NNN`; a cell wider
/// than [`WINDOW_D`] in a window of that width, which the title names.
fn frames(dir: &Path, plan: &Plan, p: &Point) -> Result<()> {
    let Some(rec) = plan
        .runs
        .iter()
        .filter(|r| r.point == p.index)
        .find_map(|r| RunRecord::load(dir, r).ok().flatten())
    else {
        return Ok(());
    };
    let label = short_label(p, 0);
    let label = if label.is_empty() {
        String::new()
    } else {
        format!(", {label}")
    };
    pictures(
        &Pictured {
            head: format!("{}{label}", plan.name),
            seed: rec.run.seed,
            mean_diameter_m: rec.mean_diameter_m,
            width_m: rec.width_m,
            obstacle_m: rec.obstacle_m,
            output: &rec.output,
        },
        &dir.join(format!("snapshot_point_{:03}.png", p.index)),
        &dir.join(format!("trajectory_point_{:03}.png", p.index)),
    )
}

/// One run, as its pictures need it.
#[derive(Debug)]
pub struct Pictured<'a> {
    /// The titles' first words: the study or scene and what sets the run apart.
    pub head: String,
    /// The run's seed.
    pub seed: u64,
    /// `<d>` (m): the pictures' unit of length.
    pub mean_diameter_m: f64,
    /// Cell width L (m).
    pub width_m: f64,
    /// The obstacle's centre x, z and diameter (m), if any.
    pub obstacle_m: Option<[f64; 3]>,
    /// What the run recorded: its last snapshot and its trajectory are drawn.
    pub output: &'a RunOutput,
}

/// The snapshot (the last one recorded: discs coloured by speed, velocity arrows) and the
/// trajectories over one cycle of a run, where it recorded them, into `snapshot_png` and
/// `trajectory_png` (each with its `.svg`); a cell wider than 60 `<d>` in a window of that
/// width, centred on the obstacle where there is one, which the title names.
pub fn pictures(run: &Pictured<'_>, snapshot_png: &Path, trajectory_png: &Path) -> Result<()> {
    let d = run.mean_diameter_m;
    let l = run.width_m / d;
    let head = &run.head;
    // The obstacle in <d>, and the title's word for it.
    let obstacle = run.obstacle_m.map(|[x, z, o]| [x / d, z / d, 0.5 * o / d]);
    let grey = obstacle.map_or(String::new(), |o| {
        format!(
            ", obstacle d_o = {} ⟨d⟩ in grey",
            labels::number(2.0 * o[2], "")
        )
    });
    // A cell wider than WINDOW_D is drawn in part, centred on the obstacle where there is one.
    let window = (l > WINDOW_D).then(|| {
        let a = obstacle.map_or(0.0, |o| o[0] - 0.5 * WINDOW_D);
        (a, a + WINDOW_D)
    });
    let part = window.map_or(String::new(), |(a, b)| {
        format!(
            "; x from {} to {} of {} ⟨d⟩",
            labels::number(a, ""),
            labels::number(b, ""),
            labels::number(l, "")
        )
    });
    if let Some(s) = run.output.snapshots.last() {
        let speed = |k: usize| s.vx_m_s[k].hypot(s.vz_m_s[k]);
        let n = s.x_m.len();
        let mut frame = plot::Frame {
            width_d: l,
            discs: (0..n)
                .map(|k| {
                    [
                        s.x_m[k] / d,
                        s.z_m[k] / d,
                        0.5 * s.diameter_m[k] / d,
                        speed(k),
                    ]
                })
                .collect(),
            arrows: vec![],
            paths: vec![],
            belt_z_d: Some(s.belt_z_m / d),
            obstacle,
            window_d: window,
        };
        // The fastest disc drawn has an arrow ARROW_D long.
        const ARROW_D: f64 = 1.5;
        let view = frame.view();
        let vmax = (0..n)
            .filter(|&k| view.shows(frame.discs[k][0]))
            .map(speed)
            .fold(1e-12, f64::max);
        frame.arrows = (0..n)
            .map(|k| {
                [
                    s.x_m[k] / d,
                    s.z_m[k] / d,
                    ARROW_D * s.vx_m_s[k] / vmax,
                    ARROW_D * s.vz_m_s[k] / vmax,
                ]
            })
            .collect();
        plot::write_frame_png(
            snapshot_png,
            &format!(
                "{head}{grey}{part}\nsnapshot at cycle {}, seed {}; arrows: {ARROW_D} ⟨d⟩ = {} m/s",
                s.cycle,
                run.seed,
                labels::number(vmax, "m/s")
            ),
            &frame,
        )?;
    }
    if let Some(t) = &run.output.trajectory {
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
            obstacle,
            window_d: window,
        };
        plot::write_frame_png(
            trajectory_png,
            &format!(
                "{head}{grey}{part}\ntrajectories over one cycle, every {} steps, seed {}",
                t.every_steps, run.seed
            ),
            &frame,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A point's statistics from the V_x and realized mean diameter of each of its runs.
    fn point(runs: &[(f64, f64)]) -> PointStats {
        let mut s = PointStats {
            size_expected_d: 1.0,
            ..PointStats::default()
        };
        for &(vx, d) in runs {
            s.vx.push(vx);
            s.vx_cv.push(d, vx);
        }
        s
    }

    #[test]
    fn a_point_of_one_run_is_left_out_and_does_not_make_the_figure_plain() {
        let three = point(&[(0.10, 0.99), (0.12, 1.01), (0.11, 1.00)]);
        let one = point(&[(0.07, 1.0)]);
        let none = point(&[]);
        assert!(three.vx_adjusted().is_some());
        let study = [three.clone(), one.clone(), none.clone()];
        let d = Drawn::of(&study);
        assert!(d.shows(&three) && !d.shows(&one) && !d.shows(&none));
        // A study of one seed: every point has one run, and every one is drawn.
        let one_seed = [one.clone(), one.clone(), none.clone()];
        let d1 = Drawn::of(&one_seed);
        assert!(d1.shows(&one) && !d1.shows(&none));
        assert_eq!(d1.note, "");
        // The single run neither appears nor forces the plain estimate on the others.
        assert!(d.adjusted_everywhere(&study));
        assert_eq!(Drawn::of(&[three.clone(), none.clone()]).note, "");
        assert_eq!(d.note, "; 1 point of one run left out");
        assert_eq!(
            Drawn::of(&[one.clone(), three, one.clone()]).note,
            "; 2 points of one run left out"
        );
        // One run per point: drawn, but plain.
        let only = [one];
        assert!(!Drawn::of(&only).adjusted_everywhere(&only));
    }
}
