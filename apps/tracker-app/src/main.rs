//! `tracker-app`: runs the multi-robot tracker. This file holds the command line's
//! top level (the options of a run, the subcommands), the dispatch to each command's
//! module under `cmd`, the exit status each failure maps to, the error report and the
//! logging set-up.

mod cmd;
mod foxglove;
mod outputs;
mod plot;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use cmd::Failure;
use cmd::calibrate::Command as CalibrateCommand;
use cmd::run::{Backend, RunArgs};

/// Two Khepera II robots localise and follow a moving target from bearings alone.
///
/// With `--backend sim` it runs a scenario in the simulator (by default the paper's
/// simulation: a target on a circle, bearing noise U(-0.02, 0.02) rad), streams the run's
/// record (record.bin) with the effective configuration and a JSON summary into the
/// output directory, and prints the summary.
///
/// With `--backend khepera --port PATH --robot-id N --config FILE` it drives one real
/// robot: run one such process per robot; they share bearings over the radio turrets.
/// Ctrl-C stops the wheels and writes the run.
///
/// Exit status: 0 success, 1 failure at run time, 2 bad usage or bad input, 3 a
/// simulated run that completed but in which the target was never in every robot's
/// view at once (the team never acquired it: a result, not an error, and not a
/// success).
#[derive(Debug, Parser)]
#[command(version, about, long_about, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Commands>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Debug, Subcommand)]
enum Commands {
    /// Check a robot's serial link: versions, sensors, and the K213 scan as a text plot.
    Probe(cmd::probe::Args),
    /// Draw the paper's figures (PNG and SVG; PDF with the pdf feature) from a run directory; --animate draws the
    /// run as a GIF.
    Plot(cmd::plot::Args),
    /// Write a run's record (or the emulator's truth) as CSV (run.csv, one row per
    /// tick; run_long.csv, one row per robot and tick) or as MCAP for Foxglove (run.mcap).
    Export(cmd::export::Args),
    /// Print the summary of a run directory's record, or score hardware runs against
    /// the emulator's ground truth.
    ///
    /// With one RUN_DIR and no --truth: the summary of that run's own record (score a
    /// run again).
    ///
    /// With --truth FILE: hardware runs, one directory per robot of the team (each
    /// written by `tracker-app --backend khepera --robot-id N`, with its record.bin and
    /// config.toml), scored against the ground truth record that `khepera-emu --truth
    /// FILE` wrote during those runs. The runs and the truth are on one time base, the
    /// shared robot clock (seconds since 2023-11-14 22:13:20 UTC), so the emulator and
    /// the trackers must have run together on this host. The runs are merged into the
    /// record a simulated run of the team would have: each robot's cycle in the
    /// control-period slot it ran in, with the truth interpolated at the slot (linearly;
    /// headings the short way round). Cycles outside the truth's time are not scored,
    /// and the summary says how many. The summary is the simulator's, its times world
    /// time (0 when the emulator's world started).
    #[command(after_long_help = cmd::score::EXAMPLE)]
    Score(cmd::score::Args),
    /// Seeded runs in parallel, summarised against the Cramer-Rao bound per variant.
    Montecarlo(cmd::montecarlo::Args),
    /// Find the formation (line abreast, or an arc with each robot at its own
    /// distance) with the smallest Cramer-Rao bound for a camera, a body size and a
    /// team size, keeping a margin that grows as the robots close in; print the trade-off against the margin and the team size, draw it, and
    /// write a scenario of the chosen design that runs as it is.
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
    /// Rehearse the hardware flow in simulated time: each robot's control loop and
    /// serial driver (as `--backend khepera` runs them) against the emulator's firmware
    /// and serial faults, on a simulated clock instead of pseudo-terminals.
    ///
    /// A seed gives the same run every time, and a minute of robots takes a fraction of
    /// a second, so a change is judged on many seeds rather than on wall-clock runs
    /// (which differ by tens of points from run to run). As the emulator's, the world
    /// stands until every robot has sent its first wheel command. Prints, per seed, the
    /// share of the world's truth samples (every 0.1 s) with the target in every
    /// robot's view, then their mean.
    #[command(after_long_help = cmd::rehearse::EXAMPLE)]
    Rehearse(cmd::rehearse::Args),
    /// Make a random team radio key (128 bits from the operating system) and write
    /// it to FILE, readable by its owner only, or print it. Give every robot of the
    /// team the same key: `[radio] key_file = "FILE"` in the team file, or
    /// `--radio-key-file FILE`.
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
            Backend::Sim => cmd::sim::run(&cli.run),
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

fn init_logging(level: &str) -> Result<(), String> {
    use tracing_subscriber::EnvFilter;
    let filter = match std::env::var("RUST_LOG") {
        Ok(value) if !value.is_empty() => EnvFilter::try_new(value),
        _ => EnvFilter::try_new(level),
    }
    .map_err(|e| format!("bad log level '{level}': {e}"))?;
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // Colours for a terminal only: a redirected log stays plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init()
        .map_err(|e| e.to_string())
}
