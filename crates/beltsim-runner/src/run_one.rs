//! `beltsim run-one`: one simulation, results as JSON and CSV.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use beltsim_output::atomic::Batch;
use beltsim_output::figures::run::run_figures;
use beltsim_output::progress::Bar;
use beltsim_output::summary::{self, Summary};
use beltsim_physics::{Event, Phase, Simulation};
use beltsim_scene::Scene;
use serde::Serialize;

use crate::error::{RunError, RunResult};

#[derive(Serialize)]
struct ResultFile<'a> {
    beltsim_version: &'static str,
    scene_file: String,
    overrides: &'a [String],
    scene: &'a Scene,
    derived: Derived,
    settle: beltsim_physics::SettleOutcome,
    #[serde(flatten)]
    summary: &'a Summary,
    wall_time_s: f64,
    particle_steps_per_s: f64,
    blocks: &'a [beltsim_physics::Block],
}

#[derive(Serialize)]
struct Derived {
    gamma_accel: f64,
    amplitude_x_m: f64,
    amplitude_z_m: f64,
    dt_s: f64,
    settle_dt_s: f64,
    steps_per_cycle: u64,
    stability_margin: f64,
    variant: beltsim_physics::Variant,
}

/// Run the scene at `path` with overrides `set` (and `seed`, which overrides
/// `protocol.seed`) into `out` (default `out/<scene name>-seed<seed>`): `result.json`,
/// `profiles.csv`, `series.csv`, `blocks.csv`, and where recorded `trajectory.csv` and
/// `snapshots.csv`; with `figures`, then the run's figures
/// ([`beltsim_output::figures::run::run_figures`]), once its results are written.
pub fn run(
    path: &Path,
    seed: Option<u64>,
    set: &[String],
    out: Option<PathBuf>,
    quiet: bool,
    figures: bool,
) -> RunResult<()> {
    let mut overrides = set.to_vec();
    if let Some(s) = seed {
        overrides.push(format!("protocol.seed={s}"));
    }
    let scene = Scene::load(path, &overrides)?.scene;
    let file = path.display().to_string();
    scene.check_stability(&file)?;
    let (model, protocol) = scene.to_kernel();
    let name = if scene.scene.name.is_empty() {
        path.file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().to_string())
    } else {
        scene.scene.name.clone()
    };
    let out_dir =
        out.unwrap_or_else(|| PathBuf::from("out").join(format!("{name}-seed{}", protocol.seed)));
    // A study's folder holds its plan: a single run's files there would mix with its results.
    if out_dir.join(beltsim_study::PLAN_FILE).exists() {
        return Err(RunError::Input(format!(
            "{} holds a study's results; give run-one another --out",
            out_dir.display()
        )));
    }
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create the output directory {}", out_dir.display()))?;

    let sim = Simulation::new(model.clone(), protocol.clone())
        .map_err(|e| RunError::Input(format!("{file}: {e}")))?;
    let derived = Derived {
        gamma_accel: model.belt.gamma_accel(model.gravity_m_s2),
        amplitude_x_m: model.belt.amplitude_x_m,
        amplitude_z_m: model.belt.amplitude_z_m,
        dt_s: sim.dt(),
        settle_dt_s: sim.stability().settle_dt_s,
        steps_per_cycle: sim.steps_per_cycle(),
        stability_margin: sim.stability().margin,
        variant: sim.variant(),
    };
    let mut bar = Bar::new(&name, !quiet);
    let steps_per_cycle = sim.steps_per_cycle();
    let start = Instant::now();
    let result = sim.run(&mut |e| {
        let Event::Progress(p) = e else { return };
        let (done, status) = match p.phase {
            Phase::Settle => (
                p.settle_steps,
                format!("settling, <v^2> = {:.2e} m^2/s^2", p.mean_sq_velocity_m2_s2),
            ),
            Phase::Shake => (
                p.settle_steps + p.cycle * steps_per_cycle,
                format!("cycle {}/{}", p.cycle, p.cycles_total),
            ),
        };
        bar.update(
            step_fraction(done, p.settle_steps, p.cycles_total * steps_per_cycle),
            &status,
        );
    });
    bar.update(1.0, "done");
    bar.finish();
    let output = result.map_err(|a| RunError::Aborted(format!("{file}: {a}")))?;
    let wall = start.elapsed().as_secs_f64();
    if !output.settle.settled {
        eprintln!(
            "warning: the bed did not settle within {} s (<v^2> = {:.3e} m^2/s^2, threshold {:.3e}); shaking started anyway",
            protocol.settle_max_s,
            output.settle.mean_sq_velocity_m2_s2,
            protocol.settle_threshold_m2_s2
        );
    }
    let s = summary::summarize(&model, &protocol, &output);
    let result = ResultFile {
        beltsim_version: env!("CARGO_PKG_VERSION"),
        scene_file: file,
        overrides: &overrides,
        scene: &scene,
        derived,
        settle: output.settle,
        summary: &s,
        wall_time_s: wall,
        particle_steps_per_s: output.steps as f64 * model.count as f64 / wall,
        blocks: &output.blocks,
    };
    let json = serde_json::to_vec_pretty(&result).context("cannot serialise the result")?;
    // The CSV files in one batch (one sync of the folder), then result.json: its presence
    // means the run is complete, so it is renamed once the CSV files' renames are synced.
    let mut files = Batch::default();
    files.stage(
        &out_dir.join("profiles.csv"),
        &summary::profiles_csv(&s.profiles)?,
    )?;
    files.stage(&out_dir.join("series.csv"), &summary::series_csv(&output))?;
    files.stage(&out_dir.join("blocks.csv"), &summary::blocks_csv(&output)?)?;
    if let Some(t) = summary::trajectory_csv(&output) {
        files.stage(&out_dir.join("trajectory.csv"), &t?)?;
    }
    if let Some(t) = summary::snapshots_csv(&output) {
        files.stage(&out_dir.join("snapshots.csv"), &t?)?;
    }
    files.commit_then(&out_dir.join("result.json"), &json)?;
    println!(
        "V_x = {:.6} +- {:.6} m/s ({:.4} of 2 pi f A_x; {} samples, correlation time {:.3e} s{})",
        s.vx.mean_m_s,
        s.vx.sem_m_s,
        s.vx.relative_to_belt,
        s.vx.samples,
        s.vx.correlation_time_s,
        if s.vx.converged {
            ""
        } else {
            ", blocking not converged: the error is a lower bound"
        }
    );
    println!(
        "max overlap {:.3} of the smaller diameter, energy balance closed to {:.2e}, {:.3e} particle-steps/s",
        s.diagnostics.max_overlap_fraction,
        s.diagnostics.energy_residual_worst,
        result.particle_steps_per_s
    );
    println!("results in {}", out_dir.display());
    if figures {
        // After result.json: a figure that cannot be drawn loses none of the results.
        let written = run_figures(
            &out_dir,
            &name,
            protocol.seed,
            &model,
            &protocol,
            &output,
            &s,
        )
        .map_err(|e| {
            RunError::Internal(e.context(format!(
                "the results are in {}, but a figure failed",
                out_dir.display()
            )))
        })?;
        let names: Vec<String> = written
            .iter()
            .filter_map(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .collect();
        println!("figures: {} (and .svg)", names.join(", "));
    }
    Ok(())
}

