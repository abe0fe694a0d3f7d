//! The Rerun recordings (rerun 0.36): a study's `study.rrd`, written by the aggregator while the
//! study runs and optionally streamed to a live viewer too, and `convergence.rrd`. Each carries
//! a blueprint ([`crate::blueprint`]), sent before any data so that a live viewer shows the
//! layout as soon as the study starts.
//!
//! Entity layout of a study (velocities in mm/s, lengths in `<d>`; [`crate::blueprint`] names
//! the timelines and the paths):
//! - `transport/vx/series_KK/{mean,minus_sem,plus_sem}`: V_x, mean and mean +- standard error,
//!   of each point once it has finished, on the first swept axis' timeline (and `point`);
//! - `transport/running/point_NNN`: a point's V_x over its runs so far, on `wall_time` and the
//!   first swept axis' timeline;
//! - `profiles/{rho,ux}/point_NNN/{mean,minus_sem,plus_sem}`: density (`1/<d>^2`) and u_x
//!   (mm/s) of a finished point against the height, on the `z` timeline;
//! - `runs/{progress,failed,retries}`: one bar per run, static (the latest state);
//! - `runs/count/{done,failed}`: on `wall_time`;
//! - `runs/{kinetic,max_overlap,energy_residual}/run_NNNNN`: per block (the residual per
//!   sample), on `sim_time`;
//! - `pictures/point_NNN/snapshot/{discs,belt,obstacle}`,
//!   `pictures/point_NNN/trajectories/{paths,belt,obstacle}` (the obstacle where the scene has
//!   one): static, in `<d>` (x, -z: a 2D view's y axis points down);
//! - `telemetry/{accepted,lost,foreign,malformed,stale}`: message counts, on `wall_time`.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use beltsim_physics::{Snapshot, Trajectory};
use beltsim_study::Plan;
use rerun::blueprint::{Blueprint, BlueprintActivation};
use rerun::components::MarkerShape;
use rerun::log::TimeColumn;
use rerun::{
    BarChart, Color, LineStrips2D, Points2D, RecordingStream, Scalars, SeriesLines, SeriesPoints,
};

use crate::blueprint::{self, Layout, POINT, SIM_TIME, WALL_TIME};

/// The recording and the study clock.
pub struct Recorder {
    rec: RecordingStream,
    start: Instant,
    /// A study's layout ([`Recorder::open_study`]).
    layout: Option<Layout>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").finish_non_exhaustive()
    }
}

fn rr<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("rerun: {e}")
}

/// Whether a viewer listens at `url` (`rerun+http://HOST:PORT/proxy`): a gRPC sink without a
/// viewer would stall the file sink beside it, so it is only added when one answers.
fn viewer_reachable(url: &str) -> bool {
    let hostport = url
        .split("://")
        .nth(1)
        .and_then(|r| r.split('/').next())
        .unwrap_or("");
    use std::net::ToSocketAddrs;
    hostport
        .to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .is_some_and(|a| {
            std::net::TcpStream::connect_timeout(&a, Duration::from_millis(300)).is_ok()
        })
}

/// How long the recording collects rows before it writes (or streams) them as chunks: every
/// chunk carries its own schema, so a study's counters and block diagnostics, logged a few times
/// a second, would otherwise cost more in chunk headers than in data. A live viewer lags by as
/// much.
pub const FLUSH_TICK: Duration = Duration::from_secs(1);

/// Most samples of a run's energy residual in the recording.
pub const RESIDUAL_POINTS: usize = 200;

/// Matplotlib's ten colours, one per series or point.
const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

fn colour(k: usize) -> Color {
    let c = PALETTE[k % PALETTE.len()];
    Color::from_rgb(c[0], c[1], c[2])
}

/// `colour(k)` halfway to white: the +- sem lines.
fn pale(k: usize) -> Color {
    let c = PALETTE[k % PALETTE.len()].map(|v| ((u16::from(v) + 255) / 2) as u8);
    Color::from_rgb(c[0], c[1], c[2])
}

fn line(name: &str, c: Color, width: f32) -> SeriesLines {
    SeriesLines::new()
        .with_names([name])
        .with_colors([c])
        .with_widths([width])
}

