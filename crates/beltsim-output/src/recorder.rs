//! The study's Rerun recording (`study.rrd`, rerun 0.36), written by the aggregator while the
//! study runs, optionally streamed to a live viewer too.
//!
//! Entity layout (lengths in `<d>`, velocities in m/s unless a path says `mm_s`):
//! - `progress/run_NNNNN`: fraction of the run done, on `wall_time` (and `sim_time`);
//! - `diagnostics/run_NNNNN/{vx,kinetic,max_overlap}`: per block, on `sim_time` and `wall_time`;
//! - `study/runs_done`, `study/runs_failed`, `study/messages_{received,lost,dropped}`: on `wall_time`;
//! - `vx/mean`, `vx/upper`, `vx/lower`: the ensemble V_x +- its standard error per point, on the
//!   `point` timeline (a sequence over the grid), and `vx/param` the swept value;
//! - `vx_curve/points`, `vx_curve/error_bars`: V_x (mm/s) against the first axis in a 2D view,
//!   error bars as line segments (Rerun has no error-bar archetype);
//! - `profiles/point_NNN/{rho,ux}`: mean and mean +- standard error against z as line strips;
//! - `snapshots/point_NNN`: discs (Points2D with radii, coloured by speed) of the first seed;
//! - `trajectories/point_NNN`: one cycle of trajectories (LineStrips2D) of the first seed.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use beltsim_physics::{Snapshot, Trajectory};
use rerun::{Color, LineStrips2D, Points2D, RecordingStream, Scalars, SeriesLines};

/// The recording and the study clock.
pub struct Recorder {
    rec: RecordingStream,
    start: Instant,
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

impl Recorder {
    /// Open `path` (and stream to `connect` when a viewer answers there).
    pub fn open(path: &Path, study: &str, connect: Option<&str>) -> Result<Self> {
        let app =
            rerun::external::re_log_types::ApplicationId::try_from(format!("beltsim/{study}"))
                .map_err(rr)?;
        let builder =
            rerun::RecordingStreamBuilder::new(app).recording_id(format!("beltsim-{study}"));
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
        let r = Self {
            rec,
            start: Instant::now(),
        };
        r.styles().context("rerun styles")?;
        Ok(r)
    }

    fn styles(&self) -> Result<()> {
        let line = |name: &str, c: [u8; 3], w: f32| {
            SeriesLines::new()
                .with_names([name])
                .with_colors([Color::from_rgb(c[0], c[1], c[2])])
                .with_widths([w])
        };
        self.rec
            .log_static("vx/mean", &line("V_x mean", [31, 119, 180], 2.5))
            .map_err(rr)?;
        self.rec
            .log_static("vx/upper", &line("V_x + sem", [150, 180, 220], 1.0))
            .map_err(rr)?;
        self.rec
            .log_static("vx/lower", &line("V_x - sem", [150, 180, 220], 1.0))
            .map_err(rr)?;
        Ok(())
    }

    fn clock(&self) {
        self.rec
            .set_duration_secs("wall_time", self.start.elapsed().as_secs_f64());
    }

    /// A run's progress and the diagnostics of its latest block.
    pub fn progress(&self, run: u32, fraction: f64, sim_time_s: f64) -> Result<()> {
        self.clock();
        self.rec.set_duration_secs("sim_time", sim_time_s);
        self.rec
            .log(format!("progress/run_{run:05}"), &Scalars::single(fraction))
            .map_err(rr)
    }

    /// Diagnostics of a block.
    pub fn block(
        &self,
        run: u32,
        sim_time_s: f64,
        vx: f64,
        kinetic: f64,
        overlap: f64,
    ) -> Result<()> {
        self.clock();
        self.rec.set_duration_secs("sim_time", sim_time_s);
        let base = format!("diagnostics/run_{run:05}");
        self.rec
            .log(format!("{base}/vx"), &Scalars::single(vx))
            .map_err(rr)?;
        self.rec
            .log(format!("{base}/kinetic"), &Scalars::single(kinetic))
            .map_err(rr)?;
        self.rec
            .log(format!("{base}/max_overlap"), &Scalars::single(overlap))
            .map_err(rr)
    }

    /// One value `y` of a series at `x` on timeline `timeline` (a duration in seconds when the
    /// name ends in `time`, else a sequence of `x` rounded): for tables such as error against
    /// run time.
    pub fn point_series(&self, entity: &str, timeline: &'static str, x: f64, y: f64) -> Result<()> {
        if !(x.is_finite() && y.is_finite()) {
            return Ok(());
        }
        if timeline.ends_with("time") {
            self.rec.set_duration_secs(timeline, x);
        } else {
            self.rec.set_time_sequence(timeline, x.round() as i64);
        }
        self.rec
            .log(entity.to_string(), &Scalars::single(y))
            .map_err(rr)?;
        self.rec.disable_timeline(timeline);
        Ok(())
    }

