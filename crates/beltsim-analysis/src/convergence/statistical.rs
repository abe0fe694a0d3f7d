//! The statistical part of `beltsim convergence`: `seeds` runs with a long averaging window;
//! the standard error of V_x across seeds and from blocking within runs, and the profile bins'
//! errors, as the window grows and as seeds are added; a fit of `sem = a T^b`, and the window
//! or number of seeds projected to reach a target error.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{anyhow, Result};
use beltsim_output::plot::{self, Curve};
use beltsim_output::progress::Bar;
use beltsim_output::recorder::Recorder;
use beltsim_output::run_metrics::ProfileScale;
use beltsim_physics::{Block, Model, Protocol, RunOutput, Simulation};
use beltsim_stats::{blocking, median, Running};
use rayon::prelude::*;
use serde::Serialize;

use super::setup::{Args, Setup};
use beltsim_output::plot::log10;
use beltsim_output::tabular::write_rows_csv as write_csv;

pub(super) struct Timed {
    pub out: RunOutput,
    pub wall_s: f64,
}

pub(super) fn run_seed(model: &Model, protocol: &Protocol, seed: u64) -> Result<Timed> {
    let mut p = protocol.clone();
    p.seed = seed;
    let t = Instant::now();
    let sim = Simulation::new(model.clone(), p).map_err(|e| anyhow!("seed {seed}: {e}"))?;
    let out = sim
        .run(&mut |_| {})
        .map_err(|e| anyhow!("seed {seed}: {e}"))?;
    Ok(Timed {
        out,
        wall_s: t.elapsed().as_secs_f64(),
    })
}

/// The totals of a run's first `blocks` blocks (blocks of one cycle).
pub(super) fn first_blocks(o: &RunOutput, blocks: usize) -> Block {
    Block::total(&o.blocks[..blocks.min(o.blocks.len())])
}

/// rho per bin (1/`<d>`^2) and u_x per bin (m/s) of a window's totals.
pub(super) fn profile(scale: &ProfileScale, w: &Block) -> (Vec<f64>, Vec<Option<f64>>) {
    (scale.rho(w), w.ux_m_s())
}

/// One row of the statistical table.
#[derive(Clone, Debug, Default, Serialize)]
pub(super) struct StatRow {
    /// Averaging window (cycles).
    pub window_cycles: u64,
    /// Simulated averaging time per run (s).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub sim_time_s: f64,
    /// Seeds.
    pub seeds: usize,
    /// Wall time of the window, per run (s, one core).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub wall_per_run_s: f64,
    /// Core-seconds of the window for all seeds.
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub core_s: f64,
    /// Ensemble mean V_x (m/s).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub vx_m_s: f64,
    /// Standard error of the mean across seeds (m/s).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub sem_across_m_s: f64,
    /// Standard error of the ensemble mean implied by the runs' blocking errors (m/s).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub sem_within_m_s: f64,
    /// Median over the filled bins of the relative standard error of rho(z).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub rho_rel_sem: f64,
    /// Median over the filled bins of the standard error of u_x(z) (m/s).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub ux_sem_m_s: f64,
}

fn stat_row(runs: &[Timed], n: usize, cycles: u64, period: f64, scale: &ProfileScale) -> StatRow {
    let runs = &runs[..n.min(runs.len())];
    let blocks = cycles as usize;
    let vx: Vec<f64> = runs
        .iter()
        .map(|r| first_blocks(&r.out, blocks).vx_mean_m_s())
        .collect();
    let across = Running::of(&vx);
    let within: f64 = runs
        .iter()
        .map(|r| {
            let s = &r.out.series;
            let per_cycle =
                (s.vx_m_s.len() - s.first_averaged) as f64 / r.out.blocks.len().max(1) as f64;
            let end = s.first_averaged + (per_cycle * cycles as f64).round() as usize;
            let e = blocking(&s.vx_m_s[s.first_averaged..end.min(s.vx_m_s.len())])
                .map_or(f64::NAN, |b| b.sem);
            e * e
        })
        .sum::<f64>()
        .sqrt()
        / runs.len().max(1) as f64;
    let profiles: Vec<_> = runs
        .iter()
        .map(|r| profile(scale, &first_blocks(&r.out, blocks)))
        .collect();
    let bins = profiles.first().map_or(0, |p| p.0.len());
    let mut rho_rel = Vec::new();
    let mut ux_sem = Vec::new();
    let rho_stats: Vec<Running> = (0..bins)
        .map(|k| Running::of(&profiles.iter().map(|p| p.0[k]).collect::<Vec<_>>()))
        .collect();
    let rho_max = rho_stats.iter().map(|r| r.mean).fold(0.0, f64::max);
    for (k, r) in rho_stats.iter().enumerate() {
        if r.mean > 0.2 * rho_max {
            rho_rel.push(r.sem() / r.mean);
            let u: Vec<f64> = profiles.iter().filter_map(|p| p.1[k]).collect();
            ux_sem.push(Running::of(&u).sem());
        }
    }
    let wall_per_step: f64 = runs
        .iter()
        .map(|r| r.wall_s / r.out.steps.max(1) as f64)
        .sum::<f64>()
        / runs.len().max(1) as f64;
    let spc = runs.first().map_or(0, |r| r.out.steps_per_cycle) as f64;
    let wall_per_run = cycles as f64 * spc * wall_per_step;
    StatRow {
        window_cycles: cycles,
        sim_time_s: cycles as f64 * period,
        seeds: runs.len(),
        wall_per_run_s: wall_per_run,
        core_s: wall_per_run * runs.len() as f64,
        vx_m_s: across.mean,
        sem_across_m_s: across.sem(),
        sem_within_m_s: within,
        rho_rel_sem: median(&rho_rel),
        ux_sem_m_s: median(&ux_sem),
    }
}

