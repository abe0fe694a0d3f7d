//! `beltsim convergence SCENE|STUDY`: error against run time.
//!
//! Two parts, written to `OUT/` as CSV, PNG, `convergence.json` and `convergence.rrd`:
//!
//! 1. Statistical error. `seeds` runs of the scene with a long averaging window; the standard
//!    error of V_x across seeds and the blocking error within runs, and the profile bins' errors,
//!    as the window grows (1, 2, 4, ... cycles) and as seeds are added; a fit of
//!    `sem = a T^b` (b = -1/2 for independent samples), the projected window or number of seeds
//!    to reach a target error, and the correlation time of V_x found by blocking.
//! 2. Integration error. For Gear 5-value, Gear 6-value and velocity Verlet over a ladder of dt:
//!    an isolated head-on collision (restitution against the analytic spring-dashpot value, and
//!    the trajectory against a fine-dt reference), and the belt scene (disc positions a quarter
//!    cycle after a common start against a fine-dt Gear 6 reference, and V_x and rho(z) of short
//!    ensembles against a fine-dt ensemble), each against the wall-clock time it took: a
//!    work-precision table.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use beltsim_ensemble::plot::{self, Curve};
use beltsim_ensemble::progress::Bar;
use beltsim_ensemble::recorder::Recorder;
use beltsim_ensemble::results::write_atomic;
use beltsim_ensemble::study::Plan;
use beltsim_physics::{
    Block, DiscInit, Model, Protocol, RunOutput, Scheme, SetupError, Simulation, TimeStep, WallMass,
};
use beltsim_scene::Scene;
use beltsim_stats::{blocking, Running};
use rayon::prelude::*;
use serde::Serialize;

use crate::Failure;