impl Recorder {
    /// Open `path` as application `beltsim/<app>` (and stream to `connect` when a viewer
    /// answers there).
    pub fn open(path: &Path, app: &str, connect: Option<&str>) -> Result<Self> {
        let id = rerun::external::re_log_types::ApplicationId::try_from(format!("beltsim/{app}"))
            .map_err(rr)?;
        let builder = rerun::RecordingStreamBuilder::new(id)
            .recording_id(format!("beltsim-{app}"))
            .batcher_config(rerun::log::ChunkBatcherConfig {
                flush_tick: FLUSH_TICK,
                ..rerun::log::ChunkBatcherConfig::DEFAULT
            });
        let rec = match connect {
            Some(url) if viewer_reachable(url) => {
                let uri: rerun::external::re_uri::ProxyUri = url.parse().map_err(rr)?;
                builder
                    .set_sinks((
                        rerun::sink::FileSink::new(path).map_err(rr)?,
                        rerun::sink::GrpcSink::new(uri),
                    ))
                    .map_err(rr)?
            }
            Some(url) => {
                eprintln!("warning: no Rerun viewer answers at {url}; recording to the file only");
                builder.save(path).map_err(rr)?
            }
            None => builder.save(path).map_err(rr)?,
        };
        rec.set_log_time_enabled(false);
        Ok(Self {
            rec,
            start: Instant::now(),
            layout: None,
        })
    }

    /// Open a study's recording: [`Recorder::open`], then the study's blueprint and the styles
    /// of its series, before any data.
    pub fn open_study(path: &Path, plan: &Plan, connect: Option<&str>) -> Result<Self> {
        let mut r = Self::open(path, &plan.name, connect)?;
        let layout = Layout::of(plan);
        r.send_blueprint(&blueprint::study(&layout))?;
        r.styles(&layout).context("rerun styles")?;
        r.layout = Some(layout);
        Ok(r)
    }

    /// Send `bp` as the recording's blueprint, active and the default of the application.
    pub fn send_blueprint(&self, bp: &Blueprint) -> Result<()> {
        bp.send(&self.rec, BlueprintActivation::default())
            .map_err(rr)
    }

    fn styles(&self, layout: &Layout) -> Result<()> {
        let marker = |name: &str, c: Color, size: f32| {
            SeriesPoints::new()
                .with_names([name])
                .with_colors([c])
                .with_markers([MarkerShape::Circle])
                .with_marker_sizes([size])
        };
        for (k, name) in layout.series.iter().enumerate() {
            let base = format!("transport/vx/series_{k:02}");
            self.rec
                .log_static(format!("{base}/mean"), &line(name, colour(k), 2.5))
                .map_err(rr)?;
            self.rec
                .log_static(format!("{base}/mean"), &marker(name, colour(k), 4.0))
                .map_err(rr)?;
            // The same name as the mean: the legend shows one entry for the three lines.
            for side in ["plus_sem", "minus_sem"] {
                self.rec
                    .log_static(format!("{base}/{side}"), &line(name, pale(k), 1.0))
                    .map_err(rr)?;
            }
        }
        for (p, label) in layout.point_label.iter().enumerate() {
            self.rec
                .log_static(
                    blueprint::vx_running(p as u32),
                    &marker(label, colour(p), 3.0),
                )
                .map_err(rr)?;
        }
        for (_, points) in &layout.profile_groups {
            for (k, &p) in points.iter().enumerate() {
                let label = &layout.point_label[p as usize];
                for what in ["rho", "ux"] {
                    let base = blueprint::profile(what, p);
                    self.rec
                        .log_static(format!("{base}/mean"), &line(label, colour(k), 2.0))
                        .map_err(rr)?;
                    for side in ["plus_sem", "minus_sem"] {
                        self.rec
                            .log_static(format!("{base}/{side}"), &line(label, pale(k), 1.0))
                            .map_err(rr)?;
                    }
                }
            }
        }
        for (name, c) in [("done", 2), ("failed", 3)] {
            self.rec
                .log_static(
                    format!("runs/count/{name}"),
                    &line(&format!("runs {name}"), colour(c), 2.0),
                )
                .map_err(rr)?;
        }
        for (k, name) in blueprint::TELEMETRY.iter().enumerate() {
            self.rec
                .log_static(
                    format!("telemetry/{name}"),
                    &line(&format!("messages {name}"), colour(k), 2.0),
                )
                .map_err(rr)?;
        }
        Ok(())
    }

    fn layout(&self) -> Result<&Layout> {
        self.layout
            .as_ref()
            .ok_or_else(|| anyhow!("the recording was not opened for a study"))
    }