/// Least-squares fit of `ln y = ln a + b ln x`: `(a, b)`.
fn power_fit(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let p: Vec<(f64, f64)> = pts
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let mx = p.iter().map(|q| q.0).sum::<f64>() / n;
    let my = p.iter().map(|q| q.1).sum::<f64>() / n;
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let b = sxy / sxx;
    Some(((my - b * mx).exp(), b))
}

#[derive(Clone, Debug, Serialize)]
pub(super) struct StatSummary {
    pub seeds: usize,
    pub window_cycles: u64,
    pub vx_m_s: f64,
    pub sem_across_m_s: f64,
    /// Fit `sem_across = a T^b` over the window ladder (T in cycles).
    pub fit_prefactor_m_s: f64,
    pub fit_exponent: f64,
    /// Integrated correlation time of the V_x samples (s), mean over runs, and whether every
    /// run's blocking reached a plateau.
    pub correlation_time_s: f64,
    pub blocking_converged: bool,
    pub target_sem_m_s: f64,
    /// Window (cycles, per run, with all seeds) projected to reach the target, from the fit and
    /// from the 1/sqrt(T) law; and the core-seconds it costs.
    pub projected_window_cycles_fit: f64,
    pub projected_window_cycles_sqrt: f64,
    pub projected_core_s: f64,
    /// Seeds needed at the full window, from the 1/sqrt(n) law.
    pub projected_seeds: f64,
}

/// The tables and the summary of the statistical part.
pub(super) struct Statistical {
    /// Errors against the averaging window, all seeds.
    pub stat: Vec<StatRow>,
    /// Errors against the number of seeds, the whole window.
    pub seeds_ladder: Vec<StatRow>,
    /// Fit and projections.
    pub summary: StatSummary,
}

