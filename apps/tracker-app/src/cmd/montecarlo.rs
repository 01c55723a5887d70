//! `tracker-app montecarlo`: seeded runs of a scenario or a suite in parallel, and
//! the table of their results against the Cramer-Rao bound.

use std::path::PathBuf;

use eval::montecarlo::{self, MonteCarloOptions, suite::SUITES};
use team_file::DEFAULT_SCENARIO;

use super::run::run_seconds;
use super::{Failure, bad_input, load_team};

/// The most runs per variant: ten thousand times the README's study, and a bound on
/// the results held in memory (a few hundred bytes a run).
const MAX_RUNS: i64 = 100_000;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A scenario shipped with the program, by name.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_SCENARIO, conflicts_with = "config")]
    pub scenario: String,
    /// A TOML scenario file instead.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Runs per variant, 1 to 100 000.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=MAX_RUNS))]
    pub runs: u32,
    /// Seed of the first run; run k uses seed + k (the last must fit in 64 bits).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulated seconds per run, at most 1e6 (default: the scenario's).
    #[arg(long, value_name = "SECONDS", value_parser = run_seconds)]
    pub duration: Option<f64>,
    /// Worker threads, 1 to 256 (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    pub threads: Option<u16>,
    /// Also evaluate every variant the core offers.
    ///
    /// The re-anchoring strategy, the event-step reading, the event period and the
    /// estimator.
    #[arg(long, conflicts_with = "suite")]
    pub variants: bool,
    /// Run a suite of generated cases instead of one scenario: `robustness` or
    /// `placement`.
    ///
    /// `robustness`: start errors up to 5 cm and 30 deg, random curves, circles both
    /// ways, occlusions of every camera. `placement`: robots set down 12-35 cm from the
    /// target at any heading, or 8 cm and 45 deg off the formation, each up to 1 cm and
    /// 5 deg off where its tracker believes it is; judged by "acquired in 15 s" and
    /// "tracks after". Each seed generates its own case; runs last 60 s unless
    /// --duration says otherwise.
    #[arg(long, value_name = "NAME", conflicts_with_all = ["config", "scenario"])]
    pub suite: Option<String>,
    /// Directory for montecarlo.md and montecarlo.json (default:
    /// `runs/montecarlo-<scenario or suite>`).
    #[arg(long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Log level on stderr.
    ///
    /// Per-run losses are info; the progress bar shows progress.
    #[arg(long, default_value = "warn")]
    pub log_level: String,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let scenario = load_team(args.config.as_deref(), &args.scenario)?;
    if args.seed.checked_add(u64::from(args.runs) - 1).is_none() {
        return Err(bad_input(format!(
            "--seed {} with --runs {}: the last run's seed would pass {}",
            args.seed,
            args.runs,
            u64::MAX
        )));
    }
    if let Some(duration) = args.duration {
        // Checked here too, so that a bad duration is the user's error (exit 2).
        scenario
            .clone()
            .set_duration(duration)
            .map_err(|reason| bad_input(format!("--duration {reason}")))?;
    }
    let options = MonteCarloOptions {
        runs: args.runs as usize,
        first_seed: args.seed,
        duration_s: args.duration,
        threads: args.threads.map(usize::from),
        variants: args.variants,
        suite: args.suite.clone(),
        output: args.output.clone().unwrap_or_else(|| {
            let subject = args.suite.as_deref().unwrap_or(&scenario.name);
            PathBuf::from(format!("runs/montecarlo-{subject}"))
        }),
    };
    if let Some(name) = &args.suite
        && !SUITES.contains(&name.as_str())
    {
        return Err(bad_input(format!(
            "--suite {name}: no such suite (there is: {})",
            SUITES.join(", ")
        )));
    }
    let table = montecarlo::run(&scenario, &options).map_err(|e| Failure::Runtime(e.into()))?;
    println!("{table}");
    Ok(())
}