    /// Only `wall_time`, at the study clock's reading.
    fn clock(&self) {
        self.rec.reset_time();
        self.rec
            .set_duration_secs(WALL_TIME, self.start.elapsed().as_secs_f64());
    }

    /// Every run's state: the fraction done, whether it failed, and its retries (attempts
    /// after the first), one bar per run, static (the viewer shows the latest on any timeline).
    pub fn runs(&self, fraction: &[f64], failed: &[bool], retries: &[u32]) -> Result<()> {
        let done: Vec<f64> = fraction
            .iter()
            .zip(failed)
            .map(|(&f, &x)| if x { 0.0 } else { f })
            .collect();
        let fail: Vec<f64> = failed.iter().map(|&x| f64::from(u8::from(x))).collect();
        let retry: Vec<f64> = retries.iter().map(|&r| f64::from(r)).collect();
        for (name, values, c) in [
            ("progress", done, colour(2)),
            ("failed", fail, colour(3)),
            ("retries", retry, colour(1)),
        ] {
            self.rec
                .log_static(
                    format!("runs/{name}"),
                    &BarChart::new(values.as_slice()).with_color(c),
                )
                .map_err(rr)?;
        }
        Ok(())
    }

    /// Diagnostics of a block of run `run` ending at `sim_time_s` (s): its mean kinetic energy
    /// (`<m> m^2/s^2`) and largest overlap (fraction of `<d>`).
    pub fn block(&self, run: u32, sim_time_s: f64, kinetic: f64, overlap: f64) -> Result<()> {
        self.clock();
        self.rec.set_duration_secs(SIM_TIME, sim_time_s);
        self.rec
            .log(
                blueprint::diagnostic("kinetic", run),
                &Scalars::single(kinetic),
            )
            .map_err(rr)?;
        self.rec
            .log(
                blueprint::diagnostic("max_overlap", run),
                &Scalars::single(overlap),
            )
            .map_err(rr)
    }

    /// A finished run's energy-balance residual (relative to the throughput) at times
    /// `time_s` (s), on `sim_time`: at most [`RESIDUAL_POINTS`] samples, each the largest in
    /// magnitude of its share of the run (the envelope a reader looks for).
    pub fn energy_residual(&self, run: u32, time_s: &[f64], residual: &[f64]) -> Result<()> {
        let samples: Vec<(f64, f64)> = time_s
            .iter()
            .zip(residual)
            .filter(|(t, v)| t.is_finite() && v.is_finite())
            .map(|(&t, &v)| (t, v))
            .collect();
        let per = samples.len().div_ceil(RESIDUAL_POINTS).max(1);
        let (t, v): (Vec<f64>, Vec<f64>) = samples
            .chunks(per)
            .filter_map(|c| {
                c.iter()
                    .copied()
                    .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            })
            .unzip();
        if t.is_empty() {
            return Ok(());
        }
        self.rec
            .send_columns(
                blueprint::diagnostic("energy_residual", run),
                [TimeColumn::new_duration_secs(SIM_TIME, t)],
                Scalars::new(v).columns_of_unit_batches().map_err(rr)?,
            )
            .map_err(rr)
    }

    /// One value `y` of a series at `x` on timeline `timeline` (a duration in seconds when the
    /// name ends in `time`, else a sequence of `x` rounded): for tables such as error against
    /// run time.
    pub fn point_series(&self, entity: &str, timeline: &'static str, x: f64, y: f64) -> Result<()> {
        if !(x.is_finite() && y.is_finite()) {
            return Ok(());
        }
        self.rec.reset_time();
        if timeline.ends_with("time") {
            self.rec.set_duration_secs(timeline, x);
        } else {
            self.rec.set_time_sequence(timeline, x.round() as i64);
        }
        self.rec
            .log(entity.to_string(), &Scalars::single(y))
            .map_err(rr)?;
        self.rec.reset_time();
        Ok(())
    }

