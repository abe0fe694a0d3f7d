//! The integration part of `beltsim convergence`: for Gear 5, Gear 6 and velocity Verlet over
//! a ladder of dt, an isolated head-on collision (restitution against the analytic
//! spring-dashpot value, trajectory against a fine-dt reference) and the belt scene (positions
//! a quarter cycle after a common start against a fine-dt Gear 6 reference; V_x and rho(z) of
//! short ensembles against a fine-dt ensemble), each with the wall time it took.

use std::time::Instant;

use anyhow::{anyhow, Result};
use beltsim_output::progress::Bar;
use beltsim_output::run_metrics::ProfileScale;
use beltsim_physics::{
    DiscInit, Model, Protocol, Scheme, SetupError, Simulation, TimeStep, WallMass,
};
use beltsim_stats::Running;
use rayon::prelude::*;
use serde::Serialize;

use super::setup::{Args, Setup};
use super::statistical::{first_blocks, profile, run_seed};

/// One row of a work-precision table.
#[derive(Clone, Debug, Default, Serialize)]
pub(super) struct WpRow {
    pub case: String,
    pub scheme: String,
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub dt_s: f64,
    /// Steps per contact duration (collision) or per belt cycle (belt).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub steps_per_unit: f64,
    /// What happened: "ok", "refused" (stability check) or "aborted" (runtime guard).
    pub outcome: String,
    /// The error measure of the case (see `measure`).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub error: f64,
    /// A second error measure (see `measure2`); none (an empty CSV cell) where there is none.
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub error2: f64,
    /// Statistical noise of `error` where it has one (belt ensembles), else none (an empty CSV
    /// cell).
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub noise: f64,
    pub measure: String,
    pub measure2: String,
    #[serde(serialize_with = "beltsim_output::tabular::finite")]
    pub wall_s: f64,
}

pub(super) fn schemes() -> [Scheme; 3] {
    [Scheme::Gear5, Scheme::Gear6, Scheme::Verlet]
}

pub(super) struct Collision {
    /// |e / e_exact - 1|.
    pub restitution_error: f64,
    /// x of disc 0 at 3 t_c (m).
    pub x_m: f64,
    /// Wall time of one collision (s).
    pub wall_s: f64,
    /// "ok", "refused" or "aborted".
    pub outcome: String,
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

/// What an ensemble of short runs gives (see [`ensemble`]).
pub(super) struct EnsembleFigures {
    /// Mean V_x across seeds (m/s).
    pub vx: f64,
    /// Its standard error (m/s).
    pub vx_sem: f64,
    /// Mean rho per bin (1/`<d>`^2).
    pub rho: Vec<f64>,
    /// Its standard error per bin.
    pub rho_sem: Vec<f64>,
    /// Wall time of all runs together (s).
    pub wall_s: f64,
}

/// Ensemble of `seeds` short runs of `scheme` at `factor` x the paper's dt.
#[allow(clippy::type_complexity)]
fn ensemble(
    model: &Model,
    protocol: &Protocol,
    scheme: Scheme,
    factor: f64,
    paper_dt: f64,
    seeds: u32,
    pool: &rayon::ThreadPool,
) -> std::result::Result<EnsembleFigures, String> {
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
    let scale = ProfileScale::of(model, &p);
    let mut wall = 0.0;
    let mut vx = Running::default();
    let mut rho: Vec<Running> = Vec::new();
    for r in runs {
        let r = r.map_err(|e| format!("aborted: {e}"))?;
        wall += r.wall_s;
        let window = first_blocks(&r.out, usize::MAX);
        vx.push(window.vx_mean_m_s());
        let (rh, _) = profile(&scale, &window);
        if rho.len() < rh.len() {
            rho.resize(rh.len(), Running::default());
        }
        for (k, v) in rh.iter().enumerate() {
            rho[k].push(*v);
        }
    }
    Ok(EnsembleFigures {
        vx: vx.mean,
        vx_sem: vx.sem(),
        rho: rho.iter().map(|r| r.mean).collect(),
        rho_sem: rho.iter().map(|r| r.sem()).collect(),
        wall_s: wall,
    })
}

fn l2(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The isolated collision at each rung of the ladder, for every scheme.
pub(super) fn collisions(args: &Args) -> Result<Vec<WpRow>> {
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
    Ok(coll)
}

/// The belt scene at each dt factor, for every scheme.
pub(super) fn belt(s: &Setup, args: &Args) -> Result<Vec<WpRow>> {
    let Setup {
        model,
        protocol,
        period,
        pool,
        ..
    } = s;
    let period = *period;
    // 2b. The belt scene.
    let paper_dt = period / 2000.0;
    let factors: Vec<f64> = if args.quick {
        vec![1.0, 0.5]
    } else {
        vec![2.0, 1.0, 0.5, 0.25]
    };
    let horizon = 500u64; // a quarter cycle at the paper's dt
    let start = settled_start(model, protocol)?;
    let (pos_ref, _) = shake_from(
        model,
        protocol,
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
    let eref = ensemble(model, &pe, Scheme::Gear6, 0.25, paper_dt, eseeds, pool)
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
                match shake_from(model, protocol, &start, scheme, f, paper_dt, horizon) {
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
            match ensemble(model, &pe, scheme, f, paper_dt, eseeds, pool) {
                Ok(e) => {
                    let is_ref = scheme == Scheme::Gear6 && (f - 0.25).abs() < 1e-12;
                    let diff: Vec<f64> = e.rho.iter().zip(&eref.rho).map(|(a, b)| a - b).collect();
                    let noise: Vec<f64> = e
                        .rho_sem
                        .iter()
                        .zip(&eref.rho_sem)
                        .map(|(a, b)| a.hypot(*b))
                        .collect();
                    belt.push(WpRow {
                        case: "belt-ensemble".into(),
                        scheme: scheme.name().into(),
                        dt_s: paper_dt * f,
                        steps_per_unit: 2000.0 / f,
                        outcome: if is_ref { "reference" } else { "ok" }.into(),
                        error: (e.vx - eref.vx).abs(),
                        error2: l2(&diff) / l2(&eref.rho),
                        noise: e.vx_sem.hypot(eref.vx_sem),
                        measure: "|V_x - V_x,ref| [m/s] (noise: combined sem)".into(),
                        measure2: format!(
                            "|rho - rho_ref| / |rho_ref| (noise {:.3})",
                            l2(&noise) / l2(&eref.rho)
                        ),
                        wall_s: e.wall_s,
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
    Ok(belt)
}
