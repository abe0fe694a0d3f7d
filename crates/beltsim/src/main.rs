//! `beltsim`: command-line front end.

//!
//! It only parses the command line and calls the libraries: [`beltsim_runner`] for runs and
//! studies, [`beltsim_analysis`] for check, convergence and bench. Every failure reaches
//! [`exit_code`], the one place where exit codes are decided.

#![forbid(unsafe_code)]
// The commands' doc comments are their `--help` text, which shows `<name>` as written.
#![allow(rustdoc::invalid_html_tags)]

use std::path::PathBuf;
use std::process::ExitCode;

use beltsim_analysis::{AnalysisError, AnalysisResult};
use beltsim_runner::{RunError, RunResult};
use beltsim_study::Share;
use clap::{Parser, Subcommand, ValueEnum};

/// Granular discs on a vibrating conveyor belt (Gallas, Herrmann & Sokołowski 1993): single
/// runs, ensemble studies with live telemetry and error bars, convergence and benchmarks.
// `about` is this doc comment, not the crate's description (which speaks of the code).
#[derive(Debug, Parser)]
#[command(name = "beltsim", version)]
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
        /// Random seed, 0 to 2^63 - 1 (overrides protocol.seed).
        #[arg(long, value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64))]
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
        /// Also draw the run's figures (PNG and SVG): V_x per cycle, rho(z), u_x(z), and the
        /// snapshot and trajectories where the scene records them.
        #[arg(long)]
        figures: bool,
    },
    /// Run a study: points x seeds as worker processes, live telemetry, ensemble statistics.
    Run {
        /// Study file (TOML); omit with --resume.
        study: Option<PathBuf>,
        /// Concurrent workers, at least 1 (default: the number of cores).
        #[arg(long, value_parser = beltsim_analysis::at_least_one)]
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
        share: Option<Share>,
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
    /// Write DIR/report.html, one self-contained page of the study's provenance, results,
    /// figures and runs (also written at the end of every study and aggregate).
    Report {
        /// The study's output folder.
        dir: PathBuf,
    },
    /// One run of a study (started by the coordinator).
    #[command(hide = true)]
    Worker(beltsim_runner::worker::WorkerArgs),
    /// The aggregator of a study (started by the coordinator).
    #[command(hide = true)]
    Aggregator(beltsim_runner::aggregator::AggregatorArgs),
    /// Error against run time: statistical error of V_x and the profiles against the window and
    /// the seeds, and the integration error of Gear 5, Gear 6 and Verlet against dt and wall time.
    Convergence(beltsim_analysis::convergence::Args),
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
        /// Measure what a worker's checkpoints cost (size, write time, share of a run's time
        /// at the default interval).
        #[arg(long)]
        checkpoint: bool,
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

fn parse_share(s: &str) -> Result<Share, String> {
    Share::parse(s)
}

/// A failure of any command, as the libraries type it.
#[derive(Debug)]
enum Failure {
    /// Of a run, a study or a merge.
    Run(RunError),
    /// Of an analysis.
    Analysis(AnalysisError),
}

impl From<RunError> for Failure {
    fn from(e: RunError) -> Self {
        Failure::Run(e)
    }
}

impl From<AnalysisError> for Failure {
    fn from(e: AnalysisError) -> Self {
        Failure::Analysis(e)
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Run(e) => write!(f, "{e:#}"),
            Failure::Analysis(e) => write!(f, "{e:#}"),
        }
    }
}

/// Exit codes: 0 success, 1 I/O or internal error, 2 invalid input (scene, study, refused time
/// step, a folder in use), 3 a run aborted by a guard or an incomplete study, 130 a study
/// stopped by Ctrl-C (SIGINT), 143 one stopped by SIGTERM.
fn exit_code(e: &Failure) -> u8 {
    match e {
        Failure::Run(RunError::Input(_)) | Failure::Analysis(AnalysisError::Input(_)) => 2,
        Failure::Run(RunError::Aborted(_)) => 3,
        Failure::Run(RunError::Interrupted(signal)) => signal.exit_code(),
        Failure::Run(RunError::Internal(_)) | Failure::Analysis(AnalysisError::Internal(_)) => 1,
    }
}

fn run_result(r: RunResult<()>) -> Result<(), Failure> {
    r.map_err(Failure::from)
}

fn analysis_result(r: AnalysisResult<()>) -> Result<(), Failure> {
    r.map_err(Failure::from)
}

fn internal(r: anyhow::Result<()>) -> Result<(), Failure> {
    r.map_err(|e| Failure::Run(RunError::Internal(e)))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { scene, set } => {
            analysis_result(beltsim_analysis::check::run(&scene, &set))
        }
        Command::RunOne {
            scene,
            seed,
            set,
            out,
            quiet,
            figures,
        } => run_result(beltsim_runner::run_one::run(
            &scene, seed, &set, out, quiet, figures,
        )),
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
            let args = beltsim_runner::options::RunArgs {
                study,
                resume,
                jobs: jobs.unwrap_or_else(beltsim_analysis::default_jobs),
                out,
                connect,
                profile,
                quiet,
                share,
            };
            run_result(match launcher {
                Launcher::Local => beltsim_runner::launch::study(args),
                Launcher::Slurm => beltsim_runner::launch::slurm_study(
                    args,
                    beltsim_runner::slurm::SlurmArgs {
                        tasks,
                        sbatch_args: sbatch_arg,
                        wait,
                        quiet,
                    },
                ),
            })
        }
        Command::Aggregate { dir, quiet } => run_result(beltsim_runner::launch::merge(&dir, quiet)),
        Command::Report { dir } => run_result(beltsim_runner::launch::report(&dir)),
        Command::Worker(args) => match beltsim_runner::worker::run(&args) {
            Ok(0) => Ok(()),
            Ok(c) => return ExitCode::from(u8::try_from(c).unwrap_or(1)),
            Err(e) => internal(Err(e)),
        },
        Command::Aggregator(args) => internal(beltsim_runner::aggregator::run(&args)),
        Command::Convergence(args) => analysis_result(beltsim_analysis::convergence::run(&args)),
        Command::Bench {
            json,
            quick,
            filter,
            telemetry,
            scaling,
            checkpoint,
        } => {
            if telemetry || scaling || checkpoint {
                let which = beltsim_runner::bench::Which {
                    telemetry,
                    scaling,
                    checkpoint,
                };
                internal(beltsim_runner::bench::run_ensemble(json, quick, which))
            } else {
                internal(beltsim_analysis::bench::run(json, quick, filter.as_deref()))
            }
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(exit_code(&e))
        }
    }
}
