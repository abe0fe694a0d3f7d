//! What the Rerun viewer shows of a recording: the layout of a study's entities (paths and
//! timelines, one home for [`crate::recorder`] and the viewer's blueprint) and the blueprints of
//! a study and of a convergence study, built with the Rust SDK's blueprint API.
//!
//! A time-series view plots against the viewer's one active timeline (Rerun has no per-view
//! timeline, rerun-io/rerun#6828), so every plot's horizontal axis is a timeline of its own:
//! the first swept axis (`f [Hz]`), the height (`z [0.1 <d>]`), `sim_time` and
//! `wall_time`. The study's blueprint makes the swept axis the active one (the headline V_x
//! curve reads at once); the names of the other tabs say which timeline they plot against.
//! Bar charts (each run's progress) and the pictures are static and read on any timeline.

use beltsim_study::Plan;
use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    BarChartView, Blueprint, BlueprintPanel, ContainerLike, Grid, Horizontal, SelectionPanel,
    Spatial2DView, Tabs, TimePanel, TimeSeriesView, Vertical,
};

use crate::figures::{labels, short_label};

/// The wall-clock timeline: seconds since the study (or the recording) started.
pub const WALL_TIME: &str = "wall_time";
/// The simulated-time timeline of a run: seconds since its shaking started.
pub const SIM_TIME: &str = "sim_time";
/// The grid point of a V_x value (a sequence, for tools that read the recording back).
pub const POINT: &str = "point";
/// Most points drawn in one profile view.
const POINTS_PER_PROFILE_VIEW: usize = 4;

/// A sequence timeline carrying real values `x` as `round(x * scale)`: the smallest power of
/// ten (up to 10^4) that makes every value a whole number.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaledTimeline {
    /// The timeline's name: the quantity and its unit, e.g. `f [Hz]`, `z [0.1 <d>]`.
    pub name: String,
    /// Sequence value per unit of the quantity.
    pub scale: f64,
}

impl ScaledTimeline {
    /// The timeline for `values` of quantity `quantity` in `unit` (`None`: dimensionless).
    pub fn new(quantity: &str, unit: Option<&str>, values: &[f64]) -> Self {
        let mut exp = 0;
        while exp < 4
            && !values
                .iter()
                .all(|v| (v * 10f64.powi(exp) - (v * 10f64.powi(exp)).round()).abs() < 1e-6)
        {
            exp += 1;
        }
        let prefix = if exp == 0 {
            String::new()
        } else {
            format!("{} ", 10f64.powi(-exp))
        };
        let unit = match (prefix.is_empty(), unit) {
            (true, Some(u)) => format!(" [{u}]"),
            (true, None) => String::new(),
            (false, Some(u)) => format!(" [{prefix}{u}]"),
            (false, None) => format!(" [{}]", prefix.trim_end()),
        };
        Self {
            name: format!("{quantity}{unit}"),
            scale: 10f64.powi(exp),
        }
    }

    /// The sequence value of `x`.
    pub fn at(&self, x: f64) -> i64 {
        (x * self.scale).round() as i64
    }
}

/// Where a study's data lies in its recording and how its views group the points.
#[derive(Clone, Debug)]
pub struct Layout {
    /// The V_x curve's horizontal axis: the first swept axis (the point index without one).
    pub x: ScaledTimeline,
    /// The first swept axis' value of each point (its index where the axis is not numeric).
    pub x_value: Vec<f64>,
    /// The profiles' horizontal axis: the height of a bin's centre above the belt.
    pub z: ScaledTimeline,
    /// The V_x series (one per value of the other axes) of each point.
    pub series_of: Vec<usize>,
    /// The V_x series' legend labels (`V_x` when only one axis is swept).
    pub series: Vec<String>,
    /// Each point's label, e.g. `frequency_hz=16`.
    pub point_label: Vec<String>,
    /// The profile views: a title and the points drawn together (a panel of the figure, split
    /// into groups of at most four points).
    pub profile_groups: Vec<(String, Vec<u32>)>,
    /// Runs of the study.
    pub runs: usize,
}

