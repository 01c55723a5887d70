//! `khepera-emu`: runs a scenario's world in real time and presents each robot as a
//! pseudo-terminal speaking the Khepera II protocol.
//!
//! Prints `robot <radio id>: <device path>` per robot on stdout. Each robot obeys its own
//! commands at once; the target waits at its start until every robot's port has received a
//! wheel command, `D` (`--start-now` starts it at once), then the run goes on for `--duration`
//! seconds or until Ctrl-C or SIGTERM. The ground
//! truth goes to `--truth` as it is sampled, a record of one block per sample. Exit status 0 on
//! success, 2 for bad arguments or scenarios, 1 for failures while running.

use hal_sim::TeamWorld as _;
use std::io::{self, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use khepera_firmware::faults::DEFAULT_STALL_MS;
use khepera_firmware::{Emulator, EmulatorConfig, FaultConfig, TruthRecording};
use khepera_protocol::parse_baud;
use run_record::RecordWriter;
use runner::sim_run::truth_header;
use team_file::{DEFAULT_SCENARIO, Team};

#[derive(Debug, Parser)]
#[command(
    name = "khepera-emu",
    version,
    about = "Khepera II robots on pseudo-terminals",
    // Help wrapped to 100 columns at most (where clap wraps: a build with its
    // wrap_help); the longer helps below keep their own line breaks to fit unwrapped.
    max_term_width = 100
)]
struct Cli {
    /// Built-in scenario to run [default: paper-simulation].
    #[arg(long, conflicts_with = "config", value_name = "NAME")]
    scenario: Option<String>,
    /// Scenario file (TOML) to run.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Seed for the world and the faults [default: the scenario's].
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Wire speed the reply timing follows.
    #[arg(long, value_name = "N", default_value_t = 9600, value_parser = parse_baud)]
    baud: u32,
    /// Seconds to run, from when the target starts
    /// [default: until Ctrl-C or SIGTERM]
    #[arg(verbatim_doc_comment, long, value_name = "S", value_parser = parse_duration)]
    duration: Option<f64>,
    /// Start the target at once rather than when every robot's port has
    /// received a wheel command (D); the robots obey their commands at once
    /// either way
    #[arg(verbatim_doc_comment, long)]
    start_now: bool,
    /// Write the ground truth here as it goes, a sample per 0.1 s of world
    /// time on the robots' clock: a record (`tracker-app score RUN_DIR...
    /// --truth FILE` scores the robots' runs against it, `tracker-app export
    /// FILE` writes it as CSV)
    #[arg(verbatim_doc_comment, long, value_name = "FILE")]
    truth: Option<PathBuf>,
    /// Probability that a reply is garbled.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = parse_probability)]
    garble: f64,
    /// Probability that a reply is dropped.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = parse_probability)]
    drop: f64,
    /// Probability that a reply is delayed by --stall-ms.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = parse_probability)]
    stall: f64,
    /// How long a stalled reply is delayed, in milliseconds.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_STALL_MS)]
    stall_ms: u64,
    /// Probability that a reply is truncated (its first half, no line
    /// end)
    #[arg(verbatim_doc_comment, long, value_name = "P", default_value_t = 0.0, value_parser = parse_probability)]
    partial: f64,
    /// Probability that a stale reply line comes before the real one.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = parse_probability)]
    interleave: f64,
    /// Probability that the robot answers "Command not found" (and
    /// ignores the command)
    #[arg(verbatim_doc_comment, long, value_name = "P", default_value_t = 0.0, value_parser = parse_probability)]
    not_found: f64,
    /// Random faults start with reply number N (from 0); before it the
    /// line is clean
    #[arg(verbatim_doc_comment, long, value_name = "N", default_value_t = 0)]
    faults_from: u64,
    /// Close each robot's port after this many replies: the port disappears.
    #[arg(long, value_name = "N")]
    close_after: Option<u64>,
    /// Reset each robot once, instead of sending reply number N (from
    /// 0): the command is lost, the wheels stop, the counters are zeroed
    /// and the boot banner printed
    #[arg(verbatim_doc_comment, long, value_name = "N")]
    reset_at: Option<u64>,
    /// Log filter (RUST_LOG wins when set).
    #[arg(long, value_name = "L", default_value = "info")]
    log_level: String,
}

fn parse_duration(text: &str) -> Result<f64, String> {
    let seconds: f64 = text
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    if seconds.is_finite() && seconds > 0.0 {
        Ok(seconds)
    } else {
        Err(format!("{seconds}: must be a positive number of seconds"))
    }
}

fn parse_probability(text: &str) -> Result<f64, String> {
    let p: f64 = text
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(format!("{p}: a probability must be in [0, 1]"))
    }
}