/// Run the statistical part; writes `statistical.csv`, `seeds.csv` and
/// `statistical_error.png` into the output folder and logs the errors to `rec`.
pub(super) fn statistical(s: &Setup, args: &Args, rec: &Recorder) -> Result<Statistical> {
    let Setup {
        model,
        protocol,
        name,
        out,
        period,
        pool,
        seeds,
        cycles,
    } = s;
    let (seeds, cycles, period) = (*seeds, *cycles, *period);
    let scale = ProfileScale::of(model, protocol);
    // 1. Statistical error.
    let mut p = protocol.clone();
    p.average_cycles = cycles;
    p.block_cycles = 1;
    if args.quick {
        p.transient_cycles = p.transient_cycles.min(4);
    }
    p.recording.trajectory_every_steps = None;
    p.recording.snapshots = 0;
    let mut bar = Bar::new(
        &format!("statistics: {seeds} seeds x {cycles} cycles"),
        !args.quiet,
    );
    let done = AtomicUsize::new(0);
    let bar_m = Mutex::new(&mut bar);
    let runs: Vec<Timed> = pool.install(|| {
        (0..u64::from(seeds))
            .into_par_iter()
            .map(|k| {
                let r = run_seed(model, &p, protocol.seed + k);
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                if let Ok(mut b) = bar_m.lock() {
                    b.update(d as f64 / seeds as f64, &format!("{d}/{seeds} runs"));
                }
                r
            })
            .collect::<Result<_>>()
    })?;
    bar.finish();
    let mut windows: Vec<u64> = std::iter::successors(Some(1u64), |w| Some(w * 2))
        .take_while(|w| *w < cycles)
        .collect();
    windows.push(cycles);
    let stat: Vec<StatRow> = windows
        .iter()
        .map(|&w| stat_row(&runs, runs.len(), w, period, &scale))
        .collect();
    let mut ns: Vec<usize> = std::iter::successors(Some(2usize), |n| Some(n * 2))
        .take_while(|n| *n < runs.len())
        .collect();
    ns.push(runs.len());
    let seeds_ladder: Vec<StatRow> = ns
        .iter()
        .map(|&n| stat_row(&runs, n, cycles, period, &scale))
        .collect();
    let full = stat.last().cloned().ok_or_else(|| anyhow!("no window"))?;
    let fit_pts: Vec<(f64, f64)> = stat
        .iter()
        .filter(|r| r.window_cycles >= 2)
        .map(|r| (r.window_cycles as f64, r.sem_across_m_s))
        .collect();
    let (fa, fb) = power_fit(&fit_pts).unwrap_or((f64::NAN, f64::NAN));
    // Default target: half the error the full window reached (what would it take to halve it?).
    let target = args.target_sem.unwrap_or(0.5 * full.sem_across_m_s);
    let tau: Vec<(f64, bool)> = runs
        .iter()
        .filter_map(|r| {
            let s = &r.out.series;
            let dt_sample = period / protocol.samples_taken_per_cycle(r.out.steps_per_cycle) as f64;
            blocking(&s.vx_m_s[s.first_averaged..])
                .map(|b| (0.5 * b.inefficiency * dt_sample, b.converged))
        })
        .collect();
    let t_fit = (target / fa).powf(1.0 / fb);
    let t_sqrt = cycles as f64 * (full.sem_across_m_s / target).powi(2);
    let summary = StatSummary {
        seeds: runs.len(),
        window_cycles: cycles,
        vx_m_s: full.vx_m_s,
        sem_across_m_s: full.sem_across_m_s,
        fit_prefactor_m_s: fa,
        fit_exponent: fb,
        correlation_time_s: tau.iter().map(|t| t.0).sum::<f64>() / tau.len().max(1) as f64,
        blocking_converged: tau.iter().all(|t| t.1),
        target_sem_m_s: target,
        projected_window_cycles_fit: t_fit,
        projected_window_cycles_sqrt: t_sqrt,
        projected_core_s: t_sqrt / cycles as f64 * full.core_s,
        projected_seeds: runs.len() as f64 * (full.sem_across_m_s / target).powi(2),
    };
    for r in &stat {
        rec.point_series(
            "statistical/sem_vx_across",
            "sim_time",
            r.sim_time_s,
            r.sem_across_m_s,
        )?;
        rec.point_series(
            "statistical/sem_vx_within",
            "sim_time",
            r.sim_time_s,
            r.sem_within_m_s,
        )?;
        rec.point_series(
            "statistical/rho_rel_sem",
            "sim_time",
            r.sim_time_s,
            r.rho_rel_sem,
        )?;
    }
    for r in &seeds_ladder {
        rec.point_series(
            "statistical/sem_vx_by_seeds",
            "seeds",
            r.seeds as f64,
            r.sem_across_m_s,
        )?;
    }
    write_csv(&out.join("statistical.csv"), &stat)?;
    write_csv(&out.join("seeds.csv"), &seeds_ladder)?;
    // The 1/sqrt(T) law through the full window's error.
    let law: Vec<f64> = stat
        .iter()
        .map(|r| full.sem_across_m_s * (r.window_cycles as f64 / cycles as f64).powf(-0.5))
        .collect();
    let x: Vec<f64> = stat.iter().map(|r| log10(r.sim_time_s)).collect();
    plot::write_png(
        &out.join("statistical_error.png"),
        &format!(
            "{name}: sem of V_x against the window, {} seeds (fit exponent {fb:.2})",
            runs.len()
        ),
        "log10 averaging time per run [s]",
        "log10 sem [m/s]",
        &[
            Curve {
                label: "across seeds".into(),
                x: x.clone(),
                y: stat.iter().map(|r| log10(r.sem_across_m_s)).collect(),
                err: vec![],
            },
            Curve {
                label: "from blocking within runs".into(),
                x: x.clone(),
                y: stat.iter().map(|r| log10(r.sem_within_m_s)).collect(),
                err: vec![],
            },
            Curve {
                label: "T^-1/2 law".into(),
                x,
                y: law.iter().map(|v| log10(*v)).collect(),
                err: vec![],
            },
        ],
    )?;
    Ok(Statistical {
        stat,
        seeds_ladder,
        summary,
    })
}