impl Layout {
    /// The layout of `plan`'s recording.
    pub fn of(plan: &Plan) -> Self {
        let x_value: Vec<f64> = plan
            .points
            .iter()
            .map(|p| {
                p.numeric
                    .first()
                    .copied()
                    .flatten()
                    .unwrap_or(f64::from(p.index))
            })
            .collect();
        let numeric = plan
            .points
            .iter()
            .all(|p| p.numeric.first().copied().flatten().is_some());
        let x = match plan.axes.first() {
            Some(key) if numeric => {
                // The figures' words: `f [Hz]`, `γ, γ_s [g]` for an axis of several keys.
                let parts: Vec<(String, String)> = key.split('+').map(labels::symbol).collect();
                let names: Vec<&str> = parts.iter().map(|(s, _)| s.as_str()).collect();
                let unit = parts.first().map(|(_, u)| u.as_str()).unwrap_or("");
                // The viewer's font has no angle brackets: `⟨d⟩` is written `<d>`.
                let unit = unit.replace('⟨', "<").replace('⟩', ">");
                ScaledTimeline::new(
                    &names.join(", "),
                    (!unit.is_empty()).then_some(unit.as_str()),
                    &x_value,
                )
            }
            _ => ScaledTimeline::new("point", None, &x_value),
        };
        let centres: Vec<f64> = (0..plan.bins.max(1))
            .map(|k| plan.bin_centre_d(k))
            .collect();
        let z = ScaledTimeline::new("z", Some("<d>"), &centres);
        let mut series: Vec<String> = Vec::new();
        let mut series_of = Vec::with_capacity(plan.points.len());
        for p in &plan.points {
            let mut label = short_label(p, 1);
            if label.is_empty() {
                label = p.panel.clone().unwrap_or_else(|| "V_x".into());
            }
            let k = series.iter().position(|s| *s == label).unwrap_or_else(|| {
                series.push(label.clone());
                series.len() - 1
            });
            series_of.push(k);
        }
        let mut panels: Vec<Option<String>> = Vec::new();
        for p in &plan.points {
            if !panels.contains(&p.panel) {
                panels.push(p.panel.clone());
            }
        }
        let mut profile_groups = Vec::new();
        for panel in &panels {
            let points: Vec<u32> = plan
                .points
                .iter()
                .filter(|p| p.panel == *panel)
                .map(|p| p.index)
                .collect();
            for chunk in points.chunks(POINTS_PER_PROFILE_VIEW) {
                let (first, last) = (chunk[0] as usize, chunk[chunk.len() - 1] as usize);
                let span = if first == last {
                    short_label(&plan.points[first], 0)
                } else {
                    format!(
                        "{} .. {}",
                        short_label(&plan.points[first], 0),
                        short_label(&plan.points[last], 0)
                    )
                };
                let title = match panel {
                    Some(name) => format!("{name}: {span}"),
                    None => span,
                };
                profile_groups.push((title, chunk.to_vec()));
            }
        }
        Self {
            x,
            x_value,
            z,
            series_of,
            series,
            point_label: plan.points.iter().map(|p| short_label(p, 0)).collect(),
            profile_groups,
            runs: plan.runs.len(),
        }
    }

    /// The entity of point `p`'s V_x series, `transport/vx/<series>` (its `mean`, `minus_sem` and
    /// `plus_sem` below it; `mean` first, so that the legend shows its colour).
    pub fn vx_series(&self, p: usize) -> String {
        format!("transport/vx/series_{:02}", self.series_of[p])
    }
}

/// Entity of point `p`'s accumulating V_x (the mean over its runs so far, on `wall_time`).
pub fn vx_running(p: u32) -> String {
    format!("transport/running/point_{p:03}")
}

/// Entity of point `p`'s profile of `what` (`rho` or `ux`); `mean`, `minus_sem`, `plus_sem` below.
pub fn profile(what: &str, p: u32) -> String {
    format!("profiles/{what}/point_{p:03}")
}

/// Entity of a run's diagnostic `what` (`kinetic`, `max_overlap`, `energy_residual`).
pub fn diagnostic(what: &str, run: u32) -> String {
    format!("runs/{what}/run_{run:05}")
}

/// Entity of point `p`'s snapshot (`discs`, `belt` and, with an obstacle, `obstacle` below it).
pub fn snapshot(p: u32) -> String {
    format!("pictures/point_{p:03}/snapshot")
}

/// Entity of point `p`'s trajectories (`paths`, `belt` and, with an obstacle, `obstacle` below
/// it).
pub fn trajectories(p: u32) -> String {
    format!("pictures/point_{p:03}/trajectories")
}

/// The telemetry counters, in the order the Telemetry view lists them.
pub const TELEMETRY: [&str; 5] = ["accepted", "lost", "foreign", "malformed", "stale"];