/// Options of `beltsim convergence`.
#[derive(Clone, Debug, clap::Args)]
pub struct Args {
    /// Scene or study file (a study gives its scene, its overrides and its first point).
    pub path: PathBuf,
    /// Override a scene key (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Output folder (default: out/convergence-<name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seeds of the statistical part.
    #[arg(long, default_value_t = 8)]
    pub seeds: u32,
    /// Averaging window of the statistical part in belt cycles (default: 4x the scene's).
    #[arg(long)]
    pub cycles: Option<u64>,
    /// Target standard error of V_x for the projection (m/s; default: half the error that the
    /// full window reaches with all seeds).
    #[arg(long)]
    pub target_sem: Option<f64>,
    /// A short version (seconds), for smoke tests: fewer seeds, cycles and rungs.
    #[arg(long)]
    pub quick: bool,
    /// Threads (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

fn load_scene(args: &Args) -> Result<(Scene, String)> {
    let text = std::fs::read_to_string(&args.path)
        .with_context(|| format!("cannot read {}", args.path.display()))?;
    if text.lines().any(|l| l.trim() == "[study]") {
        let plan = Plan::load(&args.path, None).map_err(|e| Failure::Input(e.to_string()))?;
        let point = plan
            .points
            .first()
            .ok_or_else(|| Failure::Input(format!("{}: no points", args.path.display())))?;
        let mut o = point.overrides.clone();
        o.extend(args.set.iter().cloned());
        let scene = crate::check::load(&plan.scene_file, &o)?;
        Ok((scene, plan.name))
    } else {
        let scene = crate::check::load(&args.path, &args.set)?;
        let name = if scene.scene.name.is_empty() {
            "scene".to_string()
        } else {
            scene.scene.name.clone()
        };
        Ok((scene, name))
    }
}

struct Timed {
    out: RunOutput,
    wall_s: f64,
}

fn run_seed(model: &Model, protocol: &Protocol, seed: u64) -> Result<Timed> {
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
fn first_blocks(o: &RunOutput, blocks: usize) -> Block {
    Block::total(&o.blocks[..blocks.min(o.blocks.len())])
}

/// rho per bin (counts per sample) and u_x per bin of a window's totals.
fn profile(w: &Block) -> (Vec<f64>, Vec<Option<f64>>) {
    let s = w.samples.max(1) as f64;
    (w.count.iter().map(|c| c / s).collect(), w.ux_m_s())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One row of the statistical table.
#[derive(Clone, Debug, Serialize)]
struct StatRow {
    /// Averaging window (cycles).
    window_cycles: u64,
    /// Simulated averaging time per run (s).
    sim_time_s: f64,
    /// Seeds.
    seeds: usize,
    /// Wall time of the window, per run (s, one core).
    wall_per_run_s: f64,
    /// Core-seconds of the window for all seeds.
    core_s: f64,
    /// Ensemble mean V_x (m/s).
    vx_m_s: f64,
    /// Standard error of the mean across seeds (m/s).
    sem_across_m_s: f64,
    /// Standard error of the ensemble mean implied by the runs' blocking errors (m/s).
    sem_within_m_s: f64,
    /// Median over the filled bins of the relative standard error of rho(z).
    rho_rel_sem: f64,
    /// Median over the filled bins of the standard error of u_x(z) (m/s).
    ux_sem_m_s: f64,
}

fn stat_row(runs: &[Timed], n: usize, cycles: u64, period: f64) -> StatRow {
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
        .map(|r| profile(&first_blocks(&r.out, blocks)))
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
        rho_rel_sem: median(rho_rel),
        ux_sem_m_s: median(ux_sem),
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
struct StatSummary {
    seeds: usize,
    window_cycles: u64,
    vx_m_s: f64,
    sem_across_m_s: f64,
    /// Fit `sem_across = a T^b` over the window ladder (T in cycles).
    fit_prefactor_m_s: f64,
    fit_exponent: f64,
    /// Integrated correlation time of the V_x samples (s), mean over runs, and whether every
    /// run's blocking reached a plateau.
    correlation_time_s: f64,
    blocking_converged: bool,
    target_sem_m_s: f64,
    /// Window (cycles, per run, with all seeds) projected to reach the target, from the fit and
    /// from the 1/sqrt(T) law; and the core-seconds it costs.
    projected_window_cycles_fit: f64,
    projected_window_cycles_sqrt: f64,
    projected_core_s: f64,
    /// Seeds needed at the full window, from the 1/sqrt(n) law.
    projected_seeds: f64,
}

/// One row of a work-precision table.
#[derive(Clone, Debug, Serialize)]
struct WpRow {
    case: String,
    scheme: String,
    dt_s: f64,
    /// Steps per contact duration (collision) or per belt cycle (belt).
    steps_per_unit: f64,
    /// What happened: "ok", "refused" (stability check) or "aborted" (runtime guard).
    outcome: String,
    /// The error measure of the case (see `measure`).
    error: f64,
    /// A second error measure (see `measure2`), NaN where none.
    error2: f64,
    /// Statistical noise of `error` where it has one (belt ensembles), else NaN.
    noise: f64,
    measure: String,
    measure2: String,
    wall_s: f64,
}

fn schemes() -> [Scheme; 3] {
    [Scheme::Gear5, Scheme::Gear6, Scheme::Verlet]
}

struct Collision {
    /// |e / e_exact - 1|.
    restitution_error: f64,
    /// x of disc 0 at 3 t_c (m).
    x_m: f64,
    /// Wall time of one collision (s).
    wall_s: f64,
    /// "ok", "refused" or "aborted".
    outcome: String,
}

/// Contact duration of the collision case (s), and its model.
fn collision_model() -> (Model, f64, f64) {
    let mut m = Model::paper();
    m.gravity_m_s2 = 0.0;
    m.wall_mass = WallMass::Mean;
    let d = m.mean_diameter_m;
    let (m1, m2) = (m.mass_of(0.8 * d), m.mass_of(1.3 * d));
    let meff = m1 * m2 / (m1 + m2);
    let w0 = (m.contact.stiffness_per_s2 / meff).sqrt();
    let g = m.contact.damping_normal_per_s;
    let tc = std::f64::consts::PI / (w0 * w0 - 0.25 * g * g).sqrt();
    let e_exact = (-0.5 * g * tc).exp();
    // A belt period of 4096 contact durations: dt = t_c / n divides it exactly (the belt does
    // not move: the discs never touch it).
    m.belt.frequency_hz = 1.0 / (4096.0 * tc);
    (m, tc, e_exact)
}

/// Head-on collision of two discs (0.8 and 1.3 `<d>`, 0.1 and -0.05 m/s, gravity off, touching
/// at t = 0) at `n` steps per contact duration t_c, run to 3 t_c: the restitution against the
/// analytic spring-dashpot value and the final position, with the wall time of one collision.
fn collision(scheme: Scheme, n: u64) -> Collision {
    let (m, tc, e_exact) = collision_model();
    let d = m.mean_diameter_m;
    let (d1, d2) = (0.8 * d, 1.3 * d);
    let (v1, v2) = (0.1, -0.05);
    let mut p = Protocol::paper(&m);
    p.scheme = scheme;
    p.time_step = TimeStep::Seconds(tc / n as f64);
    // An isolated pair: the runtime guards judge it, not the ensemble's coordination bound.
    p.guards.check_stability = false;
    let (x1, z) = (0.01, 0.02);
    let disc = |dd: f64, x: f64, v: f64| DiscInit {
        diameter_m: dd,
        x_m: x,
        z_m: z,
        vx_m_s: v,
        vz_m_s: 0.0,
    };
    let discs = [disc(d1, x1, v1), disc(d2, x1 + 0.5 * (d1 + d2), v2)];
    let fail = |outcome: String| Collision {
        restitution_error: f64::NAN,
        x_m: f64::NAN,
        wall_s: f64::NAN,
        outcome,
    };
    let base = match Simulation::from_discs(m.clone(), p.clone(), &discs) {
        Ok(s) => s,
        Err(e) => return fail(format!("refused: {e}")),
    };
    // Stepping time only (the set-up, with its stability analysis, is a one-off cost): each
    // repetition steps a fresh copy of the same start until 20 ms of stepping are timed.
    let mut reps = 0u32;
    let mut stepping = 0.0;
    let mut last = (f64::NAN, f64::NAN);
    while reps < 3 || stepping < 0.02 {
        let mut sim = base.clone();
        let t = Instant::now();
        let r = sim.advance(3 * n);
        stepping += t.elapsed().as_secs_f64();
        if let Err(e) = r {
            return fail(format!("aborted: {e}"));
        }
        last = (
            (sim.velocity(1).0 - sim.velocity(0).0) / (v1 - v2),
            sim.position(0).0,
        );
        reps += 1;
    }
    Collision {
        restitution_error: (last.0 / e_exact - 1.0).abs(),
        x_m: last.1,
        wall_s: stepping / f64::from(reps),
        outcome: "ok".into(),
    }
}

/// Settle the scene once (Gear 6, its own dt) and return the discs: the common start of the
/// belt-scene comparisons.
fn settled_start(model: &Model, protocol: &Protocol) -> Result<Vec<DiscInit>> {
    let mut sim =
        Simulation::new(model.clone(), protocol.clone()).map_err(|e| anyhow!("settle: {e}"))?;
    sim.settle(&mut |_| {})
        .map_err(|e| anyhow!("settle: {e}"))?;
    Ok(sim.discs())
}

/// Shake from `start` for `steps_paper` steps of the paper's dt (the same time for every dt):
/// positions (m) and the wall time, or the outcome if refused or aborted.
fn shake_from(
    model: &Model,
    protocol: &Protocol,
    start: &[DiscInit],
    scheme: Scheme,
    factor: f64,
    paper_dt: f64,
    steps_paper: u64,
) -> std::result::Result<(Vec<(f64, f64)>, f64), String> {
    let mut p = protocol.clone();
    p.scheme = scheme;
    p.time_step = TimeStep::Seconds(paper_dt * factor);
    let mut sim = match Simulation::from_discs(model.clone(), p, start) {
        Ok(s) => s,
        Err(SetupError::Unstable(r)) => return Err(format!("refused: {r}")),
        Err(e) => return Err(format!("refused: {e}")),
    };
    // Stepping time only.
    let t = Instant::now();
    sim.start_shaking();
    let steps = ((steps_paper as f64) / factor).round() as u64;
    if let Err(e) = sim.advance(steps) {
        return Err(format!("aborted: {e}"));
    }
    let pos = (0..sim.n()).map(|k| sim.position(k)).collect();
    Ok((pos, t.elapsed().as_secs_f64()))
}

/// Ensemble of `seeds` short runs of `scheme` at `factor` x the paper's dt: mean V_x, its sem,
/// the mean rho profile, and the wall time.
#[allow(clippy::type_complexity)]
fn ensemble(
    model: &Model,
    protocol: &Protocol,
    scheme: Scheme,
    factor: f64,
    paper_dt: f64,
    seeds: u32,
    pool: &rayon::ThreadPool,
) -> std::result::Result<(f64, f64, Vec<f64>, Vec<f64>, f64), String> {
    let mut p = protocol.clone();
    p.scheme = scheme;
    p.time_step = TimeStep::Seconds(paper_dt * factor);
    if let Err(e) = Simulation::new(model.clone(), p.clone()) {
        return Err(format!("refused: {e}"));
    }
    let runs: Vec<_> = pool.install(|| {
        (0..u64::from(seeds))
            .into_par_iter()
            .map(|k| run_seed(model, &p, k + 1).map_err(|e| e.to_string()))
            .collect()
    });
    let mut wall = 0.0;
    let mut vx = Running::default();
    let mut rho: Vec<Running> = Vec::new();
    for r in runs {
        let r = r.map_err(|e| format!("aborted: {e}"))?;
        wall += r.wall_s;
        let window = first_blocks(&r.out, usize::MAX);
        vx.push(window.vx_mean_m_s());
        let (rh, _) = profile(&window);
        if rho.len() < rh.len() {
            rho.resize(rh.len(), Running::default());
        }
        for (k, v) in rh.iter().enumerate() {
            rho[k].push(*v);
        }
    }
    Ok((
        vx.mean,
        vx.sem(),
        rho.iter().map(|r| r.mean).collect(),
        rho.iter().map(|r| r.sem()).collect(),
        wall,
    ))
}

fn l2(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let mut out = String::new();
    for (i, r) in rows.iter().enumerate() {
        let v = serde_json::to_value(r)?;
        let obj = v
            .as_object()
            .ok_or_else(|| anyhow!("csv rows must be objects"))?;
        if i == 0 {
            out.push_str(&obj.keys().cloned().collect::<Vec<_>>().join(","));
            out.push('\n');
        }
        let cells: Vec<String> = obj
            .values()
            .map(|c| match c {
                serde_json::Value::String(s) => format!("\"{}\"", s.replace('"', "'")),
                serde_json::Value::Null => "NaN".into(),
                other => other.to_string(),
            })
            .collect();
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    write_atomic(path, out.as_bytes())
}

fn log10(x: f64) -> f64 {
    if x > 0.0 {
        x.log10()
    } else {
        f64::NAN
    }
}

#[derive(Serialize)]
struct Report<'a> {
    scene: String,
    name: &'a str,
    statistical: &'a [StatRow],
    seeds_ladder: &'a [StatRow],
    summary: &'a StatSummary,
    collision: &'a [WpRow],
    belt: &'a [WpRow],
}

/// Run the convergence study.
pub fn run(args: &Args) -> Result<()> {
    let (scene, name) = load_scene(args)?;
    let file = args.path.display().to_string();
    scene
        .check_stability(&file)
        .map_err(|e| Failure::Input(e.to_string()))?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("convergence-{name}")));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let (model, protocol) = scene.to_kernel();
    let period = model.belt.period_s();
    let jobs = args.jobs.unwrap_or_else(crate::default_jobs).max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .context("cannot start the worker threads")?;
    let seeds = if args.quick {
        args.seeds.min(4)
    } else {
        args.seeds
    }
    .max(2);
    let cycles = args.cycles.unwrap_or(if args.quick {
        8
    } else {
        4 * protocol.average_cycles.max(1)
    });
    let rec = Recorder::open(
        &out.join("convergence.rrd"),
        &format!("convergence-{name}"),
        None,
    )?;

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
                let r = run_seed(&model, &p, protocol.seed + k);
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
        .map(|&w| stat_row(&runs, runs.len(), w, period))
        .collect();
    let mut ns: Vec<usize> = std::iter::successors(Some(2usize), |n| Some(n * 2))
        .take_while(|n| *n < runs.len())
        .collect();
    ns.push(runs.len());
    let seeds_ladder: Vec<StatRow> = ns
        .iter()
        .map(|&n| stat_row(&runs, n, cycles, period))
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
            let dt_sample = period / protocol.samples_per_cycle.max(1) as f64;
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

    // 2a. Isolated collision.
    let ladder: Vec<u64> = if args.quick {
        vec![8, 16, 32]
    } else {
        vec![4, 8, 16, 32, 64, 128, 256]
    };
    let reference = collision(Scheme::Gear6, 4096);
    if reference.outcome != "ok" {
        return Err(anyhow!("reference collision: {}", reference.outcome));
    }
    let (cm, tc, _) = collision_model();
    let mut coll = Vec::new();
    for scheme in schemes() {
        for &n in &ladder {
            let c = collision(scheme, n);
            coll.push(WpRow {
                case: "collision".into(),
                scheme: scheme.name().into(),
                dt_s: tc / n as f64,
                steps_per_unit: n as f64,
                outcome: c.outcome.split(':').next().unwrap_or("").to_string(),
                error: c.restitution_error,
                error2: (c.x_m - reference.x_m).abs() / cm.mean_diameter_m,
                noise: f64::NAN,
                measure: "|e/e_exact - 1|".into(),
                measure2: "|x - x_ref| at 3 t_c [<d>]".into(),
                wall_s: c.wall_s,
            });
        }
    }

    // 2b. The belt scene.
    let paper_dt = period / 2000.0;
    let factors: Vec<f64> = if args.quick {
        vec![1.0, 0.5]
    } else {
        vec![2.0, 1.0, 0.5, 0.25]
    };
    let horizon = 500u64; // a quarter cycle at the paper's dt
    let start = settled_start(&model, &protocol)?;
    let (pos_ref, _) = shake_from(
        &model,
        &protocol,
        &start,
        Scheme::Gear6,
        1.0 / 16.0,
        paper_dt,
        horizon,
    )
    .map_err(|e| anyhow!("belt reference: {e}"))?;
    let mut pe = protocol.clone();
    pe.transient_cycles = if args.quick { 2 } else { 10 };
    pe.average_cycles = if args.quick { 4 } else { 20 };
    pe.recording.trajectory_every_steps = None;
    pe.recording.snapshots = 0;
    let eseeds = if args.quick { 2 } else { 4 };
    let eref = ensemble(&model, &pe, Scheme::Gear6, 0.25, paper_dt, eseeds, &pool)
        .map_err(|e| anyhow!("belt ensemble reference: {e}"))?;
    let mut belt = Vec::new();
    let total = schemes().len() * factors.len();
    let mut bar = Bar::new("integration: belt scene", !args.quiet);
    for (i, scheme) in schemes().into_iter().enumerate() {
        for (j, &f) in factors.iter().enumerate() {
            bar.update(
                (i * factors.len() + j) as f64 / total as f64,
                &format!("{} dt x {f}", scheme.name()),
            );
            let d = model.mean_diameter_m;
            let (outcome, err, wall) =
                match shake_from(&model, &protocol, &start, scheme, f, paper_dt, horizon) {
                    Ok((pos, wall)) => {
                        let rms = (pos
                            .iter()
                            .zip(&pos_ref)
                            .map(|(a, b)| (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2))
                            .sum::<f64>()
                            / pos.len().max(1) as f64)
                            .sqrt();
                        ("ok".to_string(), rms / d, wall)
                    }
                    Err(e) => (e, f64::NAN, f64::NAN),
                };
            belt.push(WpRow {
                case: "belt-trajectory".into(),
                scheme: scheme.name().into(),
                dt_s: paper_dt * f,
                steps_per_unit: 2000.0 / f,
                outcome: outcome.split(':').next().unwrap_or("").to_string(),
                error: err,
                error2: f64::NAN,
                noise: f64::NAN,
                measure: "rms position error after 1/4 cycle [<d>]".into(),
                measure2: String::new(),
                wall_s: wall,
            });
            match ensemble(&model, &pe, scheme, f, paper_dt, eseeds, &pool) {
                Ok((vx, sem, rho, rho_sem, wall)) => {
                    let is_ref = scheme == Scheme::Gear6 && (f - 0.25).abs() < 1e-12;
                    let diff: Vec<f64> = rho.iter().zip(&eref.2).map(|(a, b)| a - b).collect();
                    let noise: Vec<f64> = rho_sem
                        .iter()
                        .zip(&eref.3)
                        .map(|(a, b)| a.hypot(*b))
                        .collect();
                    belt.push(WpRow {
                        case: "belt-ensemble".into(),
                        scheme: scheme.name().into(),
                        dt_s: paper_dt * f,
                        steps_per_unit: 2000.0 / f,
                        outcome: if is_ref { "reference" } else { "ok" }.into(),
                        error: (vx - eref.0).abs(),
                        error2: l2(&diff) / l2(&eref.2),
                        noise: sem.hypot(eref.1),
                        measure: "|V_x - V_x,ref| [m/s] (noise: combined sem)".into(),
                        measure2: format!(
                            "|rho - rho_ref| / |rho_ref| (noise {:.3})",
                            l2(&noise) / l2(&eref.2)
                        ),
                        wall_s: wall,
                    });
                }
                Err(e) => belt.push(WpRow {
                    case: "belt-ensemble".into(),
                    scheme: scheme.name().into(),
                    dt_s: paper_dt * f,
                    steps_per_unit: 2000.0 / f,
                    outcome: e.split(':').next().unwrap_or("").to_string(),
                    error: f64::NAN,
                    error2: f64::NAN,
                    noise: f64::NAN,
                    measure: "|V_x - V_x,ref| [m/s]".into(),
                    measure2: String::new(),
                    wall_s: f64::NAN,
                }),
            }
        }
    }
    bar.finish();
    write_csv(&out.join("work_precision_collision.csv"), &coll)?;
    write_csv(&out.join("work_precision_belt.csv"), &belt)?;
    for (rows, file, title, which) in [
        (
            &coll,
            "work_precision_collision.png",
            "isolated collision: restitution error against wall time per collision",
            "collision",
        ),
        (
            &belt,
            "work_precision_belt.png",
            "belt scene: rms position error after 1/4 cycle against wall time",
            "belt-trajectory",
        ),
    ] {
        let curves: Vec<Curve> = schemes()
            .iter()
            .map(|s| {
                let r: Vec<&WpRow> = rows
                    .iter()
                    .filter(|r| r.case == which && r.scheme == s.name() && r.outcome == "ok")
                    .collect();
                Curve {
                    label: s.name().into(),
                    x: r.iter().map(|r| log10(r.wall_s)).collect(),
                    y: r.iter().map(|r| log10(r.error)).collect(),
                    err: vec![],
                }
            })
            .collect();
        plot::write_png(
            &out.join(file),
            &format!("{name}: {title}"),
            "log10 wall time [s]",
            "log10 error",
            &curves,
        )?;
        for r in rows.iter().filter(|r| r.case == which && r.outcome == "ok") {
            rec.point_series(
                &format!("work_precision/{which}/{}", r.scheme),
                "log10_wall_time",
                log10(r.wall_s),
                log10(r.error),
            )?;
        }
    }
    rec.finish()?;
    let report = Report {
        scene: file,
        name: &name,
        statistical: &stat,
        seeds_ladder: &seeds_ladder,
        summary: &summary,
        collision: &coll,
        belt: &belt,
    };
    write_atomic(
        &out.join("convergence.json"),
        &serde_json::to_vec_pretty(&report)?,
    )?;
    print_report(&out, &report);
    Ok(())
}

fn print_report(out: &Path, r: &Report<'_>) {
    let s = r.summary;
    println!("statistical error of V_x ({} seeds):", s.seeds);
    println!(
        "  {:>8} {:>10} {:>10} {:>12} {:>12} {:>12} {:>10}",
        "cycles", "sim [s]", "core [s]", "V_x [m/s]", "sem across", "sem within", "rho rel"
    );
    for x in r.statistical {
        println!(
            "  {:>8} {:>10.3} {:>10.2} {:>12.5} {:>12.2e} {:>12.2e} {:>10.3}",
            x.window_cycles,
            x.sim_time_s,
            x.core_s,
            x.vx_m_s,
            x.sem_across_m_s,
            x.sem_within_m_s,
            x.rho_rel_sem
        );
    }
    println!(
        "  fit sem = {:.3e} T^{:.3} (T in cycles); correlation time {:.4} s (blocking {})",
        s.fit_prefactor_m_s,
        s.fit_exponent,
        s.correlation_time_s,
        if s.blocking_converged {
            "converged"
        } else {
            "not converged: a lower bound"
        }
    );
    println!(
        "  target sem {:.2e} m/s: window {:.0} cycles (fit) / {:.0} cycles (1/sqrt(T)) with {} seeds, {:.0} core-s; or {:.0} seeds at {} cycles",
        s.target_sem_m_s,
        s.projected_window_cycles_fit,
        s.projected_window_cycles_sqrt,
        s.seeds,
        s.projected_core_s,
        s.projected_seeds,
        s.window_cycles
    );
    for (title, rows) in [("isolated collision", r.collision), ("belt scene", r.belt)] {
        println!("{title}: work-precision");
        println!(
            "  {:<16} {:<7} {:>10} {:>9} {:>8} {:>10} {:>10} {:>10} {:>10}",
            "case", "scheme", "dt [s]", "steps", "outcome", "error", "error2", "noise", "wall [s]"
        );
        for x in rows {
            println!(
                "  {:<16} {:<7} {:>10.3e} {:>9.0} {:>8} {:>10.2e} {:>10.2e} {:>10.2e} {:>10.2e}",
                x.case,
                x.scheme,
                x.dt_s,
                x.steps_per_unit,
                x.outcome,
                x.error,
                x.error2,
                x.noise,
                x.wall_s
            );
        }
    }
    println!("written to {}", out.display());
}