    /// The study's counters as [`Recorder::counters`] logs them: runs done and failed, and
    /// the messages accepted, lost and dropped.
    pub fn study_counters(
        runs_done: usize,
        runs_failed: usize,
        c: &beltsim_telemetry::Counters,
    ) -> [(&'static str, f64); 5] {
        [
            ("runs_done", runs_done as f64),
            ("runs_failed", runs_failed as f64),
            ("messages_accepted", c.accepted as f64),
            ("messages_lost", c.lost as f64),
            ("messages_dropped", c.dropped() as f64),
        ]
    }

    /// Study counters.
    pub fn counters(&self, items: &[(&str, f64)]) -> Result<()> {
        self.clock();
        self.rec.disable_timeline("sim_time");
        for (name, v) in items {
            self.rec
                .log(format!("study/{name}"), &Scalars::single(*v))
                .map_err(rr)?;
        }
        Ok(())
    }

    /// The V_x curve: `(param, mean, sem)` per point in grid order.
    pub fn vx_curve(&self, points: &[(u32, f64, f64, f64)]) -> Result<()> {
        self.clock();
        self.rec.disable_timeline("sim_time");
        for &(k, param, mean, sem) in points {
            self.rec.set_time_sequence("point", i64::from(k));
            let s = if sem.is_finite() { sem } else { 0.0 };
            self.rec
                .log("vx/mean", &Scalars::single(mean))
                .map_err(rr)?;
            self.rec
                .log("vx/upper", &Scalars::single(mean + s))
                .map_err(rr)?;
            self.rec
                .log("vx/lower", &Scalars::single(mean - s))
                .map_err(rr)?;
            self.rec
                .log("vx/param", &Scalars::single(param))
                .map_err(rr)?;
        }
        self.rec.disable_timeline("point");
        let mm = |v: f64| (v * 1e3) as f32;
        let pos: Vec<[f32; 2]> = points.iter().map(|p| [p.1 as f32, mm(p.2)]).collect();
        let bars: Vec<Vec<[f32; 2]>> = points
            .iter()
            .filter(|p| p.3.is_finite())
            .map(|p| vec![[p.1 as f32, mm(p.2 - p.3)], [p.1 as f32, mm(p.2 + p.3)]])
            .collect();
        self.rec
            .log(
                "vx_curve/points",
                &Points2D::new(pos)
                    .with_radii([0.6f32])
                    .with_colors([Color::from_rgb(31, 119, 180)]),
            )
            .map_err(rr)?;
        self.rec
            .log(
                "vx_curve/error_bars",
                &LineStrips2D::new(bars).with_colors([Color::from_rgb(31, 119, 180)]),
            )
            .map_err(rr)
    }

    /// A point's profiles: mean and mean +- sem against z (`<d>`).
    pub fn profiles(
        &self,
        point: u32,
        z: &[f64],
        rho: &[(f64, f64)],
        ux: &[(f64, f64)],
    ) -> Result<()> {
        self.clock();
        self.rec.disable_timeline("sim_time");
        for (name, v, scale) in [("rho", rho, 10.0), ("ux", ux, 100.0)] {
            // The 2D view keeps aspect 1:1: rho (~0.8 per <d>^2) is drawn x10, u_x (m/s) x100
            // (cm/s), so both read well against heights of ~20 <d>.
            let strip = |f: &dyn Fn(f64, f64) -> f64| -> Vec<[f32; 2]> {
                z.iter()
                    .zip(v)
                    .filter(|(_, (m, _))| m.is_finite())
                    .map(|(&z, &(m, s))| {
                        [
                            (f(m, if s.is_finite() { s } else { 0.0 }) * scale) as f32,
                            z as f32,
                        ]
                    })
                    .collect()
            };
            let strips = vec![strip(&|m, _| m), strip(&|m, s| m - s), strip(&|m, s| m + s)];
            self.rec
                .log(
                    format!("profiles/point_{point:03}/{name}"),
                    &LineStrips2D::new(strips).with_colors([
                        Color::from_rgb(214, 39, 40),
                        Color::from_rgb(240, 160, 160),
                        Color::from_rgb(240, 160, 160),
                    ]),
                )
                .map_err(rr)?;
        }
        Ok(())
    }

    /// A snapshot of discs, coloured by speed (blue slow, red fast).
    pub fn snapshot(&self, point: u32, s: &Snapshot, d: f64) -> Result<()> {
        self.clock();
        self.rec.set_duration_secs("sim_time", s.time_s);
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
            .map(|(x, z)| [(x / d) as f32, (z / d) as f32])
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
        self.rec
            .log(
                format!("snapshots/point_{point:03}"),
                &Points2D::new(pos).with_radii(radii).with_colors(colors),
            )
            .map_err(rr)
    }

    /// One cycle of trajectories.
    pub fn trajectory(&self, point: u32, t: &Trajectory, d: f64) -> Result<()> {
        self.clock();
        self.rec.disable_timeline("sim_time");
        let discs = t.x_m.first().map_or(0, Vec::len);
        let strips: Vec<Vec<[f32; 2]>> = (0..discs)
            .map(|k| {
                t.x_m
                    .iter()
                    .zip(&t.z_m)
                    .map(|(x, z)| [(x[k] / d) as f32, (z[k] / d) as f32])
                    .collect()
            })
            .collect();
        self.rec
            .log(
                format!("trajectories/point_{point:03}"),
                &LineStrips2D::new(strips),
            )
            .map_err(rr)
    }

    /// Flush and close (the file's footer is written on drop).
    pub fn finish(self) -> Result<()> {
        let r = self.rec.flush_blocking();
        drop(self.rec);
        r.map_err(rr)
    }
}
