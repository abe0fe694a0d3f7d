//! The options of `beltsim convergence`, the scene it studies (a scene file, or a study's
//! scene with its first point's overrides), and what every part of the analysis shares.

use std::path::PathBuf;

use anyhow::Context;
use beltsim_physics::{Model, Protocol};
use beltsim_scene::{FileKind, Scene};
use beltsim_study::Plan;

use crate::error::{AnalysisError, AnalysisResult};

/// Options of `beltsim convergence`.
// The fields' doc comments are the command's `--help` text, which shows `<name>` as written.
#[allow(rustdoc::invalid_html_tags)]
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
    /// Seeds of the statistical part (at least 2: the error across seeds needs two).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(2..))]
    pub seeds: u32,
    /// Averaging window of the statistical part in belt cycles, at least 1 (default: 4x the
    /// scene's).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub cycles: Option<u64>,
    /// Target standard error of V_x for the projection (m/s, above 0; default: half the error
    /// that the full window reaches with all seeds).
    #[arg(long, value_parser = crate::positive_number)]
    pub target_sem: Option<f64>,
    /// A short version (seconds), for smoke tests: fewer seeds, cycles and rungs.
    #[arg(long)]
    pub quick: bool,
    /// Threads, at least 1 (default: the number of cores).
    #[arg(long, value_parser = crate::at_least_one)]
    pub jobs: Option<usize>,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

pub(super) fn load_scene(args: &Args) -> AnalysisResult<(Scene, String)> {
    let text = std::fs::read_to_string(&args.path)
        .with_context(|| format!("cannot read {}", args.path.display()))?;
    if FileKind::of_text(&text) == FileKind::Study {
        let plan = Plan::load(&args.path, None)?;
        let point = plan
            .points
            .first()
            .ok_or_else(|| AnalysisError::Input(format!("{}: no points", args.path.display())))?;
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

/// What every part of the analysis shares: the scene, the output folder, the thread pool, and
/// the statistical part's size.
pub(super) struct Setup {
    /// The scene's model.
    pub model: Model,
    /// The scene's protocol.
    pub protocol: Protocol,
    /// The scene's name.
    pub name: String,
    /// Output folder.
    pub out: PathBuf,
    /// Belt period (s).
    pub period: f64,
    /// Threads for independent runs.
    pub pool: rayon::ThreadPool,
    /// Seeds of the statistical part.
    pub seeds: u32,
    /// Averaging window of the statistical part (cycles).
    pub cycles: u64,
}
