//! `beltsim`: command-line front end.

mod aggregate_cmd;
mod bench;
mod bench_telemetry;
mod check;
mod convergence;
mod run_one;
mod slurm_cmd;
mod study_cmd;
mod summary;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

/// Granular discs on a vibrating conveyor belt (Gallas, Herrmann & Sokolowski 1993).
#[derive(Debug, Parser)]
#[command(name = "beltsim", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Validate a scene and print its derived numbers (Gamma, w0, t_c, e_n, dt, margins).
    Check {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Override a scene key, e.g. `--set belt.frequency_hz=20` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run one simulation and write result.json and CSV files.
    RunOne {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Random seed (overrides protocol.seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Override a scene key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output directory (default: out/<scene name>-seed<seed>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Run a study: points x seeds as worker processes, live telemetry, ensemble statistics.
    Run {
        /// Study file (TOML); omit with --resume.
        study: Option<PathBuf>,
        /// Concurrent workers (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Output folder (default: the study's output_dir, else out/<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also stream the recording to a Rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
        #[arg(long, value_name = "ADDR")]
        connect: Option<String>,
        /// Finish the study in this output folder (runs without a record).
        #[arg(long, value_name = "DIR")]
        resume: Option<PathBuf>,
        /// Study profile, e.g. `quick`.
        #[arg(long)]
        profile: Option<String>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
        /// Where the runs go: `local` (this machine) or `slurm` (a job array, see the README).
        #[arg(long, value_enum, default_value_t = Launcher::Local)]
        launcher: Launcher,
        /// Slurm: array tasks to split a new study into (default 4, at most one per run).
        #[arg(long, value_name = "N")]
        tasks: Option<u32>,
        /// Slurm: an extra sbatch argument for the array and the aggregate job, e.g.
        /// `--sbatch-arg=--partition=debug` (repeatable).
        #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
        sbatch_arg: Vec<String>,
        /// Slurm: wait until the aggregate job has ended, then print the results.
        #[arg(long)]
        wait: bool,
        /// Run only the runs with id % COUNT == INDEX and write partials/task-INDEX.bin instead
        /// of the results (what each Slurm array task runs).
        #[arg(long, value_name = "INDEX/COUNT", value_parser = parse_share)]
        share: Option<beltsim_ensemble::partial::Share>,
    },
    /// Merge the partial aggregates of a study run in shares (a Slurm job array) into its
    /// results.json, results.csv, plots and study.rrd.
    Aggregate {
        /// The study's output folder.
        dir: PathBuf,
        /// No summary table.
        #[arg(long)]
        quiet: bool,
    },
    /// One run of a study (started by the coordinator).
    #[command(hide = true)]
    Worker(beltsim_ensemble::worker::WorkerArgs),
    /// The aggregator of a study (started by the coordinator).
    #[command(hide = true)]
    Aggregator(beltsim_ensemble::aggregator::AggregatorArgs),
    /// Error against run time: statistical error of V_x and the profiles against the window and
    /// the seeds, and the integration error of Gear 5, Gear 6 and Verlet against dt and wall time.
    Convergence(convergence::Args),
    /// Measure the kernel's speed in particle-steps per second (single thread).
    Bench {
        /// Print a JSON array instead of a table.
        #[arg(long)]
        json: bool,
        /// Shorter measurements (for smoke tests; figures are noisier).
        #[arg(long)]
        quick: bool,
        /// Only the cases whose name contains this text.
        #[arg(long)]
        filter: Option<String>,
        /// Measure the telemetry instead: send cost, worker overhead, aggregator message rate.
        #[arg(long)]
        telemetry: bool,
        /// Measure a study with one worker against two.
        #[arg(long)]
        scaling: bool,
    },
}

/// Where `beltsim run` runs a study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Launcher {
    /// Worker processes on this machine.
    Local,
    /// A Slurm job array over a cluster's nodes and a dependent aggregate job.
    Slurm,
}

fn parse_share(s: &str) -> Result<beltsim_ensemble::partial::Share, String> {
    beltsim_ensemble::partial::Share::parse(s)
}

/// Exit codes: 0 success, 1 I/O or internal error, 2 invalid input (scene, refused time
/// step), 3 a run aborted by a guard.
fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { scene, set } => check::run(&scene, &set),
        Command::RunOne {
            scene,
            seed,
            set,
            out,
            quiet,
        } => run_one::run(&scene, seed, &set, out, quiet),
        Command::Run {
            study,
            jobs,
            out,
            connect,
            resume,
            profile,
            quiet,
            launcher,
            tasks,
            sbatch_arg,
            wait,
            share,
        } => {
            let args = beltsim_ensemble::coordinator::RunArgs {
                study,
                resume,
                jobs: jobs.unwrap_or_else(default_jobs),
                out,
                connect,
                profile,
                quiet,
                share,
            };
            match launcher {
                Launcher::Local => study_cmd::run(args),
                Launcher::Slurm => slurm_cmd::run(
                    args,
                    beltsim_ensemble::slurm::SlurmArgs {
                        tasks,
                        sbatch_args: sbatch_arg,
                        wait,
                        quiet,
                    },
                ),
            }
        }
        Command::Aggregate { dir, quiet } => aggregate_cmd::run(&dir, quiet),
        Command::Worker(args) => match beltsim_ensemble::worker::run(&args) {
            Ok(0) => Ok(()),
            Ok(c) => return ExitCode::from(c as u8),
            Err(e) => Err(e),
        },
        Command::Aggregator(args) => beltsim_ensemble::aggregator::run(&args),
        Command::Convergence(args) => convergence::run(&args),
        Command::Bench {
            json,
            quick,
            filter,
            telemetry,
            scaling,
        } => {
            if telemetry || scaling {
                bench::run_ensemble(json, quick, telemetry, scaling)
            } else {
                bench::run(json, quick, filter.as_deref())
            }
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit_code(&e))
        }
    }
}

/// Default number of concurrent workers or threads: the number of cores.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

/// Typed failures that decide the exit code.
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    /// Invalid input: a scene error or a refused time step.
    #[error("{0}")]
    Input(String),
    /// A run stopped by a guard.
    #[error("{0}")]
    Aborted(String),
}

fn exit_code(e: &anyhow::Error) -> u8 {
    match e.downcast_ref::<Failure>() {
        Some(Failure::Input(_)) => 2,
        Some(Failure::Aborted(_)) => 3,
        None => 1,
    }
}