fn series_view(name: String, origin: &str) -> ContainerLike {
    TimeSeriesView::new(name).with_origin(origin).into()
}

/// The blueprint of a study's recording: tabs Transport, Profiles, Runs, Pictures, Telemetry.
pub fn study(layout: &Layout) -> Blueprint {
    let x = &layout.x.name;
    let transport = Vertical::new([
        series_view(
            format!("V_x [mm/s] against {x}: mean and mean ± standard error over the seeds"),
            "/transport/vx",
        ),
        series_view(
            format!(
                "V_x [mm/s] of each point as its runs finish: the mean so far, against {x} \
                 or wall_time"
            ),
            "/transport/running",
        ),
    ])
    .with_row_shares([2.0, 1.0])
    .with_name("Transport");
    let profile_views: Vec<ContainerLike> = layout
        .profile_groups
        .iter()
        .map(|(title, points)| {
            let view = |what: &str, quantity: &str| -> ContainerLike {
                TimeSeriesView::new(format!(
                    "{quantity} ± sem against the height {} above the belt ({title})",
                    layout.z.name
                ))
                .with_origin(format!("/profiles/{what}"))
                .with_contents(points.iter().map(|&p| format!("+ $origin/point_{p:03}/**")))
                .into()
            };
            Vertical::new([
                view("rho", "density rho [1/<d>²]"),
                view("ux", "u_x [mm/s]"),
            ])
            .into()
        })
        .collect();
    let profiles =
        Grid::new(profile_views).with_name(format!("Profiles (timeline {})", layout.z.name));
    let runs = Vertical::new([
        Horizontal::new([
            BarChartView::new(format!(
                "Progress of each of the {} runs [fraction done]; failed runs in red",
                layout.runs
            ))
            .with_origin("/runs/progress")
            .with_contents(["+ /runs/progress/**", "+ /runs/failed/**"])
            .into(),
            BarChartView::new("Retries of each run [attempts after the first]")
                .with_origin("/runs/retries")
                .into(),
        ])
        .with_column_shares([2.0, 1.0])
        .into(),
        Horizontal::new([
            series_view(
                "Kinetic energy per block of each run [<m> m²/s²] against sim_time [s]".into(),
                "/runs/kinetic",
            ),
            series_view(
                "Largest overlap per block [fraction of <d>] against sim_time [s]".into(),
                "/runs/max_overlap",
            ),
            series_view(
                "Energy-balance residual [fraction of the throughput] against sim_time [s]".into(),
                "/runs/energy_residual",
            ),
        ])
        .into(),
    ])
    .with_name("Runs (timeline sim_time)");
    let pictures: Vec<ContainerLike> = layout
        .point_label
        .iter()
        .enumerate()
        .map(|(p, label)| {
            let p = p as u32;
            Vertical::new([
                Spatial2DView::new(format!(
                    "{label}: snapshot, discs to scale [<d>] by speed (blue slow, red fast)"
                ))
                .with_origin(format!("/{}", snapshot(p)))
                .into(),
                Spatial2DView::new(format!("{label}: one cycle of trajectories [<d>]"))
                    .with_origin(format!("/{}", trajectories(p)))
                    .into(),
            ])
            .into()
        })
        .collect();
    let pictures = Grid::new(pictures).with_name("Pictures");
    let counts = std::iter::once(series_view(
        "Runs done and failed against wall_time [s]".into(),
        "/runs/count",
    ));
    let telemetry = Grid::new(counts.chain(TELEMETRY.iter().map(|name| {
        series_view(
            format!("Telemetry messages {name} against wall_time [s]"),
            &format!("/telemetry/{name}"),
        )
    })))
    .with_grid_columns(3)
    .with_name("Telemetry (timeline wall_time)");
    Blueprint::new(Tabs::new([
        transport.into(),
        profiles.into(),
        runs.into(),
        pictures.into(),
        telemetry.into(),
    ]))
    .with_time_panel(
        TimePanel::new()
            .with_timeline(x.as_str())
            .with_state(PanelState::Collapsed),
    )
    .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}

