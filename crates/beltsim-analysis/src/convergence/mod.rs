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

mod integration;
mod report;
mod setup;
mod statistical;

use std::path::PathBuf;

use anyhow::{anyhow, Context};
use beltsim_output::blueprint;
use beltsim_output::recorder::Recorder;

use crate::error::AnalysisResult;
pub use setup::Args;
use setup::{load_scene, Setup};

/// Run the convergence study.
pub fn run(args: &Args) -> AnalysisResult<()> {
    let (scene, name) = load_scene(args)?;
    let file = args.path.display().to_string();
    scene.check_stability(&file)?;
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
        .map_err(|e| anyhow!("cannot start the worker threads: {e}"))?;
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
    rec.send_blueprint(&blueprint::convergence(
        &report::CASES,
        report::WALL_TIMELINE,
    ))?;

    let s = Setup {
        model,
        protocol,
        name,
        out,
        period,
        pool,
        seeds,
        cycles,
    };
    // 1. Statistical error.
    let st = statistical::statistical(&s, args, &rec)?;
    // 2a. Isolated collision; 2b. the belt scene.
    let coll = integration::collisions(args)?;
    let belt = integration::belt(&s, args)?;
    report::work_precision(&s.out, &s.name, &coll, &belt, &rec)?;
    rec.finish()?;
    let r = report::Report {
        scene: file,
        name: &s.name,
        statistical: &st.stat,
        seeds_ladder: &st.seeds_ladder,
        summary: &st.summary,
        collision: &coll,
        belt: &belt,
    };
    report::finish(&s.out, &r)?;
    Ok(())
}
