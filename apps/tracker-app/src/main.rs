//! `tracker-app`: runs the multi-robot tracker. This file holds the command line's
//! top level (the options of a run, the subcommands), the dispatch to each command's
//! module under `cmd`, the exit status each failure maps to, the error report and the
//! logging set-up.

#[cfg(test)]
mod cli_reference;
mod cmd;
mod foxglove;
mod outputs;
mod plot;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use cmd::Failure;
use cmd::calibrate::Command as CalibrateCommand;
use cmd::run::{Backend, RunArgs};

/// The top level's help: what the program does, its two backends and its exit status.
/// Its options (a run's) have no long help, so `--help` is `-h` and stays short: the
/// details are in each subcommand's `--help` and in docs/cli.md.
const ABOUT: &str = "\
Khepera II robots localise and follow a moving target from bearings alone. Without a subcommand \
it runs the tracker; the subcommands check robots, and score, draw and study runs.

--backend sim (the default) runs a scenario in the simulator (by default the paper's), writes the \
run's record, configuration and summary into --output and prints the summary; \
--backend khepera --port PATH --robot-id N --config FILE drives one real robot, one process per \
robot (they share bearings over the radio), and Ctrl-C stops the wheels and writes the run.

Exit status: 0 success, 1 failure at run time, 2 bad usage or input, 3 target never acquired (sim).";

/// Columns the help is wrapped to at most (fewer on a narrower terminal).
const HELP_COLUMNS: usize = 100;

#[derive(Debug, Parser)]
#[command(
    version,
    about = ABOUT,
    long_about = None,
    max_term_width = HELP_COLUMNS,
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Commands>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Debug, Subcommand)]
enum Commands {
    /// Check a robot's serial link: versions, sensors, and the K213 scan as a text plot.
    ///
    /// Then it checks what the code assumes of the K213: whether the image refreshes at
    /// the acquisition period set, whether the 4-bit image (M) has the first pixel in
    /// the high nibble, and whether the brightest pixel's index (O) counts from 0. Each
    /// line says holds, FAILED or undecided; the last says what to do about those that
    /// did not hold. Keep the target (or a bright stripe) in view.
    Probe(cmd::probe::Args),
    /// Draw the paper's figures (PNG and SVG) from a run directory; --animate draws a GIF.
    ///
    /// The figures go into --output (default: RUN_DIR/figures) as PNG and SVG, and as
    /// PDF too in a build with the pdf feature. `--animate` also draws the run as an
    /// animated GIF.
    Plot(cmd::plot::Args),
    /// Write a run's record (or the emulator's truth) as CSV, or as MCAP for Foxglove.
    ///
    /// CSV: run.csv, one row per tick, and run_long.csv, one row per robot and tick.
    /// MCAP: run.mcap, which Foxglove opens (see foxglove/layout.json).
    Export(cmd::export::Args),
    /// Print a run directory's summary, or score hardware runs against the emulator's truth.
    ///
    /// With one RUN_DIR and no --truth: the summary of that run's own record (score a
    /// run again).
    ///
    /// With --truth FILE: hardware runs scored against the ground truth record that
    /// `khepera-emu --truth FILE` wrote during those runs, one directory per robot of
    /// the team (each written by `tracker-app --backend khepera --robot-id N`, with its
    /// record.bin and config.toml). The runs and the truth are on one time base, the
    /// shared robot clock (seconds since 2023-11-14 22:13:20 UTC), so the emulator and
    /// the trackers must have run together on this host. The runs are merged into the
    /// record a simulated run of the team would have: each robot's cycle in the
    /// control-period slot it ran in, with the truth interpolated at the slot (linearly;
    /// headings the short way round). Cycles outside the truth's time are not scored,
    /// and the summary says how many. The summary is the simulator's, its times world
    /// time (0 when the emulator's target started).
    #[command(after_long_help = cmd::score::EXAMPLE)]
    Score(cmd::score::Args),
    /// Seeded runs in parallel, summarised against the Cramer-Rao bound per variant.
    ///
    /// Prints the table, and writes it into --output as montecarlo.md, with the options
    /// and every run's summary and seed in montecarlo.json.
    Montecarlo(cmd::montecarlo::Args),
    /// Find the formation with the smallest Cramer-Rao bound, and write a scenario of it.
    ///
    /// The formation is line abreast, or an arc with each robot at its own distance,
    /// for a camera, a body size and a team size, keeping a margin that grows as the
    /// robots close in. Prints the trade-off against the margin and the team size,
    /// draws it, and writes a scenario of the chosen design that runs as it is.
    ///
    /// The camera (view, ranges, bearing noise, target radius) is the base scenario's.
    /// Every robot must keep its desired bearing inside the half view by
    /// --heading-margin-deg + atan(--formation-error-m / range) + atan(target radius
    /// / range), and its range inside the camera's with the formation error to spare.
    #[command(after_long_help = cmd::design::EXAMPLE)]
    Design(cmd::design::Args),
    /// Measure a robot's wheel base, or fit its camera table, against a still target.
    #[command(subcommand)]
    Calibrate(CalibrateCommand),
    /// Rehearse the hardware flow (control loops, serial drivers, faults) in simulated time.
    ///
    /// Each robot's control loop and serial driver (as `--backend khepera` runs them)
    /// against the emulator's firmware and serial faults, on a simulated clock instead
    /// of pseudo-terminals. A seed gives the same run every time, and a minute of robots
    /// takes a fraction of a second, so a change is judged on many seeds rather than on
    /// wall-clock runs (which differ by tens of points from run to run). As on the
    /// emulator, the robots obey their commands from the first, and the target stands
    /// until every robot has sent its first wheel command.
    ///
    /// Prints, per seed, the share of the world's truth samples (every 0.1 s) with the
    /// target in every robot's view, then their mean.
    #[command(after_long_help = cmd::rehearse::EXAMPLE)]
    Rehearse(cmd::rehearse::Args),
    /// Make a random team radio key, and write it to a file or print it.
    ///
    /// The key is 128 bits from the operating system, written to FILE readable by its
    /// owner only, or printed. Give every robot of the team the same key: `[radio]
    /// key_file = "FILE"` in the team file, or `--radio-key-file FILE`.
    TeamKey(cmd::team_key::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let level = match &cli.command {
        Some(Commands::Probe(probe)) => &probe.log_level,
        Some(Commands::Plot(plot)) => &plot.log_level,
        Some(Commands::Export(export)) => &export.log_level,
        Some(Commands::Score(score)) => &score.log_level,
        Some(Commands::Montecarlo(mc)) => &mc.log_level,
        Some(Commands::Design(design)) => &design.log_level,
        Some(Commands::Rehearse(rehearse)) => &rehearse.log_level,
        Some(Commands::TeamKey(_)) => "warn",
        Some(Commands::Calibrate(command)) => &command.link().log_level,
        None => &cli.run.log_level,
    };
    if let Err(message) = init_logging(level) {
        eprintln!("error: {message}");
        return ExitCode::from(2);
    }
    let result = match &cli.command {
        Some(Commands::Probe(args)) => cmd::probe::run(args),
        Some(Commands::Plot(args)) => cmd::plot::run(args),
        Some(Commands::Export(args)) => cmd::export::run(args),
        Some(Commands::Score(args)) => cmd::score::run(args),
        Some(Commands::Montecarlo(args)) => cmd::montecarlo::run(args),
        Some(Commands::Design(args)) => cmd::design::run(args),
        Some(Commands::Rehearse(args)) => cmd::rehearse::run(args),
        Some(Commands::TeamKey(args)) => cmd::team_key::run(args),
        Some(Commands::Calibrate(command)) => cmd::calibrate::run(command),
        None => match cli.run.backend {
            Backend::Sim => {
                cmd::run::check_sim_options(&cli.run).and_then(|()| cmd::sim::run(&cli.run))
            }
            Backend::Khepera => cmd::khepera::run(&cli.run),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::BadInput(error)) => {
            eprintln!("error: {}", report(&error));
            ExitCode::from(2)
        }
        Err(Failure::Runtime(error)) => {
            eprintln!("error: {}", report(&error));
            ExitCode::from(1)
        }
        Err(Failure::Reported(code)) => ExitCode::from(code),
    }
}

/// Longest line of an error message printed: a parser quoting a 400 KB line of a
/// broken file says no more by quoting all of it.
const MAX_ERROR_LINE_CHARS: usize = 300;

/// The error and its causes, each said once: many of the library errors already
/// include their cause in their own text.
fn report(error: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if message.contains(text.trim()) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message
        .lines()
        .map(|line| {
            if line.chars().count() > MAX_ERROR_LINE_CHARS {
                let cut: String = line.chars().take(MAX_ERROR_LINE_CHARS).collect();
                format!(
                    "{cut}... ({} characters cut)",
                    line.chars().count() - MAX_ERROR_LINE_CHARS
                )
            } else {
                line.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The levels `--log-level` takes, alone or as `target=level` directives.
const LOG_LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];

/// Whether every comma-separated directive of `level` ends in a level: the filter's
/// own parser takes a bare word ("bogus") as a target and logs nothing, silently.
fn is_log_level(level: &str) -> bool {
    level.split(',').all(|directive| {
        let named = directive.rsplit('=').next().unwrap_or(directive);
        LOG_LEVELS.contains(&named.trim().to_ascii_lowercase().as_str())
    })
}

fn init_logging(level: &str) -> Result<(), String> {
    use tracing_subscriber::EnvFilter;
    if !is_log_level(level) {
        return Err(format!(
            "--log-level {level:?}: not a level (give one of {}, or target=level directives)",
            LOG_LEVELS.join(", ")
        ));
    }
    let filter = match std::env::var("RUST_LOG") {
        Ok(value) if !value.is_empty() => EnvFilter::try_new(value),
        _ => EnvFilter::try_new(level),
    }
    .map_err(|e| format!("bad log level '{level}': {e}"))?;
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        // Through whatever progress bar is shown: a log line prints above it.
        .with_writer(|| eval::progress::LogWriter)
        // Colours for a terminal only: a redirected log stays plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init()
        .map_err(|e| e.to_string())
}