/// Failures sorted by whose fault they are, for the exit status.
enum Failure {
    BadInput(anyhow::Error),
    Runtime(anyhow::Error),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(message) = init_logging(&cli.log_level) {
        eprintln!("error: {message}");
        return ExitCode::from(2);
    }
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::BadInput(error)) => {
            eprintln!("error: {error:#}");
            ExitCode::from(2)
        }
        Err(Failure::Runtime(error)) => {
            eprintln!("error: {error:#}");
            ExitCode::from(1)
        }
    }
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
        .with_writer(io::stderr)
        // Colours for a terminal only: a redirected log stays plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init()
        .map_err(|e| e.to_string())
}

fn run(cli: &Cli) -> Result<(), Failure> {
    let bad_input = |e: anyhow::Error| Failure::BadInput(e);
    let scenario = match &cli.config {
        Some(path) => Team::load(path),
        None => Team::built_in(cli.scenario.as_deref().unwrap_or(DEFAULT_SCENARIO)),
    }
    .map_err(|e| bad_input(e.into()))?;
    let seed = cli.seed.unwrap_or(scenario.seed);
    let world = scenario
        .build_world(seed)
        .with_context(|| format!("scenario {}", scenario.name))
        .map_err(bad_input)?;
    // Created now, so a bad path fails before the run rather than after it.
    let truth_out = cli
        .truth
        .as_ref()
        .map(|path| {
            RecordWriter::create(path)
                .map(|writer| TruthRecording::new(writer, truth_header(&scenario)))
                .with_context(|| format!("cannot create truth file {}", path.display()))
        })
        .transpose()
        .map_err(bad_input)?;
    let config = EmulatorConfig {
        baud: cli.baud,
        faults: FaultConfig {
            garble_probability: cli.garble,
            drop_probability: cli.drop,
            stall_probability: cli.stall,
            stall_ms: cli.stall_ms,
            partial_probability: cli.partial,
            interleave_probability: cli.interleave,
            not_found_probability: cli.not_found,
            close_after_replies: cli.close_after,
            random_from_reply: cli.faults_from,
            reset_at_reply: cli.reset_at,
            seed,
            ..FaultConfig::default()
        },
        wait_for_ports: !cli.start_now,
        ..EmulatorConfig::default()
    };
    if let Some(path) = &cli.truth {
        tracing::info!(path = %path.display(), "writing the truth as it goes");
    }
    let emulator = Emulator::start_recording(world, config, truth_out)
        .context("cannot start the emulator")
        .map_err(Failure::Runtime)?;
    announce(&emulator)
        .context("cannot write to stdout")
        .map_err(Failure::Runtime)?;
    let why = wait(&emulator, cli.duration);
    tracing::info!("stopping: {why}");
    let samples = emulator.truth().len();
    emulator.shutdown();
    if let Some(path) = &cli.truth {
        tracing::info!(samples, path = %path.display(), "truth written");
    }
    Ok(())
}

/// One line per robot, flushed: a parent process reads the paths from here.
fn announce(emulator: &Emulator) -> io::Result<()> {
    let mut out = io::stdout().lock();
    let mut robots: Vec<_> = emulator
        .radio_ids()
        .into_iter()
        .zip(emulator.device_paths())
        .collect();
    // Robot 1 first, whatever order the scenario lists them in.
    robots.sort_by_key(|(id, _)| *id);
    for (id, path) in robots {
        writeln!(out, "robot {id}: {}", path.display())?;
    }
    out.flush()
}

/// Blocks until the run should end, and says why. Says which robots the world waits
/// for, now and then, while it waits.
fn wait(emulator: &Emulator, duration: Option<f64>) -> &'static str {
    let (sender, receiver) = mpsc::channel();
    if let Err(error) = ctrlc::set_handler(move || {
        let _ = sender.send("interrupted");
    }) {
        tracing::warn!(%error, "Ctrl-C and SIGTERM will end the process abruptly");
    }
    let mut waiting_said: Option<Instant> = None;
    loop {
        if let Ok(why) = receiver.recv_timeout(POLL) {
            return why;
        }
        match emulator.started() {
            None => {
                if waiting_said.is_none_or(|at| at.elapsed() >= WAITING_NOTE) {
                    tracing::info!(
                        robots = ?emulator.silent_robots(),
                        "the target waits at its start until these robots' ports receive a wheel command, D (--start-now starts it at once); the robots obey their commands already"
                    );
                    waiting_said = Some(Instant::now());
                }
            }
            Some(start) => {
                if duration.is_some_and(|seconds| start.elapsed().as_secs_f64() >= seconds) {
                    return "duration reached";
                }
            }
        }
    }
}

/// How often the waiting loop looks at the clock and the signals.
const POLL: Duration = Duration::from_millis(20);
/// How often the "waiting for ports" note is repeated.
const WAITING_NOTE: Duration = Duration::from_secs(10);