    /// The study's counters as [`Recorder::counters`] logs them (entity, value): runs done and
    /// failed, and the messages accepted, lost, foreign, malformed and stale.
    pub fn study_counters(
        runs_done: usize,
        runs_failed: usize,
        c: &beltsim_telemetry::Counters,
    ) -> [(&'static str, f64); 7] {
        [
            ("runs/count/done", runs_done as f64),
            ("runs/count/failed", runs_failed as f64),
            ("telemetry/accepted", c.accepted as f64),
            ("telemetry/lost", c.lost as f64),
            ("telemetry/foreign", c.foreign as f64),
            ("telemetry/malformed", c.malformed as f64),
            ("telemetry/stale", c.stale as f64),
        ]
    }

    /// Counters `(entity, value)`, on `wall_time`.
    pub fn counters(&self, items: &[(&str, f64)]) -> Result<()> {
        self.clock();
        for (entity, v) in items {
            self.rec
                .log(entity.to_string(), &Scalars::single(*v))
                .map_err(rr)?;
        }
        Ok(())
    }

    /// Point `p`'s V_x (m/s) over its runs so far, in mm/s, on `wall_time` and at the point's
    /// value of the first swept axis (the means so far stack up there as runs finish).
    pub fn vx_running(&self, p: u32, mean_m_s: f64) -> Result<()> {
        if !mean_m_s.is_finite() {
            return Ok(());
        }
        self.clock();
        if let Some(layout) = &self.layout {
            self.rec.set_time_sequence(
                rerun::TimelineName::try_new(&layout.x.name).map_err(rr)?,
                layout.x.at(layout.x_value[p as usize]),
            );
        }
        self.rec
            .log(blueprint::vx_running(p), &Scalars::single(mean_m_s * 1e3))
            .map_err(rr)
    }

    /// Point `p`'s final V_x (m/s) and its standard error, in mm/s, at the point's value of the
    /// first swept axis.
    pub fn vx_point(&self, p: u32, mean_m_s: f64, sem_m_s: f64) -> Result<()> {
        let layout = self.layout()?;
        let i = p as usize;
        self.rec.reset_time();
        self.rec.set_time_sequence(
            rerun::TimelineName::try_new(&layout.x.name).map_err(rr)?,
            layout.x.at(layout.x_value[i]),
        );
        self.rec.set_time_sequence(POINT, i64::from(p));
        let s = if sem_m_s.is_finite() { sem_m_s } else { 0.0 };
        let base = layout.vx_series(i);
        for (side, v) in [
            ("mean", mean_m_s),
            ("plus_sem", mean_m_s + s),
            ("minus_sem", mean_m_s - s),
        ] {
            self.rec
                .log(format!("{base}/{side}"), &Scalars::single(v * 1e3))
                .map_err(rr)?;
        }
        self.rec.reset_time();
        Ok(())
    }

    /// A point's profiles against the bin centres `z_d` (`<d>`): density (`1/<d>^2`) and u_x
    /// (m/s, logged in mm/s), each `(mean, sem)`; bins with a NaN mean are left out.
    pub fn profiles(
        &self,
        point: u32,
        z_d: &[f64],
        rho: &[(f64, f64)],
        ux: &[(f64, f64)],
    ) -> Result<()> {
        let layout = self.layout()?;
        for (what, values, scale) in [("rho", rho, 1.0), ("ux", ux, 1e3)] {
            let kept: Vec<(i64, f64, f64)> = z_d
                .iter()
                .zip(values)
                .filter(|(_, (m, _))| m.is_finite())
                .map(|(&z, &(m, s))| (layout.z.at(z), m, if s.is_finite() { s } else { 0.0 }))
                .collect();
            if kept.is_empty() {
                continue;
            }
            let base = blueprint::profile(what, point);
            for (side, sign) in [("mean", 0.0), ("plus_sem", 1.0), ("minus_sem", -1.0)] {
                let v: Vec<f64> = kept.iter().map(|k| (k.1 + sign * k.2) * scale).collect();
                self.rec
                    .send_columns(
                        format!("{base}/{side}"),
                        [TimeColumn::new_sequence(
                            rerun::TimelineName::try_new(&layout.z.name).map_err(rr)?,
                            kept.iter().map(|k| k.0),
                        )],
                        Scalars::new(v).columns_of_unit_batches().map_err(rr)?,
                    )
                    .map_err(rr)?;
            }
        }
        Ok(())
    }

    /// The fixed obstacle (`obstacle_m`: centre x, z and diameter, m; none: nothing logged) at
    /// `{base}/obstacle`, in `<d>` of `d` m, grey, static.
    fn obstacle(&self, base: &str, d: f64, obstacle_m: Option<[f64; 3]>) -> Result<()> {
        let Some([x, z, o]) = obstacle_m else {
            return Ok(());
        };
        let grey = crate::plot::style::OBSTACLE;
        self.rec
            .log_static(
                format!("{base}/obstacle"),
                &Points2D::new([[(x / d) as f32, (-z / d) as f32]])
                    .with_radii([(0.5 * o / d) as f32])
                    .with_colors([Color::from_rgb(grey.0, grey.1, grey.2)]),
            )
            .map_err(rr)
    }

    /// The belt, a line across the box of width `width_d` at height `z_d` (`<d>`; a 2D view's
    /// y axis points down, so heights are drawn as -z).
    fn belt(&self, entity: String, width_d: f64, z_d: f64) -> Result<()> {
        let y = -z_d as f32;
        self.rec
            .log_static(
                entity,
                &LineStrips2D::new([[[0.0, y], [width_d as f32, y]]])
                    .with_colors([Color::from_rgb(60, 60, 60)])
                    .with_radii([0.15f32]),
            )
            .map_err(rr)
    }

    /// Point `p`'s snapshot, static: discs to scale (`<d>`, mean diameter `d` m), coloured by
    /// speed (blue slow, red fast), the belt across the box of width `width_m`, and the fixed
    /// obstacle (`obstacle_m`: centre x, z and diameter, m), grey, where there is one.
    pub fn snapshot(
        &self,
        point: u32,
        s: &Snapshot,
        d: f64,
        width_m: f64,
        obstacle_m: Option<[f64; 3]>,
    ) -> Result<()> {
        let vmax = s
            .vx_m_s
            .iter()
            .zip(&s.vz_m_s)
            .map(|(a, b)| a.hypot(*b))
            .fold(1e-12, f64::max);
        let pos: Vec<[f32; 2]> = s
            .x_m
            .iter()
            .zip(&s.z_m)
            .map(|(x, z)| [(x / d) as f32, (-z / d) as f32])
            .collect();
        let radii: Vec<f32> = s
            .diameter_m
            .iter()
            .map(|dd| (0.5 * dd / d) as f32)
            .collect();
        let colors: Vec<Color> = s
            .vx_m_s
            .iter()
            .zip(&s.vz_m_s)
            .map(|(a, b)| {
                let t = (a.hypot(*b) / vmax).clamp(0.0, 1.0);
                Color::from_rgb((255.0 * t) as u8, 60, (255.0 * (1.0 - t)) as u8)
            })
            .collect();
        let base = blueprint::snapshot(point);
        self.rec
            .log_static(
                format!("{base}/discs"),
                &Points2D::new(pos).with_radii(radii).with_colors(colors),
            )
            .map_err(rr)?;
        self.obstacle(&base, d, obstacle_m)?;
        self.belt(format!("{base}/belt"), width_m / d, s.belt_z_m / d)
    }

    /// Point `p`'s cycle of trajectories (`<d>`), static, over the belt at rest: wrapped into
    /// the periodic cell of width `width_m`, a path split where it crosses the cell's side; the
    /// fixed obstacle (`obstacle_m`, as for [`Self::snapshot`]) grey among them.
    pub fn trajectory(
        &self,
        point: u32,
        t: &Trajectory,
        d: f64,
        width_m: f64,
        obstacle_m: Option<[f64; 3]>,
    ) -> Result<()> {
        let discs = t.x_m.first().map_or(0, Vec::len);
        let width_d = width_m / d;
        let mut strips: Vec<Vec<[f32; 2]>> = Vec::new();
        for k in 0..discs {
            let mut strip: Vec<[f32; 2]> = Vec::new();
            let mut last: Option<f64> = None;
            for (x, z) in t.x_m.iter().zip(&t.z_m) {
                let (Some(&x), Some(&z)) = (x.get(k), z.get(k)) else {
                    continue;
                };
                let xw = if width_d > 0.0 {
                    (x / d).rem_euclid(width_d)
                } else {
                    x / d
                };
                if last.is_some_and(|l| (xw - l).abs() > 0.5 * width_d) && !strip.is_empty() {
                    strips.push(std::mem::take(&mut strip));
                }
                strip.push([xw as f32, (-z / d) as f32]);
                last = Some(xw);
            }
            if !strip.is_empty() {
                strips.push(strip);
            }
        }
        let base = blueprint::trajectories(point);
        self.rec
            .log_static(
                format!("{base}/paths"),
                &LineStrips2D::new(strips).with_radii([0.05f32]),
            )
            .map_err(rr)?;
        self.obstacle(&base, d, obstacle_m)?;
        self.belt(format!("{base}/belt"), width_m / d, 0.0)
    }

    /// Flush and close (the file's footer is written on drop).
    pub fn finish(self) -> Result<()> {
        let r = self.rec.flush_blocking();
        drop(self.rec);
        r.map_err(rr)
    }
}