/// The blueprint of `convergence.rrd`: the statistical error against the averaging window and
/// the seeds, and one work-precision view per case.
pub fn convergence(cases: &[&str], wall_timeline: &str) -> Blueprint {
    let statistical = Horizontal::new([
        TimeSeriesView::new(
            "Standard error of V_x [m/s] across and within seeds against the window (timeline sim_time)",
        )
        .with_origin("/statistical")
        .with_contents(["+ $origin/sem_vx_across", "+ $origin/sem_vx_within"])
        .into(),
        TimeSeriesView::new("Relative standard error of rho (timeline sim_time)")
            .with_origin("/statistical")
            .with_contents(["+ $origin/rho_rel_sem"])
            .into(),
        TimeSeriesView::new("Standard error of V_x [m/s] against the seeds (timeline seeds)")
            .with_origin("/statistical")
            .with_contents(["+ $origin/sem_vx_by_seeds"])
            .into(),
    ])
    .with_name("Statistical error");
    let work = Grid::new(cases.iter().map(|case| {
        TimeSeriesView::new(format!(
            "{case}: log10 error against 100 log10 wall time [s] (timeline {wall_timeline})"
        ))
        .with_origin(format!("/work_precision/{case}"))
        .into()
    }))
    .with_name("Work-precision");
    Blueprint::new(Tabs::new([statistical.into(), work.into()]))
        .with_time_panel(
            TimePanel::new()
                .with_timeline(SIM_TIME)
                .with_state(PanelState::Collapsed),
        )
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use beltsim_study::{Point, RunSpec};

    /// Frequency (3 values) x shear damping (2 values), one run per point; panels `panel`.
    fn two_axis_plan(panel: &dyn Fn(usize) -> Option<String>) -> Plan {
        let mut plan = Plan::synthetic("t", 1, 20);
        plan.axes = vec!["belt.frequency_hz".into(), "contact.damping_shear_g".into()];
        plan.points = (0..6)
            .map(|k| {
                let (f, g) = ([10.0, 12.5, 20.0][k / 2], [10.0, 50.0][k % 2]);
                Point {
                    index: k as u32,
                    coords: vec![
                        ("belt.frequency_hz".into(), format!("{f}")),
                        ("contact.damping_shear_g".into(), format!("{g}")),
                    ],
                    numeric: vec![Some(f), Some(g)],
                    overrides: vec![],
                    panel: panel(k),
                    labels: vec![],
                }
            })
            .collect();
        plan.runs = (0..6)
            .map(|k| RunSpec {
                id: k,
                point: k,
                seed: 1,
            })
            .collect();
        plan
    }

    #[test]
    fn the_layout_names_the_axis_and_groups_series_and_profiles() {
        let plan = two_axis_plan(&|_| None);
        let layout = Layout::of(&plan);
        assert_eq!(layout.x.name, "f [0.1 Hz]");
        assert_eq!(
            (0..6)
                .map(|p| layout.x.at(layout.x_value[p]))
                .collect::<Vec<_>>(),
            [100, 100, 125, 125, 200, 200]
        );
        // One V_x series per value of the second axis, named as the figures name it.
        assert_eq!(
            layout.series,
            [
                short_label(&plan.points[0], 1),
                short_label(&plan.points[1], 1)
            ]
        );
        assert_ne!(layout.series[0], layout.series[1]);
        assert_eq!(layout.series_of, [0, 1, 0, 1, 0, 1]);
        assert_eq!(layout.vx_series(3), "transport/vx/series_01");
        // Six points without panels: views of four and two points.
        let groups: Vec<&Vec<u32>> = layout.profile_groups.iter().map(|g| &g.1).collect();
        assert_eq!(groups, [&vec![0, 1, 2, 3], &vec![4, 5]]);
        // Panels group first.
        let panels = Layout::of(&two_axis_plan(&|k| Some(format!("g{}", k % 2))));
        let groups: Vec<(&str, &Vec<u32>)> = panels
            .profile_groups
            .iter()
            .map(|g| (g.0.split(':').next().unwrap_or(""), &g.1))
            .collect();
        assert_eq!(groups, [("g0", &vec![0, 2, 4]), ("g1", &vec![1, 3, 5])]);
    }

    #[test]
    fn timelines_carry_the_values_and_name_the_unit() {
        let f = ScaledTimeline::new("f", Some("Hz"), &[10.0, 16.0]);
        assert_eq!(f.name, "f [Hz]");
        assert_eq!(f.at(16.0), 16);
        let z = ScaledTimeline::new("z", Some("<d>"), &[0.5, 1.5, 2.5]);
        assert_eq!(z.name, "z [0.1 <d>]");
        assert_eq!(z.at(1.5), 15);
        let a = ScaledTimeline::new("α", Some("rad"), &[0.3125]);
        assert_eq!(a.name, "α [0.0001 rad]");
        assert_eq!(a.at(0.3125), 3125);
    }
}