/// The bar's fraction: `done` steps of the run's known ones, settling's `settle` so far and
/// the shaking's `shake`, so that its ETA (the time so far scaled by the steps left over the
/// steps done) is counted in steps. Settling's length is not known in advance: while it goes,
/// its steps so far stand for all of it, and the ETA errs high by as much as a settling step
/// costs more than a shaken one (about 2x at N = 20000, 1.5x at N = 200), not by how far
/// settling ends before its cap `settle_max_s`.
fn step_fraction(done: u64, settle: u64, shake: u64) -> f64 {
    let known = settle.saturating_add(shake);
    if known == 0 {
        0.0
    } else {
        done as f64 / known as f64
    }
}

#[cfg(test)]
mod tests {
    use super::step_fraction;

    #[test]
    fn the_bar_counts_steps_settling_so_far_and_all_of_the_shaking() {
        // While settling, 2000 steps of a run with 180000 shaking steps: the ETA is the time
        // so far times 180000 / 2000.
        let f = step_fraction(2000, 2000, 180_000);
        assert!((f - 2000.0 / 182_000.0).abs() < 1e-15, "{f}");
        assert!(((1.0 - f) / f - 90.0).abs() < 1e-9);
        // Shaking, 45 of 90 cycles of 2000 steps after 4000 settling steps.
        let f = step_fraction(4000 + 90_000, 4000, 180_000);
        assert!((f - 94_000.0 / 184_000.0).abs() < 1e-15, "{f}");
        assert_eq!(step_fraction(184_000, 4000, 180_000), 1.0);
        assert_eq!(step_fraction(0, 0, 0), 0.0);
    }
}
